"""Closed forms of the paper's section "Analytical formulas for energy and torque".

Each is a limit of the full model, valid only in its regime (small pre-strain
eps = dL/L0, slender filaments, small Dq and Dw); :mod:`tests.test_model_hookean`
checks that :func:`model.solve` approaches each at the order its expansion predicts.
The radius in these forms is frozen, R = R0/sqrt(lambda0), as in the paper.

Torques are returned in N m, angles in rad, lengths in m.
"""

from __future__ import annotations

import math

import numpy as np

from .params import FilamentPair, ModelError, _check_args, _wrong_type

__all__ = ["torque_in_contact", "torque_before_contact", "torque_before_contact_printed",
           "torque_before_contact_hookean", "stretch_twist_ratio", "bundle_after_contact",
           "stretch_after_contact", "torque_after_contact_hookean",
           "angle_in_contact", "angle_before_contact", "angle_after_contact"]


def _pair(pair, **arrays):
    """``pair``, checked to be a FilamentPair; each keyword an array of numbers."""
    if not isinstance(pair, FilamentPair):
        raise _wrong_type("pair", pair, "a model.FilamentPair")
    return _check_args(pair, **arrays)


def _frozen(pair):
    """Frozen radius, Dw and theta_c (eqs. R, thetac), cancellation-free."""
    R = pair.R0 / math.sqrt(pair.lambda0)
    s = math.sqrt(pair.gap0 / pair.lambda0)          # sqrt(W^2 - 4 R^2)
    return R, s / pair.L, 2.0 * math.atan2(s, 2.0 * R)


def torque_in_contact(pair, theta):
    """Hookean torque of a pair in contact from the start (eq. M2R), N m.

    M / mu V = (R0/L0)^2 (1 + 6 dL/L0) theta.

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray, rad

    Notes
    -----
    The paper derives it with lambda ~ 1 in the twist term and R ~ R0, L ~ L0 in the
    stretch term; the model's own expansion in eps = dL/L0 is
    (R0/L0)^2 (1 + 5 eps + O(eps^2)) theta (the 1/lambda0 of the twist term gives -eps),
    so eq. (M2R) is exact at leading order and its O(eps) term is approximate.
    """
    p = _pair(pair, theta=theta)
    return p.muV * (p.R0 / p.L0) ** 2 * (1.0 + 6.0 * p.strain0) * np.asarray(theta)


def _before_parts(p, theta):
    theta = np.asarray(theta, dtype=float)
    a = (p.W / p.L) * np.sin(0.5 * theta)
    lam = p.lambda0 * np.sqrt(1.0 + a * a)                       # eq. (lambda1)
    dlam2 = 0.5 * p.lambda0 ** 2 * (p.W / p.L) ** 2 * np.sin(theta)  # d(lambda^2)/dtheta
    return theta, lam, dlam2


def torque_before_contact(pair, theta):
    """General torque before contact, with the erratum corrected, N m.

    M / mu V = (1 - (1 + q0^2/4)/lambda^3) d(lambda^2)/dtheta + (R0/L0)^2 theta/lambda,
    lambda from eq. (lambda1), q0 = R0 theta/L0. This is the exact derivative of
    E_t + E_s (eqs. Et, Es) along the straight branch; the paper prints the factor as
    (1 + (R0/L0)^2/4) (see :func:`torque_before_contact_printed`).

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray, rad (theta <= theta_c)
    """
    p = _pair(pair, theta=theta)
    theta, lam, dlam2 = _before_parts(p, theta)
    q0 = p.R0 * theta / p.L0
    # 1 - c/lam^3 with c = 1 + q0^2/4, written as ((lam^3 - 1) - q0^2/4)/lam^3
    a = lam - 1.0
    lam3m1 = a * (3.0 + a * (3.0 + a))
    return p.muV * ((lam3m1 - 0.25 * q0 * q0) / lam ** 3 * dlam2
                    + (p.R0 / p.L0) ** 2 * theta / lam)


def torque_before_contact_printed(pair, theta):
    """The unnumbered before-contact torque exactly as printed (with the erratum), N m.

    M / mu V = (1 - (1 + (R0/L0)^2/4)/lambda^3) d(lambda^2)/dtheta + (R0/L0)^2 theta/lambda.
    Kept to show the erratum: it differs from :func:`torque_before_contact` by
    mu V ((R0/L0)^2/4) (theta^2 - 1) d(lambda^2)/dtheta / lambda^3.
    """
    p = _pair(pair, theta=theta)
    theta, lam, dlam2 = _before_parts(p, theta)
    c = 1.0 + 0.25 * (p.R0 / p.L0) ** 2
    return p.muV * ((1.0 - c / lam ** 3) * dlam2 + (p.R0 / p.L0) ** 2 * theta / lam)


def torque_before_contact_hookean(pair, theta):
    """Hookean torque before contact (eq. MHookbeforecontact), N m.

    M / mu V = (3/2) (W/L0)^2 (dL/L0) sin(theta) + (R0/L0)^2 theta.
    Valid for eps = dL/L0 << 1 and a twist-induced stretch (W/L)^2 sin^2(theta/2)/2
    small against eps; the relative error is O(eps) + O((W/L)^2/eps).
    """
    p = _pair(pair, theta=theta)
    theta = np.asarray(theta, dtype=float)
    return p.muV * (1.5 * (p.W / p.L0) ** 2 * p.strain0 * np.sin(theta)
                    + (p.R0 / p.L0) ** 2 * theta)


