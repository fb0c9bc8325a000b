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
           "check_setup", "F_NAT", "LOAD_FACTORS", "LOAD_W", "LOAD_R0_OVER_L0",
           "BUNDLE_N", "BUNDLE_W", "BUNDLE_L_OVER_L0", "BUNDLE_R0_OVER_L0", "LOAD_CHECKS",
           "BUNDLE_CHECKS", "make_loaded_pair", "make_bundle", "check_load_setup",
           "check_bundle_setup", "refusals", "force_excess", "BUNDLE_LOAD_N",
           "BUNDLE_LOAD_W", "BUNDLE_LOAD_FACTORS", "BUNDLE_LOAD_TURNS",
           "BUNDLE_LOAD_ANGLES", "BUNDLE_LOAD_CHECKS", "PAPER_L0", "PAPER_W",
           "make_loaded_bundle", "check_bundle_load_setup"]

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
          *(f"E_{t}" for t in model.TERMS))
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


def jumps(pair, theta, sol, radius, *, factor=20.0, levels=4, load=None):
    """Intervals of theta with a jump in E, M or l_B other than M's at theta_c.

    ``pair`` may be a FilamentBundle; ``load`` (N) bisects the intervals under that
    prescribed axial force. Returns a list of (quantity, theta_lo, theta_hi, size)
    for the persisting ones. Under a load l_B may also jump where the clamp stops
    being held at contact (l_B = 0 there by definition, the helix's value after;
    energy and torque stay continuous): an interval whose ends differ in ``held``
    is no jump of l_B.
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
            held = getattr(sol, "held", None)
            if name == "l_B" and held is not None and held[i] != held[i + 1]:
                continue
            size0 = d[i]
            persist = True
            for _ in range(levels):
                m = 0.5 * (a + b)
                v = getattr(model.solve(pair, np.array([a, m, b]), radius=radius,
                                        load=load), name)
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
                if name == "l_B" and load is not None:
                    h = model.solve(pair, np.array([a, b]), radius=radius, load=load).held
                    if h[0] != h[1]:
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
        _curve(row, theta, sols, pair, FIELDS)
        _radius_modes(row, sols, pair.lambda0)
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


# --- load mode and ring bundles ----------------------------------------------------
#: The natural force scale mu pi R0^2, N (the paper's pre-stretch tension is 0.74 of it)
F_NAT = MU * math.pi * R0 ** 2
#: Loads of the load-mode scan, in units of F_NAT: tiny to huge
LOAD_FACTORS = (1e-9, 1e-6, 1e-3, 1.0, 1e3)
#: W over the untwisted diameter under the load, D0/sqrt(lambda_u): 1 touches
LOAD_W = (1.0, 1.0 + 1e-12, 1.02, 16.0, 100.0)
LOAD_R0_OVER_L0 = (1e-5, 1e-2, 0.2)
BUNDLE_N = (3, 4, 5, 6)
#: W over the ring's touching diameter D0/(sin(pi/n) sqrt(L/L0)): 1 touches untwisted
BUNDLE_W = (1.0, 1.0 + 1e-12, 1.02, 100.0)
BUNDLE_L_OVER_L0 = (1.14, 3.0)
BUNDLE_R0_OVER_L0 = (1e-5, 1e-2, 0.2)
LOAD_CHECKS = ("finite", "energy_monotone", "torque_sign", "continuity", "force_balance")
BUNDLE_CHECKS = ("finite", "energy_monotone", "torque_sign", "continuity", "radius_modes",
                 "helix_radius", "load_mode")
LOAD_FIELDS = FIELDS + ("L", "axial_force", "contraction", "E_load")
#: Ring bundles under a prescribed load (:func:`check_bundle_load_setup`): n, W over
#: the touching diameter of the untwisted ring under the load (or ``"paper"``: the
#: paper's W = 40 mm; 0.99: no solution, a ModelError), load over F_NAT from the
#: pair's tiny to its huge, and 10
BUNDLE_LOAD_N = (3, 4, 5, 6)
BUNDLE_LOAD_W = (0.99, 1.02, 1.5, "paper")
BUNDLE_LOAD_FACTORS = (1e-9, 1e-6, 1e-3, 1.0, 10.0, 1e3)
#: 0 to 6 turns on 13 uniform angles (every half turn), plus 1e-6 rad and theta_c
#: (1 -+ 1e-3): straight, the contact transition and large twist
BUNDLE_LOAD_TURNS, BUNDLE_LOAD_ANGLES = 6, 13
BUNDLE_LOAD_CHECKS = ("finite", "energy_monotone", "torque_sign", "force_balance",
                      "untwisted", "fixed_distance", "refusal")
#: The paper's slender filaments: L = 172 mm at L/L0 = 1.14, W = 40 mm (R0/L0 = 0.0084)
PAPER_L0, PAPER_W = 0.172 / 1.14, 0.040


def make_loaded_pair(w, r, f):
    """The pair and load (N) of one load-mode set-up.

    Parameters
    ----------
    w : float, W over D0/sqrt(lambda_u), the diameter of the untwisted filaments
        stretched by the load (1: they touch untwisted)
    r : float, R0/L0
    f : float, load over F_NAT = mu pi R0^2

    Returns
    -------
    pair : model.FilamentPair, its L the untwisted distance under the load (load
        mode does not use it; the pair must still be valid)
    load : float, N
    """
    L0 = R0 / r
    load = f * F_NAT
    probe = model.FilamentPair(R0=R0, L0=L0, L=L0, W=2 * R0, mu=MU)
    L_u = model.untwisted_length(probe, load)
    W = w * 2 * R0 / math.sqrt(L_u / L0)
    return model.FilamentPair(R0=R0, L0=L0, L=max(L_u, L0), W=W, mu=MU), load


def make_bundle(n, w, l, r):
    """The FilamentBundle of one set-up: n filaments, W over the ring's touching
    diameter D0/(sin(pi/n) sqrt(L/L0)), L/L0 and R0/L0 (R0 = 1.27 mm)."""
    L0 = R0 / r
    L = L0 + L0 * 1e-12 if l == 1.0 + 1e-12 else L0 * l
    W = w * 2 * R0 / (math.sin(math.pi / n) * math.sqrt(L / L0))
    return model.FilamentBundle(n=n, R0=R0, L0=L0, L=L, W=W, mu=MU)


def _grid(tcs, turns, n):
    base = np.linspace(0.0, turns * TURN, n)
    pts = [base, np.geomspace(1e-9, 1e-1, 25)]
    for tc in tcs:
        if tc > 0:
            off = tc * np.geomspace(1e-10, 0.3, 20)
            pts += [tc - off, tc + off, [tc]]
        else:
            pts.append(np.geomspace(1e-12, 1e-2, 20))
    th = np.unique(np.concatenate(pts))
    return th[(th >= 0) & (th <= turns * TURN)]


def _radius_modes(row, sols, lambda0):
    """The ``radius_modes`` check of one set-up's two solutions, into ``row``:
    identical where both are straight, close after contact."""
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
        extra = np.max(c.stretch / lambda0 - 1)
        row["radius_diff"], row["extra_stretch"] = float(rel), float(extra)
        # The modes differ only through R = R0/sqrt(lambda) against
        # R0/sqrt(lambda0): they must converge as the twist-induced stretch
        # vanishes. Past 10 % extra stretch they describe different physics (the
        # frozen radius is outside its validity), which is reported, not failed.
        if extra < 0.1 and not rel <= 5 * extra + 1e-10:
            row["fail"]["radius_modes"] += (
                f"energies differ by {rel:.3g} of max E after contact, "
                f"more than 5 (lambda/lambda0 - 1) = {5 * extra:.3g}; ")


def _curve(row, theta, sols, system, fields, load=None):
    """finite, energy_monotone, torque_sign and continuity of solutions by mode."""
    for m, s in sols.items():
        bad = [f for f in fields if getattr(s, f) is not None
               and not np.all(np.isfinite(getattr(s, f)))]
        if bad:
            row["fail"]["finite"] += f"{m}: non-finite {', '.join(bad)}; "
            continue
        E, M = s.energy, s.torque
        scale = np.max(np.abs(E))
        dE = np.diff(E)
        # rounding of E itself (64 eps |E|) is not a decrease; under a load E holds
        # load * (L_u - L), whose rounding is eps load L per operation
        floor = 64 * EPS * load * np.max(np.abs(s.L)) if load is not None else 0.0
        dec = np.flatnonzero(dE < -(64 * EPS * np.maximum(np.abs(E[1:]), scale * 1e-3)
                                    + floor))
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
        for q, a, b, size in jumps(system, theta, s, m, load=load):
            row["fail"]["continuity"] += (f"{m}: {q} jumps by {size:.3g} in "
                                          f"[{a:.9g}, {b:.9g}] rad; ")


def force_excess(sol, load, unit):
    """|F - load| over its tolerance at each angle (0 where held at contact).

    The tolerance is 1e-9 load plus what rounding L to 8 eps relative costs: the
    filaments' stiffness along their length, unit (1 + 2/lambda^3) / L0 with
    ``unit`` the tension per unit of lambda - lambda^-2 (2 pi R0^2 mu for a pair),
    times 8 eps L. At a load of 1e-9 mu pi R0^2 that second term is ~1e-6 of the
    load: no double-precision L balances it better.
    """
    lam = sol.stretch
    L0 = sol.pair.L0
    k = unit * (1.0 + 2.0 / lam ** 3) / L0
    tol = 1e-9 * load + k * 8 * EPS * np.abs(sol.L)
    return np.where(sol.held, 0.0, np.abs(sol.axial_force - load) / tol)


def _solve_recording(system, theta, **kw):
    """model.solve, with the ModelWarnings it raised (other than the degrees one)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", model.ModelWarning)
        s = model.solve(system, theta, **kw)
    said = [str(w.message) for w in caught if issubclass(w.category, model.ModelWarning)
            and "degrees given as radians" not in str(w.message)]
    return s, said


