"""Write a rendered synthetic stack with its ground truth, and read the truth back.

Three layouts, all written frame by frame as :func:`geomtrack.synth.render_sequence`
yields them (memory does not grow with the number of frames) and atomically through
:mod:`geomtrack.atomic` (into a temporary file or folder beside the output, moved
into place with one rename when complete, so a crash never leaves a half-written
stack under the final name; a TIFF and its two truth files are all complete before
any of them replaces an old one):

``h5``
    One HDF5 file. Dataset ``/frames``, shape (frames, height, width[, 3]), uint8 or
    uint16, one frame per chunk, lossless gzip compression; group ``/truth`` with one
    1-D array per per-frame quantity (:data:`geomtrack.synth.FRAME_TRUTH_KEYS`) and
    the sequence values (:data:`geomtrack.synth.SEQUENCE_TRUTH_KEYS`) as its
    attributes; root attributes ``scene`` (the scene as JSON of
    :meth:`Scene.to_dict`), ``geomtrack_version`` and ``seed``.
``png``
    A folder of ``frame_00000.png``, ... with ``truth.csv`` (one row per frame,
    header line) and ``truth.json`` (the sequence values, the scene, the version).
``tiff``
    A multi-page TIFF, with ``<name>.truth.csv`` and ``<name>.truth.json`` beside it.
"""

from __future__ import annotations

import math
import os
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from ..atomic import (OutputError, atomic_folder, atomic_path, commit, mark_folder,
                      output_format, refuse_existing)
from ..tables import TableError, read_table, to_json, write_table_to
from .camera import Camera, _check_scene
from .geometry import RenderError, _dims
from .optics import _fields
from .render import _render, render_sequence
from .truth import FLAG_TRUTH_KEYS, FRAME_TRUTH_KEYS, SEQUENCE_TRUTH_KEYS, frame_truth_keys

__all__ = ["StackError", "FORMATS", "STACK_FORMATS", "stack_format", "write_stack",
           "read_truth", "truth_paths"]

#: The layouts :func:`write_stack` writes.
FORMATS = ("h5", "png", "tiff")
#: The file names of the two single-file layouts, as ``formats`` of
#: :func:`geomtrack.atomic.output_format` (a PNG stack is a folder: any name).
STACK_FORMATS = {"h5": {".h5": "h5", ".hdf5": "h5"}, "tiff": {".tif": "tiff", ".tiff": "tiff"}}


class StackError(RenderError):
    """A stack that cannot be written or whose truth cannot be read."""


def _version():
    from .. import __version__

    return __version__


def truth_paths(out, fmt):
    """Where the truth of a PNG folder or TIFF file goes: (csv path, json path)."""
    out = Path(out)
    if fmt == "png":
        return out / "truth.csv", out / "truth.json"
    if fmt == "tiff":
        return out.with_name(out.name + ".truth.csv"), out.with_name(out.name + ".truth.json")
    raise StackError(f"fmt = {fmt!r}: only 'png' and 'tiff' stacks keep their truth in CSV")


def _sequence_values(truth):
    return {k: truth[k] for k in SEQUENCE_TRUTH_KEYS if k in truth}


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _as_created(path, *, folder=False):
    """Give a temporary file (or folder) the permissions open() (or mkdir) would.

    mkstemp and mkdtemp make them private to the user; a stack is not.
    """
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def stack_format(out, fmt=None):
    """The layout of a stack written to ``out``: the extension's, as for every output.

    Parameters
    ----------
    out : path-like
    fmt : {"h5", "png", "tiff"} or None
        None: from the extension (``.h5``/``.hdf5`` or ``.tif``/``.tiff``); a
        folder of PNGs has no extension to tell it, so it is asked for by name.

    Returns
    -------
    fmt : str

    Raises
    ------
    StackError
        ``fmt`` is not a layout.
    OutputError
        The name's extension is not the one of ``fmt`` (HDF5 under ``a.csv``, a
        TIFF under ``s.h5``), or, without ``fmt``, not a stack's.
    """
    if fmt is not None and fmt not in FORMATS:
        raise StackError(f"fmt = {fmt!r}: expected one of " + ", ".join(map(repr, FORMATS)))
    if fmt == "png":
        return fmt
    if fmt is not None:
        return output_format(out, formats=STACK_FORMATS[fmt], what=f"{fmt} stack")
    try:
        return output_format(out, formats={**STACK_FORMATS["h5"], **STACK_FORMATS["tiff"]},
                             what="stack")
    except OutputError as exc:
        raise OutputError(f"{exc}, or fmt='png' for a folder of PNGs") from None


