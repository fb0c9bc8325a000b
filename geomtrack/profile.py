"""Sub-pixel edges of round filaments from a fitted model of their grey-level profile.

A half-level threshold places the edge of a blurred *uniform* silhouette
exactly, but a front-lit round filament is not uniform: its shading falls
towards the limbs, so the visible half-level crossing sits inside the true limb
(the radius comes out 10-30 % low against a dark backdrop). Here the edge is a
parameter of a model of the whole profile, fitted to the samples.

Notation
--------
Along a line across a filament of centre ``c`` and half width ``r`` (px), with
``u = (x - c) / r``, ``S(u) = sqrt(1 - u^2)`` and pixel centres at integer ``x``:

* backdrop (``|u| > 1``): ``b0 + b1 v``, ``v = (x - x0) / L`` a fixed
  normalised coordinate of the row;
* filament (``|u| < 1``), ``shading="lambert"`` (default):
  ``A + C max(0, cos(alpha) S(u) + sin(alpha) u)``, a Lambert cylinder with
  ambient ``A`` whose lamp makes the angle ``alpha`` with the line of sight in
  the plane normal to its axis; the part beyond the terminator
  ``u = -+cos(alpha)`` is in shadow. ``shading="linear"`` is
  ``A + B u + C S(u)``, the same without a shadow. A uniform (back-lit)
  silhouette is ``C = 0`` in both;
* the camera: a Gaussian PSF of standard deviation ``sigma`` (px), then the
  pixel's box of width 1 px.

Near a limb at ``x = e``, with ``d`` the distance inside the object, any
Lambert-type shading is ``a0 + a1 sqrt(d) + a2 d + ...`` because the normal's
component towards the camera is ``sqrt(2 d / r - d^2 / r^2)``; a single limb is
fitted with that expansion (:func:`fit_limb`). Every term of either model is a
power ``d^p H(d)`` (``H`` the unit step) anchored at a limb or at the
terminator, or a smooth remainder, and the Gaussian-blurred, pixel-integrated
power has a closed form in ``F_p(z) = int_0^inf w^p phi(z - w) dw`` (``phi``
the unit normal density; parabolic cylinder functions, tabulated once for
half-integer ``p``); the smooth remainders are integrated by Gauss-Hermite
quadrature. So the model and its analytic Jacobian are computed for all rows at
once and fitted by a damped Gauss-Newton (Levenberg-Marquardt) iteration over
every row in numpy (optionally with Huber then Tukey weights against dust or a
neighbour's tail). The Lambert fit starts from the linear one and from four
displaced starts (a dim shadowed limb, a lit crescent, a mirrored lamp) and
keeps the best.

Interface
---------
>>> import numpy as np
>>> from geomtrack.profile import fit_band, profile_columns
>>> rows = np.arange(100, 400)                                     # doctest: +SKIP
>>> x, y = profile_columns(image, rows, x0=200, x1=260)            # doctest: +SKIP
>>> fit = fit_band(x, y, centre=c_guess, half_width=r_guess)       # doctest: +SKIP
>>> fit.left, fit.right, fit.left_err, fit.right_err, fit.ok       # doctest: +SKIP

``fit_band(x, y, *, centre, half_width, sigma=None, ...) -> BandFit``
    ``x`` (M,) or (N, M) px, ``y`` (N, M) any scale and polarity (NaN samples
    are ignored), ``centre``, ``half_width`` (N,) first guesses (a half-level
    threshold is good enough). :class:`BandFit` holds (N,) arrays ``left``,
    ``right`` (the limbs ``c -+ r``), ``left_err``, ``right_err``, ``centre``,
    ``half_width`` (and their errors), ``sigma``, the fitted levels and ``ok``.
``fit_limb(x, y, *, edge, side, sigma=None, window=..., ...) -> LimbFit``
    One limb: ``side = +1`` when the object lies at ``x < edge``, ``-1`` when
    it lies at ``x > edge``. :class:`LimbFit` holds ``edge``, ``edge_err``,
    ``sigma``, the levels and ``ok``.
``profile_columns(image, rows, x0, x1)`` and ``profile_normal(image, ...)``
    sample ``(N, M)`` profiles along rows or along lines normal to a tilted band.

``sigma=None`` fits the PSF width per row; a number fixes it (one less free
parameter, better when it is known from a calibration: the PSF is one for the
whole image). Errors are standard deviations from the fit's covariance, with
the noise variance modelled per row as linear in the level (Poisson and read
noise) and scaled to the residuals. ``half_level_edges`` gives the threshold
edges (for first guesses, and to compare).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import special

from .errors import GeomtrackError

__all__ = ["ProfileError", "BandFit", "LimbFit", "fit_band", "fit_limb", "profile_columns",
           "profile_normal", "blurred_power", "half_level_edges"]


class ProfileError(GeomtrackError, ValueError):
    """Inputs to a profile fit that do not fit together (shapes, sides, sizes)."""


# ---------------------------------------------------------------------------
# Constants, each with its reason
# ---------------------------------------------------------------------------

#: Range and step of the tables of F_{-1/2} and F_{1/2}. Below -12 both are
#: below 1e-30 (the Gaussian tail, exp(-z^2/2)); above +14 their asymptotic
#: series is exact to rounding (its smallest term is about exp(-z^2/2)). The
#: step 1/64 makes the cubic Hermite interpolation error about 1e-10.
_Z_LO, _Z_HI, _Z_STEP = -12.0, 14.0, 1.0 / 64.0
#: Terms of the asymptotic series of F_p used above _Z_HI.
_ASYMPTOTIC_TERMS = 8

#: Terms of the expansion sqrt(1 - u^2) = sqrt(2 delta) (1 - delta/4 - delta^2/32 ...),
#: delta = 1 -+ u, that are blurred exactly at each limb; the rest of the
#: semicircle is then C^3 and is blurred by Gauss-Hermite quadrature.
_SQRT_SERIES = (1.0, -0.25, -1.0 / 32.0)
#: Gauss-Hermite nodes for the smooth remainder of the semicircle (error below
#: 1e-4 of C even when the PSF is as wide as the filament).
_GH_NODES = 7
#: Variance of the pixel's box (px^2), added to the PSF's for the smooth
#: remainder only (the powers are integrated over the box exactly).
_BOX_VAR = 1.0 / 12.0

#: Bounds of the PSF width (px): below 0.15 px the pixel box alone sets the
#: edge's shape and sigma has no effect on the data; above 12 px a band of a
#: few px is one blob and its width is not measurable.
SIGMA_MIN_PX, SIGMA_MAX_PX = 0.15, 12.0
#: Smallest half width (px) the fit may reach: a band of one pixel or less.
HALF_WIDTH_MIN_PX = 0.5
#: First guess of the PSF width when it is fitted (px): the middle of the
#: usual range of focused cameras (0.5-3 px).
SIGMA_GUESS_PX = 1.2

#: Huber and Tukey tuning constants in units of the robust residual scale:
#: the usual 95 % efficiencies under Gaussian noise.
HUBER_K, TUKEY_C = 1.345, 4.685
#: Levenberg-Marquardt: iterations per phase, the damping's start and factors,
#: and the convergence test: an accepted step below 1e-3 px on the geometry,
#: a tenth of the smallest edge error that matters.
_MAX_ITER, _LAMBDA0, _LAMBDA_DOWN, _LAMBDA_UP, _LAMBDA_MAX = 30, 1e-3, 0.2, 8.0, 1e10
_STEP_TOL_PX = 1e-3
#: Largest step of the geometry in one iteration (px): the model is far from
#: linear beyond a pixel or so at the edges.
_MAX_STEP_PX = 2.0
#: Floor of the residual scale relative to the sample range: exact synthetic
#: profiles have zero residuals, and robust weights need a scale.
_SCALE_FLOOR = 1e-6
#: A fit is trusted only when its edge errors are below this (px): above it the
#: edge is not located to better than a pixel and a threshold is as good.
OK_MAX_ERR_PX = 1.0
#: ... and when at least this many samples lie outside each edge and inside
#: the band: otherwise the backdrop or the object level is extrapolated.
OK_MIN_SAMPLES = 2


# ---------------------------------------------------------------------------
# Blurred powers: F_p(z) = int_0^inf w^p phi(z - w) dw
# ---------------------------------------------------------------------------

def _f_asymptotic(p, z):
    """F_p(z) for large z: E[(z + t)^p], t ~ N(0, 1), as a series in 1/z^2."""
    out = np.zeros_like(z)
    zi2 = 1.0 / (z * z)
    term = np.ones_like(z)
    coef = 1.0
    for k in range(_ASYMPTOTIC_TERMS):
        # binomial(p, 2k) (2k - 1)!!
        if k > 0:
            coef *= (p - 2 * k + 2) * (p - 2 * k + 1) / ((2 * k) * (2 * k - 1)) * (2 * k - 1)
            term = term * zi2
        out += coef * term
    return out * z ** p


@lru_cache(maxsize=1)
def _tables():
    """Nodes, F_{-1/2} and F_{1/2} and their z derivatives on the table's grid."""
    z = np.arange(_Z_LO, _Z_HI + 0.5 * _Z_STEP, _Z_STEP)
    # F_p(z) = Gamma(p + 1) exp(-z^2/4) D_{-p-1}(-z) / sqrt(2 pi)
    g = np.exp(-0.25 * z * z) / math.sqrt(2 * math.pi)
    fm = special.pbdv(-0.5, -z)[0] * g * math.gamma(0.5)
    fp = special.pbdv(-1.5, -z)[0] * g * math.gamma(1.5)
    dfp = 0.5 * fm                       # F_p' = p F_{p-1}
    dfm = fp - z * fm                    # F_{-1/2}' = F_{1/2} - z F_{-1/2}
    return z, fm, fp, dfm, dfp


