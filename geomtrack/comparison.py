"""Measured against modelled: the numbers behind ``geomtrack compare``.

A measurement (:class:`geomtrack.results.MeasureResult`, per frame: theta, contact,
L_B, R) and optionally a torque record are set against the elasto-geometric model of
:mod:`model` evaluated on the same angles, with no fit parameter: the model only knows
the scene (R0, L0, L, W, mu). Everything here is in lab units -- mm, degrees, N mm,
mJ -- and every array is indexed like the measurement's frames (or the torque
record's rows).

What is compared (Chopin, Biswas & Kudrolli, PRE 109, 025003, 2024):

* bundle length L_B versus theta against the full model (consistent radius) and the
  closed form of eq. (LB);
* helix radius R, and R/R_360, against R = R0/sqrt(lambda) of the model, eq. (R);
* the contact angle theta_c against the model's, eq. (thetac), in both radius modes;
* in load mode (``[clamps] load_N``: the sliding clamp free under a constant force),
  the contraction of the clamp distance against the model's and against the
  twisted-string kinematic formula (:func:`geomtrack.curves.twisted_string_contraction`);
* with a torque record: the torque M(theta) against the model's dE_tot/dtheta and the
  energy sum M dtheta (trapezoid) against the model's E_tot, eq. (Etot);
* with synthetic truth (:func:`geomtrack.synth.read_truth`): the measurement against
  the truth it was rendered from;
* with a Cosserat-rod simulation (:mod:`geomtrack.rods`, ``geomtrack rods``): the
  model's torque and L_B, full and twist + stretch only, against the rods' (model
  minus rods, :func:`geomtrack.rods.model_residuals`).

:func:`compare` returns a :class:`Comparison`; :mod:`geomtrack.report` draws it.
"""

from __future__ import annotations

import csv
import datetime as _dt
import functools
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .curves import (Curves, contact_angle_deg, hysteresis_summary, model_curves,
                     model_curves_rad, twisted_string_contraction)
from .errors import GeomtrackError
from .scene import LIMITS
from .tables import read_text
from .units import DEG_PER_RAD, MJ_PER_J, NMM_PER_NM, PA_PER_MPA

__all__ = ["CompareError", "Residual", "TorqueComparison",
           "TorqueControl", "Comparison", "TorqueRecord", "read_torque_csv",
           "read_torque_record", "residual",
           "torque_control", "compare",
           "REF_MODEL", "REF_FROZEN", "REF_CLOSED", "REF_TRUTH", "REF_KINEMATIC",
           "RodsComparison",
           "rods_comparison", "REF_RODS_FULL", "REF_RODS_TWIST_STRETCH"]

#: How the model's reference curve is labelled in tables and figures.
REF_MODEL = "model (consistent radius)"
REF_FROZEN = "model (frozen radius)"
REF_CLOSED = "closed form eq. (LB)"
REF_TRUTH = "synthetic truth"
#: The twisted-string kinematic formula of the contraction (load mode).
REF_KINEMATIC = "twisted-string kinematics"
#: The rods rows are model minus rods (the model is the prediction being checked),
#: for the full model and for twist + stretch only; the labels say so.
REF_RODS_FULL = "rods: full model - rods"
REF_RODS_TWIST_STRETCH = "rods: twist + stretch model - rods"


class CompareError(GeomtrackError, ValueError):
    """Inputs that cannot be compared: a bad torque file, mismatched truth, ..."""


# --------------------------------------------------------------------------
# Residuals
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Residual:
    """One row of the residual table: measured minus reference for one quantity.

    Attributes
    ----------
    quantity : str
        What is compared, e.g. ``"L_B"``, ``"R/R_360"``, ``"theta_c"``, ``"torque"``.
    reference : str
        What it is compared with, e.g. ``"model (consistent radius)"``.
    unit : str
        Unit of ``rms``, ``mean`` and ``max_abs`` (mm, %, deg, N mm, mJ).
    rms, mean, max_abs : float
        Root mean square, mean (the bias) and largest magnitude of measured minus
        reference over the ``n`` points used; NaN when ``n == 0``.
    theta_min_deg, theta_max_deg : float
        The range of twist angle the points cover, degrees.
    n : int
        Number of points (frames, or torque samples) used.
    note : str
        Which points were used, in words.
    """
    quantity: str
    reference: str
    unit: str
    rms: float
    mean: float
    max_abs: float
    theta_min_deg: float
    theta_max_deg: float
    n: int
    note: str = ""

    def as_dict(self):
        """The row as a plain dict (for CSV and JSON)."""
        return {"quantity": self.quantity, "reference": self.reference, "unit": self.unit,
                "rms": self.rms, "mean": self.mean, "max_abs": self.max_abs,
                "theta_min_deg": self.theta_min_deg, "theta_max_deg": self.theta_max_deg,
                "n": self.n, "note": self.note}


def residual(quantity, reference, unit, theta_deg, measured, expected, *, note=""):
    """Statistics of ``measured - expected`` over the points where both are finite.

    Parameters
    ----------
    quantity, reference, unit : str
        Labels of the row (see :class:`Residual`).
    theta_deg : (N,) array_like of float, degrees
        Twist angle of each point.
    measured, expected : (N,) array_like of float, in ``unit``
    note : str, optional
        Which points were used, in words.

    Returns
    -------
    Residual
    """
    theta = np.asarray(theta_deg, dtype=float).ravel()
    d = np.asarray(measured, dtype=float).ravel() - np.asarray(expected, dtype=float).ravel()
    if d.shape != theta.shape:
        raise CompareError(f"residual of {quantity}: {d.size} values for {theta.size} angles")
    use = np.isfinite(d) & np.isfinite(theta)
    d, theta = d[use], theta[use]
    if d.size == 0:
        nan = float("nan")
        return Residual(quantity, reference, unit, nan, nan, nan, nan, nan, 0, note)
    return Residual(quantity, reference, unit,
                    rms=float(np.sqrt(np.mean(d * d))), mean=float(np.mean(d)),
                    max_abs=float(np.max(np.abs(d))),
                    theta_min_deg=float(theta.min()), theta_max_deg=float(theta.max()),
                    n=int(d.size), note=note)


# --------------------------------------------------------------------------
# The torque record
# --------------------------------------------------------------------------
#: Names of the angle column (lower case, without spaces, "_" and "-").
ANGLE_NAMES = ("theta", "angle", "twist", "twistangle", "rotation", "rotationangle", "phi",
               "θ")
#: Names of the torque column.
TORQUE_NAMES = ("torque", "m", "moment", "tau", "τ")
#: Angle units, normalised (lower case; spaces, ".", "*", "·" removed), to degrees.
ANGLE_UNITS = {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "°": 1.0, "rad": DEG_PER_RAD,
               "radian": DEG_PER_RAD, "radians": DEG_PER_RAD, "turn": 360.0,
               "turns": 360.0, "rev": 360.0, "revs": 360.0, "revolution": 360.0,
               "revolutions": 360.0}
#: Torque units, normalised the same way, to N mm.
TORQUE_UNITS = {"nmm": 1.0, "nm": 1e3, "mnm": 1.0, "ncm": 10.0, "knm": 1e6, "knmm": 1e3,
                "µnm": 1e-3, "μnm": 1e-3, "unm": 1e-3, "mnmm": 1e-3}
_DEFAULT_UNITS = ("deg", "N mm")


@dataclass(frozen=True)
class TorqueRecord:
    """A torque record read from a file, in degrees and N mm; arrays of shape (N,).

    Attributes
    ----------
    theta_deg : twist angle of each sample, degrees, non-decreasing
    torque_Nmm : torque, N mm
    source : str, the file
    columns : (str, str), the header names (or positions) of the two columns read
    units : (str, str), the units they were read in, as written or assumed
    notes : tuple of str
        What was assumed (no header, a column without its unit, a decimal comma):
        shown as warnings by ``geomtrack compare``.
    """
    theta_deg: np.ndarray
    torque_Nmm: np.ndarray
    source: str
    columns: tuple
    units: tuple
    notes: tuple = ()


def _norm_name(text):
    return re.sub(r"[\s_\-]+", "", text.strip().lower())


def _norm_unit(text):
    u = text.strip().lower().replace("deg.", "deg")
    return re.sub(r"[\s.*·⋅×_\-]+", "", u)


