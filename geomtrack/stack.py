"""Write a rendered synthetic stack with its ground truth, and read the truth back.

Three layouts, all written frame by frame as :func:`geomtrack.synth.render_sequence`
yields them (memory does not grow with the number of frames) and atomically (into a
temporary name beside the output, renamed when complete, so a crash never leaves a
half-written stack under the final name):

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

import csv
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from .synth import (FLAG_TRUTH_KEYS, FRAME_TRUTH_KEYS, SEQUENCE_TRUTH_KEYS, RenderError,
                    render_sequence)

__all__ = ["StackError", "FORMATS", "write_stack", "read_truth", "truth_paths"]

#: The layouts :func:`write_stack` writes.
FORMATS = ("h5", "png", "tiff")


class StackError(RenderError):
    """A stack that cannot be written or whose truth cannot be read."""


def _version():
    from . import __version__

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


def _json_value(v):
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _csv_value(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def _tmp_name(path):
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def write_stack(scene, out, *, fmt="h5", progress=True, force=False, compression=6,
                workers=1):
    """Render every frame of a synthetic scene and write frames plus truth.

    Parameters
    ----------
    scene : Scene
        With a ``[render]`` section and ``twist.count`` (or ``twist.angles_csv``).
    out : path-like
        The HDF5 file (``fmt="h5"``), the folder of PNGs (``"png"``), or the
        multi-page TIFF (``"tiff"``).
    fmt : {"h5", "png", "tiff"}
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
    """
    if fmt not in FORMATS:
        raise StackError(f"fmt = {fmt!r}: expected one of " + ", ".join(map(repr, FORMATS)))
    if not (isinstance(compression, int) and 0 <= compression <= 9):
        raise StackError(f"compression = {compression!r}: expected a gzip level from 0 to 9")
    out = Path(out)
    targets = [out] + (list(truth_paths(out, fmt)) if fmt == "tiff" else [])
    for t in targets:
        if (t.exists() or t.is_symlink()) and not force:
            raise FileExistsError(f"{t} exists: not overwritten (use force=True, or --force)")
    if not out.parent.exists():
        raise StackError(f"cannot write {out}: the folder {out.parent} does not exist")
    try:
        n = len(scene.angles_deg())
    except ValueError as exc:
        raise StackError(f"cannot render the sequence: {exc}") from None
    frames = render_sequence(scene, progress=progress, workers=workers)
    writer = {"h5": _write_h5, "png": _write_png, "tiff": _write_tiff}[fmt]
    return writer(scene, out, frames, n=n, compression=compression)


def _collect(rows):
    per = {k: np.array([r[k] for r in rows]) for k in FRAME_TRUTH_KEYS}
    per["frame"] = per["frame"].astype(np.int64)
    for k in FLAG_TRUTH_KEYS:
        per[k] = per[k].astype(np.int8)
    for k in FRAME_TRUTH_KEYS:
        if per[k].dtype.kind not in "iu":
            per[k] = per[k].astype(np.float64)
    return per


def _write_h5(scene, out, frames, *, n, compression):
    import h5py

    tmp = _tmp_name(out)
    rows = []
    try:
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
            for k, arr in _collect(rows).items():
                g.create_dataset(k, data=arr, track_times=False)
            for k, v in _sequence_values(rows[0]).items():
                g.attrs[k] = v
            f.attrs["scene"] = json.dumps(scene.to_dict())
            f.attrs["geomtrack_version"] = _version()
            f.attrs["seed"] = int(scene.render.seed if scene.render is not None else 0)
        os.replace(tmp, out) if not out.is_dir() else _replace_dir(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out


def _replace_dir(tmp, out):
    shutil.rmtree(out)
    os.replace(tmp, out)


def _write_truth_files(scene, rows, csv_path, json_path):
    per = _collect(rows)
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FRAME_TRUTH_KEYS)
        for i in range(len(rows)):
            w.writerow([_csv_value(per[k][i]) for k in FRAME_TRUTH_KEYS])
    meta = {k: _json_value(v) for k, v in _sequence_values(rows[0]).items()}
    meta.update({"scene": scene.to_dict(), "geomtrack_version": _version(),
                 "seed": int(scene.render.seed if scene.render is not None else 0)})
    with open(json_path, "w") as fh:
        json.dump(meta, fh, indent=2, sort_keys=True)
        fh.write("\n")


def _write_png(scene, out, frames, *, n, compression):
    import cv2

    tmp = _tmp_name(out)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    rows = []
    try:
        digits = max(5, len(str(n - 1)))
        for i, (img, truth) in enumerate(frames):
            src = img[..., ::-1] if img.ndim == 3 else img  # cv2 writes BGR
            if not cv2.imwrite(str(tmp / f"frame_{i:0{digits}d}.png"), np.ascontiguousarray(src)):
                raise StackError(f"cannot write frame {i} into {tmp}")
            rows.append(truth)
        _write_truth_files(scene, rows, *truth_paths(tmp, "png"))
        if out.exists():
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_tiff(scene, out, frames, *, n, compression):
    import tifffile

    tmp = _tmp_name(out)
    csv_path, json_path = truth_paths(out, "tiff")
    tcsv, tjson = _tmp_name(csv_path), _tmp_name(json_path)
    rows = []
    try:
        with tifffile.TiffWriter(tmp) as tw:
            for img, truth in frames:
                tw.write(img, photometric="rgb" if img.ndim == 3 else "minisblack",
                         compression="zlib", contiguous=False)
                rows.append(truth)
        _write_truth_files(scene, rows, tcsv, tjson)
        os.replace(tcsv, csv_path)
        os.replace(tjson, json_path)
        os.replace(tmp, out)
    except BaseException:
        for p in (tmp, tcsv, tjson):
            p.unlink(missing_ok=True)
        raise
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
    for q in (csv_path, json_path):
        if not q.exists():
            raise StackError(f"cannot read truth: {q} does not exist")
    with open(csv_path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    cols = list(zip(*body)) if body else [()] * len(header)
    out = {}
    for k, col in zip(header, cols):
        if k == "frame" or k in FLAG_TRUTH_KEYS:
            out[k] = np.array([int(c) for c in col], dtype=np.int64 if k == "frame" else np.int8)
        else:
            out[k] = np.array([float(c) for c in col], dtype=np.float64)
    meta = json.loads(json_path.read_text())
    for k in SEQUENCE_TRUTH_KEYS:
        if k in meta:
            out[k] = math.nan if meta[k] is None else meta[k]
    return out