def _f_half(z):
    """(F_{-1/2}(z), F_{1/2}(z)) for any real array z."""
    zt, fm, fp, dfm, dfp = _tables()
    h = _Z_STEP
    t = (np.clip(z, _Z_LO, _Z_HI) - _Z_LO) / h
    i = np.minimum(t.astype(np.intp), zt.size - 2)
    t = t - i
    t2 = t * t
    h01 = t2 * (3.0 - 2.0 * t)
    h00 = 1.0 - h01
    h10 = (t - 2.0 * t2 + t2 * t) * h
    h11 = (t2 * t - t2) * h
    a = h00 * fm[i] + h10 * dfm[i] + h01 * fm[i + 1] + h11 * dfm[i + 1]
    b = h00 * fp[i] + h10 * dfp[i] + h01 * fp[i + 1] + h11 * dfp[i + 1]
    lo = z < _Z_LO
    if lo.any():
        a[lo] = 0.0
        b[lo] = 0.0
    hi = z > _Z_HI
    if hi.any():
        zh = z[hi]
        a[hi] = _f_asymptotic(-0.5, zh)
        b[hi] = _f_asymptotic(0.5, zh)
    return a, b


def _f_orders(z, orders):
    """F_p(z) for every p in ``orders`` (integers >= -1, half-integers >= -1/2).

    ``F_{-1}`` stands for ``phi`` (the limit of the recurrence), so that
    ``F_{p+1} - z F_p = p F_{p-1}`` holds with ``0 * F_{-1}`` read as ``phi``
    for ``p = 0``. Returns a dict ``{p: array}``.
    """
    out = {}
    ints = [p for p in orders if float(p).is_integer()]
    halves = [p for p in orders if not float(p).is_integer()]
    if ints:
        top = int(max(ints))
        phi = np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
        Phi = special.ndtr(z)
        seq = {-1: phi, 0: Phi}
        if top >= 1:
            seq[1] = z * Phi + phi
        for n in range(1, top):
            seq[n + 1] = z * seq[n] + n * seq[n - 1]
        for p in ints:
            out[p] = seq[int(p)]
    if halves:
        top = max(halves)
        fm, fp = _f_half(z)
        seq = {-0.5: fm, 0.5: fp}
        p = 0.5
        while p < top:
            seq[p + 1] = z * seq[p] + p * seq[p - 1]
            p += 1.0
        for q in halves:
            out[q] = seq[q]
    return out


def blurred_power(d, p, sigma):
    """A power ``d^p H(d)`` blurred by a Gaussian and averaged over the pixel.

    Parameters
    ----------
    d : ndarray of float, px
        Signed distance of each pixel centre inside the object from its limb.
    p : float
        Power, 0 or a positive integer or half-integer (0 is the step, 1/2 the
        limb of a Lambert cylinder).
    sigma : float or ndarray broadcasting with ``d``, px
        Standard deviation of the Gaussian PSF.

    Returns
    -------
    value : ndarray of float
        ``int box(x) int phi_sigma(x - t) (d(t))^p H(d(t)) dt dx`` in px^p: the
        pixel's value of the blurred power.

    Notes
    -----
    With ``z = d / sigma`` and ``F_p`` the Gaussian integral of ``w^p`` over
    ``w > 0``, the blurred power is ``sigma^p F_p(z)`` and its mean over the box
    ``[d - 1/2, d + 1/2]`` is ``sigma^(p+1) (F_{p+1}(z+) - F_{p+1}(z-)) / (p + 1)``
    since ``F_{p+1}' = (p + 1) F_p``.
    """
    d = np.asarray(d, dtype=float)
    s = np.broadcast_to(np.asarray(sigma, dtype=float), d.shape)
    return _powers(d, s, (float(p),))[0][float(p)]


def _powers(d, s, ps):
    """Pixel values, d-derivatives and s-derivatives of the blurred powers.

    Returns three dicts keyed by p: ``T_p``, ``dT_p/dd``, ``dT_p/ds``.
    """
    zp = (d + 0.5) / s
    zm = (d - 0.5) / s
    need = set()
    for p in ps:
        need.update((p + 1, p, p - 1 if p > 0 else -1))
    need = sorted(need)
    Fp = _f_orders(zp, need)
    Fm = _f_orders(zm, need)
    T, Td, Ts = {}, {}, {}
    for p in ps:
        sp = s ** p if p else 1.0
        T[p] = sp * s / (p + 1) * (Fp[p + 1] - Fm[p + 1])
        Td[p] = sp * (Fp[p] - Fm[p])
        if p == 0:
            Ts[p] = Fp[-1] - Fm[-1]
        else:
            Ts[p] = sp * p * (Fp[p - 1] - Fm[p - 1])
    return T, Td, Ts


# ---------------------------------------------------------------------------
# The semicircle's smooth remainder (for the band model)
# ---------------------------------------------------------------------------

def _sigma_series(delta):
    """sqrt(2) (delta^1/2 - delta^3/2 / 4 - delta^5/2 / 32) H(delta) and its derivative."""
    dp = np.maximum(delta, 0.0)
    sq = np.sqrt(dp)
    a0, a1, a2 = _SQRT_SERIES
    val = math.sqrt(2.0) * sq * (a0 + dp * (a1 + a2 * dp))
    with np.errstate(divide="ignore", invalid="ignore"):
        der = math.sqrt(2.0) * (0.5 * a0 / sq + 1.5 * a1 * sq + 2.5 * a2 * sq * dp)
    der = np.where(dp > 0, der, 0.0)
    return val, der


def _remainder(u):
    """R(u) = sqrt(1 - u^2) 1(|u| < 1) - sigma(1 + u) - sigma(1 - u) and R'(u)."""
    inside = np.abs(u) < 1.0
    w = np.where(inside, 1.0 - u * u, 1.0)
    S = np.where(inside, np.sqrt(w), 0.0)
    sL, dL = _sigma_series(1.0 + u)
    sR, dR = _sigma_series(1.0 - u)
    val = S - sL - sR
    # S' = -u / S; near the limbs it cancels against the series' derivative,
    # whose difference is bounded (delta^(5/2)); the cancellation is evaluated
    # in closed form there to avoid inf - inf.
    with np.errstate(divide="ignore", invalid="ignore"):
        dS = np.where(inside, -u / np.sqrt(w), 0.0)
    der = dS - dL + dR
    der = np.where(np.isfinite(der), der, 0.0)
    return val, der


@lru_cache(maxsize=1)
def _gh():
    t, w = np.polynomial.hermite_e.hermegauss(_GH_NODES)
    return t, w / math.sqrt(2 * math.pi)


# ---------------------------------------------------------------------------
# Design matrices: basis G (n, M, K) and dG/dtheta (n, M, K, P)
# ---------------------------------------------------------------------------

def _band_design(x, th, x0, L):
    """Band basis at geometry th = (c, r, s) for rows of x (n, M)."""
    return _band_parts(x, th, x0, L)[:2]