def _split_header_cell(cell):
    """``(name, unit or None)`` of one header cell: ``theta (deg)``, ``M [N*mm]``,
    ``torque_Nmm``, ``angle_rad``, ``theta``..."""
    c = cell.strip()
    m = re.match(r"^(.*?)\s*[\(\[]\s*(.*?)\s*[\)\]]\s*$", c)
    if m:
        return m.group(1).strip(), m.group(2)
    m = re.match(r"^(.*?)\s+in\s+(.+)$", c, re.I)
    if m:
        return m.group(1).strip(), m.group(2)
    # a unit glued on with "_" or a space: the longest known unit wins
    for sep in ("_", " "):
        parts = c.split(sep)
        for k in range(1, len(parts)):
            name, unit = sep.join(parts[:k]), sep.join(parts[k:])
            u = _norm_unit(unit)
            if u in ANGLE_UNITS or u in TORQUE_UNITS:
                return name, unit
    # an angle or torque name with something else glued on: that is its unit
    m = re.match(r"^([^\s_]+)[\s_]+(.+)$", c)
    if m and _kind(m.group(1)) is not None and _kind(c) is None:
        return m.group(1), m.group(2)
    return c, None


def _kind(name):
    n = _norm_name(name)
    if n in ANGLE_NAMES:
        return "angle"
    if n in TORQUE_NAMES:
        return "torque"
    return None


def _unit_factor(kind, unit, column, where):
    table = ANGLE_UNITS if kind == "angle" else TORQUE_UNITS
    u = _norm_unit(unit)
    if u not in table:
        known = ("deg, rad, turns" if kind == "angle" else "N mm (Nmm, N*mm, N.mm, mN m), "
                 "N m (Nm), N cm")
        raise CompareError(f"{where}: column {column!r} has the unit {unit!r}, not an "
                           f"{'angle' if kind == 'angle' else 'torque'} unit geomtrack "
                           f"knows ({known}); give --torque-units (torque_units=)")
    return table[u]


def _cells(line, delim):
    if delim is None:   # whitespace; a bracketed unit stays with its name
        toks = re.findall(r"[\(\[][^\)\]]*[\)\]]|[^\s\(\[]+", line)
        out = []
        for t in toks:
            if t[0] in "([" and out:
                out[-1] += " " + t
            else:
                out.append(t)
        return out
    return [c.strip() for c in next(csv.reader([line], delimiter=delim))]


def _number(cell, decimal_comma):
    t = cell.strip()
    if decimal_comma:
        t = t.replace(",", ".")
    return float(t)


def _is_number(cell):
    try:
        float(cell.strip().replace(",", "."))
    except ValueError:
        return False
    return True


def _pick(cells, spec, kind, where):
    """Index of the column ``spec`` (a header name, or a 1-based position)."""
    if re.fullmatch(r"\d+", spec.strip()):
        i = int(spec) - 1
        if not 0 <= i < len(cells):
            raise CompareError(f"{where}: column {spec} asked for the {kind}, but the "
                               f"record has {len(cells)} column(s)")
        return i
    names = [c.strip() for c in cells]
    if spec.strip() in names:
        return names.index(spec.strip())
    lowered = [n.lower() for n in names]
    if spec.strip().lower() in lowered:
        return lowered.index(spec.strip().lower())
    raise CompareError(f"{where}: no column {spec!r} for the {kind}; the header names "
                       f"{', '.join(repr(n) for n in names)}")


def _parse_pair(text, what, where):
    if text is None:
        return None
    items = list(text) if isinstance(text, (list, tuple)) else str(text).split(",")
    items = [str(i).strip() for i in items]
    if len(items) != 2 or not all(items):
        raise CompareError(f"{where}: {what} = {text!r}: expected two comma-separated "
                           "entries, the angle's then the torque's")
    return items


#: The largest twist angle of a torque record, degrees: the scene's own bound.
_TWIST_LIMIT_DEG = LIMITS["twist.angle_deg"][1]


def read_torque_record(path, *, columns=None, units=None):
    """Read a torque record (angle and torque per sample) in whatever usual form.

    Parameters
    ----------
    path : path-like
        A text table. Delimiter: comma, semicolon, tab or whitespace (from the
        first line); ``#`` starts a comment; a UTF-8 byte order mark is ignored;
        with a semicolon, tab or whitespace delimiter a decimal comma is read too.
    columns : str or (str, str), optional
        ``"A,B"``: the angle's and the torque's column, by header name or by
        1-based position (``"1,2"``). Default: the header's angle column
        (``theta``, ``angle``, ``twist``, ``rotation``, ``phi``) and torque column
        (``torque``, ``M``, ``moment``, ``tau``), in any case; without a header
        the first two columns.
    units : str or (str, str), optional
        ``"deg,Nmm"``: the units of the two columns, overriding the header's.
        Default: the units the header names -- ``theta_deg``, ``angle (rad)``,
        ``torque [N*mm]``, ``M_mNm``, ``torque in N m``... (angles: deg, rad,
        turns; torques: N mm, N m, mN m, N cm, with or without ``*``, ``.`` or a
        space) -- and degrees and N mm for a column whose unit is not written
        (with a note).

    Returns
    -------
    TorqueRecord
        In degrees and N mm.

    Raises
    ------
    CompareError
        The file cannot be read, has no angle or torque column, a unit that is
        not known (the message names the column), a value that is not a finite
        number, an angle beyond +-1e7 degrees (the scene's range; in its unit
        converted), fewer than two rows, or decreasing angles; the message names
        the file, the line and the value. No row is ever left out.
    """
    p = Path(path)
    where = f"torque record {p}"
    text = read_text(p, what=where, error=CompareError)
    col_spec = _parse_pair(columns, "columns", where)
    unit_spec = _parse_pair(units, "units", where)
    rows = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if line:
            rows.append((lineno, line))
    if not rows:
        raise CompareError(f"{where} is empty: expected a header line "
                           "'theta_deg,torque_Nmm' and at least two rows")
    first = rows[0][1]
    delim = ";" if ";" in first else "\t" if "\t" in first else "," if "," in first else None
    decimal_comma = delim != ","
    notes = []
    head_line, head = rows[0][0], _cells(first, delim)
    has_header = not all(_is_number(c) for c in head if c)
    if has_header:
        rows = rows[1:]
    if col_spec is not None:
        if has_header:
            idx = [_pick(head, col_spec[0], "angle", where),
                   _pick(head, col_spec[1], "torque", where)]
        else:
            if not all(re.fullmatch(r"\d+", c) for c in col_spec):
                raise CompareError(f"{where} has no header line: give the columns by "
                                   f"position (1-based, e.g. '1,2'), not {col_spec!r}")
            idx = [_pick(head, c, k, where) for c, k in zip(col_spec, ("angle", "torque"))]
    elif has_header:
        split = [_split_header_cell(c) for c in head]
        kinds = [_kind(name) for name, _ in split]

        def known(i):
            unit = split[i][1]
            return unit is None or _norm_unit(unit) in (ANGLE_UNITS if kinds[i] == "angle"
                                                        else TORQUE_UNITS)
        # a column whose unit is known wins over one whose is not (that one's error
        # is raised only if it is the only candidate)
        kinds = [k if k is None or known(i) else (k, "unknown") for i, k in enumerate(kinds)]
        for kind in ("angle", "torque"):
            if kind not in kinds and (kind, "unknown") in kinds:
                kinds[kinds.index((kind, "unknown"))] = kind
        if "angle" not in kinds or "torque" not in kinds:
            raise CompareError(
                f"{where}, line {head_line}: header {first!r} must name an angle column "
                "('theta_deg', or theta/angle/twist with a unit) and a torque column "
                "('torque_Nmm', or torque/M with a unit); or give the columns with "
                "--torque-columns (columns=)")
        idx = [kinds.index("angle"), kinds.index("torque")]
    else:
        idx = [0, 1]
        notes.append(f"{where} has no header line: its first two columns are read as "
                     "theta_deg and torque_Nmm (degrees, N mm)")
    names = ([head[i].strip() for i in idx] if has_header else
             [f"column {i + 1}" for i in idx])
    used_units, factors = [], []
    for k, (kind, i, name) in enumerate(zip(("angle", "torque"), idx, names)):
        written = _split_header_cell(head[i])[1] if has_header else None
        unit = written
        if unit_spec is not None:
            unit = unit_spec[k]
            if written is not None and _unit_factor(kind, written, name, where) != \
                    _unit_factor(kind, unit, name, where):
                notes.append(f"{where}: column {name!r} says {written!r}, read as "
                             f"{unit!r} as asked")
        elif unit is None:
            unit = _DEFAULT_UNITS[k]
            if has_header:
                notes.append(f"{where}: column {name!r} does not say its unit: read as "
                             f"{'degrees' if kind == 'angle' else 'N mm'}")
        factors.append(_unit_factor(kind, unit, name, where))
        used_units.append(unit)
    theta, torque, lines, comma_used = [], [], [], False
    for lineno, line in rows:
        cells = _cells(line, delim)
        row = []
        for col, name in zip(idx, names):
            cell = cells[col] if col < len(cells) else ""
            try:
                value = _number(cell, decimal_comma)
            except ValueError:
                value = float("nan")
            if not math.isfinite(value):
                raise CompareError(f"{where}, line {lineno}: {name} = {cell!r}, "
                                   "expected a finite number")
            comma_used |= decimal_comma and "," in cell
            row.append(value)
        row = [row[0] * factors[0], row[1] * factors[1]]
        # a row the model cannot be evaluated at is an error, never silently left out
        if not (math.isfinite(row[0]) and abs(row[0]) <= _TWIST_LIMIT_DEG):
            raise CompareError(f"{where}, line {lineno}: {names[0]} = {cells[idx[0]]!r} "
                               f"is {row[0]!r} deg: expected a twist angle within "
                               f"+-{_TWIST_LIMIT_DEG:g} deg (the scene's range)")
        if not math.isfinite(row[1]):
            raise CompareError(f"{where}, line {lineno}: {names[1]} = {cells[idx[1]]!r} "
                               "is not a finite torque in N mm")
        if theta and row[0] < theta[-1]:
            raise CompareError(f"{where}, line {lineno}: theta_deg = {row[0]!r} is below "
                               f"{theta[-1]!r} on line {lines[-1]}: expected "
                               "non-decreasing angles (one loading ramp)")
        theta.append(row[0])
        torque.append(row[1])
        lines.append(lineno)
    if comma_used:
        notes.append(f"{where}: decimal commas read as decimal points")
    if len(theta) < 2:
        raise CompareError(f"{where} has {len(theta)} data row(s): expected at least two")
    return TorqueRecord(theta_deg=np.array(theta), torque_Nmm=np.array(torque), source=str(p),
                        columns=tuple(names), units=tuple(used_units), notes=tuple(notes))


