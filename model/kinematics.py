"""Geometry of the twisted pair: contact angle, stretch before and after contact.

Notation: theta twist angle (rad), lambda stretch, R = R0/sqrt(lambda) the stretched
radius (eq. R), l_B = L_B/L and l_T = 1 - l_B the helical and straight fractions of
the clamp distance, Dq = R (theta - theta_c)/L, Dw = sqrt(W^2 - 4 R^2)/L.

Two radius modes. ``"consistent"`` (default): after contact every R is R0/sqrt(lambda)
with the lambda being solved for, including the theta_c inside Dq and Dw, so lambda is
the root of a scalar fixed-point equation at each (theta, l_B). ``"frozen"``: the
paper's closed-form convention R = R0/sqrt(lambda0) everywhere.

Every function here accepts complex arrays (all operations are analytic in theta and
l_B), so that a complex-step derivative through them is exact.
"""

from __future__ import annotations

import math

import numpy as np

from .params import (FilamentPair, ModelError, _check_numbers, _check_pair_like,
                     _wrong_type)

__all__ = ["RADIUS_MODES", "theta_c", "contact_angle", "stretch_before_contact",
           "HelixState", "helix_state", "check_radius"]

RADIUS_MODES = ("consistent", "frozen")

_EPS = np.finfo(float).eps


def check_radius(radius):
    """Validate a ``radius=`` option; return it."""
    if radius not in RADIUS_MODES:
        raise ModelError(f"radius = {radius!r}: expected one of "
                         + ", ".join(repr(m) for m in RADIUS_MODES))
    return radius


def _check_pair(pair):
    if not isinstance(pair, FilamentPair):
        raise _wrong_type("pair", pair, "a model.FilamentPair")


def contact_angle(W, R):
    """Twist angle at which filaments of radius R, clamped W apart, touch.

    Parameters
    ----------
    W : float or ndarray, clamp separation (any length unit)
    R : float or ndarray, filament radius (same unit)

    Returns
    -------
    theta_c : float or ndarray, rad; 0 where W <= 2R

    Notes
    -----
    W cos(theta_c/2) = 2R, eq. (thetac), as 2 atan2(sqrt((W - 2R)(W + 2R)), 2R):
    2 arccos(2R/W) loses every digit when W is within 1e-8 of 2R. This is the
    geometry alone, for a given R; :func:`theta_c` also solves for the R that the
    twist-induced stretch gives.
    """
    W = np.asarray(_check_numbers("W", W, "a clamp separation (number or array)"),
                   dtype=float)
    R = np.asarray(_check_numbers("R", R, "a filament radius (number or array)"),
                   dtype=float)
    out = 2.0 * np.arctan2(np.sqrt(np.maximum((W - 2 * R) * (W + 2 * R), 0.0)), 2 * R)
    return float(out) if out.ndim == 0 else out


def theta_c(pair, *, radius="consistent"):
    """Twist angle at which the two filaments first touch.

    Parameters
    ----------
    pair : FilamentPair
    radius : {"consistent", "frozen"}
        ``"consistent"`` solves W cos(theta_c/2) = 2 R0/sqrt(lambda1(theta_c))
        (eqs. thetac, R and lambda1: the filaments thin as the twist stretches them);
        ``"frozen"`` uses R = R0/sqrt(lambda0), theta_c = 2 arccos(2R/W).

    Returns
    -------
    theta_c : float, rad, in [0, pi)

    Notes
    -----
    With u = sin^2(theta/2) and k = (W/L)^2 the consistent equation reads
    u h(u) = g0 / (W^2 lambda0), h(u) = sqrt(1 + k u) - k/(sqrt(1 + k u) + 1),
    g0 = W^2 lambda0 - 4 R0^2 (:attr:`FilamentPair.gap0`, cancellation-free). The left
    side rises from 0 at u = 0 to exactly 1 at u = 1 and the right side lies in [0, 1),
    so a root is bracketed; it is found by Newton's method safeguarded by bisection.
    theta_c = 2 atan2(sqrt(u), cos(theta_c/2)) keeps full precision both when W is
    within rounding of 2R (theta_c -> 0) and when W >> 2R (theta_c -> pi).
    """
    _check_pair(pair)
    check_radius(radius)
    W, R0, lam0 = pair.W, pair.R0, pair.lambda0
    g0 = pair.gap0
    if radius == "frozen":
        Rf = R0 / math.sqrt(lam0)
        return 2.0 * math.atan2(math.sqrt(g0 / lam0), 2.0 * Rf)
    if g0 == 0.0:
        return 0.0
    k = (W / pair.L) ** 2
    c0 = g0 / (W * W * lam0)

    def phi(u):
        S = math.sqrt(1.0 + k * u)
        h = S - k / (S + 1.0)
        dh = k / (2.0 * S) * (1.0 + k / (S + 1.0) ** 2)
        return u * h - c0, h + u * dh

    lo, hi = 0.0, 1.0
    u = min(c0 / max(1.0 - k / 2.0, 0.5), 0.5)
    for _ in range(200):
        f, df = phi(u)
        if f == 0.0:
            break
        if f < 0:
            lo = u
        else:
            hi = u
        step = f / df if df > 0 else math.inf
        new = u - step
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - u) <= 4 * _EPS * abs(u) or hi - lo <= 4 * _EPS * hi:
            u = new
            break
        u = new
    S = math.sqrt(1.0 + k * u)
    cos2 = 4.0 * R0 * R0 / (W * W * lam0 * S)  # cos^2(theta_c/2) from eq. thetac
    return 2.0 * math.atan2(math.sqrt(u), math.sqrt(cos2))


