"""The result of measuring a sequence, and its files (HDF5 and CSV), written atomically.

Layout of the HDF5 file (``shared/SCENE.md``, plus the extra columns of
:data:`COLUMNS`):

- group ``/frames``: one dataset per column, one row per frame; ``contact`` is
  uint8 (1 in contact, 0 not), ``status`` and ``stages`` are UTF-8 strings;
  each dataset has a ``units`` attribute.
- attributes of ``/``: ``theta_c_deg``, ``theta_c_err_deg``, ``theta_c_method``,
  ``px_per_mm``, ``R_360_mm``, ``n_frames``; ``calibration``,
  ``stages_skipped``, ``provenance`` as JSON strings; and for a quick look
  with ``h5dump``, the provenance items ``geomtrack_version``, ``date``,
  ``frames``, ``scene`` (JSON) and ``options`` (JSON) on their own.

The CSV has one header line naming the columns, then one line per frame; NaN is
written as an empty field.

Both files are written to a temporary file in the destination folder and
renamed into place, so a reader never sees half a file and an interrupted run
leaves nothing behind. An existing file is refused unless ``force=True``.
"""

from __future__ import annotations

import csv as _csv
import json
import math
import os
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_path, commit
from .errors import GeomtrackError

__all__ = ["ResultError", "MeasureResult", "write_result", "read_result",
           "check_writable", "to_json", "COLUMNS", "FLOAT_COLUMNS", "UNITS", "FORMAT"]

#: Per-frame columns, in file order.
COLUMNS = ("frame", "theta_deg", "contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm",
           "pitch_mm", "z_top_mm", "z_bottom_mm", "status", "stages")
#: The per-frame columns that are floats (NaN where not measured).
FLOAT_COLUMNS = ("theta_deg", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
                 "z_top_mm", "z_bottom_mm")
#: Units of each column, stored as the ``units`` attribute of its dataset.
UNITS = {"frame": "1", "theta_deg": "degree", "contact": "1", "L_B_mm": "mm",
         "L_B_err_mm": "mm", "R_mm": "mm", "R_err_mm": "mm", "pitch_mm": "mm",
         "z_top_mm": "mm", "z_bottom_mm": "mm", "status": "", "stages": ""}
#: Value of the root attribute ``format`` of a result file.
FORMAT = "geomtrack.measure/1"
_SEQUENCE = ("theta_c_deg", "theta_c_err_deg", "px_per_mm", "R_360_mm")


class ResultError(GeomtrackError, ValueError):
    """A measurement result (object or file) that is not what it should be."""