def read_torque_csv(path, *, columns=None, units=None):
    """Read a torque record: ``(theta_deg, torque_Nmm)`` arrays.

    The same as :func:`read_torque_record` (every usual header, delimiter and
    unit; ``columns`` and ``units`` as there), without the notes.

    Returns
    -------
    theta_deg : (N,) ndarray of float, degrees
    torque_Nmm : (N,) ndarray of float, N mm
    """
    rec = read_torque_record(path, columns=columns, units=units)
    return rec.theta_deg, rec.torque_Nmm


def _torque_arrays(torque, columns=None, units=None):
    """``(theta_deg, torque_Nmm, source, notes, (columns, units))`` from a path or a pair
    of arrays."""
    if isinstance(torque, (str, Path)):
        rec = read_torque_record(torque, columns=columns, units=units)
        return rec.theta_deg, rec.torque_Nmm, rec.source, rec.notes, (rec.columns, rec.units)
    if isinstance(torque, (int, float, dict)) or torque is None:
        raise TypeError(f"torque is a {type(torque).__name__}: expected a path or a pair "
                        "(theta_deg, torque_Nmm) of arrays")
    try:
        theta, m = torque
    except (TypeError, ValueError):
        raise CompareError(f"torque = {torque!r}: expected a CSV path or a pair "
                           "(theta_deg, torque_Nmm) of arrays") from None
    theta = np.asarray(theta, dtype=float).ravel()
    m = np.asarray(m, dtype=float).ravel()
    if theta.shape != m.shape or theta.size < 2:
        raise CompareError(f"torque arrays: {theta.size} angles and {m.size} torques: "
                           "expected two arrays of the same length, at least two")
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(m))):
        raise CompareError("torque arrays hold a NaN or infinite value")
    if np.any(np.abs(theta) > _TWIST_LIMIT_DEG):
        i = int(np.argmax(np.abs(theta) > _TWIST_LIMIT_DEG))
        raise CompareError(f"torque arrays: theta_deg[{i}] = {theta[i]!r}: expected a twist "
                           f"angle within +-{_TWIST_LIMIT_DEG:g} deg (the scene's range)")
    if np.any(np.diff(theta) < 0):
        i = int(np.argmax(np.diff(theta) < 0)) + 1
        raise CompareError(f"torque arrays: theta_deg[{i}] = {theta[i]!r} is below "
                           f"theta_deg[{i - 1}] = {theta[i - 1]!r}: expected "
                           "non-decreasing angles")
    return theta, m, "arrays", (), (("theta_deg", "torque_Nmm"), _DEFAULT_UNITS)


# --------------------------------------------------------------------------
# Torque control (prescribed M): branches and the hysteresis loop
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class TorqueControl:
    """The model's twist angle under prescribed torque, in lab units.

    Attributes
    ----------
    theta_deg, torque_Nmm : (K,) ndarray of float
        The twist-controlled profile M(theta) on a dense grid, read the other way:
        theta versus M.
    stable : (K,) ndarray of bool
        Points on a stable branch: M increases with theta there (or jumps up, at the
        contact kink). The others, between theta_peak and theta_min, form the
        unstable branch.
    has_loop : bool
        False for a monotonic profile (no peak, e.g. W close to D0): then the
        hysteresis values below are NaN and the area is 0.
    M_peak_Nmm, theta_peak_deg : the torque peak before contact (jump up at M_peak)
    M_min_Nmm, theta_min_deg : the lowest torque on the after-contact branch (jump
        down at M_min); theta_min is just above theta_c when that branch only rises
    theta_jump_up_deg : angle reached on the upper stable branch after the jump at M_peak
    theta_jump_down_deg : angle reached on the lower stable branch after the jump at M_min
    area_mJ : energy dissipated by one quasi-static torque cycle (the loop's area), mJ
    M_before_contact_Nmm : M(theta_c-), the end of the falling before-contact branch,
        below which the bend and contact terms make the torque jump at theta_c
    """
    theta_deg: np.ndarray
    torque_Nmm: np.ndarray
    stable: np.ndarray
    has_loop: bool
    M_peak_Nmm: float
    theta_peak_deg: float
    M_min_Nmm: float
    theta_min_deg: float
    theta_jump_up_deg: float
    theta_jump_down_deg: float
    area_mJ: float
    M_before_contact_Nmm: float = float("nan")

    def loop_polygon(self):
        """Vertices (theta_deg, torque_Nmm) of the hysteresis loop, for shading.

        The loop runs up the lower stable branch from theta_jump_down (at M_min) to
        theta_peak (at M_peak), jumps to theta_jump_up, runs down the upper stable
        branch to theta_min (at M_min) and jumps back. Empty arrays without a loop.
        """
        if not (self.has_loop and np.isfinite(self.theta_jump_up_deg)
                and np.isfinite(self.theta_jump_down_deg)):
            return np.empty(0), np.empty(0)
        th, m = self.theta_deg, self.torque_Nmm
        low = (th >= self.theta_jump_down_deg) & (th <= self.theta_peak_deg)
        up = (th >= self.theta_min_deg) & (th <= self.theta_jump_up_deg)
        t = np.concatenate([[self.theta_jump_down_deg], th[low], [self.theta_peak_deg],
                            [self.theta_jump_up_deg], th[up][::-1], [self.theta_min_deg]])
        mm = np.concatenate([[self.M_min_Nmm], m[low], [self.M_peak_Nmm],
                             [self.M_peak_Nmm], m[up][::-1], [self.M_min_Nmm]])
        return t, mm


def torque_control(pair, theta_max_deg, *, n=4001, load=None):
    """The torque-control branches and loop of ``pair`` (see :func:`_torque_control`);
    the last few are kept, read only: the hysteresis costs a second per pair."""
    try:
        return _torque_control_cached(pair, float(theta_max_deg), int(n), load)
    except TypeError:   # an unhashable pair-like object: no cache
        return _torque_control(pair, theta_max_deg, n=n, load=load)


