"""Prescribed axial load: the clamp distance free, a force on the sliding clamp.

Under a load F (N) pulling the sliding clamp away from the fixed one, the pair at
twist theta sits at the clamp distance L and bundle fraction l_B that minimise the
potential

    Pi(theta; L, l_B) = E_el(theta, L, l_B) - F L,

E_el = E_tot + mu V f(L/L0) the elastic energy counted from the relaxed filaments
(E_tot is counted from the untwisted pair at the same L; f(x) = x^2 + 2/x - 3). The
2-D minimisation is nested: for each L the fixed-distance minimisation over l_B
(:func:`model.solve`), whose ``axial_force`` is dE_el/dL at the minimising l_B
(envelope theorem), then a 1-D root of axial_force(L) = F. For a stable state the
axial force increases with L (Pi convex in L), so the root is unique on each
branch (docs/model_load.md says what is and is not guaranteed).

Three states per angle:

- straight (before contact): L > L_c(theta), the clamp distance at which the
  filaments would just touch at that twist (closed form, :func:`contact_length`);
- helix (after contact): L < L_c(theta);
- held at contact: with bend or contact energy the axial force jumps UP as L
  crosses L_c(theta) from below (the helix is born with a finite curvature), and a
  load inside the jump holds the clamp at L = L_c(theta) exactly, the filaments
  touching at one point. Pi has a corner there; its derivative along the contact
  curve is the torque.

The torque at fixed load is dPi/dtheta = (partial E_el / partial theta) at the
equilibrium (L, l_B) by the envelope theorem (both are stationary), which is the
fixed-distance torque at L(theta); on the held stretch it is the derivative along
L = L_c(theta), by complex step through the closed form.
"""

from __future__ import annotations

import math
import numbers
import warnings

import numpy as np

# SciPy's solvers are imported in the functions that use them: importing them
# takes about a second, which every process that measures frames would pay for a
# contact angle alone.

from .params import ModelError, ModelWarning, PairAt, _check_args
from .energy import TERMS, stretch_energy

__all__ = ["check_load", "untwisted_length", "contact_length", "theta_c_under_load",
           "equilibrium_under_load"]

_EPS = np.finfo(float).eps
_H = 1e-30
# relative distance below L_c(theta) where the helix branch's axial force is taken
# as its limit at contact (the held test)
_BELOW = 1e-9


def _tension_unit(pair, scale=None):
    """2 pi R0^2 mu, N: the two filaments' tension per unit of lambda - lambda^-2
    (times the stretch weight a_stretch of a ring bundle on its equivalent pair:
    n pi R0^2 mu for its n filaments)."""
    return 2.0 * math.pi * pair.R0 ** 2 * pair.mu * (1.0 if scale is None else scale[1])


def check_load(pair, load, scale=None):
    """Validate a ``load=`` option for this pair; return it as a float (N).

    The model's filaments are straight or helical under tension. A load <= 0 leaves
    the untwisted filaments slack (0) or compressed (< 0): they would buckle or coil
    into plectonemes, which the model does not describe, so only a positive load is
    accepted. Under the load the untwisted filaments thin to R0/sqrt(lambda_u): W
    must be at least twice that.
    """
    if isinstance(load, bool) or not isinstance(load, numbers.Real):
        raise ModelError(f"load = {load!r}: expected a real axial force in N")
    load = float(load)
    if not math.isfinite(load):
        raise ModelError(f"load = {load!r}: expected a finite axial force in N")
    if load <= 0:
        raise ModelError(
            f"load = {load!r} N: expected a positive tension on the sliding clamp (at "
            "zero load the untwisted filaments are slack and under a negative one "
            "compressed: they buckle, which the model does not describe)")
    lam_u = untwisted_length(pair, load, scale=scale) / pair.L0
    if pair.W * pair.W * lam_u < 4.0 * pair.R0 ** 2 * (1.0 - 16 * _EPS):
        d = 2.0 * pair.R0 / math.sqrt(lam_u)
        raise ModelError(
            f"W = {pair.W!r} m is below the diameter {d!r} m at which the untwisted "
            f"filaments, stretched by load = {load!r} N (lambda_u = {lam_u!r}), touch "
            "each other: expected W at least that (they would overlap)")
    return load