def write_stack(scene, out, *, fmt=None, progress=True, force=False, compression=6,
                workers=1):
    """Render every frame of a synthetic scene and write frames plus truth.

    Parameters
    ----------
    scene : Scene
        With a ``[render]`` section and ``twist.count`` (or ``twist.angles_csv``).
    out : path-like
        The HDF5 file (``.h5``/``.hdf5``), the multi-page TIFF (``.tif``/``.tiff``),
        or the folder of PNGs (``fmt="png"``, any name).
    fmt : {"h5", "png", "tiff"}, optional
        The layout; default the extension's (:func:`stack_format`). Given, it
        must agree with the extension, so a name never holds another format.
    progress : bool
        Show a tqdm progress bar while rendering.
    force : bool
        Replace an existing output; without it an existing output is an error.
    compression : int
        gzip level (0-9) of the HDF5 frames (lossless at any level).
    workers : int
        Processes rendering in parallel (the frames do not depend on it).

    Returns
    -------
    path : Path
        The output written.

    Raises
    ------
    FileExistsError
        ``out`` exists and ``force`` is false.
    StackError
        Unknown ``fmt`` or a scene that cannot be rendered (message names it).
    OutputError
        An extension that is not the layout's (:func:`stack_format`), before any
        rendering.
    """
    fmt = stack_format(out, fmt)
    if not (isinstance(compression, int) and 0 <= compression <= 9):
        raise StackError(f"compression = {compression!r}: expected a gzip level from 0 to 9")
    out = Path(out)
    targets = [out] + (list(truth_paths(out, fmt)) if fmt == "tiff" else [])
    for t in targets:
        refuse_existing(t, force=force)
        if fmt != "png" and t.is_dir():
            raise StackError(f"cannot write {t}: it is a folder")
    if not out.parent.exists():
        raise StackError(f"cannot write {out}: the folder {out.parent} does not exist")
    try:
        n = len(scene.angles_deg())
    except ValueError as exc:
        raise StackError(f"cannot render the sequence: {exc}") from None
    frames = render_sequence(scene, progress=progress, workers=workers)
    writer = {"h5": _write_h5, "png": _write_png, "tiff": _write_tiff}[fmt]
    return writer(scene, out, frames, n=n, compression=compression, force=force)


def _collect(rows, keys=FRAME_TRUTH_KEYS):
    per = {k: np.array([r[k] for r in rows]) for k in keys}
    per["frame"] = per["frame"].astype(np.int64)
    for k in FLAG_TRUTH_KEYS:
        per[k] = per[k].astype(np.int8)
    for k in keys:
        if per[k].dtype.kind not in "iu":
            per[k] = per[k].astype(np.float64)
    return per


def _write_h5(scene, out, frames, *, n, compression, force):
    import h5py

    rows = []
    with atomic_path(out, force=force) as tmp:
        with h5py.File(tmp, "w") as f:
            ds = None
            for i, (img, truth) in enumerate(frames):
                if ds is None:
                    ds = f.create_dataset("frames", shape=(n,) + img.shape, dtype=img.dtype,
                                          chunks=(1,) + img.shape, compression="gzip",
                                          compression_opts=compression, shuffle=True,
                                          track_times=False)
                ds[i] = img
                rows.append(truth)
            g = f.create_group("truth")
            for k, arr in _collect(rows, frame_truth_keys(scene)).items():
                g.create_dataset(k, data=arr, track_times=False)
            for k, v in _sequence_values(rows[0]).items():
                g.attrs[k] = v
            # in the scene's own key order, as the stored fixtures have it
            f.attrs["scene"] = to_json(scene.to_dict(), sort_keys=False)
            f.attrs["geomtrack_version"] = _version()
            f.attrs["seed"] = int(scene.render.seed if scene.render is not None else 0)
        _as_created(tmp)
    return out


def _write_truth_files(scene, rows, csv_path, json_path):
    """The truth of a PNG folder or TIFF: a plain table and its JSON sidecar
    (:func:`geomtrack.tables.write_table_to`), written to the paths given."""
    keys = frame_truth_keys(scene)
    meta = dict(_sequence_values(rows[0]))
    # the sidecar lists the table's columns (written by write_table_to), so the pair
    # is recognised as geomtrack's (geomtrack.atomic.is_geomtrack_file) and --force
    # may replace it
    meta.update({"scene": scene.to_dict(), "geomtrack_version": _version(),
                 "seed": int(scene.render.seed if scene.render is not None else 0)})
    # NaN (a height where nothing is in contact) written "nan", as it always was
    write_table_to(csv_path, _collect(rows, keys), sidecar=json_path, meta=meta,
                   na_rep="nan", name=csv_path)


def _write_png(scene, out, frames, *, n, compression, force):
    import cv2

    rows = []
    with atomic_folder(out, force=force) as tmp:
        digits = max(5, len(str(n - 1)))
        names = []
        for i, (img, truth) in enumerate(frames):
            src = img[..., ::-1] if img.ndim == 3 else img  # cv2 writes BGR
            name = f"frame_{i:0{digits}d}.png"
            if not cv2.imwrite(str(tmp / name), np.ascontiguousarray(src)):
                raise StackError(f"cannot write frame {i} into {tmp}")
            names.append(name)
            rows.append(truth)
        truth_files = truth_paths(tmp, "png")
        _write_truth_files(scene, rows, *truth_files)
        # the marker lets --force replace this folder (geomtrack.atomic.folder_is_ours)
        mark_folder(tmp, "frames", names + [p.name for p in truth_files])
    return out