def check_load_setup(w, r, f, *, turns, n, radii=("consistent", "frozen")):
    """Every load-mode check on one set-up (:func:`make_loaded_pair`).

    Checks ``finite`` (every array of the Solution, L, axial force, contraction and
    E_load included), ``energy_monotone`` (the potential counted from the untwisted
    pair under the load never falls), ``torque_sign``, ``continuity`` (as at fixed
    distance; the torque is continuous at contact under a load, its held stretch
    ~1e-8 wide lies inside the excused neighbourhood of theta_c) and
    ``force_balance`` (the axial force equals the load at every angle not held at
    contact, to 1e-9 relative plus the rounding of L: :func:`force_excess`; the
    model's ModelWarnings are kept in ``warned``). A radius mode that raises a
    ModelError is listed with its message, not failed.

    Returns
    -------
    row : dict, like :func:`check_setup`'s, with ``refused`` (mode -> message),
        ``miss`` (worst :func:`force_excess`), ``L_range`` (min, max of L/L0)
    """
    row = {"w": w, "r": r, "f": f, "fail": {c: "" for c in LOAD_CHECKS}, "error": "",
           "refused": {}, "theta_c": math.nan, "miss": math.nan,
           "L_range": (math.nan, math.nan), "seconds": 0.0}
    t0 = time.perf_counter()
    try:
        pair, load = make_loaded_pair(w, r, f)
        tcs = []
        for m in radii:
            try:
                tcs.append(model.solve(pair, [0.0], load=load, radius=m).theta_c)
            except model.ModelError:
                pass
        theta = _grid(tcs, turns, n)
        sols = {}
        for m in radii:
            try:
                s, said = _solve_recording(pair, theta, load=load, radius=m)
            except model.ModelError as exc:
                row["refused"][m] = str(exc)
                continue
            sols[m] = s
            excess = force_excess(s, load, 2 * math.pi * R0 ** 2 * MU)
            worst = float(np.max(excess))
            row["miss"] = worst if not np.isfinite(row["miss"]) else max(row["miss"], worst)
            if said:
                row["warned"] = row.get("warned", "") + f"{m}: {said[0]}; "
            if not worst <= 1:
                i = int(np.argmax(np.nan_to_num(excess, nan=np.inf)))
                miss = abs(s.axial_force[i] / load - 1.0)
                row["fail"]["force_balance"] += (
                    f"{m}: axial force {miss:.2g} off the load at theta = "
                    f"{theta[i]:.6g} rad ({int(np.sum(~(excess <= 1)))} angles beyond "
                    "the tolerance)" + (", with a ModelWarning; " if said else "; "))
        if "consistent" in sols:
            s = sols["consistent"]
            row["theta_c"] = s.theta_c
            row["L_range"] = (float(np.min(s.L) / pair.L0), float(np.max(s.L) / pair.L0))
        _curve(row, theta, sols, pair, LOAD_FIELDS, load=load)
    except model.ModelError as exc:
        row["error"] = f"ModelError: {exc}"
    except Exception as exc:                                     # noqa: BLE001
        row["error"] = f"CRASH {type(exc).__name__}: {exc}"
        row["fail"]["finite"] = "crash: " + traceback.format_exc(limit=3).replace("\n", " ")
    row["seconds"] = time.perf_counter() - t0
    return row