def untwisted_length(pair, load, *, scale=None):
    """Clamp distance of the untwisted pair under a load, L_u = lambda_u L0, m.

    lambda_u solves 2 pi R0^2 mu (lambda - lambda^-2) = load (eq. sig_N, two
    filaments), written for a = lambda - 1 as a (3 + 3a + a^2) = tau (1 + a)^2,
    tau = load / (2 pi R0^2 mu), free of cancellation at small loads; Newton's
    method on the bracket [0, tau] (the polynomial is -tau at 0, tau (2 + tau) at tau).
    ``scale``: a ring bundle's weights on its equivalent pair (model.bundle).
    """
    _check_args(pair, load=load)
    tau = load / _tension_unit(pair, scale)
    lo, hi = 0.0, tau
    a = tau / 3.0 if tau < 1.0 else tau
    for _ in range(200):
        f = a * (3.0 + a * (3.0 + a)) - tau * (1.0 + a) ** 2
        if f == 0.0:
            break
        if f < 0:
            lo = a
        else:
            hi = a
        df = 3.0 + a * (6.0 + 3.0 * a) - 2.0 * tau * (1.0 + a)
        new = a - f / df if df > 0 else 0.5 * (lo + hi)
        if not lo <= new <= hi:
            new = 0.5 * (lo + hi)
        if abs(new - a) <= 2 * _EPS * abs(new) or hi - lo <= 2 * _EPS * hi:
            a = new
            break
        a = new
    return pair.L0 * (1.0 + a)


def contact_length(pair, theta, *, radius="consistent"):
    """Clamp distance at which straight filaments twisted by theta just touch, m.

    Parameters
    ----------
    pair : FilamentPair (its own L is not used)
    theta : ndarray of float or complex, rad, >= 0
    radius : {"consistent", "frozen"}

    Returns
    -------
    L_c : ndarray, m; the filaments touch for L <= L_c. inf for theta >= pi (the
        straight state has met the axis), 0 where they never touch at that twist.

    Notes
    -----
    Contact is W cos(theta/2) = 2R (eq. thetac). Consistent radius, R = R0/sqrt(lambda1)
    with lambda1 = sqrt(L^2 + W^2 sin^2(theta/2))/L0 (eq. lambda1):
    L_c^2 = (4 R0^2 L0 / (W^2 cos^2(theta/2)))^2 - W^2 sin^2(theta/2).
    Frozen radius R = R0 sqrt(L0/L): L_c = 4 R0^2 L0 / (W^2 cos^2(theta/2)).
    Complex theta is carried through (the torque on the held stretch).
    """
    _check_args(pair, theta=theta)
    th = np.asarray(theta)
    c = np.cos(0.5 * th)
    with np.errstate(divide="ignore", invalid="ignore"):
        Lf = 4.0 * pair.R0 ** 2 * pair.L0 / (pair.W ** 2 * c * c)
        if radius == "frozen":
            Lc = Lf
        else:
            sn = np.sin(0.5 * th)
            q = Lf * Lf - (pair.W * sn) ** 2
            Lc = np.sqrt(np.where(np.real(q) > 0, q, 0.0))
    return np.where(np.real(th) >= np.pi, np.inf, Lc)


def _axial(pair, th, L, contact, opts, near=None, tol=None, hint=None, lean=True,
           given=None):
    """The fixed-distance equilibrium at per-angle L: the dict of solve._equilibrium
    (``near``: minimisers l_B at nearby distances, to start from; ``tol``: per-angle
    tolerances of l_B, default the option's; ``hint``: estimates of l_B for the full
    search's refinement). ``lean`` (default): only l_B, stretch, axial_force and the
    fixed-point root s, what a trial distance needs; ``given`` = (l_B, s): the full
    dict at those minimisers (the returned distances' outputs, computed once)."""
    from .solve import _equilibrium
    r = _equilibrium(PairAt(pair, L), th, np.broadcast_to(contact, th.shape).copy(),
                     opts["radius"], opts["terms"], opts["bending_filaments"],
                     opts["tol"] if tol is None else tol, near=near,
                     scale=opts.get("scale"), hint=hint,
                     lean=lean and given is None, given=given)
    if opts["radius"] == "consistent" and np.isrealobj(L):
        # Shorter than the filaments allow: stretched less than lambda_min = (2 R0/W)^2
        # they would be thicker than W and overlap at the clamps. The fixed point then
        # holds R at W/2 and returns a meaningless force (1e29 times a load, found by
        # a stability scan of pairs touching under their load at small twist): mark
        # it as below any load, so that the root search moves up (and an angle
        # left there is refused below, never returned).
        short = r["stretch"] * pair.W ** 2 < 4.0 * pair.R0 ** 2 * (1.0 - 16 * _EPS)
        if np.any(short):
            r["axial_force"] = np.where(short, -np.inf, r["axial_force"])
    return r