def stretch_twist_ratio(pair):
    """Ratio of the stretch to the twist torque before contact, 6 (dL/L0)(W/D0)^2.

    From eq. (MHookbeforecontact) at small theta (sin theta ~ theta).
    """
    p = _pair(pair)
    return 6.0 * p.strain0 * (p.W / p.D0) ** 2


def bundle_after_contact(pair, theta):
    """Closed-form bundle length and radius versus theta (eqs. LB, lambdaa, R).

    l_B = Dq/(Dw + Dq) (eq. LB) with the frozen radius R = R0/sqrt(lambda0) inside Dq
    and Dw; the returned radius is R0/sqrt(lambda) with lambda from eq. (lambdaa).
    Before contact L_B = 0 and lambda follows eq. (lambda1).

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray, rad, any shape

    Returns
    -------
    L_B : ndarray, m, axial length of the helix (theta's shape)
    R : ndarray, m, filament radius
    """
    p = _pair(pair, theta=theta)
    theta = np.abs(np.asarray(theta, dtype=float))
    Rf, Dw, thc = _frozen(p)
    Dq = np.maximum(Rf * (theta - thc) / p.L, 0.0)
    after = (theta > thc) | (thc == 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        lB = np.where(Dw + Dq > 0, Dq / np.where(Dw + Dq > 0, Dw + Dq, 1.0),
                      np.where(thc == 0.0, 1.0, 0.0))
    lam = np.where(after, p.lambda0 * np.sqrt(1.0 + (Dw + Dq) ** 2),
                   _before_parts(p, theta)[1])
    return np.where(after, lB, 0.0) * p.L, p.R0 / np.sqrt(lam)


def stretch_after_contact(pair, theta):
    """Closed-form stretch after contact, lambda0 sqrt(1 + (Dw + Dq)^2) (eq. lambdaa)."""
    p = _pair(pair, theta=theta)
    Rf, Dw, thc = _frozen(p)
    Dq = Rf * (np.asarray(theta, dtype=float) - thc) / p.L
    return p.lambda0 * np.sqrt(1.0 + (Dw + Dq) ** 2)


def torque_after_contact_hookean(pair, theta, *, keep_dq=False):
    """Hookean torque after contact (eq. torque_analin_aftercontact), N m.

    As printed (``keep_dq=False``): M / mu V = (R0/L0) (6 (dL/L0) Dw + q0).
    With ``keep_dq=True`` the 6 (dL/L0) Dq term the paper drops is kept:
    M / mu V = (R0/L0) (6 (dL/L0)(Dw + Dq) + q0). The printed form holds when
    6 dL/L0 << 1 (then 6 eps Dq << q0); the kept form also needs only
    (Dw + Dq)^2 << dL/L0 and eps << 1, so it follows the model at large pre-stretch
    where the printed one drifts by 6 eps Dq.

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray, rad (theta >= theta_c)
    keep_dq : bool
    """
    p = _pair(pair, theta=theta)
    theta = np.asarray(theta, dtype=float)
    Rf, Dw, thc = _frozen(p)
    eps = p.strain0
    q0 = p.R0 * theta / p.L0
    geo = Dw + (Rf * (theta - thc) / p.L if keep_dq else 0.0)
    return p.muV * (p.R0 / p.L0) * (6.0 * eps * geo + q0)


def angle_in_contact(pair, M):
    """Twist angle under a prescribed torque, pair in contact from the start, rad.

    theta = (M / mu V) (L0/R0)^2 / (1 + 6 dL/L0): eq. (M2R) inverted.
    """
    p = _pair(pair, M=M)
    return np.asarray(M, dtype=float) / p.muV * (p.L0 / p.R0) ** 2 / (1.0 + 6.0 * p.strain0)


def angle_before_contact(pair, M):
    """Twist angle under a prescribed torque before contact, large pre-stretch (eq.
    theta_bef), rad: theta = asin((2/3)(M / mu V) L0^3 / (dL W^2)).

    Valid for (D0/W)^2 << dL/L0 << 1 (stretch-dominated torque). NaN where the
    argument exceeds 1: no angle on the before-contact branch carries that torque.
    """
    p = _pair(pair, M=M)
    dL = p.L - p.L0
    if dL == 0:
        raise ModelError("angle_before_contact needs a pre-stretch: L = L0 = "
                         f"{p.L!r} m gives no stretch-dominated branch")
    x = (2.0 / 3.0) * np.asarray(M, dtype=float) / p.muV * p.L0 ** 3 / (dL * p.W ** 2)
    with np.errstate(invalid="ignore"):
        return np.where(np.abs(x) <= 1, np.arcsin(np.clip(x, -1, 1)), np.nan)


def angle_after_contact(pair, M):
    """Twist angle under a prescribed torque after contact (eq.
    angle_analin_aftercontact), rad: theta = (M / mu V)(L0/R0)^2 - 6 (dL/L0) W/R0.

    Uses Dw ~ W/L0 (W >> D0) as the paper does.
    """
    p = _pair(pair, M=M)
    return (np.asarray(M, dtype=float) / p.muV * (p.L0 / p.R0) ** 2
            - 6.0 * p.strain0 * p.W / p.R0)