def _band_parts(x, th, x0, L):
    """Band basis G (n, M, 5), dG/dth (n, M, 5, 3) and the blurred limb powers."""
    c = th[:, 0:1]
    r = th[:, 1:2]
    s = th[:, 2:3]
    dL = x - (c - r)                    # inside distance from the left limb
    dR = (c + r) - x                    # ... from the right limb
    ps = (0.0, 1.0) + tuple(0.5 + k for k in range(len(_SQRT_SERIES)))
    sb = np.broadcast_to(s, x.shape)
    TL, TLd, TLs = _powers(dL, sb, ps)
    TR, TRd, TRs = _powers(dR, sb, ps)
    n, M = x.shape
    G = np.empty((n, M, 5))
    D = np.zeros((n, M, 5, 3))
    # d(dL)/dc = -1, d(dL)/dr = +1; d(dR)/dc = +1, d(dR)/dr = +1
    v = (x - x0) / L
    vL = (c - r - x0) / L
    vR = (c + r - x0) / L
    # background level: 2 - H(dL) - H(dR)
    G[..., 0] = 2.0 - TL[0] - TR[0]
    D[..., 0, 0] = TLd[0] - TRd[0]
    D[..., 0, 1] = -TLd[0] - TRd[0]
    D[..., 0, 2] = -TLs[0] - TRs[0]
    # background slope: v (1 - 1_band)
    G[..., 1] = 2 * v - vL * TL[0] - TL[1] / L - vR * TR[0] + TR[1] / L
    D[..., 1, 0] = (-TL[0] / L + vL * TLd[0] + TLd[1] / L
                    - TR[0] / L - vR * TRd[0] + TRd[1] / L)
    D[..., 1, 1] = (TL[0] / L - vL * TLd[0] - TLd[1] / L
                    - TR[0] / L - vR * TRd[0] + TRd[1] / L)
    D[..., 1, 2] = -vL * TLs[0] - TLs[1] / L - vR * TRs[0] + TRs[1] / L
    # interior level: H(dL) + H(dR) - 1
    G[..., 2] = TL[0] + TR[0] - 1.0
    D[..., 2, 0] = -TLd[0] + TRd[0]
    D[..., 2, 1] = TLd[0] + TRd[0]
    D[..., 2, 2] = TLs[0] + TRs[0]
    # interior slope u 1_band = -H(dL) + dL H(dL)/r + H(dR) - dR H(dR)/r - u
    u = (x - c) / r
    G[..., 3] = -TL[0] + TL[1] / r + TR[0] - TR[1] / r - u
    D[..., 3, 0] = TLd[0] - TLd[1] / r + TRd[0] - TRd[1] / r + 1.0 / r
    D[..., 3, 1] = (-TLd[0] + TLd[1] / r - TL[1] / r ** 2
                    + TRd[0] - TRd[1] / r + TR[1] / r ** 2 + u / r)
    D[..., 3, 2] = -TLs[0] + TLs[1] / r + TRs[0] - TRs[1] / r
    # semicircle: exact blurred series at each limb + quadrature of the remainder
    g4 = np.zeros_like(x)
    d4c = np.zeros_like(x)
    d4r = np.zeros_like(x)
    d4s = np.zeros_like(x)
    for k, a in enumerate(_SQRT_SERIES):
        p = 0.5 + k
        f = math.sqrt(2.0) * a * r ** (-p)
        g4 += f * (TL[p] + TR[p])
        d4c += f * (-TLd[p] + TRd[p])
        d4r += f * (TLd[p] + TRd[p]) - p / r * f * (TL[p] + TR[p])
        d4s += f * (TLs[p] + TRs[p])
    t, w = _gh()
    se = np.sqrt(s * s + _BOX_VAR)
    dse = s / se
    for tk, wk in zip(t, w):
        uk = (x + se * tk - c) / r
        val, der = _remainder(uk)
        g4 += wk * val
        d4c += wk * der * (-1.0 / r)
        d4r += wk * der * (-uk / r)
        d4s += wk * der * (tk * dse / r)
    G[..., 4] = g4
    D[..., 4, 0] = d4c
    D[..., 4, 1] = d4r
    D[..., 4, 2] = d4s
    return G, D, (TL, TLd, TLs), (TR, TRd, TRs)


def _shadow_remainder(w, a):
    """Remainder of the shadow term in the mirrored coordinate w (shadowed limb at w = -1).

    h(w) = max(0, -(cos a S(w) + sin a w)) 1(|w| < 1) minus its exact pieces at
    the shadowed limb, -(cos a sigma(1 + w) + sin a w) H(1 + w). Returns rho,
    d rho / dw and d rho / da.
    """
    ca, sa = np.cos(a), np.sin(a)
    inside = np.abs(w) < 1.0
    q = np.where(inside, 1.0 - w * w, 1.0)
    S = np.where(inside, np.sqrt(q), 0.0)
    sig, dsig = _sigma_series(1.0 + w)
    shadow = (w >= -1.0) & (w <= -ca)                   # closed: S(-1) = 0 is the limit
    past = w >= -1.0                                     # H(1 + w)
    with np.errstate(divide="ignore", invalid="ignore"):
        dS = np.where(inside, -w / np.sqrt(q), 0.0)
    dd = dS - dsig
    dd = np.where(np.isfinite(dd), dd, 0.0)
    lit_val = ca * sig + sa * w
    rho = np.where(shadow, -ca * (S - sig), np.where(past, lit_val, 0.0))
    drho = np.where(shadow, -ca * dd, np.where(past, ca * dsig + sa, 0.0))
    da = np.where(shadow, sa * (S - sig), np.where(past, -sa * sig + ca * w, 0.0))
    return rho, drho, da


#: Smallest lamp angle (rad) of the terminator's exact ramp: below it the
#: shadowed sliver (width r (1 - cos a) < 1e-8 r) is left to the quadrature.
_ALPHA_KINK_MIN = 1e-4
#: Shadow widths (in units of the blur) between which the narrow-shadow
#: quadrature hands over to the exact limb and terminator pieces: below 0.05
#: the sliver's own quadrature error is below 1e-3 of C, above 0.25 the
#: pieces' remainder is smooth on the blur's scale.
_SLIVER_LO, _SLIVER_HI = 0.05, 0.25
#: Where a narrow shadow's area is placed, as a fraction of its width from the
#: limb: its profile falls like sqrt from the limb to zero at the terminator.
_SLIVER_AT = 0.3


