"""Elastic energy components of the twisted pair (eqs. Et, Es, Eb, Ec), in J.

All energies are relative to the pre-stretched, untwisted state and written in
cancellation-free form, since small pre-stretch and small twist are where the Hookean
limits are checked. Every function accepts complex arrays (complex-step derivatives).

Notation: lam = lambda, dlam = lambda - lambda0 (computed without cancellation by
:mod:`model.kinematics`), strain0 = lambda0 - 1, q0 = R0 theta / L0.
"""

from __future__ import annotations

import numpy as np

from .params import ModelError, _check_args

__all__ = ["TERMS", "check_terms", "twist_energy", "stretch_energy", "bend_energy",
           "contact_energy", "helix_shape_factor"]

TERMS = ("twist", "stretch", "bend", "contact")


def check_terms(terms):
    """Validate a ``terms=`` option (a string or a sequence of TERMS); return a tuple."""
    if isinstance(terms, str):
        terms = tuple(t.strip() for t in terms.split(",") if t.strip())
    try:
        terms = tuple(terms)
    except TypeError:
        raise ModelError(f"terms = {terms!r}: expected a sequence drawn from "
                         + ", ".join(TERMS)) from None
    bad = [t for t in terms if t not in TERMS]
    if bad:
        raise ModelError(f"terms contains {bad[0]!r}: expected names drawn from "
                         + ", ".join(TERMS))
    if not terms:
        raise ModelError("terms = (): expected at least one energy term")
    return tuple(t for t in TERMS if t in terms)


def twist_energy(pair, theta, lam):
    """Twist energy of both filaments, E_t = (1/2) mu V q0^2 / lambda (eq. Et).

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray, rad
    lam : ndarray, stretch, broadcastable with theta

    Returns
    -------
    E_t : ndarray, J
    """
    _check_args(pair, theta=theta, lam=lam)
    q0 = pair.R0 * theta / pair.L0
    return 0.5 * pair.muV * q0 * q0 / lam


def stretch_energy(pair, lam, dlam):
    """Twist-induced stretching energy of both filaments (eq. Es), J.

    E_s = mu V [f(lambda) - f(lambda0)], f(x) = x^2 + 2/x - 3, evaluated as
    mu V (lambda - lambda0) P / (lambda lambda0) with
    P = lambda lambda0 (lambda + lambda0) - 2 = 3(a + b) + (a + b)^2 + 2ab + ab(a + b),
    a = lambda - 1, b = lambda0 - 1: every term is non-negative, so nothing cancels.

    Parameters
    ----------
    pair : FilamentPair
    lam, dlam : ndarrays, lambda and lambda - lambda0
    """
    _check_args(pair, lam=lam, dlam=dlam)
    b = pair.strain0
    a = b + dlam
    apb = a + b
    P = 3.0 * apb + apb * apb + 2.0 * a * b + a * b * apb
    return pair.muV * dlam * P / (lam * pair.lambda0)


def helix_shape_factor(Dq, B):
    """Dq^4 / B^3, the helix factor (kappa R)^2 L_Bs/L of the bend and contact energies.

    With kappa R = Dq^2/(Dq^2 + l_B^2) (eq. kappa, never via tan(beta): l_B = 0 at
    contact) and L_Bs/L = B = sqrt(l_B^2 + Dq^2) (eq. LBs), (kappa R)^2 B = Dq^4 / B^3,
    which tends to 0 with B.
    """
    D2 = Dq * Dq
    with np.errstate(invalid="ignore", divide="ignore"):
        r = D2 * D2 / (B * B * B)
    zero = np.real(B) == 0
    if np.any(zero):
        r = np.where(zero, 0.0, r)
    return r


def bend_energy(pair, lam, Dq, B, *, bending_filaments=2):
    """Bending energy of the helix, E_b (eq. Eb), J.

    E_b = n (3/8) mu V lambda (kappa R)^2 L_Bs/L_s = n (3/8) mu V lambda0 Dq^4/B^3.

    Parameters
    ----------
    pair : FilamentPair
    lam : ndarray, stretch (it cancels; kept for a uniform signature)
    Dq, B : ndarrays, R (theta - theta_c)/L and L_Bs/L
    bending_filaments : {1, 2}
        2 (default) counts both filaments, like E_t and E_s; 1 is the paper's
        expression verbatim, which is B/2 (L_Bs/lambda) kappa^2 of ONE filament
        while the paper's E_t and E_s count both (an erratum of eq. Eb).
    """
    _check_args(pair, lam=lam, Dq=Dq, B=B)
    return bending_filaments * 0.375 * pair.muV * pair.lambda0 * helix_shape_factor(Dq, B)


def contact_energy(pair, lam, dlam, Dq, B):
    """Hertz contact energy of the pair, E_c (eq. Ec and the line after), J.

    E_c = (1/2) mu V (lambda^2 - 1/lambda)^2 (kappa R)^2 L_Bs/L_s, with
    lambda^2 - 1/lambda = a (3 + 3a + a^2)/lambda, a = lambda - 1 (no cancellation).
    """
    _check_args(pair, lam=lam, dlam=dlam, Dq=Dq, B=B)
    a = pair.strain0 + dlam
    sig = a * (3.0 + a * (3.0 + a)) / lam
    return 0.5 * pair.muV * sig * sig * pair.lambda0 * helix_shape_factor(Dq, B) / lam
