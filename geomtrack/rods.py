"""Cross-check the reduced model with Cosserat-rod mechanics (PyElastica).

The elasto-geometric model keeps only straight segments, a uniform helix and a
uniform twist. This module builds the same experiment as a pair of discrete
Cosserat rods, which have every deformation mode (stretch, shear, bend, twist)
and a real frictionless rod-rod contact, turns the bottom clamp slowly and reads
the torque and axial force at both clamps, the axial length L_B of the contact
region and the smallest surface gap, once per degree of twist.

Notation
--------
The twist axis is z. Filament ``a`` runs from the bottom clamp at
``(+W/2, 0, 0)`` to the top clamp at ``(+W/2, 0, L)``, filament ``b`` at
``-W/2``. The top clamp is fixed, the bottom clamp (positions of the first node
and directors of the first element of each rod) is turned rigidly through
theta(t) about z, with a smooth ramp of the rate up to ``rate``.

Physics choices (issue 7, measured with PyElastica 1.0.0)
---------------------------------------------------------
* Young's modulus E = 3 mu and shear modulus G = mu (incompressible), density
  1100 kg/m^3. The rods are built at their relaxed length L0 and stretched
  uniformly to L before the run, so the rest configuration is the relaxed one.
  PyElastica's stretch law is linear, N = E A0 (lambda - 1)/lambda, not the
  neo-Hookean mu A0 (lambda - lambda^-2) of eq. (sig_N): at lambda = 1.14 the two
  differ by 0.6 %; :func:`axial_force_at_rest` gives both. Its twist couple,
  G J0 kappa / e^3 with kappa per relaxed length, is a torque 1/lambda^2 of the
  neo-Hookean torsion of eq. (Et), and its bending stiffness is E pi R^4 / 4 at
  the stretched radius: compare with the model knowing these laws
  (``docs/crosscheck_rods.md`` quantifies them).
* Uniform velocity damping (``damping``, 1/s) plus PyElastica's Laplace velocity
  filter (order 5): without the filter contact noise grows beyond two turns.
* Contact is a frictionless node-to-segment penalty (:class:`PenaltyContact`):
  line stiffness ``contact_stiffness`` (N/m^2) times the penetration, with a
  damping of ``contact_damping`` times critical on the normal approach speed.
  PyElastica's own ``RodRodContact`` gained energy after contact (issue 7).
* Torque is the clamp reaction: minus the internal plus external force at the
  clamped node and minus the internal plus external couple of the clamped
  element, ``(r x F)_z + C_z`` summed over both rods. The damping acts on
  velocities directly, so it is not in this balance: the bottom clamp exceeds
  the top one by the drag torque of the rotating rods (``drag_torque_Nmm``).
  The fixed top clamp is the quasi-static estimate (:attr:`RodsResult.torque_Nmm`):
  for the paper's set-up, halving the rate from 5 to 2.5 rad/s changes it by
  0.04 % at the peak, against 0.8 % for the bottom clamp, and the linear
  extrapolations of both clamps to zero rate meet at the top clamp's value.

PyElastica is an optional dependency (``pip install 'geomtrack[rods]'``); it is
imported only when a simulation runs, and its absence raises :class:`RodsError`.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_path, refuse_existing
from .errors import GeomtrackError

__all__ = ["RodsError", "RodSettings", "RodGeometry", "RodsResult", "rod_geometry",
           "clamp_angle", "clamp_rate", "node_segment_gaps", "contact_length",
           "axial_force_at_rest", "simulate", "write_rods_csv", "read_rods_csv",
           "require_pyelastica", "COLUMNS", "OPTIONAL", "Residual", "model_residuals"]

INSTALL_HINT = ("PyElastica is not installed: pip install 'geomtrack[rods]' "
                "(or, in a source tree, pip install '.[rods]')")

#: Columns of a rods table, in the CSV's order, with their units.
COLUMNS = ("theta_deg", "torque_top_Nmm", "torque_bottom_Nmm", "axial_force_N",
           "L_B_mm", "min_gap_mm", "kinetic_energy_mJ", "drag_torque_Nmm")
#: Diagnostic columns a table may lack (read as NaN).
OPTIONAL = ("kinetic_energy_mJ", "drag_torque_Nmm")


class RodsError(GeomtrackError, ValueError):
    """Bad settings for a rod simulation, a bad rods table, or PyElastica missing."""


def require_pyelastica():
    """Import PyElastica, or raise :class:`RodsError` saying how to install it.

    Returns
    -------
    elastica : module
    version : str
    """
    try:
        import elastica
    except ImportError:
        raise RodsError(INSTALL_HINT) from None
    from importlib.metadata import PackageNotFoundError, version
    try:
        ver = version("pyelastica")
    except PackageNotFoundError:  # pragma: no cover - vendored copy
        ver = "unknown"
    return elastica, ver


def _check_positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not value > 0:
        raise RodsError(f"{name} = {value!r}: expected a positive finite number")


@dataclass(frozen=True)
class RodSettings:
    """Numerical settings of a rod simulation (SI units).

    Attributes
    ----------
    turns : float
        Final twist of the bottom clamp, in turns.
    elements : int
        Elements per rod (at least 10).
    rate : float, rad/s
        Twist rate once the ramp is over.
    dt : float, s
        Time step (5e-6 s was stable for 1 mm rods; 1e-5 s blew up at contact).
    damping : float, 1/s
        Uniform velocity damping constant.
    filter_order : int
        Order of PyElastica's Laplace velocity filter (0 switches it off).
    contact_stiffness : float, N/m^2
        Penalty force per unit rod length per unit penetration.
    contact_damping : float
        Contact damping as a fraction of critical, per node.
    density : float, kg/m^3
    ramp_time : float, s
        Duration of the smooth (cubic) ramp of the twist rate from 0 to ``rate``.
    step_deg : float, degrees
        Twist increment between two recorded rows.
    """
    turns: float = 3.0
    elements: int = 100
    rate: float = 5.0
    dt: float = 5e-6
    damping: float = 200.0
    filter_order: int = 5
    contact_stiffness: float = 2e7
    contact_damping: float = 0.1
    density: float = 1100.0
    ramp_time: float = 0.05
    step_deg: float = 1.0

    def __post_init__(self):
        for name in ("turns", "rate", "dt", "damping", "contact_stiffness", "density",
                     "ramp_time", "step_deg"):
            _check_positive(name, getattr(self, name))
        if isinstance(self.elements, bool) or not isinstance(self.elements, int) \
                or self.elements < 10:
            raise RodsError(f"elements = {self.elements!r}: expected a whole number >= 10")
        if isinstance(self.filter_order, bool) or not isinstance(self.filter_order, int) \
                or self.filter_order < 0:
            raise RodsError(f"filter_order = {self.filter_order!r}: expected a whole "
                            "number >= 0 (0 = no filter)")
        if not 0 <= self.contact_damping < 1 or not math.isfinite(self.contact_damping):
            raise RodsError(f"contact_damping = {self.contact_damping!r}: expected a "
                            "fraction of critical damping in [0, 1)")
        if self.rate * self.dt > 1e-3:
            raise RodsError(f"rate * dt = {self.rate * self.dt:.3g} rad per step: expected "
                            "at most 1e-3 (lower rate or dt)")

    @property
    def theta_max(self):
        """Final twist angle, rad."""
        return 2 * math.pi * self.turns

    @property
    def duration(self):
        """Simulated time to reach ``theta_max``, s (the ramp costs ramp_time/2)."""
        return self.theta_max / self.rate + self.ramp_time / 2

    @property
    def n_steps(self):
        """Number of time steps of the run."""
        return int(math.ceil(self.duration / self.dt)) + 1


@dataclass(frozen=True)
class RodGeometry:
    """The two rods of a scene at theta = 0, in SI units.

    Attributes
    ----------
    positions : (2, 3, n + 1) ndarray of float, m
        Node positions of rods a and b, stretched to the clamp distance L.
    relaxed_length : float, m
        L0, the rods' rest length.
    radius : float, m
        R0, the relaxed radius (PyElastica shrinks it as sqrt(L0/L) on stretch).
    youngs_modulus, shear_modulus : float, Pa
        E = 3 mu and G = mu.
    separation, distance : float, m
        W and L.
    """
    positions: np.ndarray
    relaxed_length: float
    radius: float
    youngs_modulus: float
    shear_modulus: float
    separation: float
    distance: float

    @property
    def stretch(self):
        """lambda0 = L / L0."""
        return self.distance / self.relaxed_length


def rod_geometry(scene, *, elements=100):
    """Set-up of the two rods for a scene: straight, stretched, clamped at z = 0 and L.

    Parameters
    ----------
    scene : geomtrack.Scene
    elements : int
        Elements per rod.

    Returns
    -------
    geometry : RodGeometry
    """
    if isinstance(elements, bool) or not isinstance(elements, int) or elements < 10:
        raise RodsError(f"elements = {elements!r}: expected a whole number >= 10")
    mm = 1e-3
    R0 = scene.filament.radius_mm * mm
    L0 = scene.filament.relaxed_length_mm * mm
    mu = scene.filament.shear_modulus_MPa * 1e6
    W = scene.clamps.separation_mm * mm
    L = scene.clamps.distance_mm * mm
    z = np.linspace(0.0, L, elements + 1)
    pos = np.zeros((2, 3, elements + 1))
    pos[0, 0] = +W / 2
    pos[1, 0] = -W / 2
    pos[:, 2] = z
    return RodGeometry(positions=pos, relaxed_length=L0, radius=R0,
                       youngs_modulus=3 * mu, shear_modulus=mu, separation=W, distance=L)


def axial_force_at_rest(geometry):
    """Tension of the untwisted pair, both rods, N.

    Returns
    -------
    cosserat : float
        PyElastica's linear law, 2 E A0 (lambda - 1) / lambda.
    neo_hookean : float
        Eq. (sig_N) times the relaxed area, 2 mu A0 (lambda - lambda^-2).
    """
    lam = geometry.stretch
    A0 = math.pi * geometry.radius ** 2
    cosserat = 2 * geometry.youngs_modulus * A0 * (lam - 1) / lam
    neo = 2 * geometry.shear_modulus * A0 * (lam - lam ** -2)
    return cosserat, neo


# --- twist protocol ---------------------------------------------------------
def clamp_rate(t, *, rate, ramp_time):
    """Twist rate of the bottom clamp, rad/s: a cubic smooth step, then constant.

    Parameters
    ----------
    t : float or ndarray, s
    rate : float, rad/s
    ramp_time : float, s
    """
    s = np.clip(np.asarray(t, dtype=float) / ramp_time, 0.0, 1.0)
    return rate * s * s * (3 - 2 * s)


def clamp_angle(t, *, rate, ramp_time):
    """Twist angle of the bottom clamp, rad: the integral of :func:`clamp_rate`.

    Parameters
    ----------
    t : float or ndarray, s
    rate : float, rad/s
    ramp_time : float, s
    """
    t = np.asarray(t, dtype=float)
    s = np.clip(t / ramp_time, 0.0, 1.0)
    during = rate * ramp_time * (s ** 3 - s ** 4 / 2)
    return np.where(t < ramp_time, during, rate * (t - ramp_time / 2))


# --- contact geometry ---------------------------------------------------------
def _gaps_core(xa, ra, xb, rb, cut, gap, seg, par, normal):
    """For every node of rod a, the closest segment of rod b and the surface gap.

    Only segments of rod b whose z-range comes within ``cut`` of the node's z
    are searched (found by bisection; rod b's nodes must rise in z unless
    ``cut`` is infinite). Pure loops so that numba can compile it; see
    :func:`node_segment_gaps`. A node with no segment in reach gets ``gap = +inf``.
    """
    na = xa.shape[1]
    nn = xb.shape[1]
    for i in range(na):
        zi = xa[2, i]
        # first node of b with z >= zi - cut
        lo = 0
        hi = nn
        while lo < hi:
            mid = (lo + hi) // 2
            if xb[2, mid] < zi - cut:
                lo = mid + 1
            else:
                hi = mid
        j0 = lo - 1
        if j0 < 0:
            j0 = 0
        if i == 0:
            rai = ra[0]
        elif i == na - 1:
            rai = ra[na - 2]
        else:
            rai = 0.5 * (ra[i - 1] + ra[i])
        best = np.inf
        bj = 0
        bt = 0.0
        bn0 = 0.0
        bn1 = 0.0
        bn2 = 0.0
        j = j0
        while j < nn - 1 and xb[2, j] <= zi + cut:
            e0 = xb[0, j + 1] - xb[0, j]
            e1 = xb[1, j + 1] - xb[1, j]
            e2 = xb[2, j + 1] - xb[2, j]
            d0 = xa[0, i] - xb[0, j]
            d1 = xa[1, i] - xb[1, j]
            d2 = xa[2, i] - xb[2, j]
            ee = e0 * e0 + e1 * e1 + e2 * e2
            t = (d0 * e0 + d1 * e1 + d2 * e2) / ee
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            c0 = d0 - t * e0
            c1 = d1 - t * e1
            c2 = d2 - t * e2
            dist = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            g = dist - rai - rb[j]
            if g < best:
                best = g
                bj = j
                bt = t
                bn0 = c0 / dist
                bn1 = c1 / dist
                bn2 = c2 / dist
            j += 1
        gap[i] = best
        seg[i] = bj
        par[i] = bt
        normal[0, i] = bn0
        normal[1, i] = bn1
        normal[2, i] = bn2


def _gaps_kernel(xa, ra, xb, rb, gap, seg, par, normal):
    """Every segment of rod b against every node of rod a (see :func:`_gaps_core`)."""
    _gaps_core(xa, ra, xb, rb, np.inf, gap, seg, par, normal)


def node_segment_gaps(xa, ra, xb, rb):
    """Surface gap from every node of rod a to the closest segment of rod b.

    Parameters
    ----------
    xa : (3, na) ndarray of float, m
        Node positions of rod a.
    ra : (na - 1,) ndarray of float, m
        Element radii of rod a (a node has the mean radius of its elements).
    xb : (3, nb + 1) ndarray of float, m
        Node positions of rod b.
    rb : (nb,) ndarray of float, m
        Element radii of rod b.

    Returns
    -------
    gap : (na,) ndarray of float, m
        Centre-line distance minus the two radii (negative: penetration).
    segment : (na,) ndarray of int
        Index of the closest segment of rod b.
    t : (na,) ndarray of float
        Position of the closest point along that segment, in [0, 1].
    normal : (3, na) ndarray of float
        Unit vector from the closest point on rod b to the node of rod a.
    """
    xa = np.ascontiguousarray(xa, dtype=float)
    xb = np.ascontiguousarray(xb, dtype=float)
    ra = np.ascontiguousarray(ra, dtype=float)
    rb = np.ascontiguousarray(rb, dtype=float)
    if xa.ndim != 2 or xa.shape[0] != 3 or ra.shape != (xa.shape[1] - 1,):
        raise RodsError(f"rod a: positions of shape {xa.shape} and radii of shape "
                        f"{ra.shape}: expected (3, n + 1) and (n,)")
    if xb.ndim != 2 or xb.shape[0] != 3 or rb.shape != (xb.shape[1] - 1,):
        raise RodsError(f"rod b: positions of shape {xb.shape} and radii of shape "
                        f"{rb.shape}: expected (3, n + 1) and (n,)")
    n = xa.shape[1]
    gap = np.empty(n)
    seg = np.empty(n, dtype=np.int64)
    par = np.empty(n)
    normal = np.empty((3, n))
    _kernels()["gaps"](xa, ra, xb, rb, gap, seg, par, normal)
    return gap, seg, par, normal


def _window_gaps_kernel(xa, ra, xb, rb, gap, seg, par, normal):
    """As :func:`_gaps_kernel`, but only against the segments of rod b near in z.

    When the nodes of rod b rise monotonically in z (always so for a twisted pair
    under tension) a node of rod a can only touch segments whose z-range comes
    within the two largest radii of its own z. Falls back to the full search when
    rod b is not monotonic.
    """
    nn = xb.shape[1]
    for j in range(nn - 1):
        if xb[2, j + 1] <= xb[2, j]:
            _gaps_core(xa, ra, xb, rb, np.inf, gap, seg, par, normal)
            return
    _gaps_core(xa, ra, xb, rb, ra.max() + rb.max(), gap, seg, par, normal)


def _penalty_kernel(xa, ra, va, ma, la, fa, xb, rb, vb, mb, fb, k, zeta, gap, seg, par,
                    normal):
    """Frictionless penalty forces of rod b on the nodes of rod a, and the reaction.

    Each node gets the line stiffness ``k`` times half its Voronoi length (the other
    half comes from the pass with the rods swapped), a normal damping of ``zeta``
    times critical, and never pulls (no adhesion).
    """
    _window_gaps_kernel(xa, ra, xb, rb, gap, seg, par, normal)
    na = xa.shape[1]
    for i in range(na):
        g = gap[i]
        if g >= 0.0:
            continue
        j = seg[i]
        t = par[i]
        kn = 0.5 * k * la[i]
        c = 2.0 * zeta * math.sqrt(kn * ma[i])
        vn = 0.0
        for d in range(3):
            vrel = va[d, i] - ((1.0 - t) * vb[d, j] + t * vb[d, j + 1])
            vn += vrel * normal[d, i]
        f = -kn * g - c * vn
        if f <= 0.0:
            continue
        for d in range(3):
            fd = f * normal[d, i]
            fa[d, i] += fd
            fb[d, j] -= (1.0 - t) * fd
            fb[d, j + 1] -= t * fd


def _clamp_values_kernel(pos, q, p_bottom, p_top, q_bottom, q_top, c, s):
    """Impose both clamps of a rod: the first node and element turned by (c, s) about z,
    the last node and element fixed."""
    n = pos.shape[1] - 1
    m = q.shape[2] - 1
    pos[0, 0] = c * p_bottom[0] - s * p_bottom[1]
    pos[1, 0] = s * p_bottom[0] + c * p_bottom[1]
    pos[2, 0] = p_bottom[2]
    for d in range(3):
        pos[d, n] = p_top[d]
    # director rows are d1, d2, d3, each turned by R_z: Q -> Q R^T
    for i in range(3):
        q[i, 0, 0] = c * q_bottom[i, 0] - s * q_bottom[i, 1]
        q[i, 1, 0] = s * q_bottom[i, 0] + c * q_bottom[i, 1]
        q[i, 2, 0] = q_bottom[i, 2]
        for j in range(3):
            q[i, j, m] = q_top[i, j]


def _clamp_rates_kernel(pos, q, vel, omega, w):
    """Rates of both clamps: rigid rotation at w about z below, at rest above."""
    n = pos.shape[1] - 1
    m = q.shape[2] - 1
    vel[0, 0] = -w * pos[1, 0]
    vel[1, 0] = w * pos[0, 0]
    vel[2, 0] = 0.0
    for d in range(3):
        vel[d, n] = 0.0
        # angular velocity lives in the material frame: Q (0, 0, w)
        omega[d, 0] = w * q[d, 2, 0]
        omega[d, m] = 0.0


_KERNELS = {}


def _kernels():
    """The contact kernels, compiled with numba when it is there (it comes with PyElastica)."""
    if not _KERNELS:
        try:
            from numba import njit
        except ImportError:
            _KERNELS.update(core=_gaps_core, gaps=_gaps_kernel, window=_window_gaps_kernel,
                            penalty=_penalty_kernel, clamp_values=_clamp_values_kernel,
                            clamp_rates=_clamp_rates_kernel)
        else:
            # each kernel calls the previous one: compile it against the jitted one
            ns = {"math": math, "np": np}
            out = {}
            for key, fn in (("core", _gaps_core), ("gaps", _gaps_kernel),
                            ("window", _window_gaps_kernel),
                            ("penalty", _penalty_kernel),
                            ("clamp_values", _clamp_values_kernel),
                            ("clamp_rates", _clamp_rates_kernel)):
                jitted = njit(cache=False)(type(fn)(fn.__code__, dict(ns)))
                ns[fn.__name__] = jitted
                out[key] = jitted
            _KERNELS.update(out)
    return _KERNELS


def _warm_up():
    """Call every kernel once on a tiny pair of rods (numba compiles on first call)."""
    k = _kernels()
    x = np.zeros((3, 3))
    x[2] = (0.0, 1.0, 2.0)
    y = x.copy()
    y[0] = 1.0
    r = np.full(2, 0.6)
    n3 = np.zeros(3)
    bufs = (np.empty(3), np.empty(3, dtype=np.int64), np.empty(3), np.empty((3, 3)))
    k["gaps"](x, r, y, r, *bufs)
    k["penalty"](x, r, np.zeros((3, 3)), np.ones(3), np.ones(3), np.zeros((3, 3)),
                 y, r, np.zeros((3, 3)), np.ones(3), np.zeros((3, 3)), 1.0, 0.1, *bufs)
    q = np.zeros((3, 3, 2))
    k["clamp_values"](x.copy(), q, n3, n3, np.eye(3), np.eye(3), 1.0, 0.0)
    k["clamp_rates"](x, q, np.zeros((3, 3)), np.zeros((3, 2)), 1.0)


def contact_length(z, gap, *, tol=0.0):
    """Axial length of the contact region along one rod, m.

    The contact region runs from the first to the last node whose gap is at most
    ``tol``. Where the filaments part, the gap grows quadratically with the distance
    from the end of contact (they separate tangentially), so each end is placed where
    the straight line through sqrt(gap) at the first two outside nodes reaches zero,
    kept between the last touching node and the first outside one. With fewer than
    two outside nodes the gap is interpolated linearly instead.

    Parameters
    ----------
    z : (n,) ndarray of float, m
        Axial coordinate of the nodes.
    gap : (n,) ndarray of float, m
        Surface gap of each node (:func:`node_segment_gaps`).
    tol : float, m
        Gap below which a node counts as touching.

    Returns
    -------
    L_B : float, m
        0 when no node touches.
    """
    z = np.asarray(z, dtype=float)
    g = np.asarray(gap, dtype=float) - tol
    inside = np.flatnonzero(g <= 0)
    if inside.size == 0:
        return 0.0
    i0, i1 = inside[0], inside[-1]

    def edge(i, step):
        j, k = i + step, i + 2 * step
        if j < 0 or j >= z.size:
            return z[i]
        if 0 <= k < z.size and g[k] > g[j] > 0:
            # sqrt(g) is linear in z outside a tangential parting: extrapolate it to 0
            sj, sk = math.sqrt(g[j]), math.sqrt(g[k])
            ze = z[j] - sj * (z[k] - z[j]) / (sk - sj)
            lo, hi = sorted((z[i], z[j]))
            return min(max(ze, lo), hi)
        w = g[i] / (g[i] - g[j])
        return z[i] + w * (z[j] - z[i])

    return float(abs(edge(i1, +1) - edge(i0, -1)))


# --- results ---------------------------------------------------------------------
@dataclass(frozen=True)
class RodsResult:
    """A rod simulation, one row per recorded twist angle (units of the CSV).

    Attributes
    ----------
    theta_deg : (N,) ndarray of float, degrees
        Twist angle of the bottom clamp.
    torque_top_Nmm, torque_bottom_Nmm : (N,) ndarray of float, N mm
        Torque about the axis held by each clamp, positive in the sense of the twist.
    axial_force_N : (N,) ndarray of float, N
        Tension of the pair at the top clamp (both rods).
    L_B_mm : (N,) ndarray of float, mm
        Axial length of the contact region (0 before contact).
    min_gap_mm : (N,) ndarray of float, mm
        Smallest surface gap between the rods (negative: penetration).
    kinetic_energy_mJ : (N,) ndarray of float, mJ
        Kinetic energy of both rods (rigid rotation included): a check of the run.
    drag_torque_Nmm : (N,) ndarray of float, N mm
        Torque about the axis of the uniform damping on the moving rods, sum of
        ``damping (m r x v + Q^T J omega)_z``: quasi-statically the bottom clamp
        exceeds the top one by this much.
    meta : dict
        How the run was obtained (PyElastica version, settings, scene, wall time).
    """
    theta_deg: np.ndarray
    torque_top_Nmm: np.ndarray
    torque_bottom_Nmm: np.ndarray
    axial_force_N: np.ndarray
    L_B_mm: np.ndarray
    min_gap_mm: np.ndarray
    kinetic_energy_mJ: np.ndarray
    drag_torque_Nmm: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = None
        for name in COLUMNS:
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim != 1 or (n is not None and a.size != n):
                raise RodsError(f"column {name} has shape {a.shape}: expected ({n},)")
            n = a.size
            object.__setattr__(self, name, a)

    @property
    def torque_Nmm(self):
        """Torque at the fixed top clamp, N mm: the quasi-static estimate.

        The bottom clamp also carries the damping drag of the turning rods; the top
        one is insensitive to the twist rate (see the module notes).
        """
        return self.torque_top_Nmm

    @property
    def theta_c_deg(self):
        """First recorded angle with the rods touching (min gap <= 0), degrees, or NaN."""
        hit = np.flatnonzero(self.min_gap_mm <= 0)
        return float(self.theta_deg[hit[0]]) if hit.size else math.nan


# --- the simulation --------------------------------------------------------------
def _classes(elastica):
    """PyElastica subclasses, defined only once PyElastica is importable."""
    from elastica.boundary_conditions import ConstraintBase
    from elastica.callback_functions import CallBackBaseClass
    from elastica.contact_forces import NoContact

    class PairClamps(ConstraintBase):
        """Both clamps of one rod: the first node and element turned rigidly about z
        through ``angle(t)``, the last node and element fixed."""

        def __init__(self, p_bottom, p_top, q_bottom, q_top, *, angle, rate, **kwargs):
            super().__init__(**kwargs)
            self.p_bottom = np.array(p_bottom, dtype=float)
            self.p_top = np.array(p_top, dtype=float)
            self.q_bottom = np.array(q_bottom, dtype=float)
            self.q_top = np.array(q_top, dtype=float)
            self.angle = angle
            self.rate = rate

        def constrain_values(self, system, time):
            a = self.angle(time)
            _kernels()["clamp_values"](system.position_collection,
                                       system.director_collection, self.p_bottom,
                                       self.p_top, self.q_bottom, self.q_top,
                                       math.cos(a), math.sin(a))

        def constrain_rates(self, system, time):
            _kernels()["clamp_rates"](system.position_collection,
                                      system.director_collection,
                                      system.velocity_collection,
                                      system.omega_collection, self.rate(time))

    class PenaltyContact(NoContact):
        """Frictionless node-to-segment penalty contact between two rods."""

        def __init__(self, k, zeta):
            super().__init__()
            self.k = float(k)
            self.zeta = float(zeta)
            self.kernel = _kernels()["penalty"]
            self.buffers = None

        def apply_contact(self, system_one, system_two, time=0.0):
            if self.buffers is None:
                self.buffers = []
                for rod in (system_one, system_two):
                    n = rod.position_collection.shape[1]
                    vor = np.zeros(n)
                    vor[:-1] += 0.5 * rod.rest_lengths
                    vor[1:] += 0.5 * rod.rest_lengths
                    self.buffers.append((vor, np.empty(n), np.empty(n, dtype=np.int64),
                                         np.empty(n), np.empty((3, n))))
            for (one, two), buf in zip(((system_one, system_two),
                                        (system_two, system_one)), self.buffers):
                vor, gap, seg, par, nrm = buf
                self.kernel(one.position_collection, one.radius, one.velocity_collection,
                            one.mass, vor, one.external_forces,
                            two.position_collection, two.radius, two.velocity_collection,
                            two.mass, two.external_forces, self.k, self.zeta,
                            gap, seg, par, nrm)

    class Recorder(CallBackBaseClass):
        """Clamp reactions, contact length and gaps at the steps that close a degree."""

        def __init__(self, *, steps, rows, damping):
            super().__init__()
            self.steps = steps
            self.rows = rows
            self.damping = damping
            self.k = 0

        def make_callback(self, system, time, current_step):
            if self.k >= len(self.steps) or current_step < self.steps[self.k]:
                return
            while self.k < len(self.steps) and current_step >= self.steps[self.k]:
                self.k += 1
            self.rows.append(_measure(system, time, self.damping))

    return PairClamps, PenaltyContact, Recorder


def _reaction(rod, node, elem):
    """Force (lab frame) and couple (lab frame) that a clamp applies to a rod end."""
    f = -(rod.internal_forces[:, node] + rod.external_forces[:, node])
    q = rod.director_collection[:, :, elem]
    c = -(q.T @ (rod.internal_torques[:, elem] + rod.external_torques[:, elem]))
    r = rod.position_collection[:, node]
    return r, f, c


def _measure(rods, time, damping):
    """One row of the table (SI), from the state of both rods after a step."""
    m_bottom = m_top = f_top = ke = drag = 0.0
    for rod in rods:
        r, f, c = _reaction(rod, 0, 0)
        m_bottom += r[0] * f[1] - r[1] * f[0] + c[2]
        r, f, c = _reaction(rod, -1, -1)
        # the top clamp holds the pair against the twist: its couple is -M
        m_top -= r[0] * f[1] - r[1] * f[0] + c[2]
        f_top += f[2]
        v = rod.velocity_collection
        ke += 0.5 * float(np.sum(rod.mass * np.sum(v * v, axis=0)))
        w = rod.omega_collection
        jw = np.einsum("ijk,jk->ik", rod.mass_second_moment_of_inertia, w)
        ke += 0.5 * float(np.sum(w * jw))
        # the clamped node and element are reset by the clamp after damping: no drag
        x = rod.position_collection[:, 1:-1]
        vi = v[:, 1:-1]
        drag += damping * float(np.sum(rod.mass[1:-1] * (x[0] * vi[1] - x[1] * vi[0])))
        # angular momentum of the elements, lab frame: Q^T (J omega), z part
        lab = np.einsum("jik,jk->ik", rod.director_collection[:, :, 1:-1], jw[:, 1:-1])
        drag += damping * float(np.sum(lab[2]))
    a, b = rods
    # full search (the force pass only looks near in z): also the gap far from contact
    ga = node_segment_gaps(a.position_collection, a.radius, b.position_collection,
                           b.radius)[0]
    gb = node_segment_gaps(b.position_collection, b.radius, a.position_collection,
                           a.radius)[0]
    lb = 0.5 * (contact_length(a.position_collection[2], ga)
                + contact_length(b.position_collection[2], gb))
    gmin = min(float(ga.min()), float(gb.min()))
    return time, m_top, m_bottom, f_top, lb, gmin, ke, drag


def simulate(scene, *, turns=3.0, elements=100, rate=5.0, dt=5e-6, damping=200.0,
             filter_order=5, contact_stiffness=2e7, contact_damping=0.1, density=1100.0,
             ramp_time=0.05, step_deg=1.0, progress=True):
    """Twist the scene's pair as two Cosserat rods and record the clamp reactions.

    Parameters
    ----------
    scene : geomtrack.Scene
        Filaments (R0, L0, mu) and clamps (W, L); the twist protocol of the scene
        is not used: the run goes from 0 to ``turns`` turns.
    turns, elements, rate, dt, damping, filter_order, contact_stiffness,
    contact_damping, density, ramp_time, step_deg
        See :class:`RodSettings` (SI units: rad/s, s, 1/s, N/m^2, kg/m^3, degrees).
    progress : bool
        Show a tqdm progress bar (on standard error).

    Returns
    -------
    result : RodsResult
        One row per ``step_deg`` of twist from 0, in degrees, N mm, N and mm.

    Raises
    ------
    RodsError
        PyElastica is not installed, a setting is out of range, or the run blew up
        (non-finite state).
    """
    settings = RodSettings(turns=turns, elements=elements, rate=rate, dt=dt,
                           damping=damping, filter_order=filter_order,
                           contact_stiffness=contact_stiffness,
                           contact_damping=contact_damping, density=density,
                           ramp_time=ramp_time, step_deg=step_deg)
    elastica, version = require_pyelastica()
    from elastica import (AnalyticalLinearDamper, BaseSystemCollection, CallBacks,
                          Constraints, Contact, CosseratRod, Damping,
                          LaplaceDissipationFilter, PositionVerlet)
    PairClamps, PenaltyContact, Recorder = _classes(elastica)
    geo = rod_geometry(scene, elements=settings.elements)

    class Pair(BaseSystemCollection, Constraints, Contact, Damping, CallBacks):
        pass

    sim = Pair()
    rods = []
    for k in range(2):
        start = geo.positions[k, :, 0]
        rod = CosseratRod.straight_rod(
            settings.elements, start, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
            geo.relaxed_length, geo.radius, settings.density,
            youngs_modulus=geo.youngs_modulus, shear_modulus=geo.shear_modulus)
        # built relaxed (rest lengths L0/n), then stretched to the clamps
        rod.position_collection[:] = geo.positions[k]
        sim.append(rod)
        rods.append(rod)

    rate_ = settings.rate
    ramp = settings.ramp_time

    def angle(t):
        # scalar twin of clamp_angle: called four times per step
        if t >= ramp:
            return rate_ * (t - 0.5 * ramp)
        s = t / ramp
        return rate_ * ramp * (s ** 3 - 0.5 * s ** 4)

    def rate_fn(t):
        if t >= ramp:
            return rate_
        s = t / ramp
        return rate_ * s * s * (3.0 - 2.0 * s)

    for rod in rods:
        sim.constrain(rod).using(PairClamps, constrained_position_idx=(0, -1),
                                 constrained_director_idx=(0, -1), angle=angle,
                                 rate=rate_fn)
        sim.dampen(rod).using(AnalyticalLinearDamper,
                              uniform_damping_constant=settings.damping,
                              time_step=settings.dt)
        if settings.filter_order:
            sim.dampen(rod).using(LaplaceDissipationFilter,
                                  filter_order=settings.filter_order)
    sim.detect_contact_between(rods[0], rods[1]).using(
        PenaltyContact, k=settings.contact_stiffness, zeta=settings.contact_damping)

    # the step that first reaches each recorded angle
    n_rows = int(math.floor(360.0 * settings.turns / settings.step_deg + 1e-9)) + 1
    targets = np.radians(settings.step_deg * np.arange(n_rows))
    t_grid = np.arange(settings.n_steps + 1) * settings.dt
    steps = np.searchsorted(clamp_angle(t_grid, rate=rate_, ramp_time=ramp),
                            targets - 1e-12)
    steps = np.maximum(steps, 1).tolist()
    rows = []
    sim.collect_diagnostics(tuple(rods)).using(Recorder, steps=steps, rows=rows,
                                               damping=settings.damping)
    sim.finalize()

    _warm_up()  # compile the kernels now, so that the wall time is the run's
    stepper = PositionVerlet()
    t = 0.0
    last = steps[-1]
    wall = _time.perf_counter()
    from tqdm.auto import tqdm
    bar = tqdm(total=n_rows, unit="deg", disable=not progress, desc="rods",
               mininterval=1.0)
    check_every = 2000
    settled = None  # the first steps also compile PyElastica's kernels: time after them
    for step in range(1, last + 1):
        t = stepper.step(sim, t, settings.dt)
        if step == 1000:
            settled = _time.perf_counter()
        if step % check_every == 0 or step == last:
            bar.update(len(rows) - bar.n)
            if not np.isfinite(rods[0].position_collection).all() or \
                    not np.isfinite(rods[1].position_collection).all():
                bar.close()
                raise RodsError(f"the simulation blew up at t = {t:.4g} s (step {step}): "
                                f"dt = {settings.dt!r} s is too large for these rods")
    bar.close()
    end = _time.perf_counter()
    step_us = (end - settled) / (last - 1000) * 1e6 if settled and last > 1000 else math.nan
    wall = end - wall
    data = np.array(rows, dtype=float)
    times = data[:, 0]
    theta = np.degrees(clamp_angle(times, rate=rate_, ramp_time=ramp))
    meta = {"pyelastica": version, **asdict(settings),
            "youngs_modulus_Pa": geo.youngs_modulus, "shear_modulus_Pa": geo.shear_modulus,
            "R0_mm": geo.radius * 1e3, "L0_mm": geo.relaxed_length * 1e3,
            "W_mm": geo.separation * 1e3, "L_mm": geo.distance * 1e3,
            "contact": "frictionless node-to-segment penalty",
            "torque": "clamp reaction, (r x F)_z + C_z over both rods",
            "steps": last, "wall_time_s": round(wall, 2),
            "step_time_us": round(step_us, 1)}
    return RodsResult(theta_deg=theta, torque_top_Nmm=data[:, 1] * 1e3,
                      torque_bottom_Nmm=data[:, 2] * 1e3, axial_force_N=data[:, 3],
                      L_B_mm=data[:, 4] * 1e3, min_gap_mm=data[:, 5] * 1e3,
                      kinetic_energy_mJ=data[:, 6] * 1e3,
                      drag_torque_Nmm=data[:, 7] * 1e3, meta=meta)


# --- against the model -------------------------------------------------------------
@dataclass(frozen=True)
class Residual:
    """Model minus rods for one quantity, over the rows where both are defined.

    Attributes
    ----------
    quantity : {"torque", "L_B"}
    model : {"full", "twist+stretch"}
    unit : str
        ``"N mm"`` or ``"mm"``.
    theta_deg : (K,) ndarray of float, degrees
    rods, predicted : (K,) ndarray of float
        The rods' value (top clamp for the torque) and the model's.
    rms, max_abs, mean : float
        Of ``predicted - rods``, in ``unit``.
    n : int
    """
    quantity: str
    model: str
    unit: str
    theta_deg: np.ndarray
    rods: np.ndarray
    predicted: np.ndarray
    rms: float
    max_abs: float
    mean: float
    n: int


_MODELS = {"full": ("twist", "stretch", "bend", "contact"),
           "twist+stretch": ("twist", "stretch")}


def model_residuals(result, scene, *, after_contact_only=False):
    """The model's torque and L_B beside a rod simulation, and their differences.

    Parameters
    ----------
    result : RodsResult
        From :func:`simulate` or :func:`read_rods_csv`.
    scene : geomtrack.Scene
        The scene the rods were run for (its pair feeds ``model.solve``).
    after_contact_only : bool
        Keep only the rows where both rods and model are in contact.

    Returns
    -------
    residuals : list of Residual
        Torque and L_B for the full model and for twist + stretch only
        (``model.solve(..., terms=("twist", "stretch"))``).
    """
    import geomtrack.model as model

    pair = scene.pair()
    th = np.radians(result.theta_deg)
    out = []
    for name, terms in _MODELS.items():
        sol = model.solve(pair, th, terms=terms)
        keep = np.isfinite(result.torque_Nmm)
        if after_contact_only:
            keep &= (result.min_gap_mm <= 0) & (th >= sol.theta_c)
        for quantity, unit, rods, pred in (
                ("torque", "N mm", result.torque_Nmm, sol.torque * 1e3),
                ("L_B", "mm", result.L_B_mm, sol.L_B * 1e3)):
            k = keep & np.isfinite(rods)
            d = pred[k] - rods[k]
            out.append(Residual(
                quantity=quantity, model=name, unit=unit, theta_deg=result.theta_deg[k],
                rods=rods[k], predicted=pred[k],
                rms=float(np.sqrt(np.mean(d ** 2))) if d.size else math.nan,
                max_abs=float(np.max(np.abs(d))) if d.size else math.nan,
                mean=float(np.mean(d)) if d.size else math.nan, n=int(d.size)))
    return out


# --- CSV ---------------------------------------------------------------------------
def write_rods_csv(path, result, *, force=False):
    """Write a rods table atomically, with a header comment block of its provenance.

    Parameters
    ----------
    path : path-like
    result : RodsResult
    force : bool
        Overwrite an existing file.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``force`` is false.
    """
    path = Path(path)
    refuse_existing(path, force=force)
    # free-text lines carry no '=': the reader takes '# key = value' lines as provenance
    lines = ["# geomtrack rods: two clamped Cosserat rods (PyElastica), bottom clamp turned.",
             "# torque_top/bottom: clamp reactions about the axis, positive along the twist;",
             "# axial_force: tension at the top clamp; L_B: axial length of the contact",
             "# region; min_gap: smallest surface gap (negative: penetration);",
             "# drag_torque: torque of the velocity damping (bottom - top, quasi-statically).",
             "# Units: degrees, N mm, N, mm, mJ. Provenance:"]
    for key, value in result.meta.items():
        lines.append(f"# {key} = {value}")
    lines.append(",".join(COLUMNS))
    cols = np.column_stack([getattr(result, c) for c in COLUMNS])
    for row in cols:
        lines.append(",".join(f"{v:.9g}" for v in row))
    text = "\n".join(lines) + "\n"
    with atomic_path(path, force=force) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text)
    return path


def _parse_value(text):
    text = text.strip()
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def read_rods_csv(path):
    """Read a table written by :func:`write_rods_csv` (or ``geomtrack rods``).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    result : RodsResult
        Plain named arrays in degrees, N mm, N and mm; ``meta`` holds the header's
        ``key = value`` lines. Diagnostic columns absent from a file
        (``kinetic_energy_mJ``, ``drag_torque_Nmm``) are NaN.

    Raises
    ------
    RodsError
        The file is not a rods table: missing columns, or a value that is not a number.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RodsError(f"cannot read rods table {path}: {exc.strerror}") from None
    meta = {}
    header = None
    rows = []
    for i, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            key, eq, value = s[1:].partition("=")
            if eq and header is None:
                meta[key.strip()] = _parse_value(value)
            continue
        if header is None:
            header = [h.strip() for h in s.split(",")]
            missing = [c for c in COLUMNS if c not in header and c not in OPTIONAL]
            if missing:
                raise RodsError(f"{path}: header line {i} lacks the column {missing[0]!r}; "
                                f"expected {', '.join(COLUMNS)}")
            continue
        parts = s.split(",")
        if len(parts) != len(header):
            raise RodsError(f"{path}: line {i} has {len(parts)} values, expected "
                            f"{len(header)}")
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            raise RodsError(f"{path}: line {i} is {s!r}: expected numbers") from None
    if header is None:
        raise RodsError(f"{path}: no header line: expected {', '.join(COLUMNS)}")
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    cols = {}
    for c in COLUMNS:
        cols[c] = data[:, header.index(c)] if c in header else np.full(len(data), np.nan)
    return RodsResult(**cols, meta=meta)