def check_bundle_setup(nf, w, l, r, *, turns, n):
    """Every ring-bundle check on one set-up (:func:`make_bundle`).

    At fixed distance, both radius modes: ``finite`` (helix_radius included),
    ``energy_monotone``, ``torque_sign``, ``continuity``, ``radius_modes`` (as
    :func:`check_setup`), ``helix_radius`` (after contact the helices' radius is
    R/sin(pi/n) to 1e-12, 0 before); ``load_mode``: under the bundle's own
    pre-stretch tension n pi R0^2 mu (lambda0 - lambda0^-2) (consistent radius)
    every output finite, the axial force the load (:func:`force_excess`), the
    torque non-negative and at theta = 0 the clamp distance L to 1e-9.
    """
    row = {"n": nf, "w": w, "l": l, "r": r, "fail": {c: "" for c in BUNDLE_CHECKS},
           "error": "", "theta_c": math.nan, "radius_diff": math.nan,
           "extra_stretch": math.nan, "miss": math.nan, "seconds": 0.0}
    t0 = time.perf_counter()
    try:
        b = make_bundle(nf, w, l, r)
        tcs = [model.solve(b, [0.0], radius=m).theta_c for m in ("consistent", "frozen")]
        theta = _grid(tcs, turns, n)
        sols = {m: model.solve(b, theta, radius=m) for m in ("consistent", "frozen")}
        row["theta_c"] = sols["consistent"].theta_c
        _curve(row, theta, sols, b, FIELDS + ("helix_radius",))
        for m, s in sols.items():
            want = np.where(s.contact, s.R / b.sigma, 0.0)
            dr = np.max(np.abs(s.helix_radius - want) / np.maximum(want, R0 * 1e-300))
            if not dr <= 1e-12:
                row["fail"]["helix_radius"] += f"{m}: off R/sin(pi/n) by {dr:.3g}; "
        _radius_modes(row, sols, b.lambda0)
        lam0 = b.lambda0
        load = nf * math.pi * R0 ** 2 * MU * (lam0 - lam0 ** -2)
        if load > 0:
            try:
                s, said = _solve_recording(b, theta, load=load)
                bad = [k for k in LOAD_FIELDS + ("helix_radius",)
                       if not np.all(np.isfinite(getattr(s, k)))]
                row["miss"] = float(np.max(force_excess(s, load,
                                                       nf * math.pi * R0 ** 2 * MU)))
                msg = ""
                if bad:
                    msg += f"non-finite {', '.join(bad)}; "
                if not row["miss"] <= 1:
                    msg += (f"axial force off the load by {row['miss']:.2g} times the "
                            "tolerance; ")
                if np.any(s.torque < -64 * EPS * np.max(np.abs(s.torque))):
                    msg += "negative torque; "
                if not abs(s.L[0] / b.L - 1) <= 1e-9:
                    msg += f"L(0) = {s.L[0]!r} m, not the clamp distance {b.L!r} m; "
                row["fail"]["load_mode"] = msg
            except model.ModelError as exc:
                row["fail"]["load_mode"] = f"ModelError: {exc}"
    except model.ModelError as exc:
        row["error"] = f"ModelError: {exc}"
    except Exception as exc:                                     # noqa: BLE001
        row["error"] = f"CRASH {type(exc).__name__}: {exc}"
        row["fail"]["finite"] = "crash: " + traceback.format_exc(limit=3).replace("\n", " ")
    row["seconds"] = time.perf_counter() - t0
    return row