def theta_c_under_load(pair, load, *, radius="consistent",
                       terms=TERMS, bending_filaments=2,
                       tol=1e-14, scale=None):
    """Twist angle at which the filaments first touch under a prescribed load, rad.

    The root of F_straight(theta, L_c(theta)) = load: at theta_c the straight
    filaments' equilibrium clamp distance is the contact distance L_c(theta)
    (:func:`contact_length`). 0 when the untwisted filaments touch under the load.

    Notes
    -----
    Safeguarded Newton's method on g(theta) = F_straight(theta, L_c(theta)) - load,
    from the contact angle of filaments stretched to the untwisted pair's lambda_u.
    Each step evaluates g at the iterate and at a point 1e-7 rad above it in one
    vectorised call (the slope by that difference: it only steers the iteration,
    the root is g's), keeping a bracket [lo, hi] with g(lo) < 0 <= g(hi) and
    bisecting where a step leaves it. It stops when a step is below
    1e-15 + 4 eps theta (the tolerance of the Brent root over single-angle
    evaluations it replaces, which took about 17 calls where this takes 3 to 5).
    The angle returned is one where g < 0 (evaluated), within a few of those
    tolerances of the root: the straight filaments do not touch there yet, so the
    angle-by-angle contact test of :func:`model.solve` (g >= 0) agrees with
    theta > theta_c down to g's rounding.
    """
    opts = {"radius": radius, "terms": terms, "bending_filaments": bending_filaments,
            "tol": tol, "scale": scale}

    def g(t):
        t = np.asarray(t, dtype=float)
        Lc = contact_length(pair, t, radius=radius)
        out = np.full(t.shape, -load)    # no contact at any distance at this twist
        ok = np.flatnonzero(Lc > 0)
        if ok.size:
            out[ok] = _axial(pair, t[ok], Lc[ok], False, opts)["axial_force"] - load
        return out

    hi = math.pi * (1.0 - 1e-12)
    # start: W cos(theta/2) = 2 R0/sqrt(lambda_u), the contact of filaments at the
    # untwisted pair's stretch under the load
    lam_u = untwisted_length(pair, load, scale=scale) / pair.L0
    cos_h = min(2.0 * pair.R0 / (pair.W * math.sqrt(lam_u)), 1.0)
    t = min(max(2.0 * math.acos(cos_h), 1e-3), 0.999 * hi)
    dt = 1e-7
    g0, ghi, gt, gt2 = g(np.array([0.0, hi, t, t + dt]))
    if g0 >= 0:
        return 0.0
    if ghi <= 0:                         # cannot happen for a positive load
        return math.pi
    lo = 0.0
    slope = (gt2 - gt) / dt
    for _ in range(100):
        if gt < 0:
            lo = t
        else:
            hi = t
        new = t - gt / slope if slope > 0 else math.nan
        tol_t = 1e-15 + 4 * _EPS * t
        if abs(new - t) <= tol_t or hi - lo <= tol_t:
            break
        if not lo < new < hi:            # (NaN too)
            new = 0.5 * (lo + hi)
        t = new
        # (the difference below t near pi, where L_c grows without bound)
        h = dt if t + dt < hi else -dt
        gt, gt2 = g(np.array([t, t + h]))
        slope = (gt2 - gt) / h
    # Return an angle at which the straight filaments do not touch yet (g < 0), so
    # that the contact mask (g >= 0, angle by angle) is theta > theta_c there: the
    # root estimate or a few tolerances below it, else the bracket's lower end.
    if lo == t and abs(new - t) <= tol_t:
        return float(t)                  # (g(t) < 0 evaluated, within tol of the root)
    if not math.isfinite(new) or abs(new - t) > tol_t:
        new = 0.5 * (lo + hi)
    cand = np.array([new, new - tol_t, new - 4 * tol_t, new - 16 * tol_t])
    cand = cand[cand > lo]
    if cand.size:
        below = cand[g(cand) < 0]
        if below.size:
            return float(below[0])
    return float(lo)