def stretch_before_contact(pair, theta):
    """Stretch of the straight filaments before contact, and lambda - lambda0.

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray of float or complex, rad, any shape

    Returns
    -------
    lam, dlam : ndarrays of theta's shape
        lambda = lambda0 sqrt(1 + (W/L)^2 sin^2(theta/2)) (eq. lambda1) and
        lambda - lambda0 = lambda0 a^2/(sqrt(1 + a^2) + 1), a = (W/L) sin(theta/2),
        the second free of cancellation at small twist.
    """
    _check_pair_like(pair)
    _check_numbers("theta", theta, "an array of angles in rad")
    a = (pair.W / pair.L) * np.sin(0.5 * np.asarray(theta))
    S = np.sqrt(1.0 + a * a)
    dlam = pair.lambda0 * a * a / (S + 1.0)
    return pair.lambda0 + dlam, dlam


class HelixState:
    """Kinematics after contact at given (theta, l_B); attributes are arrays.

    Attributes
    ----------
    lam, dlam : stretch lambda and lambda - lambda0 (eq. lambdahelix)
    s : L Dw = sqrt(W^2 - 4 R^2), m
    R : filament (and helix) radius, m (eq. R)
    Dq, Dw : R (theta - theta_c)/L and sqrt(W^2 - 4 R^2)/L
    A, B : sqrt(l_T^2 + Dw^2) = L_Ts/L (eq. LTs) and sqrt(l_B^2 + Dq^2) = L_Bs/L (eq. LBs)
    """

    __slots__ = ("lam", "dlam", "s", "R", "Dq", "Dw", "A", "B", "l_B")

    def __init__(self, **kw):
        for k, v in kw.items():
            setattr(self, k, v)


def _helix_terms(pair, theta, l_B, s):
    """Everything after contact given s = L Dw (analytic in theta, l_B, s)."""
    W, L = pair.W, pair.L
    R = 0.5 * np.sqrt((W - s) * (W + s))
    thc = 2.0 * np.arctan(s / (2.0 * R))      # eq. thetac with the current R: atan form
    Dq = R * (theta - thc) / L
    Dw = s / L
    l_T = 1.0 - l_B
    A = np.sqrt(l_T * l_T + Dw * Dw)
    zero = np.real(Dw) == 0
    if np.any(zero):
        # Dw = 0 (touching at the clamps): A = |l_T| = l_T, kept analytic
        A = np.where(zero, l_T, A)
    B = np.sqrt(l_B * l_B + Dq * Dq)
    zero = np.real(l_B) == 0
    if np.any(zero):
        # sqrt is not differentiable at 0: at l_B = 0 use |Dq| = Dq (after contact)
        B = np.where(zero, Dq, B)
    return R, thc, Dq, Dw, l_T, A, B


def _excess(pair, l_T, l_B, Dw, Dq, A, B):
    """lambda - lambda0 from eq. (lambdahelix) without cancellation."""
    return pair.lambda0 * (_safe_ratio(Dw * Dw, A + l_T) + _safe_ratio(Dq * Dq, B + l_B))


