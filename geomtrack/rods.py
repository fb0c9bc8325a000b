"""Cross-check the reduced model with Cosserat-rod mechanics (PyElastica).

The elasto-geometric model keeps only straight segments, a uniform helix and a
uniform twist. This module builds the same experiment as a pair (or a ring of 3
to 6) of discrete Cosserat rods, which have every deformation mode (stretch, shear, bend, twist)
and a real frictionless rod-rod contact, turns the bottom clamp slowly and reads
the torque and axial force at both clamps, the axial length L_B of the contact
region and the smallest surface gap, once per degree of twist.

Notation
--------
The twist axis is z. Filament ``a`` runs from the bottom clamp at
``(+W/2, 0, 0)`` to the top clamp at ``(+W/2, 0, L)``, filament ``b`` at
``-W/2``; a ring of n rods (``[filament] count``) has rod k at angle 2 pi k / n on
the circle of diameter W at both clamps, as ``geomtrack.model.FilamentBundle``.
The top clamp is fixed, the bottom clamp (positions of the first node and
directors of the first element of each rod) is turned rigidly through theta(t)
about z, with a smooth ramp of the rate up to ``rate``. In load mode
(``[clamps] load_N``) the top clamp is a rigid plate that slides along z under
the load and the rods' axial reactions, still holding every rod's end in rotation
and laterally; the table then gains its distance L and the contraction.

Physics choices (measured with PyElastica 1.0.0)
------------------------------------------------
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
  PyElastica's own ``RodRodContact``, tried first, gained energy after contact.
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

Modules
-------
This module holds the settings, the set-up, :func:`simulate` and the model side
(:func:`model_series`, :func:`model_residuals`); the rest is re-exported here:
:mod:`geomtrack.rods_kernels` (the compiled loops), :mod:`geomtrack.rods_contact`
(gaps and contact length), :mod:`geomtrack.rods_elastica` (the PyElastica
classes) and :mod:`geomtrack.rods_table` (:class:`RodsResult` and its CSV).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import asdict, dataclass

import numpy as np

from .curves import model_curves_rad
from .comparison import REF_RODS_FULL, REF_RODS_TWIST_STRETCH, residual
from .rods_contact import contact_length, node_segment_gaps
from .rods_elastica import elastica_classes
from .rods_kernels import warm_up
from .rods_table import (COLUMNS, OPTIONAL, RodsError, RodsResult, read_rods_csv,
                         write_rods_csv)
from .units import M_PER_MM, MJ_PER_J, MM_PER_M, NMM_PER_NM, PA_PER_MPA

__all__ = ["RodsError", "RodSettings", "RodGeometry", "RodsResult", "rod_geometry",
           "clamp_angle", "clamp_rate", "node_segment_gaps", "contact_length",
           "axial_force_at_rest", "simulate", "write_rods_csv", "read_rods_csv",
           "require_pyelastica", "COLUMNS", "OPTIONAL", "RodsSeries", "model_series",
           "model_residuals", "MODELS"]

INSTALL_HINT = ("PyElastica is not installed: pip install 'geomtrack[rods]' "
                "(or, in a source tree, pip install '.[rods]')")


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
    """The rods of a scene at theta = 0, in SI units.

    Attributes
    ----------
    positions : (n_rods, 3, n + 1) ndarray of float, m
        Node positions of the rods (a pair: rod a at x = +W/2, rod b at -W/2; a ring
        of n_rods: rod k at angle 2 pi k / n_rods on the circle of diameter W),
        stretched to the clamp distance L.
    relaxed_length : float, m
        L0, the rods' rest length.
    radius : float, m
        R0, the relaxed radius (PyElastica shrinks it as sqrt(L0/L) on stretch).
    youngs_modulus, shear_modulus : float, Pa
        E = 3 mu and G = mu.
    separation, distance : float, m
        W and L. In load mode L is the rods' own untwisted clamp distance under the
        load (PyElastica's stretch law, :func:`axial_force_at_rest`), where the
        sliding clamp starts at rest.
    load : float or None, N
        The load on the sliding top clamp, or None at fixed distance.
    """
    positions: np.ndarray
    relaxed_length: float
    radius: float
    youngs_modulus: float
    shear_modulus: float
    separation: float
    distance: float
    load: float | None = None

    @property
    def stretch(self):
        """lambda0 = L / L0."""
        return self.distance / self.relaxed_length

    @property
    def count(self):
        """Number of rods."""
        return self.positions.shape[0]


def rod_geometry(scene, *, elements=100):
    """Set-up of the scene's rods: straight, stretched, clamped at z = 0 and L.

    Parameters
    ----------
    scene : geomtrack.Scene
        ``filament.count`` rods (2 to 6) with their axes on a circle of diameter W
        at both clamps (for a pair, W is the centre-to-centre separation), as in
        ``geomtrack.model.FilamentBundle``. In load mode (``clamps.load_N``) L is
        where the rods' linear stretch law carries the load untwisted.
    elements : int
        Elements per rod.

    Returns
    -------
    geometry : RodGeometry

    Raises
    ------
    RodsError
        ``elements`` is not a whole number >= 10, or the load is beyond what the
        rods' stretch law can carry (F / (n E A0) >= 1).
    """
    if isinstance(elements, bool) or not isinstance(elements, int) or elements < 10:
        raise RodsError(f"elements = {elements!r}: expected a whole number >= 10")
    R0 = scene.filament.radius_mm * M_PER_MM
    L0 = scene.filament.relaxed_length_mm * M_PER_MM
    mu = scene.filament.shear_modulus_MPa * PA_PER_MPA
    W = scene.clamps.separation_mm * M_PER_MM
    n_rods = int(scene.filament.count)
    load = scene.clamps.load_N
    if load is None:
        L = scene.clamps.distance_mm * M_PER_MM
    else:
        # per rod N = E A0 (lambda - 1) / lambda: lambda = 1 / (1 - N / (E A0))
        strain = float(load) / (n_rods * 3 * mu * math.pi * R0 ** 2)
        if not 0 < strain < 1:
            raise RodsError(f"clamps.load_N = {load!r}: the rods' linear stretch law "
                            f"cannot carry it (load / (n E A0) = {strain:.3g}, expected "
                            "below 1)")
        L = L0 / (1 - strain)
        load = float(load)
    z = np.linspace(0.0, L, elements + 1)
    pos = np.zeros((n_rods, 3, elements + 1))
    if n_rods == 2:
        # written out: cos/sin of pi would put rod b a rounding error off the x axis
        pos[0, 0] = +W / 2
        pos[1, 0] = -W / 2
    else:
        phi = 2 * math.pi * np.arange(n_rods) / n_rods
        pos[:, 0] = (W / 2 * np.cos(phi))[:, None]
        pos[:, 1] = (W / 2 * np.sin(phi))[:, None]
    pos[:, 2] = z
    return RodGeometry(positions=pos, relaxed_length=L0, radius=R0,
                       youngs_modulus=3 * mu, shear_modulus=mu, separation=W, distance=L,
                       load=load)


def axial_force_at_rest(geometry):
    """Tension of the untwisted rods, all of them, N.

    Returns
    -------
    cosserat : float
        PyElastica's linear law, n E A0 (lambda - 1) / lambda (n rods).
    neo_hookean : float
        Eq. (sig_N) times the relaxed area, n mu A0 (lambda - lambda^-2).
    """
    lam = geometry.stretch
    A0 = math.pi * geometry.radius ** 2
    n = geometry.count
    cosserat = n * geometry.youngs_modulus * A0 * (lam - 1) / lam
    neo = n * geometry.shear_modulus * A0 * (lam - lam ** -2)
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
def simulate(scene, *, turns=3.0, elements=100, rate=5.0, dt=5e-6, damping=200.0,
             filter_order=5, contact_stiffness=2e7, contact_damping=0.1, density=1100.0,
             ramp_time=0.05, step_deg=1.0, progress=True):
    """Twist the scene's filaments as Cosserat rods and record the clamp reactions.

    Parameters
    ----------
    scene : geomtrack.Scene
        Filaments (R0, L0, mu, ``count``: a pair or a ring of 3 to 6, see
        :func:`rod_geometry`) and clamps (W, and L or the load); the twist protocol
        of the scene is not used: the run goes from 0 to ``turns`` turns. Every pair
        of rods has the penalty contact. In load mode (``clamps.load_N``) the top
        clamp is a rigid plate holding every rod's end, still in rotation and
        laterally, free along the axis: its position is a dynamic degree of
        freedom under the load and the rods' axial reactions
        (:class:`geomtrack.rods_elastica.ClampPlate`), of the rods' total mass and
        damped by the rods' ``damping``, starting at rest at the rods' untwisted
        length under the load.
    turns, elements, rate, dt, damping, filter_order, contact_stiffness,
    contact_damping, density, ramp_time, step_deg
        See :class:`RodSettings` (SI units: rad/s, s, 1/s, N/m^2, kg/m^3, degrees).
    progress : bool
        Show a tqdm progress bar (on standard error).

    Returns
    -------
    result : RodsResult
        One row per ``step_deg`` of twist from 0, in degrees, N mm, N and mm. In
        load mode also the clamp distance L and the contraction (the untwisted L
        under the load minus L), both mm; ``meta`` then holds ``load_N`` and, for a
        ring, ``count``.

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
    PairClamps, SlidingClamps, PenaltyContact, Recorder = elastica_classes(elastica)
    from .rods_elastica import ClampPlate
    geo = rod_geometry(scene, elements=settings.elements)

    class Pair(BaseSystemCollection, Constraints, Contact, Damping, CallBacks):
        pass

    sim = Pair()
    rods = []
    for k in range(geo.count):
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

    plate = None
    if geo.load is not None:
        plate = ClampPlate(geo.distance, mass=float(sum(np.sum(r.mass) for r in rods)),
                           load=geo.load, damping=settings.damping, dt=settings.dt,
                           rods=rods)
    for rod in rods:
        if plate is None:
            sim.constrain(rod).using(PairClamps, constrained_position_idx=(0, -1),
                                     constrained_director_idx=(0, -1), angle=angle,
                                     rate=rate_fn)
        else:
            sim.constrain(rod).using(SlidingClamps, constrained_position_idx=(0, -1),
                                     constrained_director_idx=(0, -1), angle=angle,
                                     rate=rate_fn, plate=plate)
        sim.dampen(rod).using(AnalyticalLinearDamper,
                              uniform_damping_constant=settings.damping,
                              time_step=settings.dt)
        if settings.filter_order:
            sim.dampen(rod).using(LaplaceDissipationFilter,
                                  filter_order=settings.filter_order)
    for i in range(geo.count):
        for j in range(i + 1, geo.count):
            sim.detect_contact_between(rods[i], rods[j]).using(
                PenaltyContact, k=settings.contact_stiffness,
                zeta=settings.contact_damping)

    # the step that first reaches each recorded angle
    n_rows = int(math.floor(360.0 * settings.turns / settings.step_deg + 1e-9)) + 1
    targets = np.radians(settings.step_deg * np.arange(n_rows))
    t_grid = np.arange(settings.n_steps + 1) * settings.dt
    steps = np.searchsorted(clamp_angle(t_grid, rate=rate_, ramp_time=ramp),
                            targets - 1e-12)
    steps = np.maximum(steps, 1).tolist()
    rows = []
    sim.collect_diagnostics(tuple(rods)).using(Recorder, steps=steps, rows=rows,
                                               damping=settings.damping, plate=plate)
    sim.finalize()

    warm_up()  # compile the kernels now, so that the wall time is the run's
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
            if not all(np.isfinite(rod.position_collection).all() for rod in rods):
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
            "R0_mm": geo.radius * MM_PER_M, "L0_mm": geo.relaxed_length * MM_PER_M,
            "W_mm": geo.separation * MM_PER_M, "L_mm": geo.distance * MM_PER_M,
            "contact": "frictionless node-to-segment penalty",
            "torque": "clamp reaction, (r x F)_z + C_z over both rods",
            "steps": last, "wall_time_s": round(wall, 2),
            "step_time_us": round(step_us, 1)}
    load_cols = {}
    if geo.count != 2:
        meta["count"] = geo.count
        meta["contact"] += ", every pair of rods"
        meta["torque"] = meta["torque"].replace("both rods", "every rod")
    if plate is not None:
        meta["load_N"] = geo.load
        meta["clamp_mass_kg"] = plate.mass
        meta["top_clamp"] = ("rigid plate sliding along the axis under load_N, held "
                             "in rotation and laterally; L_mm is its untwisted distance "
                             "under the load (the rods' stretch law)")
        load_cols = {"clamp_distance_mm": data[:, 8] * MM_PER_M,
                     "contraction_mm": (geo.distance - data[:, 8]) * MM_PER_M}
    return RodsResult(theta_deg=theta, torque_top_Nmm=data[:, 1] * NMM_PER_NM,
                      torque_bottom_Nmm=data[:, 2] * NMM_PER_NM, axial_force_N=data[:, 3],
                      L_B_mm=data[:, 4] * MM_PER_M, min_gap_mm=data[:, 5] * MM_PER_M,
                      kinetic_energy_mJ=data[:, 6] * MJ_PER_J,
                      drag_torque_Nmm=data[:, 7] * NMM_PER_NM, meta=meta, **load_cols)