@dataclass(frozen=True, eq=False)
class MeasureResult:
    """What :func:`geomtrack.run.measure_sequence` measured: one row per frame.

    Attributes
    ----------
    frame : (N,) ndarray of int
        Index in the sequence, from 0.
    theta_deg : (N,) ndarray of float, degrees
    contact : (N,) ndarray of bool
        True where a double helix is present. False, and meaningless, where
        ``status`` is not ``"ok"``.
    L_B_mm, L_B_err_mm : (N,) ndarray of float, mm
        Axial length of the double helix (0 before contact) and its uncertainty.
    R_mm, R_err_mm : (N,) ndarray of float, mm
        Helix radius (NaN before contact) and its uncertainty.
    pitch_mm : (N,) ndarray of float, mm
        Helix pitch, NaN where it cannot be seen.
    z_top_mm, z_bottom_mm : (N,) ndarray of float, mm
        Axial positions of the helix ends, from the fixed clamp.
    status : (N,) ndarray of str
        ``"ok"`` or a short reason why the frame was not measured (then the
        float columns are NaN).
    stages : (N,) ndarray of str
        The measurement stages that ran on the frame, joined by ``"+"``.
    theta_c_deg, theta_c_err_deg : float, degrees
        Contact angle estimated from the whole sequence, and its uncertainty
        (NaN when the sequence does not show the onset).
    theta_c_method : str
        How ``theta_c_deg`` was estimated.
    px_per_mm : float
        Image scale used.
    R_360_mm : float, mm
        Helix radius at theta = 360 degrees (NaN when not measured).
    calibration : dict
        How ``px_per_mm`` was obtained (see :func:`geomtrack.view.find_view`).
    stages_skipped : tuple of str
        Measurement stages that did not run on any frame.
    provenance : dict
        geomtrack version, scene, frame source, options, date, ...
    """
    frame: np.ndarray
    theta_deg: np.ndarray
    contact: np.ndarray
    L_B_mm: np.ndarray
    L_B_err_mm: np.ndarray
    R_mm: np.ndarray
    R_err_mm: np.ndarray
    pitch_mm: np.ndarray
    z_top_mm: np.ndarray
    z_bottom_mm: np.ndarray
    status: np.ndarray
    stages: np.ndarray
    theta_c_deg: float = math.nan
    theta_c_err_deg: float = math.nan
    theta_c_method: str = ""
    px_per_mm: float = math.nan
    R_360_mm: float = math.nan
    calibration: dict = field(default_factory=dict)
    stages_skipped: tuple = ()
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        set_ = object.__setattr__  # frozen: normalise once, here
        set_(self, "frame", np.asarray(self.frame, dtype=np.int64))
        n = self.frame.shape
        if len(n) != 1:
            raise ResultError(f"frame has shape {n}: expected a 1-D column")
        set_(self, "contact", np.asarray(self.contact, dtype=bool))
        for name in FLOAT_COLUMNS:
            set_(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in ("status", "stages"):
            set_(self, name, np.asarray(getattr(self, name), dtype=str))
        for name in COLUMNS:
            shape = getattr(self, name).shape
            if shape != n:
                raise ResultError(f"column {name} has shape {shape} but frame has {n}: "
                                  "expected one value per frame")
        for name in _SEQUENCE:
            set_(self, name, float(getattr(self, name)))
        set_(self, "theta_c_method", str(self.theta_c_method))
        set_(self, "stages_skipped", tuple(str(s) for s in self.stages_skipped))

    def __len__(self):
        return self.frame.size

    @property
    def ok(self):
        """(N,) ndarray of bool: the frames whose ``status`` is ``"ok"``."""
        return self.status == "ok"

    def columns(self):
        """The per-frame columns as a dict of arrays, in :data:`COLUMNS` order."""
        return {name: getattr(self, name) for name in COLUMNS}


# --- JSON -----------------------------------------------------------------------
def _jsonable(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (Path, os.PathLike)):
        return os.fspath(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if hasattr(obj, "__dataclass_fields__"):
        from dataclasses import asdict

        return asdict(obj)
    return repr(obj)


def to_json(obj):
    """JSON text of ``obj``; numpy values, paths and dataclasses converted, NaN kept."""
    return json.dumps(obj, default=_jsonable, sort_keys=True)


# --- writing ----------------------------------------------------------------------
def check_writable(out, *, csv=None, force=False):
    """Refuse, before any work, to overwrite existing result files.

    Parameters
    ----------
    out : path-like
        The HDF5 result file.
    csv : path-like, optional
    force : bool, keyword-only
        Allow overwriting.

    Raises
    ------
    FileExistsError
        An output exists and ``force`` is False; the message names it.
    FileNotFoundError
        The folder of an output does not exist.
    """
    for path in (out, csv):
        if path is None:
            continue
        p = Path(path)
        if p.exists() and not force:
            raise FileExistsError(f"{p} exists: use --force (force=True) to overwrite it")
        if not p.parent.is_dir():
            raise FileNotFoundError(f"cannot write {p}: the folder {p.parent} does not exist")
    if out is not None and csv is not None and Path(out).resolve() == Path(csv).resolve():
        raise FileExistsError(f"the HDF5 and the CSV output are the same file {out}")


def write_result(result, out, *, csv=None, force=False):
    """Write a result as HDF5 (and CSV), atomically.

    Parameters
    ----------
    result : MeasureResult
    out : path-like
        The HDF5 file.
    csv : path-like, optional, keyword-only
        Also write the per-frame columns as CSV with a header line.
    force : bool, keyword-only
        Overwrite existing files. Without it an existing file is refused
        (FileExistsError naming it) and nothing is written.

    Notes
    -----
    Each file is written to a temporary file in its own folder, flushed to
    disk, then moved into place (``os.replace`` with ``force``; otherwise a
    hard link, which fails rather than replace a file that appeared in the
    meantime). On any error the temporary files are removed.
    """
    if not isinstance(result, MeasureResult):
        raise ResultError(f"result is a {type(result).__name__}: expected a MeasureResult")
    check_writable(out, csv=csv, force=force)
    jobs = [(Path(out), _write_hdf5)]
    if csv is not None:
        jobs.append((Path(csv), _write_csv))
    with ExitStack() as stack:
        temps = [(stack.enter_context(atomic_path(path, force=force, move=False)), path, writer)
                 for path, writer in jobs]
        for tmp, _, writer in temps:
            writer(result, tmp)
        for tmp, path, _ in temps:  # both files written: only now move them into place
            commit(tmp, path, force=force)


def _write_hdf5(result, path):
    import h5py

    with h5py.File(path, "w") as f:
        g = f.create_group("frames")
        for name in COLUMNS:
            values = getattr(result, name)
            if name == "contact":
                values = values.astype(np.uint8)
            elif name in ("status", "stages"):
                values = np.array([s.encode("utf-8") for s in values], dtype=object)
                ds = g.create_dataset(name, data=values,
                                      dtype=h5py.string_dtype("utf-8"))
                ds.attrs["units"] = UNITS[name]
                continue
            ds = g.create_dataset(name, data=values)
            ds.attrs["units"] = UNITS[name]
        a = f.attrs
        a["format"] = FORMAT
        a["n_frames"] = len(result)
        for name in _SEQUENCE:
            a[name] = getattr(result, name)
        a["theta_c_method"] = result.theta_c_method
        a["calibration"] = to_json(result.calibration)
        a["stages_skipped"] = to_json(list(result.stages_skipped))
        a["provenance"] = to_json(result.provenance)
        prov = result.provenance
        for key in ("geomtrack_version", "date", "frames"):
            if key in prov:
                a[key] = str(prov[key])
        for key in ("scene", "options"):
            if key in prov:
                a[key] = to_json(prov[key])
        f.flush()
        # h5py closes the file at the end of the block; fsync after, below.
    _fsync(path)


def _fsync(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _csv_value(name, v):
    if name == "contact":
        return str(int(v))
    if name in FLOAT_COLUMNS:
        return "" if not math.isfinite(v) else repr(float(v))
    return str(v)


def _write_csv(result, path):
    cols = result.columns()
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = _csv.writer(fh)
        w.writerow(COLUMNS)
        for i in range(len(result)):
            w.writerow([_csv_value(name, cols[name][i]) for name in COLUMNS])
        fh.flush()
        os.fsync(fh.fileno())


# --- reading --------------------------------------------------------------------
def read_result(path):
    """Read a result file written by :func:`write_result`.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    result : MeasureResult

    Raises
    ------
    ResultError
        The file is not a geomtrack measurement result.
    """
    import h5py

    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise ResultError(f"cannot open {p} as HDF5: {exc}") from None
    with f:
        if f.attrs.get("format") != FORMAT or "frames" not in f:
            raise ResultError(f"{p} is not a geomtrack measurement result "
                              f"(format attribute {f.attrs.get('format')!r}, "
                              f"expected {FORMAT!r})")
        g = f["frames"]
        cols = {}
        for name in COLUMNS:
            if name not in g:
                raise ResultError(f"{p} has no dataset /frames/{name}")
            ds = g[name]
            if name in ("status", "stages"):
                cols[name] = np.array(ds.asstr()[()], dtype=str)
            else:
                cols[name] = ds[()]
        a = f.attrs
        seq = {name: float(a[name]) for name in _SEQUENCE}
        return MeasureResult(
            **cols, **seq,
            theta_c_method=str(a["theta_c_method"]),
            calibration=json.loads(a["calibration"]),
            stages_skipped=tuple(json.loads(a["stages_skipped"])),
            provenance=json.loads(a["provenance"]))