def make_loaded_bundle(n, w, f, *, L0=PAPER_L0):
    """The ring bundle and load (N) of one load-mode set-up (R0 = 1.27 mm).

    Parameters
    ----------
    n : int, 3 to 6
    w : float, W over the touching diameter 2 R0/(sin(pi/n) sqrt(lambda_u)) of the
        untwisted ring stretched by the load (1: neighbours touch untwisted), or
        ``"paper"``: W = :data:`PAPER_W`; below 1 the untwisted ring under the load
        would overlap (load mode must refuse it)
    f : float, load over F_NAT = mu pi R0^2
    L0 : float, m (default the paper's, R0/L0 = 0.0084)

    Returns
    -------
    bundle : model.FilamentBundle, its L the untwisted distance under the load (not
        below L0, nor below the distance at which its neighbours touch untwisted:
        load mode does not use it, the bundle must still be valid)
    load : float, N
    """
    load = f * F_NAT
    probe = model.FilamentBundle(n=n, R0=R0, L0=L0, L=L0, W=1.0, mu=MU)
    L_u = model.untwisted_length(probe.equivalent_pair, load, scale=probe.scale())
    if w == "paper":
        W = PAPER_W
    else:
        W = w * 2 * R0 / (math.sin(math.pi / n) * math.sqrt(L_u / L0))
    L = max(L_u, L0)
    need = L0 * (2 * R0 / (W * math.sin(math.pi / n))) ** 2
    if need > L:
        L = need * (1 + 1e-9)
    return model.FilamentBundle(n=n, R0=R0, L0=L0, L=L, W=W, mu=MU), load