# --- against the model -------------------------------------------------------------
def _models():
    """Model variant -> (energy terms, residual table label)."""
    import geomtrack.model as model

    return {"full": (model.TERMS, REF_RODS_FULL),
            "twist+stretch": (("twist", "stretch"), REF_RODS_TWIST_STRETCH)}


#: The model variants set against the rods: the full model (every term of
#: ``geomtrack.model.TERMS``) and twist + stretch only.
MODELS = ("full", "twist+stretch")


@dataclass(frozen=True)
class RodsSeries:
    """The rods' and the model's values of one quantity, row by row, for drawing.

    Attributes
    ----------
    quantity : {"torque", "L_B"}
    model : {"full", "twist+stretch"}
    unit : str
        ``"N mm"`` or ``"mm"``.
    theta_deg : (K,) ndarray of float, degrees
        The rows kept: a finite rods value (and, with ``after_contact_only``,
        contact on both sides).
    rods, predicted : (K,) ndarray of float, in ``unit``
        The rods' value (top clamp for the torque) and the model's.
    """
    quantity: str
    model: str
    unit: str
    theta_deg: np.ndarray
    rods: np.ndarray
    predicted: np.ndarray


def model_series(result, scene, *, after_contact_only=False):
    """The model's torque and L_B beside a rod simulation, row by row.

    Parameters
    ----------
    result : RodsResult
        From :func:`simulate` or :func:`read_rods_csv`.
    scene : geomtrack.Scene
        The scene the rods were run for (its pair or bundle and, in load mode, its
        load feed ``model.solve``).
    after_contact_only : bool
        Keep only the rows where both rods and model are in contact.

    Returns
    -------
    series : list of RodsSeries
        Torque and L_B for the full model and for twist + stretch only
        (``model.solve(..., terms=("twist", "stretch"))``), in that order.
    """
    pair = scene.pair()
    th = np.radians(result.theta_deg)
    out = []
    for name, (terms, _) in _models().items():
        c = model_curves_rad(pair, th, theta_deg=result.theta_deg, terms=terms,
                             **scene.solve_options())
        keep = np.isfinite(result.torque_Nmm)
        if after_contact_only:
            keep &= (result.min_gap_mm <= 0) & (th >= c.solution.theta_c)
        for quantity, unit, rods, pred in (
                ("torque", "N mm", result.torque_Nmm, c.torque_Nmm),
                ("L_B", "mm", result.L_B_mm, c.L_B_mm)):
            k = keep & np.isfinite(rods)
            out.append(RodsSeries(quantity=quantity, model=name, unit=unit,
                                  theta_deg=result.theta_deg[k], rods=rods[k],
                                  predicted=pred[k]))
    return out


def model_residuals(result, scene, *, after_contact_only=False):
    """Model minus rods, as rows of the residual table.

    Parameters
    ----------
    result : RodsResult
    scene : geomtrack.Scene
    after_contact_only : bool
        Keep only the rows where both rods and model are in contact.

    Returns
    -------
    residuals : list of geomtrack.comparison.Residual
        One per :class:`RodsSeries` of :func:`model_series`, in its order:
        ``quantity`` ``"torque"`` (N mm) or ``"L_B"`` (mm), ``reference``
        ``geomtrack.comparison.REF_RODS_FULL`` or ``REF_RODS_TWIST_STRETCH``, and
        rms, mean and max_abs of ``predicted - rods`` (the model is what is checked).
    """
    labels = {name: ref for name, (_, ref) in _models().items()}
    rows = "rows where both are in contact" if after_contact_only else "every row"
    return [residual(s.quantity, labels[s.model], s.unit, s.theta_deg, s.predicted, s.rods,
                     note=f"model minus rods ({'top clamp, ' if s.quantity == 'torque' else ''}"
                          f"{rows} with a finite rods value)")
            for s in model_series(result, scene, after_contact_only=after_contact_only)]
