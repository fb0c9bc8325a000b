"""Neo-Hookean material law: nominal stress and the shear modulus from tensile data."""

from __future__ import annotations

import math

import numpy as np

from .params import ModelError, _check_numbers

__all__ = ["nominal_stress", "fit_shear_modulus"]


def nominal_stress(stretch, mu):
    """Nominal (engineering) stress of a uniaxially stretched neo-Hookean rod (eq. sig_N).

    sigma_N = mu (lambda - 1/lambda^2), written as mu a (3 + 3a + a^2)/lambda^2 with
    a = lambda - 1 so that small strains keep their precision.

    Parameters
    ----------
    stretch : ndarray, lambda > 0
    mu : float, Pa

    Returns
    -------
    sigma_N : ndarray, Pa (force over the relaxed cross-section)
    """
    lam = np.asarray(_check_numbers("stretch", stretch, "an array of stretches"),
                     dtype=float)
    _check_numbers("mu", mu, "a shear modulus in Pa")
    if np.any(~(lam > 0)):
        raise ModelError(f"stretch contains {lam[~(lam > 0)].flat[0]!r}: expected "
                         "positive stretches")
    a = lam - 1.0
    return mu * a * (3.0 + a * (3.0 + a)) / (lam * lam)


def fit_shear_modulus(stretch, nominal_stress):
    """Least-squares shear modulus from tensile data, with its standard error.

    Fits sigma_N = mu x, x = lambda - lambda^-2 (eq. sig_N; a line through the origin,
    the paper's Fig. 3b).

    Parameters
    ----------
    stretch : (N,) array_like, lambda = L / L0 of the untwisted rod, N >= 2
    nominal_stress : (N,) array_like, Pa, force over the relaxed cross-section

    Returns
    -------
    mu : float, Pa, sum(x sigma) / sum(x^2)
    se : float, Pa, standard error sqrt(s^2 / sum(x^2)), s^2 = sum(residual^2)/(N - 1)
    """
    lam = np.asarray(_check_numbers("stretch", stretch, "an array of stretches"),
                     dtype=float).ravel()
    sig = np.asarray(_check_numbers("nominal_stress", nominal_stress,
                                    "an array of stresses in Pa"), dtype=float).ravel()
    if lam.size != sig.size:
        raise ModelError(f"stretch has {lam.size} values and nominal_stress {sig.size}: "
                         "expected one stress per stretch")
    if lam.size < 2:
        raise ModelError(f"{lam.size} data point(s): expected at least 2 to fit mu and "
                         "its error")
    for name, a in (("stretch", lam), ("nominal_stress", sig)):
        if not np.all(np.isfinite(a)):
            raise ModelError(f"{name} contains {a[~np.isfinite(a)][0]!r}: expected "
                             "finite values")
    if np.any(lam <= 0):
        raise ModelError(f"stretch contains {lam[lam <= 0][0]!r}: expected positive "
                         "stretches")
    a = lam - 1.0
    x = a * (3.0 + a * (3.0 + a)) / (lam * lam)
    sxx = float(np.dot(x, x))
    if sxx == 0.0:
        raise ModelError("every stretch is 1: the data carry no information on mu")
    mu = float(np.dot(x, sig)) / sxx
    res = sig - mu * x
    s2 = float(np.dot(res, res)) / (lam.size - 1)
    return mu, math.sqrt(s2 / sxx)
