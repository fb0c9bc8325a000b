"""Ring bundles: n = 2 to 6 identical filaments with their axes on a circle of
diameter W at both clamps, twisted together.

Before contact the filaments are straight segments on a hyperboloid of one sheet
(each joins the clamp points at azimuths phi_i and phi_i + theta), each with the
pair's stretch of eq. (lambda1). After contact they form n helices of one radius r
about the axis, each touching its two neighbours, with straight segments to the
clamps, and the pair's per-filament twist, stretch, bend and contact energies,
summed.

Contact condition of the helices: the plane-section approximation. In a plane
normal to the axis the n filament centres sit on a circle of radius r, neighbours
2 r sin(pi/n) apart, so touching means r = R / sin(pi/n) (R the filament radius;
r = R for the pair). This ignores the tilt of the filaments through the section
(their sections are ellipses): the exact closest approach of two neighbouring
helices (:func:`helix_gap`) is smaller than the in-plane distance as soon as
the helix angle is finite, so exact contact needs a larger r. docs/ring_bundles.md
gives the difference on the paper's set-up. With r in place of R, the helix
geometry (Dq, Dw, theta_c, lambda after contact) is the pair's with R0 replaced by
R0 / sin(pi/n): the bundle is solved as that *equivalent pair*, its energy
components reweighted (:meth:`FilamentBundle.scale`) to the true filaments: twist
with the true R0, volume V, and the bend and contact energies of a filament of
radius R on the helix of radius r (kappa R = sin(pi/n) kappa r).

The straight filaments' own contact (the closest approach of two neighbouring
straight segments, :func:`straight_gap`) is computed exactly; for n >= 3 it comes
before the helices' plane-section onset theta_c, which the model uses as the end
of the straight state (docs/ring_bundles.md: by how much).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

# SciPy's solvers are imported in the functions that use them: importing them
# takes about a second, which every process that measures frames would pay for a
# contact angle alone.

from .params import (_PAIR_FIELDS, FilamentPair, ModelError, _check_attrs, _check_numbers,
                     _positive_fields)

__all__ = ["FilamentBundle", "straight_gap", "straight_contact_angle", "helix_gap"]

N_MAX = 6


@dataclass(frozen=True)
class FilamentBundle:
    """n identical neo-Hookean filaments on a circle of diameter W at clamps L apart.

    Parameters
    ----------
    n : int, 2 to 6, the number of filaments (2: the pair, :class:`FilamentPair`)
    R0 : float, relaxed filament radius, m
    L0 : float, relaxed filament length, m
    L : float, clamp-to-clamp distance, m; ``L >= L0``
    W : float, m, diameter of the circle of the filaments' axes at the clamps (for
        n = 2 the centre-to-centre separation); neighbours are W sin(pi/n) apart,
        which must be at least the stretched diameter 2 R0/sqrt(L/L0)
    mu : float, shear modulus, Pa

    Raises
    ------
    ModelError
        n not an integer from 2 to 6, a non-positive or non-finite value, L < L0, or
        neighbours that overlap at the clamps; the message names the field.
    TypeError
        R0, L0, L, W or mu not a real number (a string, None, a bool).

    Examples
    --------
    >>> b = FilamentBundle(n=3, R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)
    >>> round(b.sigma, 4)
    0.866
    """

    n: int
    R0: float
    L0: float
    L: float
    W: float
    mu: float

    def __post_init__(self):
        n = self.n
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not \
                2 <= n <= N_MAX:
            raise ModelError(f"n = {n!r}: expected an integer number of filaments from 2 "
                             f"to {N_MAX}")
        object.__setattr__(self, "n", int(n))
        _positive_fields(self)
        try:
            self.equivalent_pair
        except ModelError as e:
            if self.L < self.L0:
                raise
            d = 2 * self.R0 / math.sqrt(self.L / self.L0)
            raise ModelError(
                f"W = {self.W!r} m puts neighbouring filaments W sin(pi/{self.n}) = "
                f"{self.W * self.sigma!r} m apart at the clamps, below the stretched "
                f"diameter 2 R0/sqrt(L/L0) = {d!r} m: they would overlap before any "
                "twist") from e

    @property
    def sigma(self):
        """sin(pi/n): the neighbours' chord over the circle's diameter (1 for n = 2)."""
        return 1.0 if self.n == 2 else math.sin(math.pi / self.n)

    @property
    def lambda0(self):
        """Pre-stretch L / L0."""
        return self.L / self.L0

    @property
    def equivalent_pair(self):
        """The pair with radius R0/sin(pi/n) whose geometry is the bundle's (for n = 2
        the bundle's own pair)."""
        return FilamentPair(R0=self.R0 / self.sigma, L0=self.L0, L=self.L, W=self.W,
                            mu=self.mu)

    @property
    def pair(self):
        """n = 2: the bundle as a :class:`FilamentPair` (the same numbers)."""
        if self.n != 2:
            raise ModelError(f"n = {self.n}: only a bundle of 2 filaments is a pair")
        return FilamentPair(R0=self.R0, L0=self.L0, L=self.L, W=self.W, mu=self.mu)

    def scale(self):
        """(a_twist, a_stretch, a_bend_contact): the bundle's energy components over
        its equivalent pair's.

        The equivalent pair counts two filaments of volume V' = V/sigma^2; its twist
        uses q0' = q0/sigma and its curvature is that of the helix of radius r:
        kappa R = sigma kappa r. Per filament (half the pair's expressions) and n
        filaments: twist (n/2) sigma^4, stretch (n/2) sigma^2, bend and contact
        (n/2) sigma^4 (each ~ V (kappa R)^2).
        """
        h, s2 = 0.5 * self.n, self.sigma ** 2
        return (h * s2 * s2, h * s2, h * s2 * s2)


