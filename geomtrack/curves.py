"""The model's curves for a scene, in lab units, written to CSV or HDF5.

The library side of ``geomtrack model``: :func:`model_curves` evaluates
:func:`model.solve` on a grid of twist angles and converts every column to the units
of the lab (mm, degrees, N mm, mJ); :func:`write_curves` writes them atomically (a
temporary file in the same folder, then a rename) and refuses to overwrite unless
asked; :func:`hysteresis_summary` gives the torque-control loop in the same units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import geomtrack.model as model

from .atomic import atomic_path

__all__ = ["CurvesError", "COLUMNS", "Curves", "model_curves", "scene_curves",
           "write_curves", "read_curves_csv", "hysteresis_summary"]


class CurvesError(model.ModelError):
    """A request for model curves that cannot be met (bad range, unknown format...)."""


# name, unit, Solution attribute, factor from SI
COLUMNS = (
    ("theta_deg", "deg", "theta", 180.0 / math.pi),
    ("contact", "1 if the filaments touch, else 0", "contact", 1),
    ("L_B_mm", "mm", "L_B", 1e3),
    ("l_B", "L_B / L", "l_B", 1.0),
    ("R_mm", "mm", "R", 1e3),
    ("stretch", "lambda", "stretch", 1.0),
    ("helix_angle_deg", "deg", "helix_angle", 180.0 / math.pi),
    ("curvature_per_mm", "1/mm", "curvature", 1e-3),
    ("torque_Nmm", "N mm", "torque", 1e3),
    ("energy_mJ", "mJ", "energy", 1e3),
    ("E_twist_mJ", "mJ", "E_twist", 1e3),
    ("E_stretch_mJ", "mJ", "E_stretch", 1e3),
    ("E_bend_mJ", "mJ", "E_bend", 1e3),
    ("E_contact_mJ", "mJ", "E_contact", 1e3),
)


@dataclass(frozen=True)
class Curves:
    """Model curves in lab units.

    Attributes
    ----------
    columns : dict of str to (N,) ndarray, keyed by the names of :data:`COLUMNS`
    units : dict of str to str
    meta : dict of str to str or float: theta_c_deg, radius, terms, bending_filaments,
        the parameters (mm, MPa) and how the torque was obtained
    """

    columns: dict
    units: dict
    meta: dict


def model_curves(pair, theta_deg, *, radius="consistent", bending_filaments=2,
                 terms=model.TERMS):
    """Evaluate the model at the given angles and convert to lab units.

    Parameters
    ----------
    pair : model.FilamentPair (SI)
    theta_deg : (N,) array_like, degrees
    radius, bending_filaments, terms : as for :func:`model.solve`

    Returns
    -------
    Curves
    """
    theta_deg = np.asarray(theta_deg, dtype=float).ravel()
    sol = model.solve(pair, np.radians(theta_deg), radius=radius,
                      bending_filaments=bending_filaments, terms=terms)
    cols, units = {}, {}
    for name, unit, attr, factor in COLUMNS:
        v = getattr(sol, attr)
        cols[name] = v.astype(np.int8) if attr == "contact" else v * factor
        units[name] = unit
    cols["theta_deg"] = theta_deg        # exactly the requested angles
    meta = {"theta_c_deg": math.degrees(sol.theta_c),
            "R0_mm": pair.R0 * 1e3, "L0_mm": pair.L0 * 1e3, "L_mm": pair.L * 1e3,
            "W_mm": pair.W * 1e3, "mu_MPa": pair.mu * 1e-6,
            "model": "elasto-geometric model, Chopin, Biswas & Kudrolli, PRE 109, "
                     "025003 (2024)"}
    meta.update(sol.provenance())
    meta["bending_filaments"] = (f"{bending_filaments} (" + (
        "both filaments" if bending_filaments == 2 else "one filament, the paper's "
        "eq. (Eb) verbatim") + ")")
    return Curves(cols, units, meta)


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
                          bending_filaments=bending_filaments, terms=terms)
    if scene.path is not None:
        curves.meta["scene"] = str(scene.path)
    return curves


def write_curves(curves, path, *, force=False):
    """Write curves to ``.csv`` (header with units and provenance) or ``.h5``/``.hdf5``.

    Parameters
    ----------
    curves : Curves
    path : path-like, ending in .csv, .h5 or .hdf5
    force : bool
        Overwrite an existing file. Without it an existing file is an error.

    Notes
    -----
    CSV: lines starting with ``#`` give ``key = value`` provenance and the units, then
    one header line of column names, then one row per angle (17 significant digits).
    HDF5: one dataset per column at the root, each with a ``unit`` attribute; the
    provenance as attributes of the root.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".h5", ".hdf5"):
        raise CurvesError(f"output {str(path)!r}: expected a file name ending in .csv, "
                          ".h5 or .hdf5")
    names = [c[0] for c in COLUMNS]

    def write_csv(tmp):
        with open(tmp, "w", newline="") as f:
            f.write("# geomtrack model curves\n")
            for k, v in curves.meta.items():
                f.write(f"# {k} = {v}\n")
            f.write("# units: " + ", ".join(f"{n} [{curves.units[n]}]" for n in names)
                    + "\n")
            f.write(",".join(names) + "\n")
            data = np.column_stack([curves.columns[n].astype(float) for n in names])
            fmt = ["%.17g"] * len(names)
            fmt[names.index("contact")] = "%d"
            np.savetxt(f, data, delimiter=",", fmt=fmt)

    def write_h5(tmp):
        import h5py

        with h5py.File(tmp, "w") as f:
            for n in names:
                d = f.create_dataset(n, data=curves.columns[n])
                d.attrs["unit"] = curves.units[n]
            for k, v in curves.meta.items():
                f.attrs[k] = v
            f.attrs["columns"] = ",".join(names)

    with atomic_path(path, force=force) as tmp:
        (write_csv if suffix == ".csv" else write_h5)(tmp)
    return path


def read_curves_csv(path):
    """Read a CSV written by :func:`write_curves`: (columns dict, meta dict of str)."""
    meta, header, rows = {}, None, []
    with open(path) as f:
        for line in f:
            if line.startswith("#"):
                k, sep, v = line[1:].strip().partition(" = ")
                if sep:
                    meta[k] = v
                continue
            if header is None:
                header = line.strip().split(",")
                continue
            rows.append([float(x) for x in line.split(",")])
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {h: data[:, i] for i, h in enumerate(header)}, meta


def hysteresis_summary(pair, *, radius="consistent", bending_filaments=2,
                       terms=model.TERMS):
    """The torque-control hysteresis figures in N mm, degrees and mJ.

    Returns
    -------
    summary : dict
        ``loop`` (bool) and, when there is a loop, ``M_peak_Nmm``, ``theta_peak_deg``,
        ``M_min_Nmm``, ``theta_min_deg``, ``theta_jump_up_deg``,
        ``theta_jump_down_deg``, ``area_mJ``; always ``theta_c_deg``.
    """
    h = model.hysteresis(pair, radius=radius, bending_filaments=bending_filaments,
                         terms=terms)
    out = {"loop": h.loop, "theta_c_deg": math.degrees(h.theta_c)}
    if h.loop:
        out.update(M_peak_Nmm=h.M_peak * 1e3, theta_peak_deg=math.degrees(h.theta_peak),
                   M_min_Nmm=h.M_min * 1e3, theta_min_deg=math.degrees(h.theta_min),
                   theta_jump_up_deg=math.degrees(h.theta_jump_up),
                   theta_jump_down_deg=math.degrees(h.theta_jump_down),
                   area_mJ=h.area * 1e3)
    return out