def _write_tiff(scene, out, frames, *, n, compression, force):
    import tifffile

    targets = [out, *truth_paths(out, "tiff")]
    rows = []
    with ExitStack() as stack:
        # All three complete before any replaces its old version.
        tmp, tcsv, tjson = (stack.enter_context(atomic_path(p, force=force, move=False))
                            for p in targets)
        with tifffile.TiffWriter(tmp) as tw:
            for img, truth in frames:
                # the Software tag names geomtrack (geomtrack.atomic.is_geomtrack_file)
                tw.write(img, photometric="rgb" if img.ndim == 3 else "minisblack",
                         compression="zlib", contiguous=False,
                         software=f"geomtrack {_version()}")
                rows.append(truth)
        _write_truth_files(scene, rows, tcsv, tjson)
        for t, p in zip((tcsv, tjson, tmp), targets[1:] + targets[:1]):
            _as_created(t)
            commit(t, p, force=force)
    return out


def read_truth(path):
    """The ground truth stored with a synthetic stack.

    Parameters
    ----------
    path : path-like
        An HDF5 stack (``file.h5``, optionally ``file.h5:/frames``), a PNG folder,
        or a multi-page TIFF written by :func:`write_stack`.

    Returns
    -------
    truth : dict
        Per-frame keys map to (N,) arrays, sequence keys to scalars or strings
        (NaN where a value does not apply, e.g. ``distance_mm`` of an orthographic
        camera), as :func:`geomtrack.synth.sequence_truth` returns them.
    """
    text = str(path)
    p = Path(text)
    if not p.exists() and ":" in text:
        p = Path(text.rsplit(":", 1)[0])
    if p.is_dir():
        return _read_truth_files(*truth_paths(p, "png"))
    if p.suffix.lower() in (".tif", ".tiff"):
        return _read_truth_files(*truth_paths(p, "tiff"))
    if not p.exists():
        raise StackError(f"cannot read truth: {p} does not exist")
    import h5py

    try:
        with h5py.File(p, "r") as f:
            if "truth" not in f:
                raise StackError(f"{p} has no /truth group: not a synthetic stack")
            g = f["truth"]
            out = {k: g[k][()] for k in g.keys()}
            for k, v in g.attrs.items():
                out[k] = v.decode() if isinstance(v, bytes) else (
                    v.item() if isinstance(v, np.generic) else v)
    except OSError as exc:
        raise StackError(f"cannot read truth from {p}: {exc}") from None
    return out


def _read_truth_files(csv_path, json_path):
    """Read the truth table and its sidecar (:func:`geomtrack.tables.read_table`);
    files of earlier versions (CRLF line ends) read the same."""
    for q in (csv_path, json_path):
        if not q.exists():
            raise StackError(f"cannot read truth: {q} does not exist")
    try:
        cols, meta = read_table(csv_path)
    except TableError as exc:
        raise StackError(f"cannot read truth: {exc}") from None
    out = {}
    for k, col in cols.items():
        whole = k == "frame" or k in FLAG_TRUTH_KEYS
        if col.dtype.kind != "f" or (whole and not np.all(np.isfinite(col))):
            raise StackError(f"cannot read truth: {csv_path}, column {k!r} holds "
                             f"{'a cell that is not a whole number' if whole else 'text'}")
        if whole:
            out[k] = col.astype(np.int64 if k == "frame" else np.int8)
        else:
            out[k] = np.asarray(col, dtype=np.float64)
    for k in SEQUENCE_TRUTH_KEYS:
        if k in meta:
            out[k] = math.nan if meta[k] is None else meta[k]
    return out


# --------------------------------------------------------------------------
# Parallel rendering
# --------------------------------------------------------------------------
_WORKER = {}


def _init_render_worker(scene):
    """Set a worker process up once: the scene, its camera and its per-scene fields."""
    r = _check_scene(scene)
    v = Camera.from_scene(scene)
    _WORKER.update(scene=scene, view=v, fields=_fields(r, v, _dims(scene)))


def _render_task(g, index):
    w = _WORKER
    return _render(w["scene"], g, index, w["view"], w["fields"])


def _render_parallel(scene, frames, workers):
    """Frames rendered by a pool of processes, in order, with bounded look-ahead."""
    import collections
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")  # safe with OpenCV's and BLAS's threads
    pending = collections.deque()
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_init_render_worker, initargs=(scene,)) as ex:
        try:
            for i, g in enumerate(frames):
                pending.append(ex.submit(_render_task, g, i))
                if len(pending) >= 2 * workers:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for fut in pending:
                fut.cancel()