def _small_radius_error(scene):
    """A failure of the model on ``scene`` as a CompareError naming
    ``filament.radius_mm``, when the radius looks typed in metres (the scene's own
    rule, :func:`geomtrack.scene._small_lengths_hint`); None otherwise.

    Such a radius is a valid scene (a warning only, as a fine fibre may be that
    thin), but against a clamp separation and distance tens of thousands of times
    larger the model's torque inversion cannot converge.
    """
    from .scene import _small_lengths_hint

    R0 = scene.filament.radius_mm
    hint = _small_lengths_hint(("filament.radius_mm", R0))
    if not hint:
        return None
    W, L = scene.clamps.separation_mm, scene.clamps.distance_mm
    where = f"scene {scene.path}: " if scene.path is not None else ""
    return CompareError(
        f"{where}filament.radius_mm = {R0!r} mm is {W / R0:.0f} times smaller than "
        f"clamps.separation_mm = {W!r} mm and {L / R0:.0f} times smaller than "
        f"clamps.distance_mm = {L:.6g} mm: the model's torque control cannot be solved "
        f"for filaments that thin{hint}; expected the radius in mm")


def _torque_control(pair, theta_max_deg, *, n=4001, load=None):
    """The model under prescribed torque: theta versus M, its branches and the loop.

    Parameters
    ----------
    pair : model.FilamentPair or model.FilamentBundle
    theta_max_deg : float
        Largest angle of the dense grid, degrees; extended if needed so the grid
        covers the jump up at M_peak.
    n : int
        Number of grid points.
    load : float, optional
        N, a prescribed load on the sliding clamp: the torque cycle at constant
        axial force (``model.hysteresis(load=)``); None at fixed distance.

    Returns
    -------
    TorqueControl
    """
    summary = hysteresis_summary(pair, load=load)
    has_loop = bool(summary["loop"])
    nan = float("nan")
    vals = {key: float(summary.get(key, nan)) for key in (
        "theta_peak_deg", "theta_min_deg", "theta_jump_up_deg", "theta_jump_down_deg",
        "M_peak_Nmm", "M_min_Nmm")}
    area = float(summary.get("area_mJ", 0.0))
    top = float(theta_max_deg)
    if has_loop and np.isfinite(vals["theta_jump_up_deg"]):
        top = max(top, 1.25 * vals["theta_jump_up_deg"])
    theta = np.linspace(0.0, top, int(n))
    m = model_curves_rad(pair, np.deg2rad(theta), theta_deg=theta, load=load).torque_Nmm
    # Stable where M rises with theta (invert_torque's criterion); the upward jump at
    # theta_c counts as rising, as the kink holds any M inside it.
    stable = np.gradient(m, theta) >= 0
    for a in (theta, m, stable):
        a.setflags(write=False)
    return TorqueControl(theta_deg=theta, torque_Nmm=m, stable=stable, has_loop=has_loop,
                         area_mJ=area, M_before_contact_Nmm=summary["M_before_contact_Nmm"],
                         **vals)


@functools.lru_cache(maxsize=8)
def _torque_control_cached(pair, theta_max_deg, n, load):
    return _torque_control(pair, theta_max_deg, n=n, load=load)


# --------------------------------------------------------------------------
# The torque record against the model
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class TorqueComparison:
    """A torque record set against the model; every array has shape (N,).

    Attributes
    ----------
    theta_deg : angle of each sample, degrees
    torque_Nmm : measured torque, N mm
    energy_mJ : measured energy, mJ: the trapezoid sum of M dtheta from the first
        sample, plus the model's E_tot at that sample when the record does not start
        at theta = 0 (so the two energies share their zero)
    model_torque_Nmm, model_energy_mJ : the model (consistent radius) at theta_deg
    source : str, where the record came from
    energy_offset_mJ : the model energy added at the record's first angle
    notes : tuple of str
        How the record was read (assumed units, no header) and a likely unit
        mistake (a record about 1000 times the model's or 1/1000 of it).
    read_as : dict
        ``columns`` and ``units``: the record's columns read and their units.
    """
    theta_deg: np.ndarray
    torque_Nmm: np.ndarray
    energy_mJ: np.ndarray
    model_torque_Nmm: np.ndarray
    model_energy_mJ: np.ndarray
    source: str
    energy_offset_mJ: float
    notes: tuple = ()
    read_as: dict = field(default_factory=dict)


#: Torque units by their factor to N mm, for the unit-mistake hint: (the name to
#: print, another name of the same unit or None, the spelling for a header or
#: --torque-units that :data:`TORQUE_UNITS` reads).
_TORQUE_UNIT_NAMES = {1e-3: ("µN m", "mN mm", "uNm"), 1.0: ("N mm", "mN m", "Nmm"),
                      10.0: ("N cm", None, "Ncm"), 1e3: ("N m", None, "Nm"),
                      1e6: ("kN m", None, "kNm")}


def _unit_name(factor):
    """The ``_TORQUE_UNIT_NAMES`` entry of a factor to N mm, or None."""
    for f, names in _TORQUE_UNIT_NAMES.items():
        if math.isclose(f, factor, rel_tol=1e-9):
            return names
    return None


def _unit_mistake(source, theta, m, model_m, read_as=None, asked=False):
    """A warning when the record is about 1000 (or 1/1000) times the model's torque.

    The hint names the unit the values look like they are in, worked out from
    the unit they were read in (``read_as``: the record's ``(columns, units)``),
    since the column may already be named in N mm and the mistake be elsewhere.
    With ``asked`` (the units came from ``--torque-units``, which wins over the
    header) renaming the column would change nothing, so only the units are named.
    """
    big = np.abs(model_m) > 0.1 * np.max(np.abs(model_m)) if model_m.size else model_m
    if not np.any(big) or not np.any(m[big] != 0):
        return ()
    ratio = float(np.median(np.abs(m[big]) / np.abs(model_m[big])))
    if 250.0 <= ratio <= 4000.0:
        size = f"about {round(ratio, -2):.0f} times the model's torque"
        # each number is 1000 times too large: its unit is 1000 times smaller
        shift = 1e-3
    elif 1 / 4000.0 <= ratio <= 1 / 250.0:
        size = f"about 1/{round(1 / ratio, -2):.0f} of the model's torque"
        shift = 1e3
    else:
        return ()
    (_, column), (angle_unit, unit) = read_as or (("theta_deg", "torque_Nmm"),
                                                  _DEFAULT_UNITS)
    declared = TORQUE_UNITS.get(_norm_unit(unit), 1.0)
    known = _unit_name(declared)
    # the declared unit by its usual name, or as written when that is its other name
    said = (unit if known is None or (known[1] and _norm_unit(known[1]) == _norm_unit(unit))
            else known[0])
    likely = _unit_name(declared * shift)
    head = f"the torque record {source} is {size}: "
    if likely is None:
        return (head + f"it looks like a torque in {said} {'/' if shift < 1 else 'x'} 1000 "
                f"read as {said}, a unit geomtrack does not know; convert the record to "
                "N mm",)
    name, other, spelt = likely
    also = f" (or {other})" if other else ""
    if source == "arrays":
        fix = f"pass torque_Nmm in N mm (the values {'/' if shift < 1 else 'x'} 1000)"
    else:
        angles = re.sub(r"\s+", "", angle_unit)
        rename = (f"give it the header theta_{angles},torque_{spelt}"
                  if column.startswith("column ") else
                  f"rename the column {column!r} to torque_{spelt}")
        fix = (f"pass --torque-units {angles},{spelt}" if asked else
               f"{rename} or pass --torque-units {angles},{spelt}")
    return (head + f"it looks like a torque in {name}{also} read as {said}; {fix}",)


def _compare_torque(pair, torque, columns=None, units=None, load=None):
    import geomtrack.model as model

    theta, m, source, notes, read_as = _torque_arrays(torque, columns, units)
    curves = model_curves(pair, theta, load=load)
    # Energy of the record, eq. (Etot) = sum M dtheta; integrate in SI (N m over rad).
    e = np.asarray(model.energy_from_torque(np.deg2rad(theta), m / NMM_PER_NM)) * MJ_PER_J
    offset = float(curves.energy_mJ[0]) if theta[0] != 0 else 0.0
    notes = tuple(notes) + _unit_mistake(source, theta, m, curves.torque_Nmm, read_as,
                                          asked=units is not None)
    return TorqueComparison(theta_deg=theta, torque_Nmm=m, energy_mJ=e + offset,
                            model_torque_Nmm=curves.torque_Nmm,
                            model_energy_mJ=curves.energy_mJ, source=source,
                            energy_offset_mJ=offset, notes=notes,
                            read_as={"columns": list(read_as[0]), "units": list(read_as[1])})


