"""Numerical stability checks of the model on one extreme set-up.

What ``scripts/stability.py`` sweeps (and ``docs/stability.md`` reports), as a
library: a set-up is W/D0 (or ``"touching"``: W = D0/sqrt(lambda0), zero gap at
theta = 0), L/L0 and R0/L0, with R0 = 1.27 mm and mu = 1.43 MPa. Each is checked
for

* ``finite``: every array of :func:`model.solve` finite (both radius modes);
* ``energy_monotone``: E(theta) non-decreasing (M >= 0 for theta >= 0);
* ``torque_sign``: no negative torque;
* ``continuity``: no jump in E, M or l_B other than the torque jump at theta_c
  (:func:`jumps`);
* ``round_trip``: M -> theta -> M through :func:`model.invert_torque`
  (:func:`round_trip`);
* ``radius_modes``: the two radius modes agree exactly before contact and, where
  the extra stretch lambda/lambda0 - 1 stays below 10 %, within five times it after
  contact;
* ``float32``: float32 input gives finite values within 1e-3 relative of the
  float64 run, or a clear ModelError.

An exception other than :class:`model.ModelError` is a crash, and a failure.
"""

from __future__ import annotations

import math
import time
import traceback
import warnings

import numpy as np

import geomtrack.model as model

__all__ = ["TURN", "R0", "MU", "W_OVER_D0", "L_OVER_L0", "R0_OVER_L0", "QUICK", "CHECKS",
           "FIELDS", "make_pair", "angle_grid", "bad_fields", "jumps", "round_trip",
           "check_setup"]

TURN = 2 * math.pi
R0 = 1.27e-3
MU = 1.43e6
# "touching" is W = D0 / sqrt(lambda0): zero gap at theta = 0
W_OVER_D0 = ("touching", 1.0, 1.0 + 1e-12, 1.02, 4.0, 16.0, 100.0)
L_OVER_L0 = (1.0, 1.0 + 1e-12, 1.01, 1.14, 3.0)
R0_OVER_L0 = (1e-5, 1e-3, 1e-2, 0.2)
QUICK = dict(w=("touching", 1.0 + 1e-12, 100.0), l=(1.0 + 1e-12, 1.14, 3.0),
             r=(1e-5, 0.2))
CHECKS = ("finite", "energy_monotone", "torque_sign", "continuity", "round_trip",
          "radius_modes", "float32")
FIELDS = ("energy", "torque", "l_B", "stretch", "R", "helix_angle", "curvature",
          "E_twist", "E_stretch", "E_bend", "E_contact")
EPS = np.finfo(float).eps


def make_pair(w, l, r, *, dtype=np.float64):
    """The FilamentPair of one set-up (SI units), its inputs cast to ``dtype``.

    Parameters
    ----------
    w : float or "touching", W/D0
    l : float, L/L0
    r : float, R0/L0
    dtype : numpy float type of the inputs

    Returns
    -------
    pair : model.FilamentPair
    """
    L0 = R0 / r
    L = L0 * l
    if l == 1.0 + 1e-12:
        # L0 (1 + 1e-12) rounds; keep the intended strain exactly representable
        L = L0 + L0 * 1e-12
    W = 2 * R0 / math.sqrt(L / L0) if w == "touching" else 2 * R0 * w
    c = lambda v: dtype(v)  # noqa: E731
    return model.FilamentPair(R0=c(R0), L0=c(L0), L=c(L), W=c(W), mu=c(MU))


def angle_grid(pair, turns, n):
    """Twist angles, rad: uniform to ``turns`` turns, plus points crowding theta_c
    from both sides and small angles (where the Hookean limits and the flat E live)."""
    base = np.linspace(0.0, turns * TURN, n)
    small = np.geomspace(1e-9, 1e-1, 25)
    pts = [base, small]
    for radius in ("consistent", "frozen"):
        tc = model.theta_c(pair, radius=radius)
        if tc > 0:
            off = tc * np.geomspace(1e-10, 0.3, 20)
            pts += [tc - off, tc + off, [tc]]
        else:
            pts.append(np.geomspace(1e-12, 1e-2, 20))
    th = np.unique(np.concatenate(pts))
    return th[(th >= 0) & (th <= turns * TURN)]


def bad_fields(sol):
    return [f for f in FIELDS if not np.all(np.isfinite(getattr(sol, f)))]