def _lambert_design(x, th, x0, L):
    """Lambert band basis at th = (c, r, s, alpha): backdrop b0, b1, ambient A, lit C.

    The filament is ``A + C max(0, cos(alpha) sqrt(1 - u^2) + sin(alpha) u)``:
    a Lambert cylinder whose lamp makes the angle alpha with the line of sight
    in the plane normal to the axis (the terminator at ``u = -cos(alpha)`` for
    alpha > 0, ``+cos(alpha)`` for alpha < 0).
    """
    G5, D5, (TL, TLd, TLs), (TR, TRd, TRs) = _band_parts(x, th[:, :3], x0, L)
    c = th[:, 0:1]
    r = th[:, 1:2]
    s = th[:, 2:3]
    al = th[:, 3:4]
    m = np.where(al >= 0, 1.0, -1.0)
    a = np.abs(al)
    ca, sa = np.cos(al), np.sin(al)          # of the signed angle
    cA, sA = np.cos(a), np.sin(a)            # of |alpha|, the mirrored frame
    n, M = x.shape
    G = np.empty((n, M, 4))
    D = np.zeros((n, M, 4, 4))
    G[..., :3] = G5[..., :3]
    D[..., :3, :3] = D5[..., :3, :]
    # max(0, g) = g + h, g = cos(al) S + sin(al) u on the band
    col = ca * G5[..., 4] + sa * G5[..., 3]
    dcol = ca[..., None] * D5[..., 4, :] + sa[..., None] * D5[..., 3, :]
    dal = -sa * G5[..., 4] + ca * G5[..., 3]
    g_col, g_dcol, g_dal = col, dcol, dal
    col, dcol, dal = np.zeros_like(x), np.zeros_like(dcol), np.zeros_like(x)
    # h = max(0, -g) on the band: a shadow at the limb the lamp does not see.
    # (i) wide shadows: exact pieces of h at the shadowed limb (left when m = +1, right when -1):
    # -(cA sum_k f_k T_pk(d) + sA (-T0(d) + T1(d) / r))
    left = m > 0
    T = {p: np.where(left, TL[p], TR[p]) for p in TL}
    Td = {p: np.where(left, TLd[p], TRd[p]) for p in TL}
    Ts = {p: np.where(left, TLs[p], TRs[p]) for p in TL}
    dd_dc = -m                                # d(d_shadow)/dc; d(d_shadow)/dr = 1
    ser = np.zeros_like(x)
    ser_d = np.zeros_like(x)
    ser_r = np.zeros_like(x)
    ser_s = np.zeros_like(x)
    for k, ak in enumerate(_SQRT_SERIES):
        p = 0.5 + k
        f = math.sqrt(2.0) * ak * r ** (-p)
        ser += f * T[p]
        ser_d += f * Td[p]
        ser_r += -p / r * f * T[p]
        ser_s += f * Ts[p]
    lin = -T[0] + T[1] / r
    lin_d = -Td[0] + Td[1] / r
    lin_r = -T[1] / r ** 2
    lin_s = -Ts[0] + Ts[1] / r
    col += -(cA * ser + sA * lin)
    dcol[..., 0] += -(cA * ser_d + sA * lin_d) * dd_dc
    dcol[..., 1] += -(cA * (ser_d + ser_r) + sA * (lin_d + lin_r))
    dcol[..., 2] += -(cA * ser_s + sA * lin_s)
    dal += -m * (-sA * ser + cA * lin)
    # the terminator's kink, exact: h ~ kappa (w_t - w) H(w_t - w) there, with
    # w_t = -cos(a), kappa = 1 / sin(a) and d_t = r (w_t - w) px
    a_k = np.maximum(a, _ALPHA_KINK_MIN)
    sk, ck = np.sin(a_k), np.cos(a_k)
    kappa = 1.0 / sk
    dkappa = np.where(a >= _ALPHA_KINK_MIN, -ck / sk ** 2, 0.0)
    d_t = -r * ck - m * (x - c)
    Tt, Ttd, Tts = _powers(d_t, np.broadcast_to(s, x.shape), (1.0,))
    T1, T1d, T1s = Tt[1.0], Ttd[1.0], Tts[1.0]
    col += kappa * T1 / r
    dcol[..., 0] += kappa / r * T1d * m
    dcol[..., 1] += kappa * (-T1 / r ** 2 - T1d * ck / r)
    dcol[..., 2] += kappa / r * T1s
    dal += m * (dkappa * T1 / r + kappa * T1d * np.where(a >= _ALPHA_KINK_MIN, sk, 0.0))
    # the rest, C^1 with a curvature jump at the terminator, by Gauss-Hermite
    t, wts = _gh()
    se = np.sqrt(s * s + _BOX_VAR)
    dse = s / se
    for tk, wk in zip(t, wts):
        uk = (x + se * tk - c) / r
        wk_ = m * uk
        rho, drho, da = _shadow_remainder(wk_, a_k)
        below = wk_ < -ck
        ramp = np.where(below, -ck - wk_, 0.0)
        rho = rho - kappa * ramp
        drho = drho + np.where(below, kappa, 0.0)
        da = da - np.where(below, dkappa * ramp + np.where(a >= _ALPHA_KINK_MIN, 1.0, 0.0), 0.0)
        col += wk * rho
        dcol[..., 0] += wk * drho * (-m / r)
        dcol[..., 1] += wk * drho * (-m * uk / r)
        dcol[..., 2] += wk * drho * (m * tk * dse / r)
        dal += wk * da * m
    # (ii) a shadow much narrower than the blur (a lamp near the line of sight):
    # the pieces of (i) would leave their sqrt singularity to the quadrature,
    # so the sliver is taken as its area I_h = r (sin a - a cos a) / 2 (px)
    # at a point 0.3 of its width inside the limb, blurred and box-averaged
    wc = -1.0 + _SLIVER_AT * (1.0 - ck)
    xc = c + m * r * wc
    Ih = 0.5 * r * (sk - a_k * ck)
    dIh_da = 0.5 * r * a_k * sk
    zp = (x - xc + 0.5) / s
    zm = (x - xc - 0.5) / s
    ph_p, ph_m = np.exp(-0.5 * zp * zp), np.exp(-0.5 * zm * zm)
    ph_p, ph_m = ph_p / math.sqrt(2 * math.pi), ph_m / math.sqrt(2 * math.pi)
    B = special.ndtr(zp) - special.ndtr(zm)
    dB = (ph_p - ph_m) / s                    # d B / d x
    dBs = -(ph_p * zp - ph_m * zm) / s
    n_col = Ih * B
    n_dcol = np.zeros_like(dcol)
    n_dcol[..., 0] = -Ih * dB
    n_dcol[..., 1] = Ih / r * B - Ih * dB * m * wc
    n_dcol[..., 2] = Ih * dBs
    n_dal = m * (dIh_da * B - Ih * dB * m * r * _SLIVER_AT * sk)
    # blend by the shadow's width in units of the blur (the slope of the
    # blend is left out of the Jacobian: it only steers the iteration)
    qw = r * (1.0 - ck) / se
    lam = np.clip((qw - _SLIVER_LO) / (_SLIVER_HI - _SLIVER_LO), 0.0, 1.0)
    lam = lam * lam * (3.0 - 2.0 * lam)
    col = g_col + lam * col + (1 - lam) * n_col
    dcol = g_dcol + lam[..., None] * dcol + (1 - lam[..., None]) * n_dcol
    dal = g_dal + lam * dal + (1 - lam) * n_dal
    G[..., 3] = col
    D[..., 3, :3] = dcol
    D[..., 3, 3] = dal
    return G, D


def _limb_design(x, th, x0, L, side):
    """Limb basis at geometry th = (e, s); side (n, 1) = +1 object at x < e."""
    e = th[:, 0:1]
    s = th[:, 1:2]
    d = side * (e - x)
    sb = np.broadcast_to(s, x.shape)
    T, Td, Ts = _powers(d, sb, (0.0, 0.5, 1.0))
    n, M = x.shape
    G = np.empty((n, M, 5))
    D = np.zeros((n, M, 5, 2))
    v = (x - x0) / L
    ve = (e - x0) / L
    G[..., 0] = 1.0 - T[0]
    D[..., 0, 0] = -Td[0] * side
    D[..., 0, 1] = -Ts[0]
    # v (1 - H(d)) = v - v_e H(d) + side d H(d) / L
    G[..., 1] = v - ve * T[0] + side * T[1] / L
    D[..., 1, 0] = -T[0] / L - ve * Td[0] * side + Td[1] / L
    D[..., 1, 1] = -ve * Ts[0] + side * Ts[1] / L
    G[..., 2] = T[0]
    D[..., 2, 0] = Td[0] * side
    D[..., 2, 1] = Ts[0]
    q = 1.0 / math.sqrt(L) if np.isscalar(L) else 1.0 / np.sqrt(L)
    G[..., 3] = T[0.5] * q
    D[..., 3, 0] = Td[0.5] * q * side
    D[..., 3, 1] = Ts[0.5] * q
    G[..., 4] = T[1] / L
    D[..., 4, 0] = Td[1] / L * side
    D[..., 4, 1] = Ts[1] / L
    return G, D


# ---------------------------------------------------------------------------
# Batched robust Levenberg-Marquardt
# ---------------------------------------------------------------------------

def _rho_w(t, loss):
    """Robust loss rho(t) and IRLS weight psi(t)/t of standardised residuals t."""
    a = np.abs(t)
    if loss == "huber":
        rho = np.where(a <= HUBER_K, 0.5 * t * t, HUBER_K * (a - 0.5 * HUBER_K))
        w = np.where(a <= HUBER_K, 1.0, HUBER_K / np.maximum(a, 1e-300))
    elif loss == "tukey":
        q = np.minimum((t / TUKEY_C) ** 2, 1.0)
        rho = TUKEY_C ** 2 / 6.0 * (1.0 - (1.0 - q) ** 3)
        w = np.where(a < TUKEY_C, (1.0 - q) ** 2, 0.0)
    else:
        rho = 0.5 * t * t
        w = np.ones_like(t)
    return rho, w


def _linear_levels(G, y, w):
    """Weighted least-squares levels beta (n, K) for fixed geometry."""
    Gw = G * w[..., None]
    A = np.einsum("nmk,nml->nkl", Gw, G)
    b = np.einsum("nmk,nm->nk", Gw, y)
    K = G.shape[-1]
    reg = 1e-12 * np.trace(A, axis1=1, axis2=2)[:, None, None] * np.eye(K) + 1e-300 * np.eye(K)
    return np.linalg.solve(A + reg, b[..., None])[..., 0]