def check_bundle_load_setup(nf, w, f, *, turns=BUNDLE_LOAD_TURNS, n=BUNDLE_LOAD_ANGLES):
    """``model.solve(bundle, theta, load=F)`` (consistent radius) on one set-up of
    :func:`make_loaded_bundle`, checked for

    * ``finite``: every output (energy, torque, l_B, L, axial_force, contraction,
      E_load, stretch, R, helix_radius, ...) finite;
    * ``energy_monotone``, ``torque_sign``: the potential never falls, the torque
      is never negative (as :func:`check_load_setup`);
    * ``force_balance``: the axial force the load at every angle not held at contact,
      to 1e-9 relative plus the rounding of L (:func:`force_excess`);
    * ``untwisted``: at theta = 0 the clamp distance is L_u (contraction 0 to 1e-12 L0);
    * ``fixed_distance``: independently, the fixed-distance bundle at the solution's
      L at the largest angle not held where a FilamentBundle at that L is valid
      (L >= L0, neighbours apart untwisted) has the load as its reaction (1e-9 plus
      the rounding of L) and the same torque (1e-9);
    * ``refusal``: W below the touching diameter under the load (w < 1) has no
      solution and must raise a ModelError naming W.

    A set-up without a solution must raise a ModelError: it is recorded in
    ``error`` (not a failure); any other exception is a crash (``finite`` fails).
    The contraction L_u - L is not required to be >= 0: the twist energy
    mu V q0^2/(2 lambda) falls with the stretch, so under a large load (where the
    filaments barely shorten geometrically) the twisted ring is longer than the
    untwisted one; ``c_min`` reports the smallest contraction over L0.

    Returns
    -------
    row : dict, ``fail`` (check -> message), ``error``, ``warned``, ``theta_c``,
        ``miss`` (worst relative |F/load - 1|), ``excess`` (worst
        :func:`force_excess`), ``L_range``, ``c_min``, ``seconds``
    """
    row = {"n": nf, "w": w, "f": f, "fail": {c: "" for c in BUNDLE_LOAD_CHECKS},
           "error": "", "warned": "", "theta_c": math.nan, "miss": math.nan,
           "excess": math.nan, "L_range": (math.nan, math.nan), "c_min": math.nan,
           "seconds": 0.0}
    t0 = time.perf_counter()
    fields = LOAD_FIELDS + ("helix_radius",)
    try:
        b, load = make_loaded_bundle(nf, w, f)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", model.ModelWarning)
            tc = model.solve(b, [0.0], load=load).theta_c
        th = [np.linspace(0.0, turns * TURN, n), [1e-6]]
        if tc > 0:
            th.append(tc * np.array([1 - 1e-3, 1 + 1e-3]))
        theta = np.unique(np.concatenate(th))
        s, said = _solve_recording(b, theta, load=load)
        row["warned"] = said[0] if said else ""
        row["theta_c"] = s.theta_c
        L0 = b.L0
        bad = [k for k in fields if not np.all(np.isfinite(getattr(s, k)))]
        if bad:
            row["fail"]["finite"] = f"non-finite {', '.join(bad)}"
        else:
            row["L_range"] = (float(np.min(s.L) / L0), float(np.max(s.L) / L0))
            row["c_min"] = float(np.min(s.contraction) / L0)
            row["miss"] = float(np.max(np.abs(s.axial_force / load - 1.0)))
            excess = force_excess(s, load, nf * math.pi * R0 ** 2 * MU)
            row["excess"] = float(np.max(excess))
            if not row["excess"] <= 1:
                i = int(np.argmax(excess))
                row["fail"]["force_balance"] = (
                    f"axial force {row['miss']:.2g} off the load at theta = "
                    f"{theta[i]:.6g} rad ({int(np.sum(excess > 1))} angles beyond the "
                    "tolerance)" + (", with a ModelWarning" if said else ""))
            scale = np.max(np.abs(s.energy))
            floor = 64 * EPS * load * np.max(np.abs(s.L))
            dE = np.diff(s.energy)
            dec = np.flatnonzero(dE < -(64 * EPS * np.maximum(np.abs(s.energy[1:]),
                                                               scale * 1e-3) + floor))
            if dec.size:
                i = dec[0]
                row["fail"]["energy_monotone"] = (f"E falls by {-dE[i]:.3g} J at theta = "
                                                  f"{theta[i + 1]:.6g} rad")
            neg = np.flatnonzero(s.torque < -64 * EPS * np.max(np.abs(s.torque)))
            if neg.size:
                i = neg[0]
                row["fail"]["torque_sign"] = (f"M = {s.torque[i]:.3g} N m at theta = "
                                              f"{theta[i]:.6g} rad")
            if not abs(s.contraction[0]) <= 1e-12 * L0:
                row["fail"]["untwisted"] = (f"contraction {s.contraction[0]!r} m at "
                                            "theta = 0")
            # a FilamentBundle at L: L >= L0, neighbours apart untwisted there
            valid = (s.L >= L0) & (b.W * b.sigma * np.sqrt(s.L / L0) >= 2 * R0 * (1 + 1e-12))
            ok = np.flatnonzero(~s.held & valid & (theta > 0))
            if ok.size:
                k = ok[-1]
                bk = model.FilamentBundle(n=nf, R0=R0, L0=L0, L=float(s.L[k]), W=b.W,
                                          mu=MU)
                fx = model.solve(bk, [theta[k]])
                # the tolerance of force_excess: 1e-9 plus the rounding of L
                lam = fx.stretch[0]
                slack = (nf * math.pi * R0 ** 2 * MU * (1.0 + 2.0 / lam ** 3) / L0
                         * 8 * EPS * bk.L / load)
                dF = abs(fx.axial_force[0] / load - 1.0)
                dM = abs(fx.torque[0] - s.torque[k]) / max(abs(s.torque[k]), 1e-300)
                if not (dF <= 1e-9 + slack and dM <= 1e-9):
                    row["fail"]["fixed_distance"] = (
                        f"at theta = {theta[k]:.6g} rad the fixed-distance bundle at L "
                        f"has F/load - 1 = {dF:.2g} (tolerance {1e-9 + slack:.2g}), "
                        f"torque off by {dM:.2g}")
        if w != "paper" and w < 1:
            row["fail"]["refusal"] = "no ModelError: solved a ring that overlaps untwisted"
    except model.ModelError as exc:
        row["error"] = f"ModelError: {exc}"
        if w == "paper" or w >= 1:
            row["fail"]["refusal"] = "ModelError where a solution exists"
        elif "W =" not in str(exc):
            row["fail"]["refusal"] = "the ModelError does not name W"
    except Exception as exc:                                     # noqa: BLE001
        row["error"] = f"CRASH {type(exc).__name__}: {exc}"
        row["fail"]["finite"] = "crash: " + traceback.format_exc(limit=3).replace("\n", " ")
    row["seconds"] = time.perf_counter() - t0
    return row


