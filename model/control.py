"""Prescribed torque: inverting M(theta), the hysteresis loop, energy from a record.

Under a prescribed torque M the pair sits where dE/dtheta = M; an equilibrium is
stable where dM/dtheta > 0. For separated filaments (W > D0) M(theta) rises to a peak
M_peak before contact, falls to theta_c and rises again after contact, so between
the lowest after-contact torque M_min and M_peak there are two stable angles and an
unstable one: a quasi-static torque cycle jumps up at M_peak, down at M_min, and
dissipates the loop's area (section "Prescribed torque", Fig. 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# SciPy's solvers are imported in the functions that use them: importing them
# takes about a second, which every process that measures frames would pay for a
# contact angle alone.

from .kinematics import theta_c as _theta_c
from .bundle import FilamentBundle
from .energy import TERMS
from .params import FilamentPair, ModelError, _check_numbers, _wrong_type
from .solve import _solve as solve  # no degrees check: these scans are the model's

__all__ = ["TorqueRoots", "Hysteresis", "invert_torque", "hysteresis",
           "energy_from_torque"]

_TURN = 2.0 * math.pi


@dataclass(frozen=True)
class TorqueRoots:
    """Every twist angle at which the model's torque equals a prescribed M.

    Attributes
    ----------
    M : float, N m
    theta : (K,) ndarray, rad, increasing
    stable : (K,) ndarray of bool, dM/dtheta > 0 there (or the contact kink, where
        the torque jumps up and any M inside the jump is held: stable)
    at_contact : (K,) ndarray of bool, the root is theta_c itself (M inside the jump)
    """

    M: float
    theta: np.ndarray
    stable: np.ndarray
    at_contact: np.ndarray


@dataclass(frozen=True)
class Hysteresis:
    """The quasi-static torque-cycle loop of a twisted pair (SI units).

    Attributes
    ----------
    loop : bool
        False for a monotonic torque profile (W close to D0): no hysteresis, the other
        fields are NaN and ``area`` is 0.
    M_peak, theta_peak : N m, rad: the before-contact torque maximum
    M_min, theta_min : N m, rad: the lowest torque on the after-contact branch
        (theta_min = theta_c when the after-contact torque only rises: the limit
        theta -> theta_c+, taken 1e-7 rad above theta_c)
    theta_jump_up : rad, where the pair lands when the torque passes M_peak
    theta_jump_down : rad, where it lands when the torque falls below M_min
    area : J, energy dissipated by one cycle (the loop's area)
    theta_c : rad
    M_before_contact : N m, M(theta_c-), the end of the falling before-contact branch
    """

    loop: bool
    M_peak: float
    theta_peak: float
    M_min: float
    theta_min: float
    theta_jump_up: float
    theta_jump_down: float
    area: float
    theta_c: float
    M_before_contact: float


def _opts(radius, bending_filaments, terms, load=None):
    return {"radius": radius, "bending_filaments": bending_filaments, "terms": terms,
            "load": load}


def _contact_angle(pair, opts):
    """theta_c at fixed distance, or where the filaments first touch under the load."""
    if opts["load"] is None and isinstance(pair, FilamentPair):
        return _theta_c(pair, radius=opts["radius"])
    return float(solve(pair, np.array([0.0]), **opts).theta_c)


def _M(pair, theta, opts):
    return float(solve(pair, np.array([theta]), **opts).torque[0])


def _E(pair, theta, opts):
    return float(solve(pair, np.array([theta]), **opts).energy[0])


def _check_pair(pair):
    if not isinstance(pair, (FilamentPair, FilamentBundle)):
        raise _wrong_type("pair", pair, "a model.FilamentPair or model.FilamentBundle")


def _right_of(thc):
    return thc + 1e-7 * max(thc, 1.0)


def invert_torque(pair, M, *, theta_max=None, step=None, load=None, radius="consistent",
                  bending_filaments=2, terms=TERMS):
    """Every twist angle at which the torque equals M, flagged stable or unstable.

    Parameters
    ----------
    pair : FilamentPair
    M : float, N m, >= 0 (a negative M mirrors the angles)
    theta_max : float, rad, optional
        Upper end of the search. Default: doubled from max(2 theta_c, 1 turn) until
        the after-contact torque exceeds M (the after-contact branch rises without
        bound), up to 1000 turns.
    step : float, rad, optional
        Scan spacing used to bracket the roots (default theta_max / 4000, at most
        1 degree); roots closer together than this may be missed.
    load, radius, bending_filaments, terms : as for :func:`model.solve` (with a
        load, the torque at that prescribed axial force)

    Returns
    -------
    TorqueRoots

    Notes
    -----
    A scan of :func:`model.solve` brackets sign changes of M(theta) - M, each refined
    by Brent's method to 1e-13 rad. The torque jumps up at theta_c when bend or
    contact are included; a prescribed M inside that jump is held at theta_c itself.
    """
    from scipy.optimize import brentq
    _check_pair(pair)
    _check_numbers("M", M, "a torque in N m")
    for name, value in (("theta_max", theta_max), ("step", step)):
        if value is not None:
            _check_numbers(name, value, "an angle in rad")
    opts = _opts(radius, bending_filaments, terms, load)
    try:
        M = float(M)
    except (TypeError, ValueError):
        raise ModelError(f"M = {M!r}: expected a torque in N m") from None
    if not math.isfinite(M):
        raise ModelError(f"M = {M!r}: expected a finite torque in N m")
    if M < 0:
        r = invert_torque(pair, -M, theta_max=theta_max, step=step, **opts)
        return TorqueRoots(M, -r.theta[::-1], r.stable[::-1], r.at_contact[::-1])
    thc = _contact_angle(pair, opts)
    if theta_max is None:
        theta_max = max(2.0 * thc, _TURN)
        while _M(pair, theta_max, opts) <= M:
            theta_max *= 2.0
            if theta_max > 1000 * _TURN:
                raise ModelError(f"M = {M!r} N m is not reached within 1000 turns")
    if not (theta_max > 0 and math.isfinite(theta_max)):
        raise ModelError(f"theta_max = {theta_max!r}: expected a positive angle in rad")
    if step is None:
        step = min(theta_max / 4000.0, math.radians(1.0))
    # scan grid with theta_c and its right neighbour as nodes, so no cell straddles
    # the jump
    grid = np.linspace(0.0, theta_max, int(math.ceil(theta_max / step)) + 1)
    if 0 < thc < theta_max:
        grid = np.union1d(grid[(grid < thc) | (grid > _right_of(thc))],
                          [thc, _right_of(thc)])
    Mg = solve(pair, grid, **opts).torque - M
    roots, stable, kink = [], [], []
    f = lambda t: _M(pair, t, opts) - M
    for i in range(grid.size - 1):
        a, b, fa, fb = grid[i], grid[i + 1], Mg[i], Mg[i + 1]
        if a == thc and b == _right_of(thc):
            # the contact cell: M(theta_c) is the left value, the right one is after
            # the jump; M inside the jump is held at theta_c
            if fa < 0 < fb:
                roots.append(thc), stable.append(True), kink.append(True)
            continue
        if fa == 0:
            if i == 0 or Mg[i - 1] != 0:
                roots.append(a), stable.append(fb > 0 or (i > 0 and Mg[i - 1] < 0))
                kink.append(False)
            continue
        if fa * fb < 0:
            t = brentq(f, a, b, xtol=1e-13, rtol=4 * np.finfo(float).eps)
            roots.append(t), stable.append(fb > fa), kink.append(False)
    if Mg[-1] == 0:
        roots.append(grid[-1]), stable.append(Mg[-2] < 0), kink.append(False)
    return TorqueRoots(M, np.array(roots, dtype=float), np.array(stable, dtype=bool),
                       np.array(kink, dtype=bool))


def hysteresis(pair, *, load=None, radius="consistent", bending_filaments=2,
               terms=TERMS, step=None):
    """The hysteresis loop of a quasi-static torque cycle, or a clear "no loop".

    Parameters
    ----------
    pair : FilamentPair
    load, radius, bending_filaments, terms : as for :func:`model.solve`; with a load
        the cycle is one of torque at that prescribed axial force (the clamp
        distance free), ``area`` the energy it dissipates (of E_el - load L)
    step : float, rad, optional
        Scan spacing (default theta_c / 2000, at most 0.1 degree).

    Returns
    -------
    Hysteresis
        ``loop=False`` when the torque never falls after a peak (W close to D0).

    Notes
    -----
    M_peak is the largest before-contact torque at an interior maximum (refined by
    bounded Brent maximisation); M_min the lowest after-contact torque. The loop
    exists iff M_peak > M_min. With theta_jd < theta_peak (lower stable branch) where
    M = M_min and theta_ju > theta_min (upper branch) where M = M_peak, the energy
    dissipated by the two jumps, each at constant torque, is
    area = [M_peak (theta_ju - theta_peak) - (E(theta_ju) - E(theta_peak))]
    + [(E(theta_min) - E(theta_jd)) - M_min (theta_min - theta_jd)],
    which equals the area between the two stable branches, with E the model's energy.
    """
    from scipy.optimize import brentq, minimize_scalar
    _check_pair(pair)
    if step is not None:
        _check_numbers("step", step, "an angle in rad")
    opts = _opts(radius, bending_filaments, terms, load)
    thc = _contact_angle(pair, opts)
    nan = float("nan")

    def none():
        Mb = _M(pair, thc, opts) if thc > 0 else nan
        return Hysteresis(False, nan, nan, nan, nan, nan, nan, 0.0, thc, Mb)

    if thc == 0.0:
        return none()
    if step is None:
        step = min(thc / 2000.0, math.radians(0.1))
    before = np.linspace(0.0, thc, int(math.ceil(thc / step)) + 1)
    Mb = solve(pair, before, **opts).torque
    i = int(np.argmax(Mb))
    if i == before.size - 1:
        return none()              # torque rises all the way to contact
    lo, hi = before[max(i - 1, 0)], before[min(i + 1, before.size - 1)]
    r = minimize_scalar(lambda t: -_M(pair, t, opts), bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-12})
    theta_peak, M_peak = float(r.x), -float(r.fun)
    if Mb[i] > M_peak:
        theta_peak, M_peak = float(before[i]), float(Mb[i])
    # after contact: the torque dips (if at all) within a short span, then rises
    t0 = _right_of(thc)
    span = max(thc, 1.0)
    after = np.linspace(t0, t0 + span, 4001)
    Ma = solve(pair, after, **opts).torque
    j = int(np.argmin(Ma))
    if j == 0:
        theta_min, M_min = t0, float(Ma[0])
    else:
        r = minimize_scalar(lambda t: _M(pair, t, opts),
                            bounds=(after[j - 1], after[min(j + 1, after.size - 1)]),
                            method="bounded", options={"xatol": 1e-12})
        theta_min, M_min = float(r.x), float(r.fun)
    if not M_peak > M_min:
        return none()
    f_dn = lambda t: _M(pair, t, opts) - M_min
    theta_jd = brentq(f_dn, 0.0, theta_peak, xtol=1e-13)
    # upper branch: first angle past theta_min where the torque is back at M_peak
    up = invert_torque(pair, M_peak, **opts)
    cand = up.theta[(up.theta > theta_min) & up.stable]
    theta_ju = float(cand[0])
    E = solve(pair, np.array([theta_jd, theta_peak, theta_min, theta_ju]), **opts).energy
    area = (M_peak * (theta_ju - theta_peak) - (E[3] - E[1])
            + (E[2] - E[0]) - M_min * (theta_min - theta_jd))
    return Hysteresis(True, M_peak, theta_peak, M_min, theta_min, theta_ju, float(theta_jd),
                      float(area), thc, float(Mb[-1]))


def energy_from_torque(theta, torque):
    """Stored energy from a torque record, E(theta) = int_0^theta M dtheta, J.

    The measured-energy definition of the paper (E_tot = sum M dtheta, eq. Es's
    remark), by the cumulative trapezoid rule.

    Parameters
    ----------
    theta : (N,) array_like, rad
    torque : (N,) array_like, N m

    Returns
    -------
    E : (N,) ndarray, J, E[0] = 0
    """
    from scipy.integrate import cumulative_trapezoid
    theta = np.asarray(_check_numbers("theta", theta, "an array of angles in rad"),
                       dtype=float)
    torque = np.asarray(_check_numbers("torque", torque, "an array of torques in N m"),
                        dtype=float)
    if theta.ndim != 1 or torque.shape != theta.shape:
        raise ModelError(f"theta has shape {theta.shape} and torque {torque.shape}: "
                         "expected two 1-D arrays of the same length")
    if theta.size == 0:
        raise ModelError("theta is empty: expected at least one angle")
    for name, a in (("theta", theta), ("torque", torque)):
        if not np.all(np.isfinite(a)):
            raise ModelError(f"{name} contains {a[~np.isfinite(a)][0]!r}: expected "
                             "finite values")
    return cumulative_trapezoid(torque, theta, initial=0.0)