def jumps(pair, theta, sol, radius, *, factor=20.0, levels=4):
    """Intervals of theta with a jump in E, M or l_B other than M's at theta_c.

    Returns a list of (quantity, theta_lo, theta_hi, size) for the persisting ones.
    """
    thc = sol.theta_c
    found = []
    for name in ("energy", "torque", "l_B"):
        y = getattr(sol, name)
        d = np.abs(np.diff(y))
        dt = np.diff(theta)
        # rate of change scaled to each interval: a smooth curve has comparable
        # rates in neighbouring intervals
        rate = d / dt
        k = 3
        pad = np.pad(rate, k, mode="edge")
        ref = np.array([np.median(np.r_[pad[i:i + k], pad[i + k + 1:i + 2 * k + 1]])
                        for i in range(rate.size)])
        scale = np.max(np.abs(y)) if y.size else 0.0
        floor = 1e-9 * scale
        cand = np.flatnonzero((d > factor * ref * dt + floor))
        # The documented jump at contact, for M (and l_B leaving 0): solve() flags
        # contact from its theta_c, while each angle's helix uses theta_c(s) of its
        # own fixed point, which may differ by rounding: the jump can land a few
        # 1e-9 relative to one side of theta_c.
        near = lambda a, b: a <= thc * (1 + 1e-8) and b >= thc * (1 - 1e-8)  # noqa: E731
        for i in cand[:40]:
            a, b = theta[i], theta[i + 1]
            if name in ("torque", "l_B") and near(a, b):
                continue
            size0 = d[i]
            persist = True
            for _ in range(levels):
                m = 0.5 * (a + b)
                v = getattr(model.solve(pair, np.array([a, m, b]), radius=radius), name)
                # keep the half with the larger change
                if abs(v[1] - v[0]) >= abs(v[2] - v[1]):
                    b = m
                    dv = abs(v[1] - v[0])
                else:
                    a = m
                    dv = abs(v[2] - v[1])
                if name in ("torque", "l_B") and near(a, b):
                    persist = False
                    break
                if dv < 0.3 * size0:   # a smooth change halves; a jump stays
                    persist = False
                    break
            if persist and dv > floor:
                found.append((name, float(a), float(b), float(dv)))
    return found


def round_trip(pair, sol, *, samples=4):
    """Worst errors of M -> theta -> M at a few angles.

    Returns
    -------
    worst_theta : float, distance from the angle to the nearest root over
        (1e-11 rad + 1e-9 theta): at most 1 passes (invert_torque refines roots to
        1e-13 rad absolute, which is 1e-4 relative at theta = 1e-9 rad)
    worst_M : float, |M(root) - M| over all roots, over
        (1e-9 M + |dM/dtheta| 1e-11 rad): at most 1 passes
    """
    th, M = sol.theta, sol.torque
    pick = np.unique(np.linspace(1, th.size - 1, samples).astype(int))
    wt = wm = 0.0
    for i in pick:
        if not M[i] > 0:
            continue
        r = model.invert_torque(pair, M[i])
        if r.theta.size == 0:
            return math.inf, math.inf
        wt = max(wt, float(np.min(np.abs(r.theta - th[i])) / (1e-11 + 1e-9 * th[i])))
        keep = ~r.at_contact
        # roots held at theta_c sit inside the jump: M there is not a function value
        if np.any(keep):
            t = r.theta[keep]
            h = 1e-6 * np.maximum(t, 1e-9)
            Mb = model.solve(pair, np.concatenate([t, t + h])).torque
            back, slope = Mb[:t.size], np.abs(Mb[t.size:] - Mb[:t.size]) / h
            wm = max(wm, float(np.max(np.abs(back - M[i]) / (1e-9 * M[i] + 1e-11 * slope))))
    return wt, wm


def check_setup(w, l, r, *, turns, n, samples=4):
    """Run every check on one set-up.

    Returns
    -------
    row : dict
        ``fail`` maps each check to a message ('' when passed); figures for the
        report.
    """
    row = {"w": w, "l": l, "r": r, "fail": {c: "" for c in CHECKS}, "error": "",
           "theta_c": math.nan, "radius_diff": math.nan, "trip_theta": math.nan,
           "trip_M": math.nan, "f32_diff": math.nan, "seconds": 0.0}
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        # the sweep twists to 50 turns on purpose: not degrees given as radians
        warnings.simplefilter("ignore", model.ModelWarning)
        row = _check(row, w, l, r, turns=turns, n=n, samples=samples)
    row["seconds"] = time.perf_counter() - t0
    return row