def _record_extremes(tq, control):
    """Peak and minimum of the measured torque, in the windows the model's loop sets.

    The peak is the largest sample before the model's theta_min; the minimum the
    smallest sample from the measured peak to as far past the model's theta_min as
    theta_min is past theta_peak (the model's minimum sits at contact, so this
    window holds it without reaching far up the after-contact rise). Raw samples, no
    smoothing: sensor noise biases the peak up and the minimum down. An extreme on
    the edge of its window is not one (the record starts or ends there) and is left
    out.
    """
    out = {}
    if not control.has_loop:
        return out
    th, m = tq.theta_deg, tq.torque_Nmm
    pre = np.flatnonzero(th <= control.theta_min_deg)
    i = int(pre[np.argmax(m[pre])]) if pre.size else -1
    if 0 < i < pre[-1]:
        out["M_peak_measured_Nmm"] = float(m[i])
        out["theta_peak_measured_deg"] = float(th[i])
        end = 2 * control.theta_min_deg - control.theta_peak_deg
        win = np.flatnonzero((th >= th[i]) & (th <= end))
        j = int(win[np.argmin(m[win])])
        if j < win[-1]:
            out["M_min_measured_Nmm"] = float(m[j])
            out["theta_min_measured_deg"] = float(th[j])
    return out


# --------------------------------------------------------------------------
# A Cosserat-rod simulation against the model
# --------------------------------------------------------------------------
#: Model variants of :func:`geomtrack.rods.model_residuals`, with their table labels.
_RODS_MODELS = (("full", REF_RODS_FULL), ("twist+stretch", REF_RODS_TWIST_STRETCH))

#: Scene values a rods table records in its provenance: (meta key, scene -> value).
_RODS_GEOMETRY = (
    ("R0_mm", "filament.radius_mm", lambda sc: sc.filament.radius_mm),
    ("L0_mm", "filament.relaxed_length_mm", lambda sc: sc.filament.relaxed_length_mm),
    ("W_mm", "clamps.separation_mm", lambda sc: sc.clamps.separation_mm),
    ("L_mm", "clamps.distance_mm", lambda sc: sc.clamps.distance_mm),
    ("shear_modulus_Pa", "filament.shear_modulus_MPa",
     lambda sc: sc.filament.shear_modulus_MPa * PA_PER_MPA),
)


@dataclass(frozen=True)
class RodsComparison:
    """A Cosserat-rod simulation set against the model of the same scene.

    Attributes
    ----------
    source : str
        Where the rods came from (the CSV's path, or ``"RodsResult"``).
    result : geomtrack.rods.RodsResult
        The rods table (degrees, N mm, mm); its torque is the top clamp's.
    series : dict
        ``(quantity, model) -> geomtrack.rods.Residual`` for quantity ``"torque"`` or
        ``"L_B"`` and model ``"full"`` or ``"twist+stretch"``: the rods' and the
        model's values on every row with a finite rods torque, (K,) arrays in N mm or
        mm, as :func:`geomtrack.rods.model_residuals` returns them. For drawing.
    residuals : tuple of Residual
        The rows for the residual table, **model minus rods**: torque over every row,
        torque after contact, and L_B where either side has contact, for both models.
    how : str
        One sentence on how the rods were obtained, from the table's provenance.
    theta_c_deg : float
        The rods' first touching row, degrees (NaN if they never touch).
    warnings : tuple of str
        Where the rods were run for other dimensions than the scene's.
    """
    source: str
    result: object
    series: dict
    residuals: tuple
    how: str
    theta_c_deg: float
    warnings: tuple = ()


def _rods_result(rods):
    """``(RodsResult, source)`` from a path or a RodsResult, checked."""
    from .rods import RodsError, RodsResult, read_rods_csv

    if isinstance(rods, (str, Path)):
        try:
            res = read_rods_csv(rods)
        except RodsError as exc:
            text = str(exc)
            raise CompareError(text if str(rods) in text else
                               f"rods table {rods}: {text}") from None
        source = str(rods)
    elif isinstance(rods, RodsResult):
        res, source = rods, "RodsResult"
    else:
        raise TypeError(f"rods is a {type(rods).__name__}: expected the path of a rods CSV "
                        "(geomtrack rods) or a geomtrack.rods.RodsResult")
    th = res.theta_deg
    if th.size < 2:
        raise CompareError(f"rods table {source} has {th.size} data row(s): expected at "
                           "least two")
    if not np.all(np.isfinite(th)):
        i = int(np.argmax(~np.isfinite(th)))
        raise CompareError(f"rods table {source}: theta_deg of row {i} is {th[i]!r}: "
                           "expected a finite angle")
    if np.any(np.diff(th) < 0):
        i = int(np.argmax(np.diff(th) < 0)) + 1
        raise CompareError(f"rods table {source}: theta_deg of row {i} = {th[i]!r} is "
                           f"below the previous {th[i - 1]!r}: expected non-decreasing "
                           "angles (one twisting run)")
    return res, source


def _rods_how(source, res):
    """The sentence saying how the rods were obtained, from the table's provenance."""
    meta = res.meta
    parts = []

    def add(fmt, *keys):
        if all(k in meta for k in keys):
            parts.append(fmt.format(*(meta[k] for k in keys)))

    add("{} elements per rod", "elements")
    add("time step dt = {} s", "dt")
    add("bottom clamp turned at {} rad/s", "rate")
    add("after a {} s ramp", "ramp_time")
    add("to {} turns", "turns")
    add("uniform damping {} 1/s", "damping")
    add("Laplace velocity filter of order {}", "filter_order")
    add("contact: {}", "contact")
    add("contact stiffness {} N/m^2", "contact_stiffness")
    add("contact damping {} of critical", "contact_damping")
    add("density {} kg/m^3", "density")
    for key, name in (("youngs_modulus_Pa", "E"), ("shear_modulus_Pa", "G")):
        if isinstance(meta.get(key), (int, float)):
            parts.append(f"{name} = {meta[key] / PA_PER_MPA:.6g} MPa")
    add("{} steps", "steps")
    add("wall time {} s", "wall_time_s")
    th = res.theta_deg
    # to the millidegree: the clamp angle is a float sum, 1e-11 means 0
    rows = f"{th.size} rows from {round(th[0], 3):.6g} to {round(th[-1], 3):.6g} deg"
    engine = (f"PyElastica {meta['pyelastica']}" if "pyelastica" in meta else
              "PyElastica (version not recorded)")
    if parts:
        how = f"{engine}, " + ", ".join(parts)
    else:
        how = (f"{engine}; the table records no provenance (no '# key = value' header "
               "lines), so how it was run is unknown")
    torque = f" ({meta['torque']})" if "torque" in meta else ""
    return (f"Two clamped Cosserat rods from {source} ({rows}): {how}. The rods' torque "
            f"is the fixed top clamp's reaction{torque}, the quasi-static estimate.")


def rods_comparison(scene, rods):
    """Set a Cosserat-rod simulation against the model of the scene.

    The differences are those of :func:`geomtrack.rods.model_residuals`: model minus
    rods, with the model solved (consistent radius, both filaments bending) on the
    rods' own angles, for the full model and for twist + stretch only
    (``model.solve(..., terms=("twist", "stretch"))``).

    Parameters
    ----------
    scene : geomtrack.scene.Scene
    rods : path-like or geomtrack.rods.RodsResult
        A rods table written by ``geomtrack rods`` (degrees, N mm, mm), or one in
        memory.

    Returns
    -------
    RodsComparison

    Raises
    ------
    CompareError
        The table cannot be read or is not a rods table, has fewer than two rows, or
        its angles are not finite and non-decreasing; the message names the file.
    """
    from .rods import model_series

    res, source = _rods_result(rods)
    series = {(r.quantity, r.model): r for r in model_series(res, scene)}
    after = {(r.quantity, r.model): r
             for r in model_series(res, scene, after_contact_only=True)}
    rows = []
    for name, ref in _RODS_MODELS:
        t = series[("torque", name)]
        rows.append(residual("torque", ref, "N mm", t.theta_deg, t.predicted, t.rods,
                             note="model minus rods (top clamp), every row of the rods "
                                  "table"))
        a = after[("torque", name)]
        rows.append(residual("torque after contact", ref, "N mm", a.theta_deg, a.predicted,
                             a.rods, note="model minus rods (top clamp), rows where both "
                                          "the rods and the model are in contact"))
        b = series[("L_B", name)]
        # Either side in contact: a contact-angle disagreement counts, the shared
        # zeros before contact do not dilute the RMS.
        use = (b.rods > 0) | (b.predicted > 0)
        rows.append(residual("L_B", ref, "mm", b.theta_deg[use], b.predicted[use],
                             b.rods[use], note="model minus rods, rows where the rods or "
                                               "the model has contact"))
    warnings = []
    for key, name, value in _RODS_GEOMETRY:
        then = res.meta.get(key)
        now = float(value(scene))
        if isinstance(then, (int, float)) and not math.isclose(float(then), now,
                                                               rel_tol=1e-6):
            warnings.append(f"the rods table {source} was run with {key} = {then!r} but "
                            f"this scene's {name} gives {now:.9g}: the model is this "
                            "scene's")
    return RodsComparison(source=source, result=res, series=series, residuals=tuple(rows),
                          how=_rods_how(source, res), theta_c_deg=res.theta_c_deg,
                          warnings=tuple(warnings))