def _helix_predictor(pair, th, load, lam_u, scale=None):
    """A first clamp distance after contact, and the helices' lateral length c, m.

    The closed forms after contact (eqs. LB and lambdaa: lambda L0 = sqrt(L^2 + c^2),
    c = s + R (theta - theta_c), s = sqrt(W^2 - 4R^2), R = R0/sqrt(lambda)) with the
    energy of twist and stretch only, E = mu V (q0^2/(2 lambda) + f(lambda)), whose
    axial force mu V f_q'(lambda) L/(L0^2 lambda) is set to the load by bisection in
    lambda (it increases with lambda). Bend, contact and the straight segments'
    slope are left out: the model's own iteration corrects for them.
    """
    q2 = (pair.R0 * th / pair.L0) ** 2
    muV = pair.muV
    if scale is not None:           # a ring bundle on its equivalent pair
        q2 = q2 * scale[0] / scale[1]
        muV = muV * scale[1]
    L0, W = pair.L0, pair.W

    def geo(lam):
        R = pair.R0 / np.sqrt(lam)
        s = np.sqrt(np.maximum(W * W - 4 * R * R, 0.0))
        return s + R * np.maximum(th - 2.0 * np.arctan2(s, 2 * R), 0.0)

    def force(lam):
        c = geo(lam)
        L = np.sqrt(np.maximum((L0 * lam) ** 2 - c * c, 0.0))
        g = 2.0 * lam - (2.0 + 0.5 * q2) / (lam * lam)
        return muV * g * L / (L0 * L0 * lam) - load

    lo = np.full(th.shape, max(lam_u, 1.0) * (1.0 - 1e-3))
    lo = np.minimum(lo, np.maximum(geo(lo) / L0, 1e-3))
    hi = np.full(th.shape, max(lam_u, 1.0))
    for _ in range(60):
        up = force(hi) < 0
        if not up.any():
            break
        hi = np.where(up, 2.0 * hi, hi)
    for _ in range(30):              # a start: 1e-9 relative is plenty
        mid = 0.5 * (lo + hi)
        neg = force(mid) < 0
        lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
    lam = 0.5 * (lo + hi)
    c = geo(lam)
    L = np.sqrt(np.maximum((L0 * lam) ** 2 - c * c, (1e-3 * L0) ** 2))
    return L, c


#: Angles above which the helix branch is first solved on every SUBSAMPLE-th one,
#: whose L(theta) interpolated then starts the others. Every fourth: the spline's
#: error (~4e-15 of L on the paper's pair at 1801 angles, 16 times below every
#: eighth's) then meets the stopping test at the first evaluation for almost all
#: the others, and a call on twice the subsample costs little more.
_MANY, _SUBSAMPLE = 64, 4


def _subsample(th):
    """Indices of the angles th (1-D) solved first: all of them up to _MANY, else
    every _SUBSAMPLE-th in order of theta and the largest, distinct angles only (a
    spline of their L(theta) starts the others)."""
    n = th.size
    if n <= _MANY:
        return np.arange(n)
    order = np.argsort(th, kind="stable")
    first = order[::_SUBSAMPLE]
    if first[-1] != order[-1]:
        first = np.append(first, order[-1])
    # (a spline needs increasing abscissae)
    return first[np.concatenate([[True], np.diff(th[first]) > 0])]


def _evaluator(pair, th, contact, opts, hint=None):
    """F(idx, L, prev, tol) for :func:`_root_L` at the angles th (1-D) with their
    branch ``contact`` (False: straight, True: helix): one vectorised fixed-distance
    evaluation whatever the mix (each angle's result is that of its own call). A helix
    angle with a previous evaluation follows the basin it found; its first, full
    search refines from ``hint`` (estimates of l_B, optional)."""
    def F(idx, x, prev, tk):
        return _axial(pair, th[idx], x, contact[idx], opts,
                      near=None if prev is None else _near(prev), tol=tk,
                      hint=None if prev is not None or hint is None else hint[idx])
    return F


def _start(L_a, hi):
    """The first clamp distance :func:`_root_L` evaluates, from the predictor L_a
    below the upper end hi."""
    return np.where(np.isfinite(hi), np.minimum(L_a, 0.5 * (L_a + hi)), L_a)


