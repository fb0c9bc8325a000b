"""The model in lab units: the one place the SI model becomes mm, degrees, N mm and mJ.

:func:`model_curves` evaluates :func:`model.solve` on a grid of twist angles and
converts every column to the units of the lab; :func:`closed_form_curves` does the
same for the Hookean closed forms of :mod:`model.hookean`; both take a ring bundle
(``model.FilamentBundle``) like a pair, and :func:`model_curves` the load mode
(``load=F``, N: the sliding clamp free, its distance ``L_mm`` and ``contraction_mm``
the model's). :func:`twisted_string_contraction` is the kinematic formula of a
twisted string, set against the load mode's contraction. The command line
(``geomtrack model``), the comparison, the presets and the report all take the
model from here. :func:`write_curves` writes curves atomically to a plain CSV with
a JSON sidecar or to HDF5 (the format from the extension) and refuses to overwrite
unless asked; :func:`hysteresis_summary` gives the torque-control loop in the same
units.

Unit factors, from the model's SI to the lab's: :data:`MM_PER_M`,
:data:`NMM_PER_NM`, :data:`MJ_PER_J`, :data:`DEG_PER_RAD` (those of
:mod:`geomtrack.units`, importable from here too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import geomtrack.model as model

from .atomic import (atomic_path, check_writable, hdf5_for_writing, output_format,
                     write_errors)
from .tables import read_table, write_table
from .units import DEG_PER_RAD, MJ_PER_J, MM_PER_M, MPA_PER_PA, NMM_PER_NM

__all__ = ["CurvesError", "COLUMNS", "Curves", "model_curves", "model_curves_rad",
           "closed_form_curves", "twisted_string_contraction",
           "scene_curves", "write_curves", "read_curves_csv", "hysteresis_summary",
           "contact_angle_deg",
           "MM_PER_M", "NMM_PER_NM", "MJ_PER_J", "DEG_PER_RAD"]



class CurvesError(model.ModelError):
    """A request for model curves that cannot be met (bad range, unknown format...)."""


# name, unit, Solution attribute, factor from SI
COLUMNS = (
    ("theta_deg", "deg", "theta", DEG_PER_RAD),
    ("contact", "1 if the filaments touch, else 0", "contact", 1),
    ("L_B_mm", "mm", "L_B", MM_PER_M),
    ("l_B", "L_B / L", "l_B", 1.0),
    ("R_mm", "mm", "R", MM_PER_M),
    ("stretch", "lambda", "stretch", 1.0),
    ("helix_angle_deg", "deg", "helix_angle", DEG_PER_RAD),
    ("curvature_per_mm", "1/mm", "curvature", 1 / MM_PER_M),
    ("torque_Nmm", "N mm", "torque", NMM_PER_NM),
    ("L_mm", "mm, clamp distance", "L", MM_PER_M),
    ("axial_force_N", "N, on the turned clamp (dE/dL at fixed twist)", "axial_force", 1.0),
    ("contraction_mm", "mm, untwisted clamp distance under the load minus L (0 at fixed "
                       "distance: the clamp does not move)", "contraction", MM_PER_M),
    ("helix_radius_mm", "mm, radius of the helices' centre lines (R for a pair in contact, "
                        "R/sin(pi/n) for a ring of n; 0 before contact)", "helix_radius",
     MM_PER_M),
    ("energy_mJ", "mJ", "energy", MJ_PER_J),
    # from the model's list of terms, so that a term it gains or renames has its column
    *((f"E_{term}_mJ", "mJ", f"E_{term}", MJ_PER_J) for term in model.TERMS),
    # energy_mJ is their sum plus this: under a load, the load's potential energy
    ("E_load_mJ", "mJ, the load's potential energy, load x contraction (0 at fixed distance)",
     "E_load", MJ_PER_J),
)
#: The extra column of ``model_curves(..., with_closed_form=True)``.
CLOSED_FORM_COLUMN = ("L_B_closed_mm", "mm, closed form eq. (LB), frozen radius")


@dataclass(frozen=True)
class Curves:
    """Model curves in lab units; every column has shape (N,).

    Each column is also an attribute (``curves.L_B_mm`` is
    ``curves.columns["L_B_mm"]``).

    Attributes
    ----------
    columns : dict of str to (N,) ndarray
        Keyed by the names of :data:`COLUMNS` (``contact`` is bool) and, when asked
        for, ``L_B_closed_mm`` (:data:`CLOSED_FORM_COLUMN`); the closed-form curves
        hold only the columns their formulas give.
    units : dict of str to str
    meta : dict of str to str or float
        theta_c_deg, radius, terms, bending_filaments, the parameters (mm, MPa) and
        how the torque was obtained: what the files record.
    theta_c_deg : float, contact angle of this radius mode, degrees
    radius : {"consistent", "frozen"}
    terms : tuple of str, energy terms of eq. (Etot) included
    bending_filaments : {1, 2}
    energy_fractions : dict of (N,) ndarray
        E_i / E_tot per term (``model.energy_fractions``), NaN where E_tot = 0.
    solution : model.Solution or None
        The SI solution the columns were converted from (None for the closed
        forms), for callers that need the model's own numbers bit for bit.
    """

    columns: dict
    units: dict
    meta: dict
    theta_c_deg: float = math.nan
    radius: str = "consistent"
    terms: tuple = model.TERMS
    bending_filaments: int = 2
    energy_fractions: dict = field(default_factory=dict)
    solution: object = field(default=None, repr=False)

    def __getattr__(self, name):
        # only called when normal lookup fails: the columns as attributes
        columns = self.__dict__.get("columns")
        if columns is not None and name in columns:
            return columns[name]
        raise AttributeError(f"Curves has no attribute or column {name!r}")

    def fractions(self):
        """Energy fractions E_i / E_tot: dict of (N,) arrays keyed ``twist, stretch,
        bend, contact``, NaN where E_tot = 0."""
        return self.energy_fractions


def _meta(pair, theta_c, sol_provenance, bending_filaments, load=None):
    meta = {"theta_c_deg": math.degrees(theta_c),
            "R0_mm": pair.R0 * MM_PER_M, "L0_mm": pair.L0 * MM_PER_M,
            "L_mm": pair.L * MM_PER_M, "W_mm": pair.W * MM_PER_M,
            "mu_MPa": pair.mu * MPA_PER_PA,
            "model": "elasto-geometric model, Chopin, Biswas & Kudrolli, PRE 109, "
                     "025003 (2024)"}
    # (a pair at fixed distance records what it always did)
    if isinstance(pair, model.FilamentBundle):
        meta["filaments"] = pair.n
    if load is not None:
        meta["load_N"] = float(load)
        meta["L_mm_means"] = "untwisted clamp distance under the load (L_u)"
    meta.update(sol_provenance)
    meta["bending_filaments"] = (f"{bending_filaments} (" + (
        "both filaments" if bending_filaments == 2 else "one filament, the paper's "
        "eq. (Eb) verbatim") + ")")
    return meta


def _angles(theta_deg):
    if isinstance(theta_deg, (str, bytes, dict)) or theta_deg is None:
        raise TypeError(f"theta_deg is a {type(theta_deg).__name__}: expected an array "
                        "of angles in degrees")
    return np.asarray(theta_deg, dtype=float).ravel()


def _check_pair(pair, *, bundles=True):
    kinds = (model.FilamentPair, model.FilamentBundle) if bundles else model.FilamentPair
    if not isinstance(pair, kinds):
        raise TypeError(f"pair is a {type(pair).__name__}: expected a "
                        "geomtrack.model.FilamentPair"
                        + (" or FilamentBundle" if bundles else ""))


def model_curves(pair, theta_deg, *, load=None, radius="consistent", bending_filaments=2,
                 terms=model.TERMS, tol=1e-14, with_closed_form=False):
    """Evaluate the model at the given angles and convert to lab units.

    Parameters
    ----------
    pair : model.FilamentPair or model.FilamentBundle (SI)
    theta_deg : (N,) array_like, degrees
    load : float, optional, keyword-only
        N, a prescribed load on the sliding clamp (``model.solve(load=)``): the
        clamp distance ``L_mm`` then follows the twist and ``contraction_mm`` is the
        untwisted distance under the load minus it. None: fixed distance, L_mm the
        pair's L and contraction_mm 0.
    radius, bending_filaments, terms, tol : as for :func:`model.solve`
    with_closed_form : bool
        Also the column ``L_B_closed_mm``: the bundle length of the closed form,
        eq. (LB) (frozen radius, twist and stretch only), mm. A pair at fixed
        distance only (a :class:`CurvesError` otherwise: the closed form is the
        pair's at fixed distance).

    Returns
    -------
    Curves
        ``theta_deg`` is exactly the angles asked for; ``contact`` is bool.
    """
    theta_deg = _angles(theta_deg)
    return model_curves_rad(pair, np.radians(theta_deg), theta_deg=theta_deg, load=load,
                            radius=radius, bending_filaments=bending_filaments, terms=terms,
                            tol=tol, with_closed_form=with_closed_form)


def model_curves_rad(pair, theta, *, theta_deg=None, load=None, radius="consistent",
                     bending_filaments=2, terms=model.TERMS, tol=1e-14,
                     with_closed_form=False):
    """:func:`model_curves` for angles held in radians (solved at exactly ``theta``).

    Parameters
    ----------
    pair : model.FilamentPair or model.FilamentBundle (SI)
    theta : (N,) array_like, rad
    theta_deg : (N,) array_like, degrees, optional
        The ``theta_deg`` column (default ``np.degrees(theta)``).
    load, radius, bending_filaments, terms, tol, with_closed_form : as for
        :func:`model_curves`

    Returns
    -------
    Curves
    """
    _check_pair(pair)
    theta = _angles(theta)
    theta_deg = np.degrees(theta) if theta_deg is None else _angles(theta_deg)
    if with_closed_form and (load is not None or not isinstance(pair, model.FilamentPair)):
        raise CurvesError("with_closed_form: eq. (LB) is the closed form of a pair at fixed "
                          "distance, not of " + ("a load mode" if load is not None else
                                                 f"a ring of {pair.n} filaments"))
    sol = model.solve(pair, theta, load=load, radius=radius,
                      bending_filaments=bending_filaments, terms=terms, tol=tol)
    cols, units = {}, {}
    for name, unit, attr, factor in COLUMNS:
        v = getattr(sol, attr)
        if attr == "contraction" and v is None:
            v = np.zeros(theta.shape)    # fixed distance: the clamp does not move
        if attr == "helix_radius" and v is None:
            v = np.where(sol.contact, sol.R, 0.0)    # a pair: the helix radius is R
        v = np.asarray(v)
        cols[name] = v.astype(bool) if attr == "contact" else v * factor
        units[name] = unit
    cols["theta_deg"] = theta_deg        # exactly the requested angles
    if with_closed_form:
        name, unit = CLOSED_FORM_COLUMN
        L_B, _ = model.hookean.bundle_after_contact(pair, theta)  # eq. (LB)
        cols[name] = np.asarray(L_B, dtype=float) * MM_PER_M
        units[name] = unit
    return Curves(cols, units, _meta(pair, sol.theta_c, sol.provenance(), bending_filaments,
                                     load=sol.load),
                  theta_c_deg=math.degrees(sol.theta_c), radius=str(sol.radius),
                  terms=tuple(sol.terms), bending_filaments=int(sol.bending_filaments),
                  energy_fractions={k: np.asarray(v, dtype=float)
                                    for k, v in model.energy_fractions(sol).items()},
                  solution=sol)


def closed_form_curves(pair, theta_deg):
    """The Hookean closed forms at the given angles, in lab units.

    Parameters
    ----------
    pair : model.FilamentPair (SI)
    theta_deg : (N,) array_like, degrees, increasing from 0

    Returns
    -------
    Curves
        Columns ``theta_deg, contact, L_B_mm, l_B, torque_Nmm, energy_mJ`` only;
        radius ``"frozen"``, terms twist and stretch.

    Notes
    -----
    The torque is the neo-Hookean straight-filament torque before contact and eq.
    (torque_analin_aftercontact) with its 6 (dL/L0) Dq term kept after it, l_B =
    Dq/(Dq + Dw) (eq. LB), and the energy the trapezoid rule on the torque
    (:func:`model.energy_from_torque`): cheap, and only as good as the Hookean
    limit (small pre-stretch and twist).
    """
    _check_pair(pair, bundles=False)
    theta_deg = _angles(theta_deg)
    theta = np.radians(theta_deg)
    thc = model.theta_c(pair, radius="frozen")
    after = theta > thc
    M = np.where(after, model.hookean.torque_after_contact_hookean(pair, np.where(
        after, theta, thc), keep_dq=True), model.hookean.torque_before_contact(pair, theta))
    L_B, _ = model.hookean.bundle_after_contact(pair, np.where(after, theta, thc))
    lb = np.where(after, L_B / pair.L, 0.0)
    E = np.asarray(model.energy_from_torque(theta, M))
    cols = {"theta_deg": theta_deg, "contact": np.asarray(after, dtype=bool),
            "L_B_mm": np.where(after, L_B, 0.0) * MM_PER_M, "l_B": np.asarray(lb, dtype=float),
            "torque_Nmm": np.asarray(M, dtype=float) * NMM_PER_NM, "energy_mJ": E * MJ_PER_J}
    units = {n: u for n, u, _, _ in COLUMNS if n in cols}
    prov = {"radius": "frozen", "terms": "twist,stretch",
            "torque": "Hookean closed forms of model.hookean; energy by the trapezoid rule"}
    return Curves(cols, units, _meta(pair, thc, prov, 2), theta_c_deg=math.degrees(thc),
                  radius="frozen", terms=("twist", "stretch"), bending_filaments=2)


def scene_curves(scene, *, to_deg=1800.0, step_deg=1.0, radius="consistent",
                 bending_filaments=2, terms=model.TERMS):
    """Model curves for a scene from 0 to ``to_deg`` in steps of ``step_deg`` degrees.

    Parameters
    ----------
    scene : geomtrack.scene.Scene
    to_deg, step_deg : float, degrees; ``to_deg`` > 0, 0 < ``step_deg`` <= ``to_deg``
    radius, bending_filaments, terms : as for :func:`model.solve`

    Returns
    -------
    Curves
    """
    if not callable(getattr(scene, "pair", None)):
        raise TypeError(f"scene is a {type(scene).__name__}: expected a geomtrack Scene")
    for name, v in (("to_deg", to_deg), ("step_deg", step_deg)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise CurvesError(f"{name} = {v!r}: expected a positive angle in degrees")
    if step_deg > to_deg:
        raise CurvesError(f"step_deg = {step_deg!r} exceeds to_deg = {to_deg!r}: expected "
                          "a step no larger than the range")
    n = int(math.floor(to_deg / step_deg + 1e-9)) + 1
    if n > 10_000_001:
        raise CurvesError(f"{n} angles from to_deg = {to_deg!r} and step_deg = "
                          f"{step_deg!r}: expected at most 10 million")
    theta = step_deg * np.arange(n, dtype=float)
    curves = model_curves(scene.pair(), theta, radius=radius,
                          bending_filaments=bending_filaments, terms=terms,
                          **scene.solve_options())
    if scene.path is not None:
        curves.meta["scene"] = str(scene.path)
    return curves


def write_curves(curves, path, *, force=False):
    """Write curves to ``.csv`` (plain, JSON sidecar) or ``.h5``/``.hdf5``.

    Parameters
    ----------
    curves : Curves
    path : path-like, ending in .csv, .h5 or .hdf5
    force : bool
        Overwrite an existing file. Without it an existing file is an error.

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    TypeError
        ``curves`` is not a Curves.
    geomtrack.atomic.OutputError
        Any other extension; ``path`` is a folder or its folder is not writable;
        ``force`` would replace a file geomtrack did not write; the disk filled
        up while writing (the old file is then left as it was).

    Notes
    -----
    CSV: one header line of column names, then one row per angle (``repr``:
    every digit); the provenance (``curves.meta``) and the units in the sidecar
    ``curve.json`` beside ``curve.csv`` (:mod:`geomtrack.tables`). HDF5: one
    dataset per column at the root, each with a ``unit`` attribute; the
    provenance as attributes of the root.
    """
    if not isinstance(curves, Curves):
        raise TypeError(f"curves is a {type(curves).__name__}: expected a Curves")
    path = Path(path)
    fmt = output_format(path, what="output")
    names = list(curves.units)      # every column has its unit: a missing one is a KeyError

    if fmt == "csv":
        cols = {n: (curves.columns[n].astype(np.int8) if n == "contact" else
                    curves.columns[n]) for n in names}
        return write_table(path, cols, meta=curves.meta, units=curves.units, force=force)

    def write_h5(tmp):
        from . import __version__

        with hdf5_for_writing(tmp) as f:
            for n in names:
                v = curves.columns[n]
                d = f.create_dataset(n, data=v.astype(np.int8) if n == "contact" else v)
                d.attrs["unit"] = curves.units[n]
            for k, v in curves.meta.items():
                f.attrs[k] = v
            f.attrs["columns"] = ",".join(names)
            # every HDF5 file of the package says so: what --force may replace
            f.attrs.setdefault("geomtrack_version", __version__)

    check_writable(path, force=force)
    with write_errors(path, hdf5=True), atomic_path(path, force=force) as tmp:
        write_h5(tmp)
    return path


def read_curves_csv(path):
    """Read a CSV written by :func:`write_curves`: (columns dict, meta dict).

    The meta is the sidecar's (numbers as numbers, ``units`` among it); an
    older CSV with ``# key = value`` header lines is read too.
    """
    return read_table(path)


def hysteresis_summary(pair, *, load=None, radius="consistent", bending_filaments=2,
                       terms=model.TERMS):
    """The torque-control hysteresis figures in N mm, degrees and mJ.

    ``pair`` may be a ring bundle; ``load`` (N) a prescribed load on the sliding
    clamp (``model.hysteresis(load=)``), None at fixed distance.

    Returns
    -------
    summary : dict
        ``loop`` (bool) and, when there is a loop, ``M_peak_Nmm``, ``theta_peak_deg``,
        ``M_min_Nmm``, ``theta_min_deg``, ``theta_jump_up_deg``,
        ``theta_jump_down_deg``, ``area_mJ``; always ``theta_c_deg`` and
        ``M_before_contact_Nmm`` (the torque just before contact).
    """
    _check_pair(pair)
    h = model.hysteresis(pair, radius=radius, bending_filaments=bending_filaments,
                         terms=terms, **({} if load is None else {"load": load}))
    out = {"loop": h.loop, "theta_c_deg": math.degrees(h.theta_c),
           "M_before_contact_Nmm": float(h.M_before_contact) * NMM_PER_NM}
    if h.loop:
        out.update(M_peak_Nmm=h.M_peak * NMM_PER_NM, theta_peak_deg=math.degrees(h.theta_peak),
                   M_min_Nmm=h.M_min * NMM_PER_NM, theta_min_deg=math.degrees(h.theta_min),
                   theta_jump_up_deg=math.degrees(h.theta_jump_up),
                   theta_jump_down_deg=math.degrees(h.theta_jump_down),
                   area_mJ=h.area * MJ_PER_J)
    return out


def contact_angle_deg(pair, *, radius="frozen"):
    """The pair's contact angle of eq. (thetac), degrees, at its frozen radius
    R0/sqrt(L/L0) (or, with ``radius="consistent"``, the stretched one)."""
    _check_pair(pair, bundles=False)
    return math.degrees(model.theta_c(pair, radius=radius))


def twisted_string_contraction(theta_deg, L_s_mm, R_mm, *, n=2):
    """Contraction of a twisted string by the kinematic formula, mm.

    Parameters
    ----------
    theta_deg : (N,) array_like, degrees, twist angle
    L_s_mm : float, mm, the string's zero-twist length (the clamp distance at zero
        twist: in load mode the untwisted distance under the load, L_u)
    R_mm : float, mm, the filament radius (at zero twist: R0/sqrt(L_s/L0))
    n : int, keyword-only, filaments in the string (2: a pair; 3 to 6: a ring)

    Returns
    -------
    contraction : (N,) ndarray, mm, L_s - L with L = sqrt(L_s^2 - (theta r)^2);
        NaN where theta r > L_s (the formula has no length left)

    Notes
    -----
    The twisted-string actuator's kinematics: n inextensible strands of radius R
    touching from zero twist (W = 2R for a pair), wound on a helix of radius
    r = R/sin(pi/n) (r = R for the pair: each strand's centre line is R from the
    axis) over their whole length L_s. A strand's length is conserved, so unrolling
    the helix, L_s^2 = L^2 + (theta r)^2. Assumed: no stretch (mu -> infinity under
    the load), no thinning, no straight segments (the strands touch from the
    clamps), no bending or contact energy. ``model.solve(..., load=)`` of
    inextensible filaments touching from the start, stretch energy only, tends to it
    (docs/model_load.md, "Limits"); with separated clamps (W > 2R) the straight
    filaments shorten by the chord W sin(theta/2) before contact instead, which this
    formula does not describe.
    """
    th = np.radians(_angles(theta_deg))
    r = R_mm / (1.0 if n == 2 else math.sin(math.pi / n))
    q = L_s_mm * L_s_mm - (th * r) ** 2
    with np.errstate(invalid="ignore"):
        return np.where(q >= 0, L_s_mm - np.sqrt(np.where(q >= 0, q, 0.0)), np.nan)
