"""The rods table: :class:`RodsResult` in memory, a CSV on disk.

One row per recorded twist angle, in degrees, N mm, N, mm and mJ
(:data:`COLUMNS`), with a header block of ``# key = value`` provenance lines.
:class:`RodsError`, the error of every rods module, lives here, at the bottom
of their imports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_path, check_writable, write_errors
from .errors import GeomtrackError

__all__ = ["RodsError", "COLUMNS", "OPTIONAL", "RodsResult", "write_rods_csv",
           "read_rods_csv"]

#: Columns of a rods table, in the CSV's order, with their units.
COLUMNS = ("theta_deg", "torque_top_Nmm", "torque_bottom_Nmm", "axial_force_N",
           "L_B_mm", "min_gap_mm", "kinetic_energy_mJ", "drag_torque_Nmm")
#: Diagnostic columns a table may lack (read as NaN).
OPTIONAL = ("kinetic_energy_mJ", "drag_torque_Nmm")


class RodsError(GeomtrackError, ValueError):
    """Bad settings for a rod simulation, a bad rods table, or PyElastica missing."""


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
    geomtrack.atomic.OutputError
        ``path`` is a folder, its folder is not writable, ``force`` would
        replace a file geomtrack did not write, or the disk filled up.
    """
    path = Path(path)
    check_writable(path, force=force)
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
    with write_errors(path), atomic_path(path, force=force) as tmp:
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