def _near(prev):
    """The local search's (centre, half-width) from the root iteration's prediction;
    the default half-width where the prediction is not known yet."""
    c = np.clip(prev["near"], 0.0, 1.0)
    d = np.minimum(c, 1.0 - c)
    w = np.where(np.isfinite(prev["width"]), np.maximum(prev["width"], 1e-3 * d), 1e-2 * d)
    return c, w


def _root_L(F, L_a, hi, fhi, k_est, load, tol, *, maxiter=60, tol_first=1e-6,
            first=None):
    """Per-angle root of F(idx, L) = load, F increasing in L, L in (0, hi).

    ``F(idx, L, prev, tol)`` evaluates the angles idx at L; ``prev`` is the previous
    evaluation's dict at those angles (None the first time), ``tol`` the tolerance
    of l_B per angle: ``tol_first`` for the first evaluation (from a predictor far
    from the root), ``tol`` for the others, and an angle stops only on an evaluation at
    the full ``tol``. (A loose tolerance at later steps, tied to the residual, made
    the iteration stall on stiff filaments, where F depends strongly on l_B.)
    Secant from the predictor ``L_a`` (first step Newton with the stiffness estimate
    ``k_est``, N/m), safeguarded by the bracket once both signs are seen (regula
    falsi, every third step from the sixth bisection) and by steps of at most a
    factor 2 while one side is unknown. ``hi`` is an upper end with F(hi) - load =
    ``fhi`` (>= 0; inf: not evaluated, and hi may be inf). Stops where
    |F - load| <= 1e-13 load or the step is at rounding.

    ``first``: the first evaluation, F(all, _start(L_a, hi), None, max(tol, tol_first)),
    when the caller made it (in one call with other angles' evaluations).

    Returns L and the last evaluation's dict at L.
    """
    n = L_a.size
    L = np.empty(n)
    lo = np.zeros(n)
    hi = np.array(hi, dtype=float)
    fhi = np.array(fhi, dtype=float)
    flo = np.full(n, -np.inf)
    x = _start(L_a, hi)
    xp = fp = None
    res = None
    act = np.arange(n)
    tk = np.full(n, max(tol, tol_first))
    lb_rate = np.full(n, np.nan)                 # d l_B / d L from the last two steps
    for it in range(maxiter):
        if res is None:
            prev = None
        else:
            prev = {k: v[act] for k, v in res.items()}
            # where l_B is expected: the last one moved along its rate of change
            dl = lb_rate[act] * (x - L[act])
            prev["near"] = prev["l_B"] + np.where(np.isfinite(dl), dl, 0.0)
            prev["width"] = np.where(np.isfinite(dl), 4.0 * np.abs(dl), np.nan)
        ev = F(act, x, prev, tk) if it or first is None else first
        if res is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                lb_rate[act] = (ev["l_B"] - res["l_B"][act]) / (x - L[act])
        f = ev["axial_force"] - load
        if res is None:
            res = {k: v.copy() for k, v in ev.items()}
        else:
            for k, v in ev.items():
                res[k][act] = v
        L[act] = x
        below = f < 0
        # Only an evaluation at the full tolerance may bound the root: at a loose
        # one (the first, l_B to 1e-6) the force is off by far more than a small
        # load, and a wrong end would trap the iteration there.
        sure = tk <= tol
        lo[act] = np.where(below & sure, x, lo[act])
        flo[act] = np.where(below & sure, f, flo[act])
        hi[act] = np.where(~below & sure, x, hi[act])
        fhi[act] = np.where(~below & sure, f, fhi[act])
        done = (np.abs(f) <= 1e-13 * load) & (tk <= tol)
        with np.errstate(divide="ignore", invalid="ignore"):
            if xp is None:
                new = x - f / k_est[act]
            else:
                # (no secant through a point marked -inf, too short: Newton instead)
                new = np.where(np.isfinite(fp), x - f * (x - xp) / (f - fp),
                               x - f / k_est[act])
            la, ha, fla, fha = lo[act], hi[act], flo[act], fhi[act]
            both = np.isfinite(fla) & np.isfinite(fha)
            rf = ha - fha * (ha - la) / (fha - fla)
        rf = np.where(np.isfinite(rf) & (rf > la) & (rf < ha), rf, 0.5 * (la + ha))
        if it >= 6 and it % 3 == 0:
            rf = 0.5 * (la + ha)
            bad = np.ones(act.size, dtype=bool)
        else:
            bad = ~((new > la) & (new < ha))            # NaN is bad too
        new = np.where(both & bad, rf, new)
        # one side unknown: at most a factor 2, and inside the known end
        up = np.where(np.isfinite(ha), 0.5 * (x + ha), 2.0 * x)
        dn = np.where(np.isfinite(fla), 0.5 * (x + la), 0.5 * x)
        # The root lies above x where f < 0. A secant through a stretch where F
        # falls with L (far below the root after many turns) points down; clipped
        # to x it would stop the iteration there as if converged: expand upwards
        # instead (a longer distance stretches the filaments: always a valid state,
        # while a shorter one can thicken them until they overlap at the clamps).
        new = np.where(~np.isfinite(new), np.where(f > 0, dn, up),
                       np.where((f < 0) & (new <= x), up, new))
        new = np.where(~both, np.clip(new, dn, up), new)
        done |= (np.abs(new - x) <= 4 * _EPS * x) & (tk <= tol)
        keep = ~done
        tk = np.full(keep.sum(), tol)
        xp, fp = x[keep], f[keep]
        act, x = act[keep], new[keep]
        if not act.size:
            break
    return L, res