def _safe_ratio(num, den):
    """num/den, 0 where den = 0 (there num = 0 too: a length that vanishes with it)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        r = num / den
    zero = np.real(den) == 0
    if np.any(zero):
        r = np.where(zero, 0.0, r)
    return r


def _residual(pair, theta, l_B, s):
    """G(s) = 1/lambda(s) - 1/(lambda0 (A + B)) and dG/ds, lambda(s) = 4 R0^2/(W^2 - s^2).

    The reciprocal form has no pole at s = W (1/lambda(s) is a quadratic in s), so
    Newton's method converges quadratically for separated filaments (s close to W)
    as well as for touching ones (s close to 0). Written without cancellation:
    1/lambda(s) - 1/lambda0 = (g0/lambda0 - s^2)/(4 R0^2) and
    1/lambda0 - 1/lambda_rhs = d/(lambda0 lambda_rhs), d = lambda_rhs - lambda0.
    """
    L, lam0 = pair.L, pair.lambda0
    R, thc, Dq, Dw, l_T, A, B = _helix_terms(pair, theta, l_B, s)
    d = _excess(pair, l_T, l_B, Dw, Dq, A, B)
    lam_r = lam0 + d
    c = 0.25 / pair.R0 ** 2
    G = (pair.gap0 / lam0 - s * s) * c + d / (lam0 * lam_r)
    dA = _safe_ratio(s, L * L * A)
    dDq = -(s * (theta - thc) / (4.0 * R) + 1.0) / L   # d(theta_c)/ds = 1/R
    with np.errstate(invalid="ignore", divide="ignore"):
        dB = Dq * dDq / B
    zero = np.real(l_B) == 0
    if np.any(zero):
        # at l_B = 0, B = Dq (see _helix_terms), so dB/ds = dDq/ds
        dB = np.where(zero, dDq, dB)
    return G, -2.0 * s * c + lam0 * (dA + dB) / (lam_r * lam_r)


def _solve_s(pair, theta, l_B, *, s0=None, maxiter=60):
    """Real root s of the consistent fixed point, vectorised safeguarded Newton.

    ``s0`` is an optional starting guess (e.g. the root at a nearby l_B); by default
    the frozen-radius stretch is used, within ~1e-4 of the root for lab set-ups.
    Iteration stops once every element has taken a Newton step below 1e-9 relative
    (quadratic convergence: the remaining error is then at rounding level) or has
    collapsed its bracket.

    Bracket: at s_lo = sqrt(g0/lambda0) (lambda = lambda0) G >= 0 because
    A + B >= l_T + l_B = 1; at lambda_hi = lambda0 (1 + W/L + R0 (theta + pi)/L),
    an upper bound of lambda0 (A + B) since R <= R0 and theta_c <= pi, G <= 0.
    Newton steps that leave the bracket are replaced by bisection.

    Conditioning: s carries an absolute rounding error ~eps W, so R (from W - s)
    has a relative error ~eps (W/2R)^2: ~1e-13 for W/D0 = 16, but 1e-10 for
    W/2R ~ 200, where the energy shows that much noise.
    """
    W, L, lam0 = pair.W, pair.L, pair.lambda0
    theta = np.asarray(theta, dtype=float)
    l_B = np.asarray(l_B, dtype=float)
    theta, l_B = np.broadcast_arrays(theta, l_B)

    def s_of(lam, dlam):
        # rounding can put lambda a hair below lambda0: s is then sqrt(g0/lambda0)
        return np.sqrt(np.maximum(pair.gap0 + W * W * dlam, 0.0) / lam)

    per_angle = np.ndim(lam0) > 0          # one clamp distance per angle (load mode)
    lo = np.array(np.broadcast_to(s_of(lam0, 0.0), theta.shape), dtype=float)
    lam_hi = lam0 * (1.0 + W / L + pair.R0 * (np.abs(theta) + np.pi) / L)
    hi = np.minimum(s_of(lam_hi, lam_hi - lam0), W)
    # The helix exists only where theta >= theta_c(s) = 2 atan2(s, sqrt(W^2 - s^2)),
    # i.e. s <= W sin(theta/2) for theta < pi. Beyond it Dq < 0 enters B only through
    # Dq^2, which gives G spurious roots: just after contact for nearly touching, fat
    # filaments (W/D0 = L/L0 = 1 + 1e-12, R0/L0 = 0.2) Newton landed on one with
    # lambda = 1.145 instead of 1 + 3e-13 (docs/stability.md).
    with np.errstate(invalid="ignore"):
        s_geo = W * np.sin(0.5 * np.minimum(np.abs(theta), np.pi))
    # (Not when the pair touches untwisted, g0 = 0: there the thinning filaments open
    # a sliver at the clamps and the minimum may sit at theta < theta_c(s).)
    if per_angle:
        hi = np.where((np.abs(theta) < np.pi) & (pair.gap0 > 0),
                      np.maximum(np.minimum(hi, s_geo), lo), hi)
    elif pair.gap0 > 0:
        hi = np.where(np.abs(theta) < np.pi, np.maximum(np.minimum(hi, s_geo), lo), hi)
    if s0 is None and per_angle:
        Rf = pair.R0 / np.sqrt(lam0)
        sf = np.sqrt(np.maximum(pair.gap0, 0.0) / lam0)
        thf = 2.0 * np.arctan2(sf, 2.0 * Rf)
    elif s0 is None:
        Rf = pair.R0 / math.sqrt(lam0)
        sf = math.sqrt(pair.gap0 / lam0)
        thf = 2.0 * math.atan2(sf, 2.0 * Rf)
    if s0 is None:
        Dq = Rf * (theta - thf) / L
        A = np.sqrt((1.0 - l_B) ** 2 + (sf / L) ** 2)
        B = np.sqrt(l_B * l_B + Dq * Dq)
        lam = lam0 * (A + B)
        # one explicit fixed-point pass (R from that stretch, eq. lambdahelix again)
        # shrinks the ~1e-4 error of the frozen guess about twentyfold for lab set-ups
        s1 = np.clip(s_of(lam, lam - lam0), lo, hi)
        R, thc, Dq, Dw, l_T, A, B = _helix_terms(pair, theta, l_B, s1)
        d = _excess(pair, l_T, l_B, Dw, Dq, A, B)
        s0 = s_of(lam0 + d, d)
    s = np.clip(s0, lo, hi)
    for _ in range(maxiter):
        F, dF = _residual(pair, theta, l_B, s)
        lo = np.where(F >= 0, s, lo)
        hi = np.where(F <= 0, s, hi)
        with np.errstate(invalid="ignore", divide="ignore"):
            new = s - F / dF
        bad = ~((new >= lo) & (new <= hi)) | ~np.isfinite(new)
        new = np.where(bad, 0.5 * (lo + hi), new)
        step = np.abs(new - s)
        s = new
        if np.all((~bad & (step <= 1e-9 * np.abs(s))) | (hi - lo <= 8 * _EPS * hi)
                  | (F == 0)):
            break
    return s


def helix_state(pair, theta, l_B, *, radius="consistent", s=None):
    """Kinematics after contact at twist theta and bundle fraction l_B.

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray of float or complex, rad
    l_B : ndarray of float or complex, L_B / L in [0, 1], broadcastable with theta
    radius : {"consistent", "frozen"}
    s : ndarray of float, optional
        The real fixed-point root (L Dw) at the real parts of (theta, l_B), if known.
        With complex inputs one Newton step from it carries the imaginary parts exactly
        to first order, which is what the complex-step derivative needs.

    Returns
    -------
    state : HelixState
        lambda from eq. (lambdahelix), R from eq. (R), Dq, Dw, L_Bs/L, L_Ts/L.

    Notes
    -----
    Consistent mode: lambda = lambda0 [sqrt(l_T^2 + Dw^2) + sqrt(l_B^2 + Dq^2)] with
    R = R0/sqrt(lambda) inside Dw and inside Dq = R (theta - 2 arccos(2R/W))/L. It is
    solved for s = L Dw = sqrt(W^2 - 4R^2), in which every term is smooth (unlike in
    lambda itself, where Dw has a square-root branch point when W = 2R).
    """
    check_radius(radius)
    _check_pair_like(pair)
    theta = np.asarray(_check_numbers("theta", theta, "an array of angles in rad"))
    l_B = np.asarray(_check_numbers("l_B", l_B, "an array of bundle fractions"))
    if s is not None:
        _check_numbers("s", s, "an array of fixed-point roots in m")
    if radius == "frozen":
        # (np.sqrt: with a complex step in L the root is complex)
        s = np.full(np.broadcast_shapes(theta.shape, l_B.shape),
                    np.sqrt(pair.gap0 / pair.lambda0))
    else:
        if s is None:
            s = _solve_s(pair, np.real(theta), np.real(l_B))
        if np.iscomplexobj(theta) or np.iscomplexobj(l_B):
            F, dF = _residual(pair, theta, l_B, s.astype(complex))
            with np.errstate(invalid="ignore", divide="ignore"):
                corr = np.where(dF == 0, 0.0, F / dF)
            s = s - corr
    R, thc, Dq, Dw, l_T, A, B = _helix_terms(pair, theta, l_B, s)
    dlam = _excess(pair, l_T, l_B, Dw, Dq, A, B)
    return HelixState(lam=pair.lambda0 + dlam, dlam=dlam, s=s, R=R, Dq=Dq, Dw=Dw,
                      A=A, B=B, l_B=l_B)