def _check_bundle(bundle):
    _check_attrs("bundle", bundle, ("n", *_PAIR_FIELDS), "a model.FilamentBundle")


def _ends(b, theta):
    """Clamp points of filament 0 and its neighbour, (..., 3) arrays, m."""
    th = np.asarray(theta, dtype=float)
    a = 2.0 * math.pi / b.n
    r = 0.5 * b.W
    z = np.zeros_like(th)

    def pt(phi, zz):
        return np.stack([r * np.cos(phi), r * np.sin(phi), zz + z], axis=-1)

    return (pt(0.0 + z, 0.0), pt(th, b.L), pt(a + z, 0.0), pt(a + th, b.L))


def straight_gap(bundle, theta):
    """Closest approach of two neighbouring straight filaments' axes, m.

    Parameters
    ----------
    bundle : FilamentBundle
    theta : ndarray, rad, twist angles (0 <= theta < pi)

    Returns
    -------
    d : ndarray, m: the shortest distance between the two segments joining their
        clamp points (the common perpendicular's length where its feet lie on both
        segments, else an end point's distance). For n = 2 it is W cos(theta/2), the
        mid-height chord.
    """
    _check_bundle(bundle)
    _check_numbers("theta", theta, "an array of angles in rad")
    A1, B1, A2, B2 = _ends(bundle, theta)
    u, v, w = B1 - A1, B2 - A2, A1 - A2
    a = np.sum(u * u, -1)
    bb = np.sum(u * v, -1)
    c = np.sum(v * v, -1)
    d = np.sum(u * w, -1)
    e = np.sum(v * w, -1)
    den = a * c - bb * bb
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(den > 1e-30 * a * c, (bb * e - c * d) / den, 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.clip((bb * s + e) / c, 0.0, 1.0)
    s = np.clip((bb * t - d) / a, 0.0, 1.0)
    gap = w + s[..., None] * u - t[..., None] * v
    return np.sqrt(np.sum(gap * gap, -1))


def straight_contact_angle(bundle, *, radius="consistent"):
    """Twist angle at which neighbouring straight filaments first touch, rad.

    The root of straight_gap(theta) = 2R, R = R0/sqrt(lambda1(theta)) (eq. lambda1;
    ``"frozen"``: R0/sqrt(lambda0)). 0 when they touch untwisted. For n = 2 this is
    the pair's theta_c; for n >= 3 it comes before the helices' onset of the
    plane-section condition (:func:`model.solve`'s theta_c for the bundle).
    """
    from scipy.optimize import brentq
    from .kinematics import stretch_before_contact
    _check_bundle(bundle)
    p = bundle.equivalent_pair

    def f(t):
        lam = stretch_before_contact(p, np.array([t]))[0][0] if radius == "consistent" \
            else bundle.lambda0
        return float(straight_gap(bundle, np.array([t]))[0]) - 2 * bundle.R0 / math.sqrt(lam)

    if f(0.0) <= 0:
        return 0.0
    hi = math.pi * (1 - 1e-12)
    return brentq(f, 0.0, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)


def helix_gap(r, k, n):
    """Closest approach of two neighbouring helices' axes in a ring, m.

    Parameters
    ----------
    r : float, m, helix radius
    k : float, rad/m, twist per axial length (tan(beta) = r k, beta the helix angle)
    n : int, filaments in the ring

    Returns
    -------
    d : float, m: min over delta of sqrt(2 r^2 (1 - cos(k delta + 2 pi/n)) + delta^2),
        the distance from a point of one helix to the points of the next (by the
        screw symmetry, a function of their axial offset delta alone). The
        plane-section value, delta = 0, is 2 r sin(pi/n).
    """
    from scipy.optimize import minimize_scalar
    for name, value in (("r", r), ("k", k), ("n", n)):
        _check_numbers(name, value, "a number")
    a = 2.0 * math.pi / n

    def d2(dz):
        return 2 * r * r * (1 - math.cos(k * dz + a)) + dz * dz

    # the minimum lies between delta = 0 and the offset that brings the phases together
    span = a / k if k > 0 else 0.0
    if span == 0.0:
        return 2 * r * math.sin(a / 2)
    res = minimize_scalar(d2, bounds=(-span, span), method="bounded",
                          options={"xatol": 1e-15 * max(span, r)})
    return math.sqrt(min(res.fun, d2(0.0)))