# --------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """A measurement against the model (and optionally a torque record and the truth).

    Attributes
    ----------
    scene : geomtrack.scene.Scene
    measured : dict of (N,) ndarray
        The measurement per frame: ``frame, theta_deg, contact`` (bool), ``L_B_mm,
        L_B_err_mm, R_mm, R_err_mm, status`` (str), ``ok`` (bool, status "ok") and
        the helix ends ``z_top_mm, z_bottom_mm`` (NaN where the measurement has none).
    model : geomtrack.curves.Curves
        The model (consistent radius, every term) on the measured angles, with the
        closed form's ``L_B_closed_mm``.
    dense : geomtrack.curves.Curves
        The same on a fine grid over the measured range, for drawing.
    theta_c : dict
        ``measured_deg, measured_err_deg, method, consistent_deg, frozen_deg`` and,
        with truth, ``truth_deg``.
    R_360 : dict
        ``measured_mm`` (from the measurement) and ``model_mm`` (model at 360 deg).
    torque : TorqueComparison or None
    control : TorqueControl
    truth : dict of (N,) ndarray or None
        ``theta_deg, contact, L_B_mm, R_mm`` and the attrs ``theta_c_deg``.
    residuals : tuple of Residual
    summary : dict
        The headline numbers (see :func:`compare`).
    provenance : dict
        How everything was obtained: model settings, geomtrack version, the
        measurement's own provenance, the torque source, the date.
    warnings : tuple of str
        Inconsistencies between the scene and the measurement (or the rods) that do
        not stop the comparison (made with other dimensions, other angles), and the
        torque record's notes (assumed units, a likely unit mistake).
    rods : RodsComparison or None
        A Cosserat-rod simulation against the model; its rows are also in
        ``residuals`` (model minus rods).
    contraction : dict or None
        Load mode only (None at fixed distance): per frame ``theta_deg``,
        ``measured_mm`` (the measurement's ``contraction_mm``, NaN where it has
        none), ``model_mm``, ``kinematic_mm`` (the twisted-string formula),
        ``truth_mm`` (with truth that has it); on the dense grid ``dense_theta_deg``,
        ``dense_model_mm``, ``dense_kinematic_mm``; and the formula's inputs
        ``L_s_mm`` (the untwisted clamp distance under the load), ``R_mm`` (the
        filament radius there), ``n`` and ``load_N``.
    """
    scene: object
    measured: dict
    model: Curves
    dense: Curves
    theta_c: dict
    R_360: dict
    torque: TorqueComparison | None
    control: TorqueControl
    truth: dict | None
    residuals: tuple
    summary: dict
    provenance: dict = field(default_factory=dict)
    warnings: tuple = ()
    rods: RodsComparison | None = None
    contraction: dict | None = None

    def residual(self, quantity, reference):
        """The residual row for ``quantity`` against ``reference`` (KeyError if absent)."""
        for r in self.residuals:
            if r.quantity == quantity and r.reference == reference:
                return r
        raise KeyError((quantity, reference))


_COLUMNS = ("frame", "theta_deg", "contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm",
            "status")


def _measured(result):
    """The measurement's per-frame columns as plain arrays, checked."""
    cols = {}
    for name in _COLUMNS:
        if not hasattr(result, name):
            raise CompareError(f"the measurement has no column {name!r}: expected a "
                               "MeasureResult from geomtrack measure")
        cols[name] = np.asarray(getattr(result, name))
    n = cols["theta_deg"].size
    for name, a in cols.items():
        if a.shape != (n,):
            raise CompareError(f"measurement column {name!r} has shape {a.shape}, "
                               f"expected ({n},) like theta_deg")
    if n == 0:
        raise CompareError("the measurement has no frames")
    out = {k: cols[k].astype(float) for k in ("theta_deg", "L_B_mm", "L_B_err_mm",
                                              "R_mm", "R_err_mm")}
    out["frame"] = cols["frame"].astype(int)
    out["status"] = np.array([s.decode() if isinstance(s, bytes) else str(s)
                              for s in cols["status"]])
    out["ok"] = out["status"] == "ok"
    # for annotated frames, and the sliding clamp in load mode; optional
    for name in ("z_top_mm", "z_bottom_mm", "L_mm", "contraction_mm", "camera_shift_px"):
        v = np.asarray(getattr(result, name, np.full(n, np.nan)), dtype=float)
        out[name] = v if v.shape == (n,) else np.full(n, np.nan)
    contact = cols["contact"].astype(float)
    out["contact"] = np.where(np.isfinite(contact), contact, 0) > 0.5
    if not np.all(np.isfinite(out["theta_deg"])):
        raise CompareError("the measurement's theta_deg holds NaN")
    return out


def _truth(truth, measured):
    """Check a synthetic truth dict against the measured frames; lab-unit arrays."""
    need = ("theta_deg", "contact", "L_B_mm", "R_mm")
    for k in need:
        if k not in truth:
            raise CompareError(f"the truth has no {k!r}: expected the dict of "
                               "geomtrack.synth.read_truth")
    out = {k: np.asarray(truth[k], dtype=float).ravel() for k in need}
    n = measured["theta_deg"].size
    if out["theta_deg"].size != n:
        raise CompareError(f"the truth has {out['theta_deg'].size} frames but the "
                           f"measurement has {n}")
    bad = np.abs(out["theta_deg"] - measured["theta_deg"]) > 1e-6
    if np.any(bad):
        i = int(np.argmax(bad))
        raise CompareError(f"frame {i}: truth theta_deg = {out['theta_deg'][i]!r} but the "
                           f"measurement's is {measured['theta_deg'][i]!r}")
    out["contact"] = out["contact"] > 0.5
    if "contraction_mm" in truth:           # a load-mode stack's truth
        c = np.asarray(truth["contraction_mm"], dtype=float).ravel()
        if c.size == n:
            out["contraction_mm"] = c
    attrs = truth.get("attrs", {}) if isinstance(truth.get("attrs"), dict) else {}
    tc = truth.get("theta_c_deg", attrs.get("theta_c_deg", float("nan")))
    out["theta_c_deg"] = float(np.asarray(tc).ravel()[0]) if np.size(tc) else float("nan")
    return out


def _consistency(scene, meas, result):
    """Warnings where the scene differs from the one the measurement was made with."""
    out = []
    measured_with = (getattr(result, "provenance", None) or {}).get("scene")
    if isinstance(measured_with, dict):
        here = scene.to_dict()
        for sec in ("filament", "clamps"):
            for key, value in here.get(sec, {}).items():
                then = (measured_with.get(sec) or {}).get(key)
                if isinstance(then, (int, float)) and not math.isclose(
                        float(then), float(value), rel_tol=1e-9, abs_tol=0.0):
                    out.append(f"{sec}.{key} = {value!r} in this scene but {then!r} in the "
                               "scene the frames were measured with: the model is this "
                               "scene's")
    th = meas["theta_deg"]
    try:
        angles = scene.angles_deg(th.size)
    except ValueError as exc:
        out.append(f"the scene's twist angles do not fit the measurement ({exc}): the "
                   "measurement's angles are used")
    else:
        if not np.allclose(angles, th, rtol=0, atol=1e-6):
            i = int(np.argmax(np.abs(angles - th) > 1e-6))
            out.append(f"frame {i}: the scene says theta = {angles[i]!r} deg, the "
                       f"measurement {th[i]!r} deg: the measurement's angles are used")
    return tuple(out)