def equilibrium_under_load(pair, th, load, opts):
    """The equilibrium under a load at each angle th (1-D, >= 0; options validated).

    Returns the dict of solve._equilibrium (at each angle's L) with ``L``,
    ``contraction``, ``E_load`` and ``held`` added, E_stretch and energy counted from
    the untwisted pair under the same load (see :func:`model.solve`); the contact
    mask; theta_c (rad).
    """
    from .solve import _straight_energy
    radius = opts["radius"]
    scale = opts.get("scale")
    n = th.size
    L_u = untwisted_length(pair, load, scale=scale)
    lam_u = L_u / pair.L0
    thc = theta_c_under_load(pair, load, **opts)
    Lc = contact_length(pair, th, radius=radius)
    # before contact where the straight filaments' equilibrium lies above L_c(theta),
    # i.e. their axial force at L_c is below the load (it increases with L)
    finite = np.isfinite(Lc) & (Lc > 0)
    straight = Lc == 0
    ifin = np.flatnonzero(finite)
    if ifin.size:
        Fc = _axial(pair, th[ifin], Lc[ifin], False, opts)["axial_force"]
        straight[ifin] = Fc < load
    # stiffness estimate for the first step: two filaments of tension T = load at
    # the inclination cos = L/(lambda L0) of a segment of length lambda L0
    kT = _tension_unit(pair, scale) * (1.0 + 2.0 / lam_u ** 3)

    def stiffness(Lp, c):
        lam = np.sqrt(Lp * Lp + c * c) / pair.L0
        cs = Lp / (lam * pair.L0)
        return kT * cs * cs / pair.L0 + load * c * c / (lam * pair.L0) ** 3

    L = np.empty(n)
    held = np.zeros(n, dtype=bool)
    parts = []
    tol = opts["tol"]
    tol1 = max(tol, 1e-6)                 # _root_L's first evaluation (tol_first)
    # Few calls, each on many angles: a vectorised evaluation costs about as much on
    # ten angles as on a thousand. The first call holds the straight angles' first
    # step, the helix subsample's (full grid) and the helix branch's axial force at
    # contact (the held test); the next ones continue the straight and subsample
    # roots together; then the other helix angles from the subsample's spline.
    # --- straight: predictor inextensible at lambda_u (eq. lambda1), above L_c ---
    ib = np.flatnonzero(straight)
    c_b = pair.W * np.sin(0.5 * th[ib])
    Lp_b = np.sqrt(np.maximum((lam_u * pair.L0) ** 2 - c_b * c_b, (0.1 * L_u) ** 2))
    Lp_b = np.maximum(Lp_b, Lc[ib] * (1.0 + 1e-9))
    k_b = stiffness(Lp_b, c_b)
    # --- in contact: helix, or held at L_c --------------------------------------
    ia = np.flatnonzero(~straight)
    t_a = th[ia]
    Lmax = Lc[ia] * (1.0 - _BELOW)
    fmax = np.full(ia.size, np.inf)
    fin = np.flatnonzero(np.isfinite(Lmax))
    first = _subsample(t_a)
    # the closed-form predictor and its stiffness: on the subsample (the others
    # start from its spline, and take the stiffness interpolated from it)
    Lp_a, k_a = np.full(ia.size, np.nan), np.full(ia.size, np.nan)

    def predict(sel):
        Lp, c = _helix_predictor(pair, t_a[sel], load, lam_u, scale)
        Lp_a[sel] = np.minimum(Lp, Lmax[sel])
        k_a[sel] = stiffness(Lp_a[sel], c)

    if first.size:
        predict(first)
    # the first call
    nb, ns = ib.size, first.size
    ev = _axial(pair, np.concatenate([th[ib], t_a[first], t_a[fin]]),
                np.concatenate([Lp_b, _start(Lp_a[first], Lmax[first]) if ns else [],
                                Lmax[fin]]),
                np.concatenate([np.zeros(nb, dtype=bool), np.ones(ns + fin.size,
                                                                  dtype=bool)]),
                opts, tol=np.concatenate([np.full(nb + ns, tol1), np.full(fin.size, tol)]))
    # the helix branch's axial force at contact: below the load, held there
    fmax[fin] = ev["axial_force"][nb + ns:] - load
    pinned = fmax < 0
    keep = first[~pinned[first]]
    ev1 = {k: np.concatenate([v[:nb], v[nb:nb + ns][~pinned[first]]])
           for k, v in ev.items()}
    # --- straight and the helix subsample, together ------------------------------
    th_j = np.concatenate([th[ib], t_a[keep]])
    cont_j = np.concatenate([np.zeros(nb, dtype=bool), np.ones(keep.size, dtype=bool)])
    if th_j.size:
        L_j, r_j = _root_L(_evaluator(pair, th_j, cont_j, opts),
                           np.concatenate([Lp_b, Lp_a[keep] if keep.size else []]),
                           np.concatenate([np.full(nb, np.inf), Lmax[keep]]),
                           np.concatenate([np.full(nb, np.inf), fmax[keep]]),
                           np.concatenate([k_b, k_a[keep] if keep.size else []]),
                           load, tol, first=ev1)
        L[ib] = L_j[:nb]
        solved = [(ib, False, {k: v[:nb] for k, v in r_j.items()}),
                  (ia[keep], True, {k: v[nb:] for k, v in r_j.items()})]
    else:
        solved = []
    # --- the other helix angles, from the spline of the subsample's L(theta) ------
    L_a = np.empty(ia.size)
    L_a[keep] = L_j[nb:] if keep.size else []
    todo = ~pinned
    todo[keep] = False
    rest = np.flatnonzero(todo)
    if rest.size:
        from scipy.interpolate import CubicSpline
        # the subsample's L(theta), and its l_B(theta) to speed up the full search's
        # refinement (the grid still chooses the basin): one spline of both
        if keep.size >= 4:
            start, hint = CubicSpline(t_a[keep], np.stack([L_a[keep], r_j["l_B"][nb:]],
                                                          axis=1))(t_a[rest]).T
        else:
            start, hint = np.full(rest.size, np.nan), np.full(rest.size, np.nan)
        # (the subsample is in order of theta; its stiffness is smooth in theta)
        k_a[rest] = np.interp(t_a[rest], t_a[first], k_a[first])
        bad = ~(np.isfinite(start) & (start > 0))
        if bad.any():
            predict(rest[bad])
            start[bad] = Lp_a[rest[bad]]
        start = np.minimum(start, Lmax[rest])
        # (a start this close needs l_B exact from the first evaluation on)
        L_r, r_r = _root_L(_evaluator(pair, t_a[rest], np.ones(rest.size, dtype=bool),
                                      opts, hint=hint),
                           start, Lmax[rest], fmax[rest], k_a[rest], load, tol,
                           tol_first=0.0)
        L_a[rest] = L_r
        solved.append((ia[rest], True, r_r))
    free = ~pinned
    L[ia[free]] = L_a[free]
    # The outputs at the returned distances, in one call: the iteration evaluated
    # only what it needed (l_B, the axial force); the same numbers as its last
    # evaluation at each angle, with the torque and energies.
    solved = [d for d in solved if d[0].size]
    if solved:
        idx = np.concatenate([d[0] for d in solved])
        cont = np.concatenate([np.full(d[0].size, d[1]) for d in solved])
        lb, sr = (np.concatenate([d[2][k] for d in solved]) for k in ("l_B", "s"))
        parts.append((idx, _axial(pair, th[idx], L[idx], cont, opts,
                                  given=(lb, None if radius == "frozen" else sr))))
    ih = ia[pinned]
    if ih.size:
        held[ih] = True
        L[ih] = Lc[ih]
        rh = _axial(pair, th[ih], Lc[ih], False, opts, lean=False)
        # the torque along L = L_c(theta): complex step through the closed form
        tc = th[ih] + 1j * _H
        Lcc = contact_length(pair, tc, radius=radius)
        Pc = _straight_energy(PairAt(pair, Lcc), tc, opts) - load * Lcc
        rh["torque"] = np.imag(Pc) / _H
        rh["axial_force"] = np.full(ih.size, load)
        parts.append((ih, rh))
    if radius == "frozen" and np.any(PairAt(pair, L).gap0 < 0):
        i = int(np.argmax(PairAt(pair, L).gap0 < 0))
        raise ModelError(
            f"radius = 'frozen' with load = {load!r} N: at theta = {th[i]!r} rad the "
            f"clamps come to L = {L[i]!r} m, where the frozen radius R0/sqrt(L/L0) "
            "exceeds W/2 (the filaments would overlap): expected radius='consistent' "
            "for a contraction this large")
    out = {}
    for idx, r in parts:
        for k_, v in r.items():
            out.setdefault(k_, np.zeros(n))[idx] = v
    miss = np.abs(out["axial_force"] / load - 1.0)
    # What rounding L to a few ulps costs in force: the filaments' stiffness along
    # their length times 8 eps L (at a load of 1e-9 mu pi R0^2, ~1e-6 of the load)
    lam = out["stretch"]
    slack = (_tension_unit(pair, scale) * (1.0 + 2.0 / lam ** 3) / pair.L0
             * 8 * _EPS * np.abs(L) / load)
    if radius == "frozen" and np.any(~(miss <= 1e-9 + slack) & ~held):
        # The frozen radius is valid only while R0/sqrt(L/L0) <= W/2: below that
        # distance its axial force is meaningless, and an iteration that does not
        # converge has been there (a stability scan found clamp distances of 100 L0
        # and forces 1e5 times the load after such excursions): refuse, as for a
        # contraction that ends below it.
        i = int(np.argmax(np.where(np.isfinite(miss), miss, np.inf)))
        raise ModelError(
            f"radius = 'frozen' with load = {load!r} N: at theta = {float(th[i])!r} rad "
            f"no clamp distance balances the load (axial force "
            f"{float(out['axial_force'][i])!r} N at L = {float(L[i])!r} m): the frozen "
            "radius R0/sqrt(L/L0) holds only while it stays below W/2; expected "
            "radius='consistent'")
    gross = ~(miss <= 1e-3 + slack) & ~held
    if np.any(gross):
        # not the equilibrium under this load in any useful sense: refuse rather
        # than return it (a stability scan found forces 1e16 times the load off,
        # with torques of the wrong sign, behind a mere warning)
        i = int(np.argmax(np.where(gross, np.nan_to_num(miss, nan=np.inf), -1.0)))
        raise ModelError(
            f"load = {load!r} N: at theta = {float(th[i])!r} rad no clamp distance was "
            f"found that balances the load (axial force {float(out['axial_force'][i])!r} N "
            f"at L = {float(L[i])!r} m, {miss[i]:.2g} off; {int(np.sum(gross))} angles "
            "so): the axial force changes too abruptly with L here (filaments very "
            "stiff against the load, or touching at the clamps)")
    if np.any(~(miss <= 1e-9)):
        i = int(np.argmax(np.where(np.isfinite(miss), miss, np.inf)))
        warnings.warn(f"load = {load!r} N: at theta = {float(th[i])!r} rad the clamp "
                      f"distance was not converged (axial force "
                      f"{float(out['axial_force'][i])!r} N, "
                      f"{miss[i]:.2g} off the load): filaments this stiff against the "
                      "load make the axial force change by the whole load over a "
                      "rounding-level change of L", ModelWarning, stacklevel=4)
    # energies counted from the untwisted pair under the same load
    lam = out["stretch"]
    out["E_stretch"] = stretch_energy(PairAt(pair, np.full(n, L_u)), lam, lam - lam_u) \
        * (1.0 if scale is None else scale[1])
    out["contraction"] = L_u - L
    out["E_load"] = load * out["contraction"]
    out["energy"] = (out["E_twist"] + out["E_stretch"] + out["E_bend"] + out["E_contact"]
                     + out["E_load"])
    out["L"] = L
    out["held"] = held
    return out, ~straight, thc