def _robust_scale(r, mask):
    """1.4826 MAD of the residuals of each row (masked samples ignored)."""
    rr = np.where(mask, r, np.nan)
    med = np.nanmedian(rr, axis=1, keepdims=True)
    return 1.4826 * np.nanmedian(np.abs(rr - med), axis=1)


#: Extra starts of the Lambert fit: the shadowed limb moved out by these
#: fractions of the first radius (see :func:`fit_band`).
_SHADOW_STARTS = (0.5, 1.0)
#: Largest |alpha| of the Lambert model (rad): beyond 83 deg from the line of
#: sight the lamp lights a sliver of the filament and its terminator is the edge.
ALPHA_MAX = 1.45


def _clip_theta(th, geometry):
    th = th.copy()
    if geometry == "lambert":
        th[:, 3] = np.clip(th[:, 3], -ALPHA_MAX, ALPHA_MAX)
    if geometry in ("band", "lambert"):
        th[:, 1] = np.maximum(th[:, 1], HALF_WIDTH_MIN_PX)
        th[:, 2] = np.clip(th[:, 2], SIGMA_MIN_PX, SIGMA_MAX_PX)
    else:
        th[:, 1] = np.clip(th[:, 1], SIGMA_MIN_PX, SIGMA_MAX_PX)
    return th


