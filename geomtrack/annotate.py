"""Frames with what was measured drawn on them: axis, clamps, bands, helix ends, R envelope.

In the spirit of ``trackpy.annotate``: one look at a frame says whether the
measurement saw what a person sees. Everything drawn comes from the result
file (the view the run used and the frame's row) and the scene's geometry,
never from the pixels, so a wrong line on the picture is a wrong number in the
table:

* the twist axis, from the fixed to the turned clamp plane (the view's axis
  column at mid-height and its tilt);
* the clamp faces, short bars across the axis at z = 0 and z = L, or, for a
  view without clamps (a close-up), a note that they are out of the frame;
  where the run followed the camera, each frame's at the rows it was measured
  at (the view's moved by its ``camera_shift_px``), and in load mode the
  sliding clamp at the frame's tracked distance ``L_mm``;
* the edges of the straight bands, in the geometry the measurement implies:
  each band's centre runs from x = W/2 at the fixed clamp to the helix's
  top end at x = 2 R^2 / W (eq. (thetac)), and from x = R cos(theta -
  theta_c/2) at the bottom end to (W/2) cos theta at the turned clamp; an
  edge lies R sqrt(1 + x'^2) from the centre across the axis. Before
  contact the band runs straight from W/2 to (W/2) cos theta, R the stretched
  radius R0/sqrt(lambda);
* the helix ends (bars across the bundle at ``z_top_mm`` and ``z_bottom_mm``)
  with their error bars (half of ``L_B_err_mm`` each: the two ends share the
  length's variance when they are combined through z_top + z_bottom = L);
* the R envelope between the ends, R (1 + |cos phi|) on each side of the axis
  (:func:`geomtrack.measure.envelope_half_width`);
* a box in the top left corner with the frame, its angle, the status and the
  measured numbers. A frame whose status is not ``ok`` gets its status and
  no numbers, and only the view's lines (axis and clamps).

Axial positions z (mm from the fixed clamp) map to the image through the view
as the measurement places them: axis coordinate ``v = L_px / 2 + (z - L/2)
px_per_mm`` and ``(col, row) = view.to_image(u, v)`` (the notation of
:mod:`geomtrack.view`).

Frames larger than :data:`MAX_SIDE_PX` on their long side are reduced by the
smallest whole factor that brings them within it (block averaging, which maps
pixel centres exactly) before drawing, so a 9.6-megapixel frame is drawn in
about 50 ms and its PNG stays small; lines are drawn with sub-pixel positions
on the reduced image.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

import cv2
import numpy as np

import geomtrack.model as model

from .errors import GeomtrackError

__all__ = ["AnnotateError", "Overlay", "overlay", "annotate", "annotate_frames",
           "default_frames", "sheet_frames", "check_inputs", "contact_sheet", "parse_frame_list",
           "view_from_result", "scene_from_result", "result_row", "frame_file_name",
           "COLOURS", "MAX_SIDE_PX", "DEFAULT_COUNT", "MIN_TEXT_SCALE"]

#: Longest side (px) of an annotated frame; larger frames are reduced first.
MAX_SIDE_PX = 2000
#: Frames chosen by :func:`default_frames` (``geomtrack measure --annotate``).
DEFAULT_COUNT = 8
#: RGB colour of each kind of line. The axis is the only one with blue and no
#: red, the helix ends the only magenta: a reader (and a test) can tell them apart.
COLOURS = {"axis": (0, 140, 255), "clamp": (255, 150, 0), "band": (0, 230, 0),
           "end": (255, 0, 255), "envelope": (255, 235, 0), "text": (255, 255, 255),
           "bad": (255, 70, 70), "box": (0, 0, 0)}
_SHIFT = 4                  # cv2 sub-pixel bits: coordinates in 1/16 px
_SAMPLES = 120              # points per drawn curve


class AnnotateError(GeomtrackError, ValueError):
    """Frames that cannot be annotated: a bad index, frames of another size or count,
    a result without the view it was measured with."""


@dataclass(frozen=True)
class Overlay:
    """What :func:`annotate` draws on one frame, in full-resolution image px.

    Every curve is a ``(M, 2)`` ndarray of float of ``(column, row)`` points,
    pixel centres at integers.

    Attributes
    ----------
    axis : (2, 2) ndarray
        The twist axis from the fixed clamp plane (z = 0) to the turned one (z = L).
    clamps : tuple of (2, 2) ndarray
        The clamp faces, across the axis at z = 0 and z = L; empty for a view
        without clamps.
    band_edges : tuple of (M, 2) ndarray
        The straight bands' edges (four per straight segment).
    ends : tuple of dict
        One per helix end seen: ``name`` ("top", "bottom"), ``z_mm``,
        ``err_mm``, ``bar`` (the (2, 2) line across the bundle), ``error_bar``
        (the (2, 2) segment along the axis from z - err to z + err), ``row``
        (image row where the end crosses the axis).
    envelope : tuple of (M, 2) ndarray
        The R envelope on each side of the axis, between the helix ends.
    lines : tuple of str
        The text of the corner box.
    ok : bool
        The frame's status is ``"ok"`` (numbers are shown).
    """
    axis: np.ndarray
    clamps: tuple
    band_edges: tuple
    ends: tuple
    envelope: tuple
    lines: tuple
    ok: bool


# --- from a result ------------------------------------------------------------------
def view_from_result(result):
    """The :class:`geomtrack.view.View` a result was measured with.

    Parameters
    ----------
    result : geomtrack.results.MeasureResult

    Returns
    -------
    view : geomtrack.view.View

    Raises
    ------
    AnnotateError
        The result holds no view (written before the view was stored).
    """
    from .view import View

    raw = dict(getattr(result, "view", None) or {})
    names = {f.name for f in fields(View)}
    if not raw or not {"axis_x_px", "axis_tilt_deg", "z0_row_px", "zL_row_px",
                       "px_per_mm", "image_shape"} <= set(raw):
        raise AnnotateError("the result holds no view (it was written by an earlier "
                            "geomtrack, or not by geomtrack measure): measure the frames "
                            "again to annotate them")
    # a NaN float is written as null by the JSON-based result files
    kw = {k: (math.nan if v is None else v) for k, v in raw.items() if k in names}
    for key in ("levels", "image_shape"):
        if key in kw:
            kw[key] = tuple(kw[key])
    kw.setdefault("polarity", "dark")
    kw.setdefault("levels", (1.0, 0.0))
    kw.setdefault("diameter_px", math.nan)
    kw.setdefault("half_width_px", math.nan)
    kw.setdefault("in_contact_at_start", False)
    kw.setdefault("clamps_visible", True)
    kw["calibration"] = dict(getattr(result, "calibration", None) or {})
    return View(**kw)


def scene_from_result(result):
    """The scene a result was measured with, from its provenance.

    Only the geometry is needed (filament, clamps, camera); the twist angles
    are the result's own, so ``[twist]`` is replaced by a plain start and step
    (an ``angles_csv`` file need not exist any more) and ``[torque]`` dropped.

    Raises
    ------
    AnnotateError
        The provenance holds no valid scene.
    """
    from .scene import SceneError, scene_from_dict

    raw = (getattr(result, "provenance", None) or {}).get("scene")
    if not isinstance(raw, dict) or "filament" not in raw or "clamps" not in raw:
        raise AnnotateError("the result's provenance holds no scene: expected a result "
                            "written by geomtrack measure")
    keep = {k: raw[k] for k in ("filament", "clamps", "camera", "render") if k in raw}
    keep["twist"] = {"start_deg": 0.0, "step_deg": 1.0}
    try:
        return scene_from_dict(keep)
    except SceneError as exc:
        raise AnnotateError(f"the scene in the result's provenance is not valid: {exc}") \
            from None


def result_row(result, i):
    """Row ``i`` of a result as a dict of plain values (the keys of its columns,
    the optional ones it has included)."""
    out = {}
    for name in result.columns():
        value = getattr(result, name)[i]
        out[name] = value.item() if isinstance(value, np.generic) else value
    return out


# --- geometry -------------------------------------------------------------------------
def _f(row, key):
    try:
        v = float(row.get(key, math.nan))
    except (TypeError, ValueError):
        return math.nan
    return v


#: Smallest camera move (px) the corner box mentions: the fixed face's reading
#: varies by up to 0.2 px as the pair twists on a camera that stands still.
CAMERA_NOTE_PX = 0.5


def overlay(row, view, scene):
    """The lines and text :func:`annotate` draws for one frame.

    Parameters
    ----------
    row : dict
        One frame of a result (:func:`result_row`): ``frame, theta_deg, contact,
        L_B_mm, L_B_err_mm, R_mm, R_err_mm, z_top_mm, z_bottom_mm, status``, and
        ``camera_shift_px`` where the run followed the camera: the view's clamp
        rows are moved by it, as the frame was measured; in load mode ``L_mm``,
        the frame's tracked clamp distance: the sliding clamp is drawn there,
        and the pair as held at that distance (as the frame was measured).
    view : geomtrack.view.View
    scene : geomtrack.scene.Scene

    Returns
    -------
    Overlay
    """
    from .clamp_track import held_at
    from .measure import envelope_half_width
    from .view import stretched_radius_mm

    L_frame = _f(row, "L_mm")
    if math.isfinite(L_frame):
        # load mode: the frame as measured, a pair held at its tracked distance with
        # the sliding face at its row and the axis' column kept at mid-height
        view = view.with_turned_face(
            view.z0_row_px + L_frame * view.px_per_mm * math.cos(math.radians(view.axis_tilt_deg)))
        try:
            scene = held_at(scene, L_frame)
        except GeomtrackError:
            # a distance no pair can be held at (the frame says so in its status):
            # the clamp is drawn where it was found, the rest as the scene has it
            pass
    shift = _f(row, "camera_shift_px")
    if math.isfinite(shift):
        view = view.moved(shift)

    W = scene.clamps.separation_mm
    L = L_frame if math.isfinite(L_frame) else scene.clamps.distance_mm
    ppm = view.px_per_mm
    L_px = view.L_px
    status = str(row.get("status", ""))
    ok = status == "ok"
    theta_deg = _f(row, "theta_deg")
    theta = math.radians(theta_deg) if math.isfinite(theta_deg) else math.nan

    def pts(u_mm, z_mm):
        u = np.asarray(u_mm, float) * ppm
        v = 0.5 * L_px + (np.asarray(z_mm, float) - 0.5 * L) * ppm
        u, v = np.broadcast_arrays(u, v)
        c, r = view.to_image(u, v)
        return np.column_stack([np.ravel(c), np.ravel(r)])

    axis = pts([0.0, 0.0], [0.0, L])
    reach = 0.5 * W + 3 * stretched_radius_mm(scene, 0.0)
    clamps = ()
    if view.clamps_visible:
        clamps = tuple(pts([-reach, reach], [z, z]) for z in (0.0, L))
    frame = row.get("frame", "?")
    lines = [f"frame {frame}   theta = {theta_deg:.2f} deg" if math.isfinite(theta_deg)
             else f"frame {frame}"]
    if not view.clamps_visible:
        lines.append("clamps: out of the frame (planes assumed about the middle row)")
    elif math.isfinite(shift) and abs(shift) >= CAMERA_NOTE_PX:
        lines.append(f"camera: moved {shift:+.1f} px along the rows since the first frame")
    bands, ends, envelope = [], [], []
    if not ok:
        lines += _wrap(f"status: {status}", 60)
        return Overlay(axis=axis, clamps=clamps, band_edges=(), ends=(), envelope=(),
                       lines=tuple(lines), ok=False)

    contact = bool(row.get("contact", False))
    L_B, L_B_err = _f(row, "L_B_mm"), _f(row, "L_B_err_mm")
    R, R_err = _f(row, "R_mm"), _f(row, "R_err_mm")
    zt, zb = _f(row, "z_top_mm"), _f(row, "z_bottom_mm")
    z_all = np.linspace(0.0, L, _SAMPLES)

    def band(z0, x0, z1, x1, radius):
        # centre x linear in z; an edge lies radius sqrt(1 + x'^2) across the axis
        z = np.linspace(z0, z1, max(2, _SAMPLES // 4))
        slope = (x1 - x0) / (z1 - z0) if z1 != z0 else 0.0
        x = x0 + slope * (z - z0)
        off = radius * math.sqrt(1 + slope * slope)
        for sign in (1.0, -1.0):            # filament 2 is filament 1 turned by pi
            for edge in (-off, off):
                bands.append(pts(sign * x + edge, z))

    if not contact:
        lines += ["status: ok, no contact (straight filaments)", "L_B = 0 mm"]
        R_pre = stretched_radius_mm(scene, theta_deg)
        if view.in_contact_at_start:
            hw = envelope_half_width(z_all, 0.0, theta=theta, W=W, L=L, R=R_pre)
            envelope = [pts(s * hw, z_all) for s in (1.0, -1.0)]
        else:
            band(0.0, 0.5 * W, L, 0.5 * W * math.cos(theta), R_pre)
    else:
        lines += ["status: ok, in contact",
                  f"L_B = {L_B:.3f} +- {L_B_err:.3f} mm",
                  f"R = {R:.4f} +- {R_err:.4f} mm"]
        if math.isfinite(zt) and math.isfinite(zb):
            lines.append(f"helix ends: z = {zt:.2f} and {zb:.2f} mm")
        have_R = math.isfinite(R) and R > 0
        tc = model.contact_angle(W, R) if have_R else math.nan
        if have_R and not view.in_contact_at_start:
            if math.isfinite(zt) and zt > 0:
                band(0.0, 0.5 * W, zt, 2 * R * R / W, R)
            if math.isfinite(zb) and zb < L:
                band(zb, R * math.cos(theta - tc / 2), L, 0.5 * W * math.cos(theta), R)
        if have_R and math.isfinite(L_B) and math.isfinite(zt) and math.isfinite(zb):
            # envelope_half_width centres the helix on L/2; shift it onto the ends found
            shift = 0.5 * (zt + zb) - 0.5 * L
            if view.in_contact_at_start:
                z = z_all
            else:
                z = np.linspace(zt, zb, _SAMPLES)
            hw = envelope_half_width(z - shift, L_B, theta=theta, W=W, L=L, R=R)
            envelope = [pts(s * hw, z) for s in (1.0, -1.0)]
        half = 0.5 * L_B_err if math.isfinite(L_B_err) else math.nan
        wide = (2 * R if have_R else 2 * stretched_radius_mm(scene, theta_deg)) + 4.0 / ppm
        for name, z in (("top", zt), ("bottom", zb)):
            if not math.isfinite(z):
                continue
            e = half if math.isfinite(half) else 0.0
            bar = pts([-wide, wide], [z, z])
            err = pts([wide, wide], [z - e, z + e])
            ends.append({"name": name, "z_mm": z, "err_mm": e, "bar": bar, "error_bar": err,
                         "row": float(pts([0.0], [z])[0, 1])})
    return Overlay(axis=axis, clamps=clamps, band_edges=tuple(bands), ends=tuple(ends),
                   envelope=tuple(envelope), lines=tuple(lines), ok=True)


def _wrap(text, width):
    words, out, line = text.split(), [], ""
    for w in words:
        if line and len(line) + 1 + len(w) > width:
            out.append(line)
            line = "  " + w
        else:
            line = f"{line} {w}" if line else w
    return out + ([line] if line else [])


# --- drawing --------------------------------------------------------------------------
def _display(image, max_side):
    """An (h, w, 3) RGB uint8 copy of a frame, reduced to ``max_side``, and the factor."""
    img = np.asarray(image)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise AnnotateError(f"a frame of shape {img.shape}: expected (H, W) or (H, W, 3)")
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[:, :, :3]
    H, W = img.shape[:2]
    k = max(1, math.ceil(max(H, W) / max_side))
    f = 1.0 / k
    if k > 1:
        # an integer factor: OpenCV's fast block average, and pixel centres map
        # exactly, (x + 0.5) / k - 0.5; the last < k rows and columns are dropped
        img = img[:H - H % k, :W - W % k]
        if img.dtype not in (np.uint8, np.uint16, np.float32):
            img = img.astype(np.float32)
        img = cv2.resize(img, (img.shape[1] // k, img.shape[0] // k),
                         interpolation=cv2.INTER_AREA)
    if img.dtype != np.uint8:
        # 16-bit or float frames: the levels between the 0.1 and 99.9 percentiles
        a = img.astype(np.float32)
        sample = a[::4, ::4]       # the levels of one pixel in 16 are plenty
        finite = sample[np.isfinite(sample)]
        lo, hi = (np.percentile(finite, [0.1, 99.9]) if finite.size else (0.0, 1.0))
        if not hi > lo:
            hi = lo + 1.0
        img = np.clip((np.nan_to_num(a, nan=lo) - lo) * (255.0 / (hi - lo)), 0, 255)
        img = img.astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    return np.ascontiguousarray(img), f


def _fix(p, f):
    """Full-resolution (col, row) points to cv2 fixed-point ints on the reduced image."""
    q = (np.asarray(p, float) + 0.5) * f - 0.5
    return np.round(q * (1 << _SHIFT)).astype(np.int32)


def annotate(image, row, view, scene, *, max_side=MAX_SIDE_PX):
    """Draw what was measured on one frame.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray
        The frame (grey or RGB; uint8, uint16 or float: other than uint8, the
        levels are stretched between their 0.1 and 99.9 percentiles).
    row : dict
        The frame's row of the result (:func:`result_row`).
    view : geomtrack.view.View
        The view of the run (:func:`view_from_result`).
    scene : geomtrack.scene.Scene
    max_side : int, keyword-only
        Longest side of the output, px; larger frames are reduced first.

    Returns
    -------
    rgb : (h, w', 3) ndarray of uint8
        The frame, reduced to at most ``max_side`` px, with the lines of
        :func:`overlay` and the corner box drawn on it. A frame too narrow for
        the box's text gets a dark panel on its right (``w' > w``); the
        frame's pixels keep their coordinates.

    Raises
    ------
    AnnotateError
        The frame's size is not the view's.
    """
    shape = tuple(np.shape(image)[:2])
    if shape != tuple(view.image_shape):
        raise AnnotateError(f"a frame of {shape[0]} x {shape[1]} px (rows x columns), but "
                            f"the result was measured on frames of {view.image_shape[0]} x "
                            f"{view.image_shape[1]} px")
    ov = overlay(row, view, scene)
    rgb, f = _display(image, max_side)
    h, w = rgb.shape[:2]
    t = max(1, int(round(max(h, w) / 1000)))
    # the box first: it dims what is under it, and the lines stay visible across it
    rgb, text = _text_layout(rgb, ov, t)

    def poly(p, colour, thick=t):
        cv2.polylines(rgb, [_fix(p, f).reshape(-1, 1, 2)], False, colour, thick,
                      cv2.LINE_AA, _SHIFT)

    for p in ov.band_edges:
        poly(p, COLOURS["band"])
    for p in ov.envelope:
        poly(p, COLOURS["envelope"])
    for p in ov.clamps:
        poly(p, COLOURS["clamp"], t + 1)
    poly(ov.axis, COLOURS["axis"])
    for e in ov.ends:
        poly(e["bar"], COLOURS["end"])
        poly(e["error_bar"], COLOURS["end"], t + 1)
        # caps of the error bar, across the axis
        cap = 3.0 / f
        for q in e["error_bar"]:
            poly(np.array([[q[0] - cap, q[1]], [q[0] + cap, q[1]]]), COLOURS["end"])
    for args in text:
        cv2.putText(rgb, *args, cv2.LINE_AA)
    return rgb


_LEGEND = (("axis", "axis"), ("clamp", "clamps"), ("band", "bands"), ("end", "ends"),
           ("envelope", "R envelope"))


#: Smallest text scale (cv2 Hershey units) of the corner box: a frame too narrow
#: for its lines at this size gets a dark panel on its right to hold them.
MIN_TEXT_SCALE = 0.4


def _text_layout(rgb, ov, t):
    """Dim the corner box; the image (widened if it is too narrow) and the putText
    arguments of its lines."""
    h, w = rgb.shape[:2]
    font = cv2.FONT_HERSHEY_SIMPLEX
    status_at = next((i for i, line in enumerate(ov.lines) if line.startswith("status")), -1)
    rows = [(line, COLOURS["bad"] if (not ov.ok and i >= status_at >= 0) else COLOURS["text"])
            for i, line in enumerate(ov.lines)]
    legend_text = "  ".join(name for _, name in _LEGEND)
    widest = max(cv2.getTextSize(s, font, 1.0, t)[0][0]
                 for s in [r[0] for r in rows] + [legend_text])
    # as large as a long frame side asks for, as small as a narrow frame needs
    scale = float(min(np.clip(max(h, w) / 1800, 0.35, 1.0), (0.96 * w - 12) / widest))
    if scale < MIN_TEXT_SCALE:
        scale = MIN_TEXT_SCALE
        need = int(widest * scale) + 16
        # the frame keeps its pixel coordinates: the panel is added on the right
        rgb = np.concatenate([rgb, np.zeros((h, need - w, 3), np.uint8)], axis=1) \
            if need > w else rgb
        w = rgb.shape[1]
    lh = int(cv2.getTextSize("Ag", font, scale, t)[0][1] * 1.8) + 2
    bw = min(w, int(widest * scale) + 12)
    bh = min(h, lh * (len(rows) + 1) + 8)
    sub = rgb[:bh, :bw]
    sub[:] = (sub.astype(np.uint16) * 2 // 7).astype(np.uint8)
    out, y = [], lh
    for text, colour in rows:
        out.append((text, (6, y), font, scale, colour, t))
        y += lh
    x = 6
    for key, name in _LEGEND:
        out.append((name, (x, y), font, scale, COLOURS[key], t))
        x += cv2.getTextSize(name + "  ", font, scale, t)[0][0]
    return rgb, out


# --- choosing frames -----------------------------------------------------------------
def parse_frame_list(text, n_frames=None):
    """Frame indices from ``"0,40,120"``, checked against ``n_frames`` when given.

    Raises
    ------
    AnnotateError
        Not a comma-separated list of whole numbers, or an index out of range.
    """
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    try:
        idx = [int(p) for p in parts]
    except ValueError:
        raise AnnotateError(f"--frames {text!r}: expected frame indices separated by commas, "
                            "like 0,40,120") from None
    if not idx:
        raise AnnotateError(f"--frames {text!r}: no frame index given")
    if n_frames is not None:
        _check_indices(idx, n_frames)
    return tuple(idx)


def _check_indices(idx, n):
    for i in idx:
        if not 0 <= i < n:
            raise AnnotateError(f"frame {i} is out of range: the result has {n} frames "
                                f"(0 to {n - 1})")


def _contact_index(theta, contact, ok, theta_c):
    """Index of the first frame at or past theta_c (else the first ok frame in contact)."""
    if math.isfinite(theta_c):
        past = np.flatnonzero(theta >= theta_c)
        if past.size:
            return int(past[np.argmin(theta[past])])
    seen = np.flatnonzero(ok & contact)
    return int(seen[0]) if seen.size else None


def default_frames(result, *, count=DEFAULT_COUNT):
    """The frames ``geomtrack measure --annotate`` draws: first, last, near theta_c,
    and evenly spread ones, ``count`` at most.

    Parameters
    ----------
    result : geomtrack.results.MeasureResult
    count : int, keyword-only

    Returns
    -------
    indices : tuple of int, sorted
    """
    n = len(result)
    theta = np.asarray(result.theta_deg, float)
    pick = [0, n - 1]
    k = _contact_index(theta, np.asarray(result.contact, bool), np.asarray(result.ok),
                       float(result.theta_c_deg))
    if k is not None:
        pick += [k, max(k - 1, 0)]
    return _fill(pick, n, count)


def _fill(pick, n, count):
    chosen = list(dict.fromkeys(int(i) for i in pick if 0 <= i < n))[:count]
    for m in range(count, n + 1):
        if len(chosen) >= min(count, n):
            break
        for i in np.round(np.linspace(0, n - 1, m)).astype(int):
            if len(chosen) >= count:
                break
            if int(i) not in chosen:
                chosen.append(int(i))
    return tuple(sorted(chosen))


def sheet_frames(theta_deg, contact, ok, theta_c_deg, residual_mm, *, count=6):
    """The frames of a report's contact sheet and what each shows.

    Before contact (the last frame before theta_c), near theta_c (the first at or
    past it), the last frame, the worst residual (largest |measured - model| of
    L_B among the frames measured ok), then the first and evenly spread frames up
    to ``count``.

    Parameters
    ----------
    theta_deg : (N,) ndarray of float, degrees
    contact, ok : (N,) ndarray of bool
    theta_c_deg : float, degrees (NaN: the first frame measured in contact)
    residual_mm : (N,) ndarray of float, mm (NaN where there is none)
    count : int, keyword-only

    Returns
    -------
    picks : list of (int, str)
        Frame index and caption, in frame order, distinct frames.
    """
    theta = np.asarray(theta_deg, float)
    n = theta.size
    roles = []
    k = _contact_index(theta, np.asarray(contact, bool), np.asarray(ok, bool),
                       float(theta_c_deg))
    if k is not None:
        before = np.flatnonzero(theta < theta[k])
        if before.size:
            roles.append((int(before[np.argmax(theta[before])]), "before contact"))
        roles.append((k, "near theta_c"))
    roles.append((n - 1, "last frame"))
    res = np.where(np.asarray(ok, bool), np.abs(np.asarray(residual_mm, float)), np.nan)
    if np.isfinite(res).any():
        roles.append((int(np.nanargmax(res)), "worst L_B residual"))
    seen, picks = set(), []
    for i, role in roles:
        if i in seen:
            picks = [(j, r if j != i else f"{r}, {role}") for j, r in picks]
            continue
        seen.add(i)
        picks.append((i, role))
    for i in _fill([i for i, _ in picks], n, count):
        if i not in seen:
            seen.add(i)
            picks.append((i, "first frame" if i == 0 else "evenly spread"))
    return sorted(picks[:count])


def frame_file_name(i, n_frames):
    """PNG name of frame ``i``: ``frame_00040.png`` (at least five digits)."""
    return f"frame_{int(i):0{max(5, len(str(n_frames - 1)))}d}.png"


# --- many frames --------------------------------------------------------------------
def _open(result, frames):
    from .frames import open_frames
    from .results import MeasureResult, read_result

    if isinstance(result, (str, os.PathLike)):
        result = read_result(result)
    if not isinstance(result, MeasureResult):
        raise TypeError(f"result is a {type(result).__name__}: expected a MeasureResult "
                        "or the path of a result file")
    view = view_from_result(result)
    scene = scene_from_result(result)
    source = open_frames(frames)
    n = len(result)
    if len(source) != n:
        raise AnnotateError(f"{source.describe()} holds {len(source)} frames but the result "
                            f"has {n}: expected the frames it was measured on")
    hw = tuple(source.shape[:2])
    if hw != tuple(view.image_shape):
        # (describe() gives the size as rows x columns too)
        raise AnnotateError(f"{source.describe()}: the result was measured on frames of "
                            f"{view.image_shape[0]} x {view.image_shape[1]} px "
                            "(rows x columns)")
    source.check_shapes()
    return result, view, scene, source


def check_inputs(result, frames):
    """Check a result and its frames before anything is written; the result, read.

    Parameters
    ----------
    result : geomtrack.results.MeasureResult or path-like
    frames : anything :func:`geomtrack.frames.open_frames` takes

    Returns
    -------
    result : geomtrack.results.MeasureResult

    Raises
    ------
    AnnotateError
        The result holds no view or scene, or the frames are not as many or
        not of the size of those it was measured on.
    geomtrack.results.ResultError
        ``result`` is a file that is not a geomtrack result.
    geomtrack.frames.FrameError
        The frames cannot be opened.
    """
    return _open(result, frames)[0]


def _indices(n, indices, every):
    if indices is not None and every is not None:
        raise AnnotateError("give the frames to draw or every how many, not both")
    if every is not None:
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise AnnotateError(f"every = {every!r}: expected a whole number >= 1")
        return tuple(range(0, n, int(every)))
    if indices is None:
        return None
    idx = [int(i) for i in indices]
    _check_indices(idx, n)
    return tuple(sorted(set(idx)))


def annotate_frames(result, frames, out_dir, *, indices=None, every=None, force=False,
                    max_side=MAX_SIDE_PX):
    """Write annotated PNGs of chosen frames of a measured sequence to a folder.

    Parameters
    ----------
    result : geomtrack.results.MeasureResult or path-like
        The measurement (or its file), with the view it was measured with.
    frames : FrameSource, str, path-like or ndarray
        The frames it was measured on (anything
        :func:`geomtrack.frames.open_frames` takes): same count and size.
    out_dir : path-like
        The folder to write, ``frame_NNNNN.png`` per frame. Built beside its
        place and renamed into it (:func:`geomtrack.atomic.atomic_folder`), so
        it is complete or absent; missing parent folders are created.
    indices : iterable of int, optional, keyword-only
        The frames to draw; default :func:`default_frames`.
    every : int, optional, keyword-only
        Draw frames 0, every, 2 every, ... instead.
    force : bool, keyword-only
        Replace an existing ``out_dir`` that geomtrack wrote (its
        ``.geomtrack-folder`` marker, nothing else in it).
    max_side : int, keyword-only
        Longest side of each PNG, px.

    Returns
    -------
    paths : list of pathlib.Path
        The PNGs written, in frame order.

    Raises
    ------
    AnnotateError
        An index out of range, both ``indices`` and ``every``, frames of another
        count or size than the result's, a result without its view, or a frame
        that cannot be read (nothing is written then).
    geomtrack.results.ResultError
        ``result`` is a file that is not a geomtrack result.
    FileExistsError, geomtrack.atomic.OutputError
        ``out_dir`` exists (without ``force``) or is not geomtrack's to replace.
    """
    from .atomic import atomic_folder, check_writable, ensure_parent, mark_folder, write_errors
    from .frames import FrameError

    result, view, scene, source = _open(result, frames)
    n = len(result)
    idx = _indices(n, indices, every)
    if idx is None:
        idx = default_frames(result)
    out = Path(out_dir)
    ensure_parent(out)
    check_writable(out, force=force, folder=True)
    names = []
    with write_errors(out), atomic_folder(out, force=force) as tmp:
        for i in idx:
            try:
                image = source[i]
            except FrameError as exc:
                raise AnnotateError(f"frame {i} cannot be read: {exc}") from None
            rgb = annotate(image, result_row(result, i), view, scene, max_side=max_side)
            name = frame_file_name(i, n)
            if not cv2.imwrite(str(tmp / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
                raise AnnotateError(f"could not write {out / name}")
            names.append(name)
        mark_folder(tmp, "annotate", names)
    return [out / name for name in names]


def contact_sheet(tiles, captions, *, columns=3, tile_height=720):
    """Tiles side by side, a caption of one or two lines above each: one RGB image.

    Parameters
    ----------
    tiles : sequence of (h, w, 3) ndarray of uint8
    captions : sequence of str
        One per tile; a newline splits it into two lines.
    columns : int, keyword-only
    tile_height : int, keyword-only
        Every tile is scaled to this height (px) and its caption set above it.

    Returns
    -------
    sheet : (H, W, 3) ndarray of uint8
    """
    if len(tiles) != len(captions) or not tiles:
        raise AnnotateError("a contact sheet needs one caption per tile, and a tile")
    font, scale, cap_h = cv2.FONT_HERSHEY_SIMPLEX, 0.5, 44
    scaled = []
    for img in tiles:
        h, w = img.shape[:2]
        f = tile_height / h
        scaled.append(cv2.resize(img, (max(1, round(w * f)), tile_height),
                                 interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR))
    cell_w = max(max(t.shape[1] for t in scaled), 240) + 8
    cells = []
    for img, cap in zip(scaled, captions):
        cell = np.full((tile_height + cap_h, cell_w, 3), 255, np.uint8)
        x0 = (cell_w - img.shape[1]) // 2
        cell[cap_h:, x0:x0 + img.shape[1]] = img
        for k, line in enumerate(str(cap).split("\n")[:2]):
            cv2.putText(cell, line, (4, 18 + 20 * k), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
        cells.append(cell)
    columns = max(1, min(int(columns), len(cells)))
    rows = math.ceil(len(cells) / columns)
    cells += [np.full_like(cells[0], 255)] * (rows * columns - len(cells))
    return np.vstack([np.hstack(cells[r * columns:(r + 1) * columns]) for r in range(rows)])