def _check(row, w, l, r, *, turns, n, samples):
    try:
        pair = make_pair(w, l, r)
    except model.ModelError as exc:
        row["error"] = f"ModelError: {exc}"
        return row
    try:
        theta = angle_grid(pair, turns, n)
        sols = {m: model.solve(pair, theta, radius=m) for m in ("consistent", "frozen")}
        sol = sols["consistent"]
        row["theta_c"] = sol.theta_c
        for m, s in sols.items():
            bad = bad_fields(s)
            if bad:
                row["fail"]["finite"] += f"{m}: non-finite {', '.join(bad)}; "
        for m, s in sols.items():
            E, M = s.energy, s.torque
            scale = np.max(np.abs(E))
            dE = np.diff(E)
            # rounding of E itself (64 eps |E|) is not a decrease
            dec = np.flatnonzero(dE < -64 * EPS * np.maximum(np.abs(E[1:]), scale * 1e-3))
            if dec.size:
                i = dec[0]
                row["fail"]["energy_monotone"] += (
                    f"{m}: E falls by {-dE[i]:.3g} J at theta = {theta[i + 1]:.6g} rad "
                    f"({dec.size} intervals); ")
            neg = np.flatnonzero(M[1:] < -64 * EPS * np.max(np.abs(M))) + 1
            if neg.size:
                i = neg[0]
                row["fail"]["torque_sign"] += (f"{m}: M = {M[i]:.3g} N m at theta = "
                                               f"{theta[i]:.6g} rad; ")
            for q, a, b, size in jumps(pair, theta, s, m):
                row["fail"]["continuity"] += (f"{m}: {q} jumps by {size:.3g} in "
                                              f"[{a:.9g}, {b:.9g}] rad; ")
        # radius modes: identical where both are straight, close after contact
        c, f = sols["consistent"], sols["frozen"]
        straight = ~c.contact & ~f.contact
        if np.any(straight):
            dd = np.max(np.abs(c.energy[straight] - f.energy[straight])
                        / np.maximum(np.abs(c.energy[straight]), 1e-300))
            if dd > 1e-12:
                row["fail"]["radius_modes"] += f"differ by {dd:.3g} before contact; "
        both = c.contact | f.contact
        if np.any(both) and np.max(c.energy) > 0:
            # relative to the curve's scale: E itself starts from 0 at contact
            rel = np.max(np.abs(f.energy[both] - c.energy[both])) / np.max(c.energy)
            extra = np.max(c.stretch / pair.lambda0 - 1)
            row["radius_diff"] = float(rel)
            row["extra_stretch"] = float(extra)
            # The modes differ only through R = R0/sqrt(lambda) against
            # R0/sqrt(lambda0): they must converge as the twist-induced stretch
            # vanishes. Past 10 % extra stretch they describe different physics (the
            # frozen radius is outside its validity), which is reported, not failed.
            if extra < 0.1 and not rel <= 5 * extra + 1e-10:
                row["fail"]["radius_modes"] += (
                    f"energies differ by {rel:.3g} of max E after contact, "
                    f"more than 5 (lambda/lambda0 - 1) = {5 * extra:.3g}; ")
        if samples:
            wt, wm = round_trip(pair, sol, samples=samples)
            row["trip_theta"], row["trip_M"] = wt, wm
            if not (wt <= 1 and wm <= 1):
                row["fail"]["round_trip"] = (f"angle off by {wt:.3g}, torque by {wm:.3g} "
                                             "times the tolerance")
        # float32 input
        try:
            p32 = make_pair(w, l, r, dtype=np.float32)
            s32 = model.solve(p32, theta.astype(np.float32))
            bad = bad_fields(s32)
            if bad:
                row["fail"]["float32"] += f"non-finite {', '.join(bad)}; "
            else:
                sel = sol.energy > 1e-6 * np.max(sol.energy)
                d32 = float(np.max(np.abs(s32.energy[sel] / sol.energy[sel] - 1))) \
                    if np.any(sel) else 0.0
                row["f32_diff"] = d32
                if not d32 <= 1e-3:
                    row["fail"]["float32"] += f"energy differs by {d32:.3g} relative; "
        except model.ModelError as exc:
            row["f32_diff"] = math.nan
            row["f32_error"] = str(exc)
    except model.ModelError as exc:
        row["error"] = f"ModelError: {exc}"
    except Exception as exc:                                     # noqa: BLE001
        row["error"] = f"CRASH {type(exc).__name__}: {exc}"
        row["fail"]["finite"] = "crash: " + traceback.format_exc(limit=3).replace("\n", " ")
    return row
