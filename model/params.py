"""Parameters of a clamped filament pair, in SI units, validated once.

Notation (the paper's): R0 relaxed radius, L0 relaxed length, L clamp distance,
W clamp separation (centre to centre), mu neo-Hookean shear modulus,
lambda0 = L / L0 the pre-stretch, V = pi R0^2 L0 the volume of ONE filament,
D0 = 2 R0. ``mu V`` is the natural unit of energy and torque.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from geomtrack.errors import GeomtrackError
from geomtrack.errors import wrong_type as _wrong_type  # one wording for the package

__all__ = ["ModelError", "ModelWarning", "FilamentPair"]

_EPS = 2.0 ** -52


class ModelError(GeomtrackError, ValueError):
    """Parameters or options that do not describe a valid filament pair or request."""


class ModelWarning(UserWarning):
    """A valid request that looks like a mistake, e.g. angles in degrees given as rad."""


# What the model's functions read of a pair. Checked by attribute, not by class:
# the solver passes its own parameter records (per-angle clamp distances, a
# complex step in L) through the same functions.
_PAIR_FIELDS = ("R0", "L0", "L", "W", "mu")


def _check_attrs(name, value, attrs, expected):
    """Raise :func:`_wrong_type` unless ``value`` has every attribute in ``attrs``."""
    for a in attrs:
        if not hasattr(value, a):
            raise _wrong_type(name, value, expected)
    return value


def _check_pair_like(pair, name="pair"):
    """``pair`` if it has a FilamentPair's fields, else a TypeError naming ``name``."""
    return _check_attrs(name, pair, _PAIR_FIELDS, "a model.FilamentPair")


def _check_numbers(name, value, expected="a number or an array of numbers"):
    """Raise :func:`_wrong_type` unless ``value`` is a number or array_like of numbers.

    Real, complex (the complex-step derivatives) and bool all pass; a string,
    bytes, None, a dict or any object numpy can only hold as an object does not.
    """
    if isinstance(value, np.ndarray):
        kind = value.dtype.kind
    elif isinstance(value, numbers.Number):
        return value
    else:
        kind = np.asarray(value).dtype.kind
    if kind not in "biufc":
        raise _wrong_type(name, value, expected)
    return value


def _check_args(pair, **arrays):
    """``pair`` after :func:`_check_pair_like` on it and :func:`_check_numbers` on
    each keyword (named by it)."""
    _check_pair_like(pair)
    for name, value in arrays.items():
        _check_numbers(name, value)
    return pair


def _check_positive(name, value, unit):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} is a {type(value).__name__} ({value!r}): expected a real "
                        f"number in {unit}")
    if not (math.isfinite(value) and value > 0):
        raise ModelError(f"{name} = {value!r} {unit}: expected a positive finite number")


def _positive_fields(obj):
    """Check a frozen parameter record's R0, L0, L, W (m) and mu (Pa), and store them
    as floats."""
    for name, unit in (("R0", "m"), ("L0", "m"), ("L", "m"), ("W", "m"), ("mu", "Pa")):
        _check_positive(name, getattr(obj, name), unit)
        object.__setattr__(obj, name, float(getattr(obj, name)))