def _lm(design, x, y, mask, th, free, loss, scale, geometry, extra, max_iter=_MAX_ITER):
    """Robust LM over all rows at once.

    design(x, th, *extra) -> (G, D); th (n, P) geometry, of which ``free``
    (bool (P,)) are fitted; the levels are fitted jointly; ``extra`` are per-row
    (n, ...) arguments of the design, sliced with the rows still iterating.
    """
    n, M = y.shape
    fidx = np.flatnonzero(free)
    Pf = fidx.size
    G, D = design(x, th, *extra)
    beta = _linear_levels(G, y, mask.astype(float))
    K = beta.shape[1]
    lam = np.full(n, _LAMBDA0)
    resid = y - np.einsum("nmk,nk->nm", G, beta)
    sc = scale[:, None]
    rho, w = _rho_w(resid / sc, loss)
    cost = np.sum(np.where(mask, rho, 0.0), axis=1)
    done = np.zeros(n, bool)
    iters = np.zeros(n, int)
    for _ in range(max_iter):
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        Ga, Da, ba, ra = G[act], D[act], beta[act], resid[act]
        wa = np.where(mask[act], w[act], 0.0)
        Jth = np.einsum("nmkp,nk->nmp", Da[..., fidx], ba)
        J = np.concatenate([Jth, Ga], axis=2)            # (a, M, Pf + K)
        Jw = J * wa[..., None]
        A = np.einsum("nmi,nmj->nij", Jw, J)
        g = np.einsum("nmi,nm->ni", Jw, ra)
        dg = np.diagonal(A, axis1=1, axis2=2).copy()
        dg = np.maximum(dg, 1e-12 * np.max(dg, axis=1, keepdims=True) + 1e-300)
        Adamp = A + lam[act, None, None] * dg[:, :, None] * np.eye(Pf + K)
        try:
            step = np.linalg.solve(Adamp, g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.zeros_like(g)
            for i in range(act.size):   # pragma: no cover - singular rows only
                step[i] = np.linalg.lstsq(Adamp[i], g[i], rcond=None)[0]
        dth = step[:, :Pf]
        big = np.max(np.abs(dth), axis=1)
        shrink = np.minimum(1.0, _MAX_STEP_PX / np.maximum(big, 1e-300))
        dth = dth * shrink[:, None]
        th_new = th[act].copy()
        th_new[:, fidx] += dth
        th_new = _clip_theta(th_new, geometry)
        beta_new = ba + step[:, Pf:] * shrink[:, None]
        Gn, Dn = design(x[act], th_new, *(e[act] for e in extra))
        rn = y[act] - np.einsum("nmk,nk->nm", Gn, beta_new)
        rho_n, w_n = _rho_w(rn / sc[act], loss)
        cn = np.sum(np.where(mask[act], rho_n, 0.0), axis=1)
        good = np.isfinite(cn) & (cn <= cost[act])
        iters[act] += 1
        gi = act[good]
        moved = np.max(np.abs(th_new[good] - th[gi]), axis=1) if gi.size else np.zeros(0)
        th[gi] = th_new[good]
        beta[gi] = beta_new[good]
        G[gi], D[gi], resid[gi], w[gi] = Gn[good], Dn[good], rn[good], w_n[good]
        cost[gi] = cn[good]
        lam[gi] = np.maximum(lam[gi] * _LAMBDA_DOWN, 1e-12)
        bi = act[~good]
        lam[bi] *= _LAMBDA_UP
        conv = moved < _STEP_TOL_PX
        done[gi[conv]] = True
        done[bi[lam[bi] > _LAMBDA_MAX]] = True
    converged = done.copy()
    return th, beta, G, D, resid, w, converged, iters


#: Floor of the noise variance at the darkest level, relative to the row's
#: mean residual variance: keeps the weights finite when the fitted Poisson
#: slope takes all of the variance.
_VAR_FLOOR = 0.05


def _covariance(G, D, beta, resid, w, mask, free, y_model):
    """Covariance (n, P, P) of the free geometry and levels with the residual scale."""
    fidx = np.flatnonzero(free)
    Jth = np.einsum("nmkp,nk->nmp", D[..., fidx], beta)
    J = np.concatenate([Jth, G], axis=2)
    wm = np.where(mask, w, 0.0)
    Jw = J * wm[..., None]
    A = np.einsum("nmi,nmj->nij", Jw, J)
    P = J.shape[2]
    # a parameter the data do not see (the lamp angle of a uniform silhouette)
    # gets a vanishing ridge, which leaves the others' covariance unchanged
    A = A + 1e-12 * np.trace(A, axis1=1, axis2=2)[:, None, None] * np.eye(P)
    dof = np.sum(wm, axis=1) - P
    # Poisson + read noise: the residual variance grows with the level, so it
    # is modelled per row as v0 + v1 (level - lowest level), fitted to the
    # squared residuals, and the samples weighted by its inverse
    level = y_model - np.min(np.where(mask, y_model, np.inf), axis=1, keepdims=True)
    level = np.where(mask, level, 0.0)
    r2 = resid ** 2
    S0, S1, S2 = (np.sum(wm * level ** k, axis=1) for k in range(3))
    R0, R1 = np.sum(wm * r2, axis=1), np.sum(wm * r2 * level, axis=1)
    det = S0 * S2 - S1 * S1
    with np.errstate(all="ignore"):
        v1 = np.where(det > 0, (S0 * R1 - S1 * R0) / det, 0.0)
        v1 = np.where(np.isfinite(v1), np.maximum(v1, 0.0), 0.0)
        v0 = (R0 - v1 * S1) / np.maximum(S0, 1e-300)
        mean_v = R0 / np.maximum(S0, 1e-300)
        v0 = np.maximum(v0, _VAR_FLOOR * mean_v)
        var = np.maximum(v0[:, None] + v1[:, None] * level, 1e-300)
    wv = wm / var
    Jw = J * wv[..., None]
    A = np.einsum("nmi,nmj->nij", Jw, J)
    A = A + 1e-12 * np.trace(A, axis1=1, axis2=2)[:, None, None] * np.eye(P)
    s2 = np.sum(wv * r2, axis=1) / np.maximum(dof, 1.0)
    rms = np.sqrt(np.sum(wm * r2, axis=1) / np.maximum(dof, 1.0))
    with np.errstate(all="ignore"):
        try:
            cov = np.linalg.inv(A)
        except np.linalg.LinAlgError:
            cov = np.full_like(A, np.nan)
            for i in range(A.shape[0]):
                try:
                    cov[i] = np.linalg.inv(A[i])
                except np.linalg.LinAlgError:
                    pass
    return cov * s2[:, None, None], rms, dof


def _prepare(x, y):
    y = np.asarray(y, dtype=float)
    if y.ndim != 2:
        raise ProfileError(f"y must be (N, M), got shape {y.shape}")
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        if x.shape[0] != y.shape[1]:
            raise ProfileError(f"x has {x.shape[0]} samples but y rows have {y.shape[1]}")
        x = np.broadcast_to(x, y.shape)
    elif x.shape != y.shape:
        raise ProfileError(f"x {x.shape} must be (M,) or the shape of y {y.shape}")
    mask = np.isfinite(y) & np.isfinite(x)
    y = np.where(mask, y, 0.0)
    x = np.where(mask, x, 0.0) if not mask.all() else np.ascontiguousarray(x)
    return x, y, mask


def _per_row(v, n, name):
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ProfileError(f"{name} must be a scalar or ({n},), got shape {a.shape}")
    return a


def _phases(design, x, y, mask, th, free, geometry, robust, extra):
    """Huber then Tukey fits from the first guess; returns the final state."""
    n = y.shape[0]
    G, _ = design(x, th, *extra)
    beta = _linear_levels(G, y, mask.astype(float))
    r0 = y - np.einsum("nmk,nk->nm", G, beta)
    ym = np.where(mask, y, np.nan)
    span = np.nanmax(ym, axis=1) - np.nanmin(ym, axis=1)
    floor = _SCALE_FLOOR * np.maximum(span, 1e-300)
    scale = np.maximum(_robust_scale(r0, mask), floor)
    losses = ("huber", "tukey") if robust else ("l2",)
    total = np.zeros(n, int)
    for loss in losses:
        th, beta, G, D, resid, w, conv, it = _lm(design, x, y, mask, th, free, loss, scale,
                                                  geometry, extra)
        total += it
        scale = np.maximum(_robust_scale(resid, mask & (w > 0)), floor)
    return th, beta, G, D, resid, w, conv, total


# ---------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BandFit:
    """Fitted band profiles, every attribute an (N,) array (px unless stated).

    Attributes
    ----------
    left, right : (N,) float, px
        The limbs ``centre -+ half_width``.
    left_err, right_err : (N,) float, px
        Their standard deviations (covariance of the fit times the residual
        variance; the correlation through the centre is included).
    centre, half_width, centre_err, half_width_err : (N,) float, px
    sigma, sigma_err : (N,) float, px
        Standard deviation of the Gaussian PSF (fixed ones have error 0).
    background, background_slope : (N,) float
        Backdrop level at the centre guess and its slope per px, in y units.
    interior, interior_slope, interior_round : (N,) float
        A, B, C of the filament's ``A + B u + C sqrt(1 - u^2)``, in y units
        (with ``shading="lambert"``: over the lit part, ``B = C' sin(alpha)``,
        ``C = C' cos(alpha)``).
    lamp_angle : (N,) float, rad
        alpha of the Lambert model (NaN with ``shading="linear"``): the lamp's
        angle from the line of sight, positive towards +x.
    residual_rms : (N,) float
        Weighted residual standard deviation, y units.
    iterations : (N,) int
    ok : (N,) bool
        Converged, edges inside the samples with backdrop beyond each one, the
        PSF width not at a bound and both edge errors below ``OK_MAX_ERR_PX``.
    """

    left: np.ndarray
    right: np.ndarray
    left_err: np.ndarray
    right_err: np.ndarray
    centre: np.ndarray
    half_width: np.ndarray
    centre_err: np.ndarray
    half_width_err: np.ndarray
    sigma: np.ndarray
    sigma_err: np.ndarray
    background: np.ndarray
    background_slope: np.ndarray
    interior: np.ndarray
    interior_slope: np.ndarray
    interior_round: np.ndarray
    lamp_angle: np.ndarray
    residual_rms: np.ndarray
    iterations: np.ndarray
    ok: np.ndarray

    def __len__(self):
        return self.left.shape[0]


@dataclass(frozen=True)
class LimbFit:
    """Fitted single limbs, every attribute an (N,) array (px unless stated).

    Attributes
    ----------
    edge, edge_err : (N,) float, px
        The limb (where the object's silhouette ends) and its standard deviation.
    side : (N,) int
        +1 when the object lies at ``x < edge``, -1 when at ``x > edge``.
    sigma, sigma_err : (N,) float, px
    background, background_slope : (N,) float
        Backdrop at the first guess of the edge and its slope per px, y units.
    limb, limb_sqrt, limb_linear : (N,) float
        ``a0, a1, a2`` of the object's ``a0 + a1 sqrt(d / L) + a2 d / L`` (``d``
        the distance inside the limb, ``L`` the window), y units.
    residual_rms : (N,) float
    iterations : (N,) int
    ok : (N,) bool
    """

    edge: np.ndarray
    edge_err: np.ndarray
    side: np.ndarray
    sigma: np.ndarray
    sigma_err: np.ndarray
    background: np.ndarray
    background_slope: np.ndarray
    limb: np.ndarray
    limb_sqrt: np.ndarray
    limb_linear: np.ndarray
    residual_rms: np.ndarray
    iterations: np.ndarray
    ok: np.ndarray

    def __len__(self):
        return self.edge.shape[0]


def fit_band(x, y, *, centre, half_width, sigma=None, margin=None, robust=False,
             shading="lambert"):
    """Fit the limbs of a round filament's band in many 1-D profiles at once.

    Parameters
    ----------
    x : (M,) or (N, M) ndarray of float, px
        Sample positions (pixel centres at integers), shared by the rows or per row.
    y : (N, M) ndarray of float
        Intensities, any scale and either polarity; NaN samples are ignored.
    centre, half_width : (N,) ndarray of float or scalars, px
        First guesses, e.g. from a half-level threshold (which is typically
        10-30 % narrow on front-lit filaments; the fit does not mind).
    sigma : None, float or (N,) ndarray, px
        PSF standard deviation: None fits it per row, a value fixes it.
    margin : None or float, px
        If given, only the samples within ``margin`` of the first-guess band
        (``|x - centre| <= half_width + margin``) are used, so that a
        neighbour further away does not enter the fit.
    robust : bool
        Huber then Tukey weights, or plain least squares (False, default: on
        the test profiles, highlights included, the robust weights did not
        lower the edge errors and made their error bars 30 % optimistic; use
        them against dust or a neighbour's tail).
    shading : {"lambert", "linear"}
        The filament's model: ``"linear"`` is ``A + B u + C sqrt(1 - u^2)``;
        ``"lambert"`` (default) starts from it and refines with
        ``A + C max(0, cos(alpha) sqrt(1 - u^2) + sin(alpha) u)``, which also
        holds when the lamp leaves part of the band in shadow (the terminator at
        ``u = -+cos(alpha)``); a uniform silhouette is ``C = 0`` in both.

    Returns
    -------
    fit : BandFit

    Notes
    -----
    The model (module docstring) is the backdrop ``b0 + b1 v`` outside and the
    filament's shading inside, blurred by the Gaussian PSF and averaged over
    each pixel. The step and linear pieces are exact blurred powers; the
    semicircle is the exact blurred series ``sqrt(2 delta)(1 - delta/4 -
    delta^2/32)`` at each limb plus a C^3 remainder integrated by Gauss-Hermite
    quadrature; the shadow beyond the terminator has its limb pieces and its
    kink (a ramp at the terminator) exact, or, narrower than a quarter of the
    blur, is a blurred sliver of its exact area. With ``shading="lambert"``
    the linear model's fit is refined from five starts and the best kept, so
    it costs about six linear fits.

    Measured on the profiles of ``tests/test_profile.py`` (an independent
    renderer at 50 samples per pixel, 8 bits, Poisson and read noise, front and
    back lit, both polarities, r = 3-40 px, sigma = 0.5-3 px, threshold first
    guesses): median edge error 0.05 px and median |r error| 0.3 % for
    r >= 5 px, against -9 % for the half-level threshold on the front-lit ones.
    """
    x, y, mask = _prepare(x, y)
    n, M = y.shape
    c0 = _per_row(centre, n, "centre")
    r0 = _per_row(half_width, n, "half_width")
    if np.any(~np.isfinite(c0)) or np.any(~np.isfinite(r0)):
        raise ProfileError("centre and half_width guesses must be finite")
    fixed = sigma is not None
    s0 = _per_row(SIGMA_GUESS_PX if sigma is None else sigma, n, "sigma")
    if np.any(s0 <= 0):
        raise ProfileError(f"sigma must be > 0 px, got min {s0.min()}")
    if margin is not None:
        mask = mask & (np.abs(x - c0[:, None]) <= np.abs(r0)[:, None] + float(margin))
    # the backdrop's coordinate: v = (x - x0) / L, fixed per row
    x0 = c0[:, None]
    L = np.maximum(np.abs(r0), 1.0)[:, None] + 4.0
    th = np.stack([c0, np.maximum(np.abs(r0), HALF_WIDTH_MIN_PX), np.clip(s0, SIGMA_MIN_PX, SIGMA_MAX_PX)],
                  axis=1)
    free = np.array([True, True, not fixed])

    if shading not in ("lambert", "linear"):
        raise ProfileError(f"shading must be 'lambert' or 'linear', got {shading!r}")
    th, beta, G, D, resid, w, conv, iters = _phases(_band_design, x, y, mask, th, free, "band",
                                                    robust, (x0, L))
    alpha = np.full(n, np.nan)
    if shading == "lambert":
        # the lamp angle from the linear fit: B u + C S = C' (cos a S + sin a u)
        alpha0 = np.clip(np.arctan2(beta[:, 3], np.maximum(beta[:, 4], 1e-12 * np.abs(beta[:, 3]) + 1e-300)),
                         -ALPHA_MAX, ALPHA_MAX)
        th = np.concatenate([th, alpha0[:, None]], axis=1)
        free = np.append(free, True)
        # several starts, the best fit kept: the linear fit's geometry; the
        # same with the shadowed limb moved out by a half and by a whole
        # radius (a dim shadowed limb lets a threshold and the linear fit put
        # it at the terminator, a local minimum); the lamp mirrored (on a
        # dark filament the lit side can look like the shadowed one); and
        # both limbs out (a grazing lamp lights a crescent a threshold takes
        # for the whole band)
        m = np.where(alpha0 >= 0, 1.0, -1.0)
        starts = [th]
        for grow in _SHADOW_STARTS:
            t_ = th.copy()
            t_[:, 1] = th[:, 1] * (1 + grow / 2)
            t_[:, 0] = th[:, 0] - m * grow / 2 * th[:, 1]
            starts.append(t_)
        t_ = th.copy()
        t_[:, 3] = -alpha0
        starts.append(t_)
        t_ = th.copy()                         # both limbs out (a lit crescent)
        t_[:, 1] = th[:, 1] * (1 + _SHADOW_STARTS[-1] / 2)
        starts.append(t_)
        best, best_cost = None, None
        iters = iters.copy()
        for start in starts:
            run = _phases(_lambert_design, x, y, mask, start, free, "lambert", robust, (x0, L))
            iters += run[7]
            if best is None:
                sc = np.maximum(_robust_scale(run[4], mask), 1e-300)[:, None]
            cost = np.sum(np.where(mask, _rho_w(run[4] / sc, "tukey" if robust else "l2")[0], 0.0),
                          axis=1)
            if best is None:
                best, best_cost = list(run), cost
                continue
            pick = cost < best_cost
            for k, (a_, b_) in enumerate(zip(best, run)):
                sel = pick.reshape((-1,) + (1,) * (np.ndim(a_) - 1))
                best[k] = np.where(sel, b_, a_)
            best_cost = np.where(pick, cost, best_cost)
        th, beta, G, D, resid, w, conv2, _ = best
        conv = conv2.astype(bool)
        alpha = th[:, 3]
        # report the lit term as the linear model's B, C over the lit part
        beta = np.column_stack([beta[:, :3], beta[:, 3] * np.sin(alpha), beta[:, 3] * np.cos(alpha)])
    lv = beta if shading == "linear" else _unpack(beta, alpha)
    cov, rms, dof = _covariance(G, D, lv, resid, w, mask, free, y - resid)
    with np.errstate(invalid="ignore"):
        vc, vr, ccr = cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1]
        left_err = np.sqrt(vc + vr - 2 * ccr)
        right_err = np.sqrt(vc + vr + 2 * ccr)
        sig_err = np.sqrt(cov[:, 2, 2]) if not fixed else np.zeros(n)
    c, r, s = th[:, 0], th[:, 1], th[:, 2]
    left, right = c - r, c + r
    xm = np.where(mask, x, np.nan)
    n_out_l = np.sum(mask & (x < left[:, None] - 0.5), axis=1)
    n_out_r = np.sum(mask & (x > right[:, None] + 0.5), axis=1)
    n_in = np.sum(mask & (np.abs(x - c[:, None]) < r[:, None]), axis=1)
    ok = (conv & np.isfinite(left_err) & np.isfinite(right_err)
          & (left_err < OK_MAX_ERR_PX) & (right_err < OK_MAX_ERR_PX)
          & (n_out_l >= OK_MIN_SAMPLES) & (n_out_r >= OK_MIN_SAMPLES) & (n_in >= OK_MIN_SAMPLES)
          & (left >= np.nanmin(xm, axis=1)) & (right <= np.nanmax(xm, axis=1))
          & (r > HALF_WIDTH_MIN_PX))
    if not fixed:
        ok &= (s > SIGMA_MIN_PX * 1.0001) & (s < SIGMA_MAX_PX * 0.9999)
    return BandFit(left=left, right=right, left_err=left_err, right_err=right_err,
                   centre=c, half_width=r, centre_err=np.sqrt(vc), half_width_err=np.sqrt(vr),
                   sigma=s, sigma_err=sig_err,
                   background=beta[:, 0], background_slope=beta[:, 1] / L[:, 0],
                   interior=beta[:, 2], interior_slope=beta[:, 3], interior_round=beta[:, 4],
                   lamp_angle=alpha, residual_rms=rms, iterations=iters, ok=ok)