def _scalar(result, name):
    v = getattr(result, name, float("nan"))
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def compare(result, scene, *, torque=None, truth=None, rods=None, torque_columns=None,
            torque_units=None):
    """Set a measurement (and a torque record) against the model of its scene.

    No parameter is fitted: the model knows only the scene.

    Parameters
    ----------
    result : geomtrack.results.MeasureResult or path-like
        The measurement, or the ``result.h5`` that ``geomtrack measure`` wrote.
    scene : geomtrack.scene.Scene or path-like
        The scene the measurement was made of (or its ``scene.toml``).
    torque : path-like or (theta_deg, torque_Nmm) pair of (M,) arrays, optional
        A torque record: a file read by :func:`read_torque_record` (any usual
        header, delimiter and unit), or arrays in degrees and N mm. Without it,
        the scene's ``[torque] csv`` is used if it names one.
    torque_columns, torque_units : str or (str, str), optional
        The ``columns`` and ``units`` of :func:`read_torque_record`, for a record
        file its header does not describe (``"angle,M"``, ``"deg,Nm"``).
    truth : dict, optional
        Synthetic truth as returned by :func:`geomtrack.synth.read_truth` (per-frame
        ``theta_deg, contact, L_B_mm, R_mm`` and ``theta_c_deg``): adds rows against
        the truth.
    rods : path-like or geomtrack.rods.RodsResult, optional
        A Cosserat-rod simulation of the same scene (``geomtrack rods``): adds the
        rows of :func:`rods_comparison` (model minus rods, torque and L_B, full
        model and twist + stretch only) and a sentence on how the rods were run.

    Returns
    -------
    Comparison
        ``summary`` holds, in lab units: ``theta_c_measured_deg``,
        ``theta_c_model_consistent_deg``, ``theta_c_model_frozen_deg``,
        ``theta_c_diff_consistent_deg`` and ``theta_c_diff_frozen_deg`` (measured minus
        model), ``theta_c_modes_diff_deg`` (consistent minus frozen), the RMS of the L_B
        and R residuals against the model and the truth, ``R_360_measured_mm``,
        ``R_360_model_mm``, the contact agreement, the model's torque peak and minimum
        and loop area, and with a record the measured peak and minimum and the torque and
        energy residuals; with rods, ``rods_<quantity>_rms_<model>`` and
        ``rods_<quantity>_max_<model>`` for quantity ``torque``, ``torque_after_contact``
        (N mm) and ``L_B`` (mm), model ``full`` or ``twist_stretch``, and
        ``theta_c_rods_deg``.

    Raises
    ------
    TypeError
        ``result``, ``scene``, ``torque`` or ``rods`` of a type that cannot be any
        of the above.
    CompareError
        Mismatched or malformed inputs, or a result file that cannot be read; the
        message names the culprit. Also a scene the model cannot be solved for
        under torque control whose ``filament.radius_mm`` looks typed in metres
        (the message names the key and the mm it would be).
    geomtrack.scene.SceneError
        A scene file that cannot be read or is invalid.
    """
    import geomtrack.model as model

    from . import __version__
    from .scene import Scene, load_scene

    if not isinstance(result, (str, os.PathLike)) and not hasattr(result, "theta_deg"):
        raise TypeError(f"result is a {type(result).__name__}: expected a MeasureResult or "
                        "the path of a result file")
    if not isinstance(scene, (Scene, str, os.PathLike)):
        raise TypeError(f"scene is a {type(scene).__name__}: expected a Scene or the path "
                        "of a scene.toml")
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if isinstance(result, (str, os.PathLike)):
        from .results import ResultError, read_result

        try:
            result = read_result(result)
        except ResultError as exc:
            raise CompareError(f"result = {str(result)!r}: {exc}") from None
    pair = scene.pair()
    so = scene.solve_options()              # {"load": F} in load mode, else {}
    load = so.get("load")
    # eq. (LB) is a pair's closed form at fixed distance: not drawn otherwise
    closed = load is None and isinstance(pair, model.FilamentPair)
    L_mm = scene.clamps.distance_mm
    meas = _measured(result)
    th = meas["theta_deg"]

    mod = model_curves(pair, th, with_closed_form=closed, **so)
    lo, hi = min(0.0, float(th.min())), float(th.max())
    dense = model_curves(pair, np.linspace(lo, max(hi, lo + 1.0), 1201),
                         with_closed_form=closed, **so)
    if closed:
        tc_frozen = contact_angle_deg(pair, radius="frozen")
    else:   # under the load, or the ring's helices (plane section): the model's own
        tc_frozen = model_curves(pair, [0.0], radius="frozen", **so).theta_c_deg
    if load is not None:
        # L_B/L at the clamp distance of each frame (the model's: the clamp moves)
        L_mm = mod.L_mm
    tc_cons = mod.theta_c_deg
    tc_meas = _scalar(result, "theta_c_deg")
    theta_c = {"measured_deg": tc_meas, "measured_err_deg": _scalar(result, "theta_c_err_deg"),
               "method": str(getattr(result, "theta_c_method", "")),
               "consistent_deg": tc_cons, "frozen_deg": tc_frozen}
    tru = None if truth is None else _truth(truth, meas)
    if tru is not None:
        theta_c["truth_deg"] = tru["theta_c_deg"]

    # R_360: the measurement's own, and the model's at one full turn, eq. (R).
    r360_meas = _scalar(result, "R_360_mm")
    r360_model = float(model_curves(pair, [360.0], **so).R_mm[0])
    R_360 = {"measured_mm": r360_meas, "model_mm": r360_model}

    ok = meas["ok"]
    # Frames where either side sees a bundle: a contact disagreement shows up as an
    # L_B residual instead of being left out.
    bundle = ok & (meas["contact"] | mod.contact)
    helix = ok & meas["contact"] & mod.contact
    rows = []
    lb = np.where(bundle, meas["L_B_mm"], np.nan)
    where_bundle = "frames measured ok where the measurement or the model has contact"
    where_helix = "frames measured ok where both the measurement and the model have contact"
    rows.append(residual("L_B", REF_MODEL, "mm", th, lb, mod.L_B_mm, note=where_bundle))
    rows.append(residual("L_B/L", REF_MODEL, "%", th, 100 * lb / L_mm,
                         100 * mod.L_B_mm / L_mm, note=where_bundle))
    if closed:
        rows.append(residual("L_B", REF_CLOSED, "mm", th, lb, mod.L_B_closed_mm,
                             note=where_bundle))
    r = np.where(helix, meas["R_mm"], np.nan)
    rows.append(residual("R", REF_MODEL, "mm", th, r, mod.R_mm, note=where_helix))
    if np.isfinite(r360_meas) and r360_meas > 0:
        rows.append(residual("R/R_360", REF_MODEL, "%", th, 100 * r / r360_meas,
                             100 * mod.R_mm / r360_model,
                             note=where_helix + "; each side normalised by its own R_360"))
    tc_note = f"measured by {theta_c['method'] or 'the measurement'}"
    rows.append(residual("theta_c", REF_MODEL, "deg", [tc_meas], [tc_meas], [tc_cons],
                         note=tc_note))
    rows.append(residual("theta_c", REF_FROZEN, "deg", [tc_meas], [tc_meas], [tc_frozen],
                         note=tc_note))
    if tru is not None:
        tb = ok & (meas["contact"] | tru["contact"])
        rows.append(residual("L_B", REF_TRUTH, "mm", th, np.where(tb, meas["L_B_mm"], np.nan),
                             tru["L_B_mm"],
                             note="frames measured ok where the measurement or the truth "
                                  "has contact"))
        th_ = ok & meas["contact"] & tru["contact"]
        rows.append(residual("R", REF_TRUTH, "mm", th, np.where(th_, meas["R_mm"], np.nan),
                             tru["R_mm"],
                             note="frames measured ok where both the measurement and the "
                                  "truth have contact"))
        rows.append(residual("theta_c", REF_TRUTH, "deg", [tc_meas], [tc_meas],
                             [tru["theta_c_deg"]], note=tc_note))

    if torque is None and scene.torque_csv_path() is not None:
        torque = scene.torque_csv_path()
    tq = None if torque is None else _compare_torque(pair, torque, torque_columns,
                                                       torque_units, load=load)
    try:
        control = torque_control(pair, hi, load=load)
    except model.ModelError:
        # the model's own words are in SI and name no scene key: a radius typed in
        # metres is the likely cause, and the key to fix is the scene's
        err = _small_radius_error(scene)
        if err is None:
            raise
        raise err from None
    con = None
    if load is not None:
        con = _contraction(scene, meas, mod, dense, tru)
        # the sliding clamp's face is tracked apart from the helix (geomtrack.clamp_track):
        # every frame where it was found counts, whatever the frame's status
        cm = con["measured_mm"]
        note = "frames where the sliding clamp's face was found"
        rows.append(residual("contraction", REF_MODEL, "mm", th, cm, con["model_mm"],
                             note=note))
        rows.append(residual("contraction", REF_KINEMATIC, "mm", th, cm,
                             con["kinematic_mm"], note=note + "; " + con["formula"]))
        if "truth_mm" in con:
            rows.append(residual("contraction", REF_TRUTH, "mm", th, cm, con["truth_mm"],
                                 note=note))
    if tq is not None:
        rows.append(residual("torque", REF_MODEL, "N mm", tq.theta_deg, tq.torque_Nmm,
                             tq.model_torque_Nmm, note="every sample of the torque record"))
        rows.append(residual("energy", REF_MODEL, "mJ", tq.theta_deg, tq.energy_mJ,
                             tq.model_energy_mJ,
                             note="trapezoid sum of the record against the model's E_tot"))
    if rods is not None and not closed:
        raise CompareError("rods: the Cosserat-rod simulation is a pair's at fixed clamp "
                           "distance; this scene has " + (f"a load ({load!r} N)" if load
                                                          is not None else
                                                          f"{pair.n} filaments"))
    rc = None if rods is None else rods_comparison(scene, rods)
    if rc is not None:
        rows.extend(rc.residuals)
    rows = tuple(rows)

    def rms(q, ref):
        for row in rows:
            if row.quantity == q and row.reference == ref:
                return row.rms
        return float("nan")

    agree = ok & np.isfinite(th)
    summary = {
        "n_frames": int(th.size), "n_ok": int(ok.sum()),
        "theta_c_measured_deg": tc_meas,
        "theta_c_measured_err_deg": theta_c["measured_err_deg"],
        "theta_c_model_consistent_deg": tc_cons,
        "theta_c_model_frozen_deg": tc_frozen,
        "theta_c_diff_consistent_deg": tc_meas - tc_cons,
        "theta_c_diff_frozen_deg": tc_meas - tc_frozen,
        "theta_c_modes_diff_deg": tc_cons - tc_frozen,
        "L_B_rms_vs_model_mm": rms("L_B", REF_MODEL),
        "L_B_rms_vs_closed_form_mm": rms("L_B", REF_CLOSED),
        "R_rms_vs_model_mm": rms("R", REF_MODEL),
        "R_360_measured_mm": r360_meas, "R_360_model_mm": r360_model,
        "contact_agreement": (float(np.mean(meas["contact"][agree] == mod.contact[agree]))
                              if agree.any() else float("nan")),
        "has_loop": control.has_loop,
        "M_peak_model_Nmm": control.M_peak_Nmm, "theta_peak_model_deg": control.theta_peak_deg,
        "M_min_model_Nmm": control.M_min_Nmm, "theta_min_model_deg": control.theta_min_deg,
        "M_before_contact_model_Nmm": control.M_before_contact_Nmm,
        "hysteresis_area_mJ": control.area_mJ,
    }
    if tru is not None:
        summary.update({"theta_c_truth_deg": tru["theta_c_deg"],
                        "theta_c_diff_truth_deg": tc_meas - tru["theta_c_deg"],
                        "L_B_rms_vs_truth_mm": rms("L_B", REF_TRUTH),
                        "R_rms_vs_truth_mm": rms("R", REF_TRUTH)})
    if con is not None:
        last = int(np.argmax(th))
        summary.update({"load_N": load,
                        "contraction_rms_vs_model_mm": rms("contraction", REF_MODEL),
                        "contraction_rms_vs_kinematic_mm": rms("contraction", REF_KINEMATIC),
                        "contraction_final_model_mm": float(con["model_mm"][last]),
                        "contraction_final_kinematic_mm": float(con["kinematic_mm"][last]),
                        "contraction_final_measured_mm": float(con["measured_mm"][last])})
        if "truth_mm" in con:
            summary["contraction_rms_vs_truth_mm"] = rms("contraction", REF_TRUTH)
    if tq is not None:
        summary.update({"torque_rms_Nmm": rms("torque", REF_MODEL),
                        "energy_rms_mJ": rms("energy", REF_MODEL),
                        "energy_final_measured_mJ": float(tq.energy_mJ[-1]),
                        "energy_final_model_mJ": float(tq.model_energy_mJ[-1])})
        summary.update(_record_extremes(tq, control))
    if rc is not None:
        summary["theta_c_rods_deg"] = rc.theta_c_deg
        for r in rc.residuals:
            q = r.quantity.replace(" ", "_")
            m = "full" if r.reference == REF_RODS_FULL else "twist_stretch"
            summary[f"rods_{q}_rms_{m}"] = r.rms
            summary[f"rods_{q}_max_{m}"] = r.max_abs

    provenance = {
        "geomtrack_version": __version__,
        "model": {"radius": mod.radius, "theta_c_also": "frozen", "terms": list(mod.terms),
                  "bending_filaments": mod.bending_filaments,
                  "closed_form": "eq. (LB) with R frozen at R0/sqrt(lambda0)"},
        "scene": scene.to_dict(),
        "scene_path": None if scene.path is None else str(scene.path),
        "measurement": {"provenance": dict(getattr(result, "provenance", {}) or {}),
                        "calibration": dict(getattr(result, "calibration", {}) or {}),
                        "view": dict(getattr(result, "view", {}) or {}),
                        "stages_skipped": list(getattr(result, "stages_skipped", []) or []),
                        "px_per_mm": _scalar(result, "px_per_mm"),
                        "theta_c_method": theta_c["method"]},
        "torque_source": None if tq is None else tq.source,
        "torque_read_as": None if tq is None else tq.read_as,
        "truth": truth is not None,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if con is not None:  # at fixed distance the provenance is as before
        provenance["model"]["clamp"] = f"prescribed load {load!r} N (distance free)"
        provenance["model"]["kinematic_formula"] = con["formula"]
        provenance["model"].pop("closed_form")
    if not isinstance(pair, model.FilamentPair):
        provenance["model"]["filaments"] = pair.n
        provenance["model"].pop("closed_form", None)
    if rc is not None:   # without rods the provenance is as before
        provenance["rods"] = {"source": rc.source, "how": rc.how,
                              "meta": dict(rc.result.meta)}
    return Comparison(scene=scene, measured=meas, model=mod, dense=dense, theta_c=theta_c,
                      R_360=R_360, torque=tq, control=control, truth=tru, residuals=rows,
                      summary=summary, provenance=provenance,
                      warnings=_consistency(scene, meas, result)
                      + (() if tq is None else tq.notes)
                      + (() if rc is None else rc.warnings),
                      rods=rc, contraction=con)


def _contraction(scene, meas, mod, dense, tru):
    """The load mode's contraction per frame: measured, model, kinematic formula.

    The formula (:func:`geomtrack.curves.twisted_string_contraction`) takes the
    string's zero-twist length L_s = the untwisted clamp distance under the load
    (``scene.clamps.distance_mm`` in load mode) and the filament radius there,
    R = R0/sqrt(L_s/L0) (eq. R at the untwisted stretch).
    """
    n = scene.filament.count
    L_s = float(scene.clamps.distance_mm)
    R = scene.filament.radius_mm / math.sqrt(L_s / scene.filament.relaxed_length_mm)
    formula = (f"L = sqrt(L_s^2 - (theta r)^2), L_s = {L_s:.6g} mm (untwisted clamp "
               f"distance under the load), r = R/sin(pi/n) with R = R0/sqrt(L_s/L0) = "
               f"{R:.6g} mm, n = {n}: inextensible strands touching from zero twist")
    out = {"theta_deg": meas["theta_deg"], "measured_mm": meas["contraction_mm"],
           "model_mm": np.asarray(mod.contraction_mm, dtype=float),
           "kinematic_mm": twisted_string_contraction(meas["theta_deg"], L_s, R, n=n),
           "dense_theta_deg": np.asarray(dense.theta_deg, dtype=float),
           "dense_model_mm": np.asarray(dense.contraction_mm, dtype=float),
           "dense_kinematic_mm": twisted_string_contraction(dense.theta_deg, L_s, R, n=n),
           "L_s_mm": L_s, "R_mm": R, "n": n, "load_N": scene.load_N, "formula": formula}
    if tru is not None and "contraction_mm" in tru:
        out["truth_mm"] = tru["contraction_mm"]
    return out