def refusals():
    """Set-ups without a solution, each of which must raise a ModelError naming its
    culprit.

    Returns
    -------
    rows : list of dict, ``case``, ``culprit`` (a string the message must contain),
        ``error`` (the message, or what happened instead), ``ok``
    """
    paper = model.FilamentPair(R0=R0, L0=0.172 / 1.14, L=0.172, W=0.040, mu=MU)
    L0 = paper.L0
    th = np.linspace(0.0, 10.0, 5)
    wt3 = 2 * R0 / (math.sin(math.pi / 3) * math.sqrt(1.14))
    cases = [
        ("load = 0", "load = 0.0", lambda: model.solve(paper, th, load=0.0)),
        ("load = -F_NAT", "load = -", lambda: model.solve(paper, th, load=-F_NAT)),
        ("load = NaN", "load = nan", lambda: model.solve(paper, th, load=math.nan)),
        ("load = inf", "load = inf", lambda: model.solve(paper, th, load=math.inf)),
        ("load = True", "load = True", lambda: model.solve(paper, th, load=True)),
        ("load without the stretch term", "'stretch'",
         lambda: model.solve(paper, th, load=1.0, terms=("twist", "bend", "contact"))),
        ("W/D0 = 1 - 1e-6 under a tiny load (1e-9 F_NAT): the untwisted filaments "
         "overlap", "W =",
         lambda: model.solve(model.FilamentPair(R0=R0, L0=L0, L=3 * L0,
                                                W=2 * R0 * (1 - 1e-6), mu=MU),
                             th, load=1e-9 * F_NAT)),
        ("frozen radius, W = D0, load 1e-3 F_NAT, R0/L0 = 0.2: the clamps contract "
         "until R0/sqrt(L/L0) > W/2", "radius = 'frozen'",
         lambda: model.solve(model.FilamentPair(R0=R0, L0=R0 / 0.2, L=1.14 * R0 / 0.2,
                                                W=2 * R0, mu=MU),
                             np.linspace(0, 20, 21), load=1e-3 * F_NAT, radius="frozen")),
        ("bundle n = 7", "n = 7",
         lambda: model.FilamentBundle(n=7, R0=R0, L0=L0, L=0.172, W=0.04, mu=MU)),
        ("bundle n = 1", "n = 1",
         lambda: model.FilamentBundle(n=1, R0=R0, L0=L0, L=0.172, W=0.04, mu=MU)),
        ("bundle n = 3.0 (not an integer)", "n = 3.0",
         lambda: model.FilamentBundle(n=3.0, R0=R0, L0=L0, L=0.172, W=0.04, mu=MU)),
        ("bundle n = 3, W 1e-9 below the ring's touching diameter", "W =",
         lambda: model.FilamentBundle(n=3, R0=R0, L0=L0, L=0.172, W=wt3 * (1 - 1e-9),
                                      mu=MU)),
        ("bundle n = 6 touching at L/L0 = 1.14, under a load 1e-9 F_NAT (less "
         "stretched, the filaments overlap)", "W =",
         lambda: model.solve(model.FilamentBundle(
             n=6, R0=R0, L0=L0, L=0.172, W=2 * R0 / (0.5 * math.sqrt(1.14)), mu=MU),
             th, load=1e-9 * F_NAT)),
    ]
    out = []
    for name, culprit, call in cases:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", model.ModelWarning)
                call()
            out.append({"case": name, "culprit": culprit, "error": "no error", "ok": False})
        except model.ModelError as exc:
            out.append({"case": name, "culprit": culprit, "error": f"ModelError: {exc}",
                        "ok": culprit in str(exc)})
        except Exception as exc:                                 # noqa: BLE001
            out.append({"case": name, "culprit": culprit,
                        "error": f"CRASH {type(exc).__name__}: {exc}", "ok": False})
    return out