def _unpack(beta5, alpha):
    """The Lambert model's levels (b0, b1, A, C) back from the reported five."""
    C = np.hypot(beta5[:, 3], beta5[:, 4]) * np.sign(np.where(np.cos(alpha) != 0, beta5[:, 4] / np.cos(alpha), 1))
    return np.column_stack([beta5[:, :3], C])


#: Default half window of :func:`fit_limb` (px): samples farther than this from
#: the first-guess edge are ignored. Wide enough for a blurred limb (3 sigma of
#: a 3 px PSF) and a few px of the object's shading, narrow enough to stay on
#: one side of a filament of radius 10 px or more.
LIMB_WINDOW_PX = 10.0


def fit_limb(x, y, *, edge, side, sigma=None, window=LIMB_WINDOW_PX, inside=None,
             robust=False):
    """Fit one limb of a round object in many 1-D profiles at once.

    Parameters
    ----------
    x : (M,) or (N, M) ndarray of float, px
        Sample positions (pixel centres at integers).
    y : (N, M) ndarray of float
        Intensities, any scale and polarity; NaN samples are ignored.
    edge : (N,) ndarray of float or scalar, px
        First guess of the limb.
    side : int or (N,) ndarray of int
        +1 when the object lies at ``x < edge`` (a right-hand limb), -1 when it
        lies at ``x > edge``.
    sigma : None, float or (N,) ndarray, px
        PSF standard deviation; None fits it per row.
    window : float, px
        Samples within ``window`` of the first guess outside the object are used.
    inside : None or float, px
        ... and within ``inside`` of it inside the object (default ``window``);
        keep it below the object's radius so that the far limb stays out.
    robust : bool
        Huber then Tukey weights, or plain least squares (default).

    Returns
    -------
    fit : LimbFit

    Notes
    -----
    With ``d`` the distance inside the limb, the model is the backdrop
    ``b0 + b1 v`` for ``d < 0`` and ``a0 + a1 sqrt(d / L) + a2 d / L`` for
    ``d > 0`` (``L = window``), blurred by the Gaussian PSF and averaged over
    each pixel (exact blurred powers). A uniform silhouette has ``a1 = a2 = 0``;
    a Lambert-shaded round object has ``a1 != 0``.
    """
    x, y, mask = _prepare(x, y)
    n, M = y.shape
    e0 = _per_row(edge, n, "edge")
    sd = np.asarray(side)
    sd = np.full(n, int(sd)) if sd.ndim == 0 else sd.astype(int)
    if sd.shape != (n,) or not np.all(np.isin(sd, (-1, 1))):
        raise ProfileError(f"side must be +1 or -1 (scalar or ({n},)), got {np.unique(sd)}")
    if not np.all(np.isfinite(e0)):
        raise ProfileError("edge guesses must be finite")
    window = _per_row(window, n, "window")
    inside = window if inside is None else _per_row(inside, n, "inside")
    if np.any(~(window > 0)) or np.any(~(inside > 0)):
        raise ProfileError(f"window and inside must be > 0 px, got min {window.min()}, {inside.min()}")
    fixed = sigma is not None
    s0 = _per_row(SIGMA_GUESS_PX if sigma is None else sigma, n, "sigma")
    if np.any(s0 <= 0):
        raise ProfileError(f"sigma must be > 0 px, got min {s0.min()}")
    dist_in = sd[:, None] * (e0[:, None] - x)
    mask = mask & (dist_in <= inside[:, None]) & (dist_in >= -window[:, None])
    x0 = e0[:, None]
    L = np.maximum(inside, window)[:, None]
    th = np.stack([e0, np.clip(s0, SIGMA_MIN_PX, SIGMA_MAX_PX)], axis=1)
    free = np.array([True, not fixed])
    th, beta, G, D, resid, w, conv, iters = _phases(_limb_design, x, y, mask, th, free, "limb",
                                                    robust, (x0, L, sd[:, None].astype(float)))
    cov, rms, dof = _covariance(G, D, beta, resid, w, mask, free, y - resid)
    with np.errstate(invalid="ignore"):
        e_err = np.sqrt(cov[:, 0, 0])
        s_err = np.sqrt(cov[:, 1, 1]) if not fixed else np.zeros(n)
    e, s = th[:, 0], th[:, 1]
    d_fit = sd[:, None] * (e[:, None] - x)
    n_out = np.sum(mask & (d_fit < -0.5), axis=1)
    n_in = np.sum(mask & (d_fit > 0.5), axis=1)
    ok = (conv & np.isfinite(e_err) & (e_err < OK_MAX_ERR_PX)
          & (n_out >= OK_MIN_SAMPLES) & (n_in >= OK_MIN_SAMPLES)
          & (np.abs(e - e0) <= L[:, 0]))
    if not fixed:
        ok &= (s > SIGMA_MIN_PX * 1.0001) & (s < SIGMA_MAX_PX * 0.9999)
    return LimbFit(edge=e, edge_err=e_err, side=sd, sigma=s, sigma_err=s_err,
                   background=beta[:, 0], background_slope=beta[:, 1] / L[:, 0],
                   limb=beta[:, 2], limb_sqrt=beta[:, 3], limb_linear=beta[:, 4],
                   residual_rms=rms, iterations=iters, ok=ok)


