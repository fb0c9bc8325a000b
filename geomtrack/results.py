"""The result of measuring a sequence, and its files (HDF5 and CSV), written atomically.

Layout of the HDF5 file (the per-frame columns of :data:`COLUMNS`, then those of
:data:`CAMERA_COLUMNS` and :data:`LOAD_COLUMNS` where the result has them):

- group ``/frames``: one dataset per column, one row per frame; ``contact`` is
  uint8 (1 in contact, 0 not), ``status`` and ``stages`` are UTF-8 strings;
  each dataset has a ``units`` attribute.
- attributes of ``/``: ``theta_c_deg``, ``theta_c_err_deg``, ``theta_c_method``,
  ``px_per_mm``, ``R_360_mm``, ``n_frames``; ``calibration``, ``view``,
  ``stages_skipped``, ``provenance`` as JSON strings; and for a quick look
  with ``h5dump``, the provenance items ``geomtrack_version``, ``date``,
  ``frames``, ``scene`` (JSON) and ``options`` (JSON) on their own.

The format of a file is its extension's: ``.h5``/``.hdf5`` as above, ``.csv``
a plain table (:mod:`geomtrack.tables`: one header row naming the columns, one
row per frame, NaN as an empty field, ``contact`` as 0/1) with the sequence
values (``theta_c_deg``, ``theta_c_err_deg``, ``theta_c_method``,
``px_per_mm``, ``R_360_mm``, ``n_frames``, ``format``), the units, the
calibration, the view, the skipped stages and the provenance in its JSON sidecar
(``r.json`` beside ``r.csv``).

Every file is written to a temporary file in the destination folder and
renamed into place, so a reader never sees half a file and an interrupted run
leaves nothing behind. An existing file is refused unless ``force=True``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import (OutputError, atomic_paths, check_writable as _check_output,
                     hdf5_for_writing, output_format, write_errors)
from .errors import GeomtrackError, OutputExistsError
from .tables import TableError, read_table, sidecar_path, to_json, write_table_to

__all__ = ["ResultError", "OutputError", "MeasureResult", "write_result", "read_result",
           "check_writable", "to_json", "COLUMNS", "FLOAT_COLUMNS", "CAMERA_COLUMNS",
           "LOAD_COLUMNS", "UNITS",
           "FORMAT"]

#: Per-frame columns, in file order.
COLUMNS = ("frame", "theta_deg", "contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm",
           "pitch_mm", "z_top_mm", "z_bottom_mm", "status", "stages")
#: The per-frame columns that are floats (NaN where not measured).
FLOAT_COLUMNS = ("theta_deg", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
                 "z_top_mm", "z_bottom_mm")
#: Per-frame columns of a run that followed the camera (the fixed clamp's face in
#: view), after :data:`COLUMNS`: how far the camera moved along the image rows
#: since the first frame (px; NaN where the face was not found in the frame, which
#: was then measured at the first frame's rows).
CAMERA_COLUMNS = ("camera_shift_px",)
#: Per-frame columns of a load-mode measurement only (``[clamps] load_N``), after
#: :data:`COLUMNS`: the clamp distance from the fixed clamp's face to the sliding
#: clamp's face tracked in the frame, and the untwisted distance under the load
#: minus it (NaN where the face was not found).
LOAD_COLUMNS = ("L_mm", "contraction_mm")
#: Units of each column, stored as the ``units`` attribute of its dataset.
UNITS = {"frame": "1", "theta_deg": "degree", "contact": "1", "L_B_mm": "mm",
         "L_B_err_mm": "mm", "R_mm": "mm", "R_err_mm": "mm", "pitch_mm": "mm",
         "z_top_mm": "mm", "z_bottom_mm": "mm", "status": "", "stages": "",
         "L_mm": "mm", "contraction_mm": "mm", "camera_shift_px": "px"}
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
    view : dict
        The fields of the :class:`geomtrack.view.View` found on the first frame
        (axis column and tilt, clamp rows, scale, image shape, ...): what
        :mod:`geomtrack.annotate` draws from, each frame at its clamp rows moved
        by ``camera_shift_px``. Empty for a result written before it was stored.
    camera_shift_px : (N,) ndarray of float, px, or None
        Where the view follows the fixed clamp's face (``fixed_face_ref_px``):
        how far the camera moved along the image rows since the first frame,
        found in each frame; the frame was measured at the view's clamp rows
        plus this (NaN: not found, the first frame's rows). None where the face
        is not followed (clamps out of view) and in results written before it
        was stored.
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
    view: dict = field(default_factory=dict)
    L_mm: np.ndarray | None = None
    contraction_mm: np.ndarray | None = None
    camera_shift_px: np.ndarray | None = None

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
        for name in CAMERA_COLUMNS + LOAD_COLUMNS:
            if getattr(self, name) is not None:
                set_(self, name, np.asarray(getattr(self, name), dtype=float))
        for name in self._names():
            shape = getattr(self, name).shape
            if shape != n:
                raise ResultError(f"column {name} has shape {shape} but frame has {n}: "
                                  "expected one value per frame")
        for name in _SEQUENCE:
            set_(self, name, float(getattr(self, name)))
        set_(self, "theta_c_method", str(self.theta_c_method))
        set_(self, "stages_skipped", tuple(str(s) for s in self.stages_skipped))
        set_(self, "view", dict(self.view or {}))

    def __len__(self):
        return self.frame.size

    @property
    def ok(self):
        """(N,) ndarray of bool: the frames whose ``status`` is ``"ok"``."""
        return self.status == "ok"

    def _names(self):
        """:data:`COLUMNS`, then :data:`CAMERA_COLUMNS` and :data:`LOAD_COLUMNS` when
        the result has them."""
        return COLUMNS + tuple(n for n in CAMERA_COLUMNS + LOAD_COLUMNS
                               if getattr(self, n) is not None)

    def columns(self):
        """The per-frame columns as a dict of arrays, in :data:`COLUMNS` order (then
        :data:`CAMERA_COLUMNS` where the camera was followed, :data:`LOAD_COLUMNS`
        in load mode)."""
        return {name: getattr(self, name) for name in self._names()}


# --- writing ----------------------------------------------------------------------
def _outputs(out, csv):
    """The files a result is written to: [(path, writer)], the sidecars included."""
    fmt = output_format(out, what="output")
    jobs = [(Path(out), "h5")] if fmt == "h5" else [(Path(out), "csv")]
    if csv is not None:
        output_format(csv, formats={".csv": "csv"}, what="csv output")
        jobs.append((Path(csv), "csv"))
    paths = [p for p, _ in jobs] + [sidecar_path(p) for p, f in jobs if f == "csv"]
    seen = {}
    for p in paths:
        key = os.path.abspath(p)
        if key in seen:
            raise OutputExistsError(f"two outputs are the same file {p}: the HDF5, the CSV "
                                  "and the CSV's JSON sidecar must differ")
        seen[key] = p
    return jobs, paths


def check_writable(out, *, csv=None, force=False):
    """Refuse, before any work, to overwrite existing result files.

    Parameters
    ----------
    out : path-like
        The result file: ``.h5``/``.hdf5`` (HDF5) or ``.csv`` (CSV with its
        JSON sidecar).
    csv : path-like, optional
        A second copy of the per-frame table as CSV (with its sidecar).
    force : bool, keyword-only
        Allow overwriting.

    Raises
    ------
    geomtrack.atomic.OutputError
        An extension other than those above.
    FileExistsError
        An output (a sidecar included) exists and ``force`` is False, or two
        outputs are the same file; the message names it.
    FileNotFoundError
        The folder of an output does not exist.
    geomtrack.atomic.OutputError
        Also: an output is a folder, its folder is not writable (a probe file
        of the writer's temporary name is created and removed there), or
        ``force`` would replace a file geomtrack did not write
        (:func:`geomtrack.atomic.refuse_foreign`).
    """
    _, paths = _outputs(out, csv)
    for p in paths:
        _check_output(p, force=force)


def write_result(result, out, *, csv=None, force=False):
    """Write a result as HDF5 or CSV (the format from ``out``'s extension), atomically.

    Parameters
    ----------
    result : MeasureResult
    out : path-like
        ``.h5``/``.hdf5``: the HDF5 layout of this module. ``.csv``: the
        per-frame table, plain, with the sequence values, the calibration and
        the provenance in the JSON sidecar (``r.json`` beside ``r.csv``).
    csv : path-like, optional, keyword-only
        Also write the per-frame table as CSV (with its sidecar).
    force : bool, keyword-only
        Overwrite existing files. Without it an existing file is refused
        (FileExistsError naming it) and nothing is written.

    Raises
    ------
    TypeError
        ``result`` is not a MeasureResult.
    geomtrack.atomic.OutputError
        An extension other than ``.h5``, ``.hdf5`` or ``.csv``.

    Notes
    -----
    Every file is written to a temporary file in its own folder, flushed to
    disk, and only once all are written are they moved into place
    (``os.replace`` with ``force``; otherwise a hard link, which fails rather
    than replace a file that appeared in the meantime). On any error the
    temporary files are removed.
    """
    if not isinstance(result, MeasureResult):
        raise TypeError(f"result is a {type(result).__name__}: expected a MeasureResult")
    check_writable(out, csv=csv, force=force)
    jobs, paths = _outputs(out, csv)
    with write_errors(out, hdf5=True), atomic_paths(paths, force=force) as tmps:
        tmp = dict(zip(paths, tmps))
        for path, fmt in jobs:
            if fmt == "h5":
                _write_hdf5(result, tmp[path])
            else:
                _write_csv(result, tmp[path], tmp[sidecar_path(path)])


def _write_hdf5(result, path):
    import h5py

    with hdf5_for_writing(path) as f:
        g = f.create_group("frames")
        for name in result._names():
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
        a["view"] = to_json(result.view)
        a["stages_skipped"] = to_json(list(result.stages_skipped))
        a["provenance"] = to_json(result.provenance)
        prov = result.provenance
        # every HDF5 file of the package says so: what --force may replace
        from . import __version__

        a["geomtrack_version"] = str(prov.get("geomtrack_version", __version__))
        for key in ("date", "frames"):
            if key in prov:
                a[key] = str(prov[key])
        for key in ("scene", "options"):
            if key in prov:
                a[key] = to_json(prov[key])
        # the file is flushed and closed at the end of the block; fsync after, below.
    _fsync(path)


def _fsync(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sequence(result):
    """What a CSV's sidecar holds: everything of a result that is not a column."""
    return {"format": FORMAT, "n_frames": len(result),
            **{name: getattr(result, name) for name in _SEQUENCE},
            "theta_c_method": result.theta_c_method, "calibration": result.calibration,
            "view": result.view,
            "stages_skipped": list(result.stages_skipped), "provenance": result.provenance}


def _write_csv(result, path, sidecar):
    cols = result.columns()
    cols["contact"] = cols["contact"].astype(np.uint8)
    write_table_to(path, cols, sidecar=sidecar, meta=_sequence(result), units=UNITS)


# --- reading --------------------------------------------------------------------
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _is_hdf5(path):
    try:
        with open(path, "rb") as fh:
            return fh.read(8) == _HDF5_SIGNATURE
    except OSError:
        return False


def read_result(path):
    """Read a result file written by :func:`write_result` (HDF5, or CSV and its sidecar).

    Parameters
    ----------
    path : path-like
        ``.h5``/``.hdf5``, or ``.csv`` with its JSON sidecar beside it. A CSV
        without a sidecar is read with the sequence values NaN and no
        provenance; a ``.csv`` that holds HDF5 (written by earlier versions of
        ``geomtrack measure --out r.csv``) is read as HDF5.

    Returns
    -------
    result : MeasureResult

    Raises
    ------
    TypeError
        ``path`` is not a path.
    ResultError
        The file is not a geomtrack measurement result.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path is a {type(path).__name__}: expected a str or path")
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in (".h5", ".hdf5") or _is_hdf5(p):
        return _read_hdf5(p)
    if suffix == ".csv":
        return _read_csv(p)
    raise ResultError(f"{p}: expected a result file ending in .h5, .hdf5 or .csv")


def _read_csv(p):
    try:
        cols, meta = read_table(p, text=("status", "stages"))
    except TableError as exc:
        raise ResultError(str(exc)) from None
    if meta.get("format", FORMAT) != FORMAT:
        raise ResultError(f"{p} is not a geomtrack measurement result (format "
                          f"{meta.get('format')!r} in its sidecar, expected {FORMAT!r})")
    missing = [name for name in COLUMNS if name not in cols]
    if missing:
        raise ResultError(f"{p} is not a geomtrack measurement result: no column "
                          f"{missing[0]!r}")
    data = {name: cols[name] for name in COLUMNS + CAMERA_COLUMNS + LOAD_COLUMNS
            if name in cols}
    for name in ("frame", "contact"):
        v = data[name]
        if not np.all(np.isfinite(v)):
            raise ResultError(f"{p}: column {name} has an empty or non-numeric cell")
        data[name] = v.astype(np.int64)

    def num(key):
        v = meta.get(key)
        return math.nan if v is None else float(v)

    return MeasureResult(
        **data, **{name: num(name) for name in _SEQUENCE},
        theta_c_method=str(meta.get("theta_c_method", "")),
        calibration=dict(meta.get("calibration") or {}),
        stages_skipped=tuple(meta.get("stages_skipped") or ()),
        provenance=dict(meta.get("provenance") or {}),
        view=dict(meta.get("view") or {}))


def _read_hdf5(p):
    import h5py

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
        for name in CAMERA_COLUMNS + LOAD_COLUMNS:   # a followed camera's, load mode's
            if name in g:
                cols[name] = g[name][()]
        a = f.attrs
        seq = {name: float(a[name]) for name in _SEQUENCE}
        return MeasureResult(
            **cols, **seq,
            theta_c_method=str(a["theta_c_method"]),
            calibration=json.loads(a["calibration"]),
            stages_skipped=tuple(json.loads(a["stages_skipped"])),
            provenance=json.loads(a["provenance"]),
            # results written before the view was stored have none
            view=json.loads(a["view"]) if "view" in a else {})
