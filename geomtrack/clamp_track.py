"""The sliding clamp's face, frame by frame: the clamp distance in load mode.

Under a prescribed load (``[clamps] load_N``) the sliding clamp is free and moves
towards the fixed one as the filaments twist. :func:`track_sliding_clamp` finds its
face in every frame near where it was in the previous one, with the face model the
view uses on the first frame (:func:`geomtrack.view._face_row`: the grey profile
along rows, averaged over column strips either side of the axis, crosses half-way
between its two plateaus at the face), and turns the rows into the clamp distance
``L_mm`` (face to face along the axis) and the contraction ``contraction_mm``.

Which columns: the clamp always covers the axis, but the filaments run into it at
columns that change with the twist (the turned clamp's holes are at
+-(W/2) cos(theta) in projection), and the clamp block itself turns, so its
projected width changes too. The strips are chosen per frame from the image: the
column pairs (symmetric about the axis, as the pair is) up to W/2 + R + 2R from the
axis whose rows above the face are at the background's level. A column crossed by
a filament above the face is left out (it would be dark on both sides of the face);
a column beyond the clamp's edge stays at the background's level on both sides and
only dilutes the step, not its position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .view import FACE_WINDOW_DIAMETERS, FACE_WINDOW_PX, _face_row, _frame_grey

__all__ = ["ClampTrack", "track_sliding_clamp", "face_row_in", "clamp_track_from_rows",
           "held_at", "BACKGROUND_SHARE"]

#: A column is background above the face when its mean there is within this share of
#: the clamp-to-background step from the background's level.
BACKGROUND_SHARE = 0.25


@dataclass(frozen=True)
class ClampTrack:
    """The sliding clamp tracked over a sequence.

    Attributes
    ----------
    face_row_px : (N,) ndarray of float
        Sub-pixel image row where the axis meets the sliding clamp's face (NaN where
        no face was found).
    L_mm : (N,) ndarray of float, mm
        Clamp distance: from the fixed clamp's face (the view's, found on the first
        frame; it does not move) to the sliding clamp's, along the axis.
    contraction_mm : (N,) ndarray of float, mm
        ``L_ref_mm - L_mm``.
    L_ref_mm : float, mm
        The untwisted clamp distance: the mean measured L of the frames at zero
        twist when the sequence has any; otherwise the scene's (the untwisted
        distance under the load that the scene derives from the model, not a
        measurement), as ``reference`` says.
    reference : str
        Where ``L_ref_mm`` came from.
    """
    face_row_px: np.ndarray
    L_mm: np.ndarray
    contraction_mm: np.ndarray
    L_ref_mm: float
    reference: str


#: Rows (px) left out just above the face when the columns are chosen: the edge's
#: blur, and the face's move since the last estimate.
_GAP_PX = 3


def _face_region(image, view, scene, col, row, window):
    """The part of ``image`` that :func:`_strips` and the face's profile read about
    (``row``, ``col``), in grey, and its first row and column.

    Every load-mode frame is read here, and a whole 9.6-megapixel sRGB frame takes
    about 40 ms to convert (the rest of the frame's measurement: 26 ms). The region
    reaches every column the strips' background test reads and every row of a
    window along a tilted face across them, so that what is read, and where the
    frame's border clips it, is the same as in the whole frame; its corner is on
    even rows and columns, which keeps the rounding of half-pixel positions (half
    to even) the same too."""
    H, W = image.shape[:2]
    R = view.diameter_px / 2
    slope = abs(math.tan(math.radians(view.axis_tilt_deg)))
    reach = int(math.ceil(scene.clamps.separation_mm / 2 * view.px_per_mm + 3 * R))
    # (the profile reads each strip down along a tilted axis: slope columns a row)
    across = reach + 4 * int(R) + 4 + int(math.ceil(slope * (window + 2)))
    along = window + slope * across + 4
    r0 = max(0, int(math.floor(row - along))) // 2 * 2
    c0 = max(0, int(round(col)) - across) // 2 * 2
    r1, c1 = min(H, int(math.ceil(row + along)) + 1), min(W, int(round(col)) + across + 2)
    if r1 <= r0 or c1 <= c0:    # the window is outside the frame: nothing to read
        return np.zeros((0, 0)), r0, c0
    return np.asarray(_frame_grey(image[r0:r1, c0:c1], view), dtype=np.float64), r0, c0


def _strips(gray, view, scene, col, row, window, gap):
    """Column offsets (lo, hi) = (o, o) from the axis whose rows from ``window``
    above the face ``row`` down to ``gap`` above it are background on both sides
    (see the module's notes), or None."""
    H, W = gray.shape
    ppm = view.px_per_mm
    R = view.diameter_px / 2
    reach = scene.clamps.separation_mm / 2 * ppm + 3 * R
    offs = np.arange(0, int(math.ceil(reach)) + 1)
    c0 = int(round(col))
    # a face square to a tilted axis crosses column c at row - slope (c - c0):
    # the rows above and below it are read along it, column by column
    slope = math.tan(math.radians(view.axis_tilt_deg))
    face = row - slope * (np.arange(W) - c0)
    top = np.arange(-window, -gap)[:, None] + face[None, :]
    bot = np.arange(window / 3, window)[:, None] + face[None, :]
    if (math.floor(row - gap) - max(0, int(row - window)) < 2
            or min(H, int(row + window) + 1) - min(H, int(row + window / 3) + 1) < 2):
        return None
    cols = np.arange(W)[None, :]
    block = gray[np.clip(np.round(top).astype(np.int64), 0, H - 1), cols]
    # the farthest from background over those rows, column by column: one dark
    # row (a filament crossing) is enough to leave a column out
    med = np.median(block, axis=0)
    dev = np.max(np.abs(block - med), axis=0)
    below = gray[np.clip(np.round(bot).astype(np.int64), 0, H - 1), cols].mean(axis=0)
    # the clamp covers the axis: its level below the face; the background the
    # median above it beyond the pair's reach (no filament, no clamp there)
    far = np.concatenate([np.arange(max(0, c0 - int(reach) - 4 * int(R) - 2),
                                    max(0, c0 - int(reach))),
                          np.arange(min(W, c0 + int(reach) + 1),
                                    min(W, c0 + int(reach) + 4 * int(R) + 3))])
    if far.size == 0:
        return None
    bg = float(np.median(block[:, far]))
    clamp = float(np.median(below[np.clip(c0 + np.arange(-1, 2), 0, W - 1)]))
    step = abs(clamp - bg)
    if step <= 0:
        return None
    tol = BACKGROUND_SHARE * step
    worst = np.abs(med - bg) + dev
    keep = []
    for o in offs:
        a, b = c0 - o, c0 + o
        if a < 0 or b >= W:
            break
        if worst[a] <= tol and worst[b] <= tol:
            keep.append((float(o), float(o)))
    return keep or None


def track_sliding_clamp(frames, view, scene, angles_deg):
    """Find the sliding clamp's face in every frame and the clamp distance.

    Parameters
    ----------
    frames : FrameSource or (N, H, W) array_like
        The sequence (``frames.grey(i)`` or ``frames[i]`` gives frame i in grey).
    view : geomtrack.view.View
        Found on the first frame: the axis, the fixed clamp's face, the scale, the
        polarity; its ``zL_row_px`` starts the search.
    scene : geomtrack.scene.Scene
        ``clamps.separation_mm`` bounds the strips; ``clamps.distance_mm`` is the
        reference distance when no frame is at zero twist.
    angles_deg : (N,) array_like of float, degrees

    Returns
    -------
    ClampTrack

    Notes
    -----
    Frame k is searched within the view's face window (2.5 filament diameters, at
    least 12 px) about frame k - 1's face (the last one found), so the clamp may
    move by up to about a third of that between frames. A frame whose face is not
    found (no step, the image border) gets NaN and the next one is searched about
    the last face found. Through a perspective lens the faces' visible edges are
    the blocks' front edges, magnified: L_mm then holds that bias (the contraction,
    a difference of rows of the same block, much less).
    """
    angles = np.asarray(angles_deg, dtype=float)
    grey = getattr(frames, "grey", None)
    # the grey the frames are measured in (a colour sequence's channel, if the
    # view chose one)
    channel = getattr(view, "channel", "luma")
    rows = np.full(angles.size, np.nan)
    guess = float(view.zL_row_px)
    for k in range(angles.size):
        image = grey(k, channel=channel) if grey is not None else np.asarray(frames[k])
        rows[k] = face_row_in(image, view, scene, guess)
        if math.isfinite(rows[k]):
            guess = rows[k]
    return clamp_track_from_rows(rows, view, scene, angles)


def face_row_in(image, view, scene, guess):
    """The sliding clamp's face row in one frame, searched about ``guess``.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray
        The frame (colour is taken in ``view.channel``).
    view : geomtrack.view.View
    scene : geomtrack.scene.Scene
    guess : float
        Image row of the last face found, px.

    Returns
    -------
    row : float
        Sub-pixel image row where the axis meets the face, px; NaN where no face is
        found (no step, the image border, or a step farther than half the window
        from ``guess``).
    """
    from .errors import GeomtrackError

    image = np.asarray(image)
    t = math.radians(view.axis_tilt_deg)
    x0, z0 = view.axis_origin
    window = max(FACE_WINDOW_DIAMETERS * view.diameter_px, FACE_WINDOW_PX)
    # twice: columns clear above the last face, the face; then columns clear
    # above this face (a filament just above it would move the crossing)
    row = float(guess)
    for gap in (_GAP_PX + window / 3, _GAP_PX):
        col = x0 + (row - z0) * math.tan(t)          # the axis' column
        gray, r0, c0 = _face_region(image, view, scene, col, row, window)
        if gray.size == 0:      # the window is outside the frame
            return math.nan
        strips = _strips(gray, view, scene, col - c0, row - r0, window, gap)
        if strips is None:
            return math.nan
        try:
            row = r0 + _face_row(gray, col - c0, row - r0, strips, window, view.polarity,
                                 psf_sigma_px=view.psf_sigma_px, slope=math.tan(t),
                                 along_axis=True)
        except GeomtrackError:
            return math.nan
    # the clamp moves by up to about a third of the window between frames: a step
    # beyond half of it is not this face (load_short tilted by 15 degrees, where
    # the turned block is edge on: a step 52 px off, then every later frame lost)
    if abs(row - guess) > window / 2:
        return math.nan
    return row


def held_at(scene, L_mm):
    """``scene`` as a pair held at the clamp distance ``L_mm`` (mm): a load-mode
    frame measured, or drawn, at its tracked distance.

    Raises
    ------
    geomtrack.scene.SceneError
        A distance no pair can be held at (below the relaxed length).
    """
    from dataclasses import replace

    return replace(scene, clamps=replace(scene.clamps, distance_mm=float(L_mm), load_N=None,
                                         distance_from_load=None))


def clamp_track_from_rows(rows, view, scene, angles_deg):
    """The :class:`ClampTrack` of the face rows found frame by frame.

    Parameters
    ----------
    rows : (N,) array_like of float
        :func:`face_row_in` of every frame, px (NaN where not found).
    view, scene, angles_deg
        As for :func:`track_sliding_clamp`.

    Returns
    -------
    ClampTrack
    """
    rows = np.asarray(rows, dtype=float)
    angles = np.asarray(angles_deg, dtype=float)
    L = (rows - view.z0_row_px) / math.cos(math.radians(view.axis_tilt_deg)) / view.px_per_mm
    zero = (angles == 0) & np.isfinite(L)
    if zero.any():
        ref, how = float(np.mean(L[zero])), (f"measured: the mean clamp distance of the "
                                             f"{int(zero.sum())} frame(s) at zero twist")
    else:
        ref = float(scene.clamps.distance_mm)
        how = ("the scene's untwisted clamp distance under the load (no frame at zero "
               "twist): from the model, not measured")
    return ClampTrack(face_row_px=rows, L_mm=L, contraction_mm=ref - L, L_ref_mm=ref,
                      reference=how)