def half_level_edges(x, y, *, background=None, level=0.5):
    """Half-level crossings either side of a band's extreme (the threshold edges).

    Parameters
    ----------
    x : (M,) or (N, M) ndarray of float, px
        Sample positions, increasing along each row.
    y : (N, M) ndarray of float
        Intensities, either polarity; NaN samples are ignored.
    background : None or (N,) ndarray
        Backdrop level; None takes the mean of the first and last finite
        samples of each row.
    level : float
        Fraction of the way from the backdrop to the object's extreme level.

    Returns
    -------
    left, right : (N,) ndarray of float, px
        Linearly interpolated crossings of the run that holds the row's
        largest deviation from the backdrop (its sign is the sign of the summed
        deviations, so the polarity is found per row); NaN where the run
        reaches the end of the samples. This is what a threshold measures:
        exact for a blurred uniform silhouette only, and a first guess for
        :func:`fit_band`.
    """
    x, y, mask = _prepare(x, y)
    n, M = y.shape
    rows = np.arange(n)
    cols = np.arange(M)[None, :]
    first = np.argmax(mask, axis=1)
    last = M - 1 - np.argmax(mask[:, ::-1], axis=1)
    if background is None:
        bg = 0.5 * (y[rows, first] + y[rows, last])
    else:
        bg = _per_row(background, n, "background")
    dev = np.where(mask, y - bg[:, None], 0.0)
    sgn = np.sign(np.sum(dev, axis=1))
    sgn[sgn == 0] = 1.0
    a = dev * sgn[:, None]
    ipk = np.argmax(np.where(mask, a, -np.inf), axis=1)
    t = level * a[rows, ipk]
    below = (a <= t[:, None]) | ~mask
    bl = below & (cols < ipk[:, None])
    br = below & (cols > ipk[:, None])
    il = np.where(bl.any(axis=1), M - 1 - np.argmax(bl[:, ::-1], axis=1), 0)
    ir = np.where(br.any(axis=1), np.argmax(br, axis=1), M - 1)
    has_l = bl.any(axis=1) & mask[rows, il]
    has_r = br.any(axis=1) & mask[rows, ir]
    with np.errstate(invalid="ignore", divide="ignore"):
        il1 = np.minimum(il + 1, M - 1)
        fl = (t - a[rows, il]) / (a[rows, il1] - a[rows, il])
        left = np.where(has_l, x[rows, il] + fl * (x[rows, il1] - x[rows, il]), np.nan)
        ir0 = np.maximum(ir - 1, 0)
        fr = (t - a[rows, ir0]) / (a[rows, ir] - a[rows, ir0])
        right = np.where(has_r, x[rows, ir0] + fr * (x[rows, ir] - x[rows, ir0]), np.nan)
    return left, right


def profile_columns(image, rows, x0, x1):
    """Profiles of an image along rows, between two columns.

    Parameters
    ----------
    image : (H, W) ndarray
        Grey levels (any dtype; returned as float).
    rows : (N,) ndarray of int
        Row indices.
    x0, x1 : int or (N,) ndarray of int
        First and one-past-last column of each row's profile; ``x1 - x0`` must
        be the same for every row (M samples). Columns outside the image give NaN,
        which the fits ignore.

    Returns
    -------
    x : (N, M) ndarray of float, px
        The column of every sample (pixel centres at integers).
    y : (N, M) ndarray of float
        The image's values there.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ProfileError(f"image must be (H, W), got shape {img.shape}")
    rows = np.asarray(rows, dtype=np.intp).ravel()
    n = rows.size
    a = np.broadcast_to(np.asarray(x0, dtype=np.intp), (n,))
    b = np.broadcast_to(np.asarray(x1, dtype=np.intp), (n,))
    widths = np.unique(b - a)
    if widths.size != 1 or widths[0] <= 0:
        raise ProfileError(f"x1 - x0 must be one positive width for every row, got {widths}")
    M = int(widths[0])
    H, W = img.shape
    if np.any((rows < 0) | (rows >= H)):
        raise ProfileError(f"rows must lie in [0, {H}), got {rows.min()}..{rows.max()}")
    cols = a[:, None] + np.arange(M)[None, :]
    inside = (cols >= 0) & (cols < W)
    y = np.where(inside, img[rows[:, None], np.clip(cols, 0, W - 1)].astype(float), np.nan)
    return cols.astype(float), y


def profile_normal(image, points, normals, *, half_length, step=1.0):
    """Profiles sampled along lines through given points, by bilinear interpolation.

    Parameters
    ----------
    image : (H, W) ndarray
        Grey levels.
    points : (N, 2) ndarray of float, px
        ``(x, y)`` image positions (column, row; pixel centres at integers) the
        lines pass through, e.g. points on a tilted band's axis.
    normals : (N, 2) or (2,) ndarray of float
        Direction of each line (normalised here), e.g. the band's normal.
    half_length : float, px
        Each line runs from ``-half_length`` to ``+half_length`` about its point.
    step : float, px
        Sample spacing along the line (1 px keeps the noise independent).

    Returns
    -------
    t : (M,) ndarray of float, px
        Signed position along the line, 0 at the point; fit with ``x = t`` and
        add the point back: the edge in the image is ``point + t_edge * normal``.
    y : (N, M) ndarray of float
        Interpolated values (NaN outside the image).

    Notes
    -----
    Bilinear interpolation is a small extra blur (a triangle of 1 px across
    the line at most) that the fitted PSF width absorbs; it does not move a
    symmetric edge.
    """
    from scipy import ndimage

    img = np.asarray(image, dtype=float)
    if img.ndim != 2:
        raise ProfileError(f"image must be (H, W), got shape {img.shape}")
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    nv = np.broadcast_to(np.asarray(normals, dtype=float), p.shape).copy()
    norm = np.hypot(nv[:, 0], nv[:, 1])
    if np.any(norm == 0):
        raise ProfileError("normals must be non-zero")
    nv /= norm[:, None]
    if half_length <= 0 or step <= 0:
        raise ProfileError(f"half_length and step must be > 0, got {half_length}, {step}")
    k = int(math.floor(half_length / step))
    t = step * np.arange(-k, k + 1, dtype=float)
    X = p[:, 0:1] + t[None, :] * nv[:, 0:1]
    Y = p[:, 1:2] + t[None, :] * nv[:, 1:2]
    H, W = img.shape
    y = ndimage.map_coordinates(img, [Y.ravel(), X.ravel()], order=1, mode="constant",
                                cval=np.nan).reshape(X.shape)
    out = (X < -0.5) | (X > W - 0.5) | (Y < -0.5) | (Y > H - 0.5)
    y[out] = np.nan
    return t, y