@dataclass(frozen=True)
class FilamentPair:
    """Two identical neo-Hookean filaments clamped W apart at clamps L apart.

    Parameters
    ----------
    R0 : float
        Relaxed filament radius, m.
    L0 : float
        Relaxed filament length, m.
    L : float
        Clamp-to-clamp distance, m; ``L >= L0`` (the filaments are never compressed).
    W : float
        Centre-to-centre separation of the filaments at each clamp, m; at least the
        stretched diameter ``2 R0 / sqrt(L / L0)`` (eq. R), else they would overlap.
    mu : float
        Shear modulus, Pa.

    Raises
    ------
    ModelError
        A non-positive or non-finite value, ``L < L0`` or ``W`` below the stretched
        diameter; the message names the field, its value and what was expected.
    TypeError
        A field that is not a real number (a string, None, a bool).

    Examples
    --------
    >>> pair = FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)
    >>> round(pair.lambda0, 2)
    1.14
    """

    R0: float
    L0: float
    L: float
    W: float
    mu: float

    def __post_init__(self):
        _positive_fields(self)
        if self.L < self.L0:
            raise ModelError(f"L = {self.L!r} m is below L0 = {self.L0!r} m: expected "
                             "L >= L0 (the filaments cannot be compressed)")
        if self.gap0 < 0:
            d = 2 * self.R0 / math.sqrt(self.lambda0)
            raise ModelError(f"W = {self.W!r} m is below the stretched filament diameter "
                             f"2 R0/sqrt(L/L0) = {d!r} m: the filaments would overlap "
                             "before any twist")

    # --- derived quantities ---------------------------------------------
    @property
    def lambda0(self):
        """Pre-stretch L / L0 (dimensionless)."""
        return self.L / self.L0

    @property
    def strain0(self):
        """Pre-strain dL / L0 = lambda0 - 1, computed without cancellation."""
        # L - L0 is exact in floating point when L <= 2 L0 (Sterbenz).
        return (self.L - self.L0) / self.L0

    @property
    def V(self):
        """Volume of ONE relaxed filament, pi R0^2 L0, m^3."""
        return math.pi * self.R0 ** 2 * self.L0

    @property
    def D0(self):
        """Relaxed filament diameter 2 R0, m."""
        return 2.0 * self.R0

    @property
    def muV(self):
        """The natural energy (J) and torque (N m) unit mu V."""
        return self.mu * self.V

    @property
    def gap0(self):
        """W^2 lambda0 - 4 R0^2, m^2: how far from touching the untwisted pair is.

        Zero when the stretched filaments touch at theta = 0 (eq. thetac with
        R = R0/sqrt(lambda0)). Computed as (W - 2R0)(W + 2R0) + W^2 dL/L0, which is
        free of cancellation (W - 2 R0 is exact when W is near 2 R0).
        """
        g = (self.W - 2 * self.R0) * (self.W + 2 * self.R0) + self.W ** 2 * self.strain0
        # W = 2 R0/sqrt(lambda0) typed in floating point lands within rounding of 0,
        # on either side: that is "touching", not "overlapping".
        if 0 > g >= -16 * _EPS * self.W ** 2 * self.lambda0:
            return 0.0
        return g


class PairAt:
    """A pair's filaments with one clamp distance per angle (the prescribed-load mode).

    Duck-types the attributes of :class:`FilamentPair` that the model's functions
    read, with ``L`` (and everything derived from it) an array aligned with the
    angles. Not validated: under a load the clamps may come closer than L0 (the
    twisted filaments are still stretched) and closer than the untwisted pair would
    touch (``gap0 < 0``). Internal.

    Parameters
    ----------
    pair : FilamentPair, the filaments (R0, L0, W, mu); its own L is not used
    L : ndarray, m, clamp distance per angle, positive (complex: a complex step)
    """

    def __init__(self, pair, L):
        self.base = pair
        self.R0, self.L0, self.W, self.mu = pair.R0, pair.L0, pair.W, pair.mu
        self.V, self.muV, self.D0 = pair.V, pair.muV, pair.D0
        self.L = np.asarray(L)
        if not np.iscomplexobj(self.L):
            self.L = self.L.astype(float)
        self.strain0 = (self.L - self.L0) / self.L0
        self.lambda0 = self.L / self.L0
        self.gap0 = ((self.W - 2 * self.R0) * (self.W + 2 * self.R0)
                     + self.W ** 2 * self.strain0)

    def take(self, idx):
        """The same filaments at the clamp distances ``L[idx]``."""
        return PairAt(self.base, self.L[idx])

    def column(self):
        """The same with L as a column (n, 1), to broadcast against (n, m) grids."""
        return PairAt(self.base, self.L.reshape(-1, 1))
