"""Segmentation: flatten the background, find the filaments, locate edges to sub-pixel.

Notation
--------
An image is a ``(H, W)`` array of grey levels. The *normalised* image ``n`` has
the background at 0 and the filament at 1 whatever the polarity and the
lighting gradient, so that the half level 0.5 is the edge of a blurred
silhouette: for any symmetric blur (optics, Gaussian smoothing) a straight step
edge crosses half its height exactly at the edge, so half-level crossings are
unbiased sub-pixel edge positions (the binary mask only says on which pixel the
crossing lies).

Pipeline (all heavy per-pixel work in OpenCV, the row analysis vectorised over
all rows at once; no Python loop over rows or pixels):

1. :func:`as_gray` converts colour / 8 bit / 16 bit frames to ``float32``.
2. :func:`estimate_background` removes features narrower than a given width
   by a grey-level closing (dark features) or opening (bright ones) on a
   downsampled copy, which keeps the cost independent of the feature size.
3. :func:`normalise` divides by the background, estimates the two grey levels
   with an Otsu split and maps them to 0 and 1.
4. :func:`row_runs` finds, on every row at once, the runs where ``n > 0.5`` and
   their sub-pixel left and right edges from the interpolated half-level
   crossing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from .errors import GeomtrackError

__all__ = ["MeasureError", "as_gray", "estimate_background", "detect_polarity",
           "normalise", "otsu_level", "flatten", "RowRuns", "row_runs", "keep_runs",
           "highlight_merged", "local_level_edges", "sharp_edges", "interior_flatness",
           "limb_edges", "limb_blur", "level_erosion_px", "plateau_reached", "bar_levels",
           "bar_edges", "run_gaps"]


class MeasureError(GeomtrackError, ValueError):
    """An image (or its view geometry) that cannot be measured; the message says why."""


def as_gray(image):
    """A frame as a single-channel ``float32`` image scaled to [0, 1].

    Parameters
    ----------
    image : (H, W) or (H, W, 3) or (H, W, 4) ndarray
        uint8, uint16 or float. Colour is converted with OpenCV's luma weights
        (channels taken as BGR, which only changes the weights, not the edges).

    Returns
    -------
    gray : (H, W) ndarray of float32
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        if a.dtype not in (np.uint8, np.uint16, np.float32):
            a = a.astype(np.float32)
        a = cv2.cvtColor(np.ascontiguousarray(a), code)
    if a.ndim != 2:
        raise MeasureError(f"image of shape {a.shape}: expected (H, W) or (H, W, 3)")
    if a.shape[0] < 8 or a.shape[1] < 8:
        raise MeasureError(f"image of shape {a.shape}: expected at least 8 x 8 pixels")
    if a.dtype == np.uint8:
        return a.astype(np.float32) * np.float32(1 / 255)
    if a.dtype == np.uint16:
        return a.astype(np.float32) * np.float32(1 / 65535)
    if a.dtype.kind in "iu":
        return a.astype(np.float32) * np.float32(1 / np.iinfo(a.dtype).max)
    if a.dtype.kind != "f":
        raise MeasureError(f"image of dtype {a.dtype}: expected an integer or float image")
    out = a.astype(np.float32, copy=False)
    if not np.all(np.isfinite(out)):
        raise MeasureError("image contains NaN or infinite values")
    return out


def estimate_background(gray, *, feature_px, polarity):
    """Smooth background under the filaments.

    Parameters
    ----------
    gray : (H, W) ndarray of float32
    feature_px : float
        Width (px) of the widest feature to remove, e.g. the bundle width 4R plus
        the blur. Features wider than that (clamps) are kept as background.
    polarity : {"dark", "bright"}
        Whether the filaments are darker or brighter than the background.

    Returns
    -------
    bg : (H, W) ndarray of float32

    Notes
    -----
    A closing (dark features) or opening (bright ones) with a square element a
    little wider than ``feature_px`` replaces every narrower feature by the
    surrounding level. It runs on a copy downsampled (INTER_AREA, which also
    averages the noise down) by about ``feature_px / 6``, then is smoothed and
    resized back, so the cost does not grow with the scale.
    """
    if polarity not in ("dark", "bright"):
        raise MeasureError(f"polarity = {polarity!r}: expected 'dark' or 'bright'")
    if not feature_px > 0:
        raise MeasureError(f"feature_px = {feature_px!r}: expected a positive width")
    H, W = gray.shape
    f = max(1, int(feature_px // 6))
    small = cv2.resize(gray, (max(1, W // f), max(1, H // f)), interpolation=cv2.INTER_AREA)
    k = int(np.ceil(1.3 * feature_px / f)) | 1
    kernel = np.ones((k, k), np.uint8)
    op = cv2.MORPH_CLOSE if polarity == "dark" else cv2.MORPH_OPEN
    # The closing alone is biased by the noise (max then min of noisy samples);
    # the levels are re-estimated in normalise(), so only the shape matters here.
    bgs = cv2.morphologyEx(small, op, kernel, borderType=cv2.BORDER_REPLICATE)
    bgs = cv2.GaussianBlur(bgs, (0, 0), sigmaX=k / 2)
    return cv2.resize(bgs, (W, H), interpolation=cv2.INTER_LINEAR)


def detect_polarity(gray, *, feature_px):
    """Whether the filaments are darker or brighter than the background.

    Parameters
    ----------
    gray : (H, W) ndarray
    feature_px : float
        Width (px) of the filaments (or a little more).

    Returns
    -------
    polarity : {"dark", "bright"}

    Notes
    -----
    A closing removes dark features narrower than the element, an opening bright
    ones; the residual of the wrong one holds only noise, that of the right one
    the filaments. The strongest residuals (99.5th percentile) decide, on a
    downsampled copy, so a background gradient does not matter.
    """
    g = np.asarray(gray, dtype=np.float32)
    H, W = g.shape
    f = max(1, int(feature_px // 6))
    small = cv2.resize(g, (max(1, W // f), max(1, H // f)), interpolation=cv2.INTER_AREA)
    k = int(np.ceil(1.3 * feature_px / f)) | 1
    kernel = np.ones((k, k), np.uint8)
    dark = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE) - small
    bright = small - cv2.morphologyEx(small, cv2.MORPH_OPEN, kernel,
                                      borderType=cv2.BORDER_REPLICATE)
    d, b = np.percentile(dark, 99.5), np.percentile(bright, 99.5)
    noise = np.median(np.abs(np.diff(small, axis=1))) + 1e-9
    if max(d, b) < 5 * noise:
        raise MeasureError("the image has no contrast: no filament is visible")
    return "dark" if d >= b else "bright"


def otsu_level(values, *, bins=256):
    """Otsu's threshold of a sample of values (float, any range).

    Parameters
    ----------
    values : (N,) ndarray of float

    Returns
    -------
    level : float
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    lo, hi = np.percentile(v, [0.1, 99.9])
    if not hi > lo:
        raise MeasureError("the image has no contrast: cannot split filament from background")
    idx = np.clip(((v - lo) * (bins / (hi - lo))).astype(np.int64), 0, bins - 1)
    hist = np.bincount(idx, minlength=bins).astype(np.float64)
    centres = lo + (np.arange(bins) + 0.5) * ((hi - lo) / bins)
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * centres)
    mu0 = m0 / np.maximum(w0, 1)
    mu1 = (m0[-1] - m0) / np.maximum(w1, 1)
    between = w0 * w1 * (mu0 - mu1) ** 2
    return float(centres[int(np.argmax(between))])


def normalise(gray, bg, polarity, *, levels=None, edge_px=3):
    """Map background to 0 and filament to 1.

    Parameters
    ----------
    gray, bg : (H, W) ndarray of float32
    polarity : {"dark", "bright"}
    levels : (float, float), optional
        Contrast levels ``(background, filament)`` of ``1 - gray/bg`` (dark) or
        ``gray/bg - 1`` (bright); estimated when not given.
    edge_px : int
        Half-width (px) of the band around every edge kept out of the level
        estimate (about twice the blur).

    Returns
    -------
    n : (H, W) ndarray of float32
    levels : (float, float)

    Notes
    -----
    The contrast ``c = 1 - gray/bg`` removes a multiplicative illumination
    (gradient, vignetting). Otsu splits ``c`` into two classes; each class is
    eroded by ``edge_px`` so that only interior pixels remain, and each level is
    the median of its interior: unbiased by symmetric noise and independent of
    the threshold (taking, say, the upper half of the filament class instead
    would move the level by a fraction of the noise and the edges with it).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = cv2.divide(gray, np.maximum(bg, np.float32(1e-6)))
    sign = -1.0 if polarity == "dark" else 1.0
    if levels is None:
        # a regular subsample keeps the cost bounded on large frames
        step = max(1, int(np.sqrt(ratio.size / 80_000)))
        cs = sign * (np.ascontiguousarray(ratio[::step, ::step]) - np.float32(1))
        t = otsu_level(cs.ravel())
        mask = (cs > t).astype(np.uint8)
        e = int(np.ceil(edge_px / step))
        k = np.ones((2 * e + 1, 2 * e + 1), np.uint8)
        fg = cv2.erode(mask, k, borderType=cv2.BORDER_REPLICATE).astype(bool)
        bgm = cv2.erode(1 - mask, k, borderType=cv2.BORDER_REPLICATE).astype(bool)
        fgv, bgv = cs[fg], cs[bgm]
        if fgv.size < 10 and e > 1:
            # strips narrower than the erosion (a glossy filament split by its
            # highlight): their interiors at the smallest erosion, one pixel of
            # the subsample (``step`` px of the image)
            k = np.ones((3, 3), np.uint8)
            fgv = cs[cv2.erode(mask, k, borderType=cv2.BORDER_REPLICATE).astype(bool)]
        if fgv.size < 10 or bgv.size < 10:
            raise MeasureError("no filament found: the image has a single grey level "
                               "(or the filaments are narrower than the blur)")
        levels = (float(np.median(bgv)), float(np.median(fgv)))
    b, f = levels
    if not f - b > 1e-4:
        raise MeasureError(f"filament contrast {f - b:.3g}: too low to segment")
    # n = (c - b) / (f - b) with c = sign (ratio - 1), as one affine map in OpenCV
    alpha = sign / (f - b)
    beta = (-sign - b) / (f - b)
    n = cv2.addWeighted(ratio, alpha, ratio, 0.0, beta)
    return n, (float(b), float(f))


def level_erosion_px(feature_px):
    """Erosion (px) of the two classes whose medians are :func:`flatten`'s levels:
    about twice the blur, but a filament a few pixels wide keeps no interior under
    a 3 px erosion, so at most a tenth of the widest feature ``feature_px``."""
    return max(1, min(3, int(feature_px / 10)))


def flatten(gray, *, feature_px, polarity=None, levels=None, smooth_px=1.0, row_step=1):
    """The whole flattening step: polarity, background, normalisation, smoothing.

    Parameters
    ----------
    gray : (H, W) ndarray of float32
    feature_px : float
        Widest filament feature to remove from the background (px).
    polarity : {"dark", "bright"}, optional
        Detected when not given.
    levels : (float, float), optional
        Contrast levels from an earlier frame (see :func:`normalise`).
    smooth_px : float
        Standard deviation (px) of a Gaussian applied to the normalised image.
        A symmetric blur does not move a straight edge's half-level crossing, and
        it keeps noise from creating several crossings per edge (which would bias
        the edges inwards once the specks are dropped). 0 turns it off.
    row_step : int
        The rows of ``gray`` are this many pixels apart (a region sampled on
        every ``row_step``-th row): the smoothing along them is ``smooth_px /
        row_step`` rows, the same blur as across them. Smoothed over whole rows,
        an inclined edge is blurred along the row by its slope times the
        smoothing, which the limb model's blur does not hold: front-lit bands
        inclined by 0.24 read 7 % wide with every 4th row, 16 % with every 8th.

    Returns
    -------
    n : (H, W) ndarray of float32
        Background 0, filament 1.
    polarity : str
    levels : (float, float)
    """
    if polarity is None:
        polarity = detect_polarity(gray, feature_px=feature_px)
    bg = estimate_background(gray, feature_px=feature_px, polarity=polarity)
    n, levels = normalise(gray, bg, polarity, levels=levels,
                          edge_px=level_erosion_px(feature_px))
    if smooth_px > 0:
        # a kernel truncated at 2.5 sigma: still symmetric, so still unbiased, and faster
        sy = smooth_px / row_step
        k = 2 * int(math.ceil(2.5 * smooth_px)) + 1
        ky = 2 * int(math.ceil(2.5 * sy)) + 1
        n = cv2.GaussianBlur(n, (k, ky), sigmaX=smooth_px, sigmaY=sy)
    return n, polarity, levels


@dataclass(frozen=True)
class RowRuns:
    """Runs of filament on image rows, with sub-pixel edges.

    Attributes
    ----------
    row : (K,) ndarray of int
        Row index of each run, sorted by row then left edge.
    left, right : (K,) ndarray of float, px
        Sub-pixel column of the half-level crossing at each end of the run
        (pixel centres at integer columns).
    count : (H,) ndarray of int
        Number of runs on every row.
    first : (H,) ndarray of int
        Index into the run arrays of each row's first run.
    """
    row: np.ndarray
    left: np.ndarray
    right: np.ndarray
    count: np.ndarray
    first: np.ndarray

    @classmethod
    def from_rows(cls, row, left, right, *, n_rows):
        """Runs given by their rows (sorted) and edges, on an image of ``n_rows`` rows."""
        count = np.bincount(row, minlength=n_rows)
        first = np.concatenate([[0], np.cumsum(count)[:-1]])
        return cls(row=row, left=left, right=right, count=count, first=first)

    @property
    def width(self):
        """(K,) run widths, px."""
        return self.right - self.left

    def on_rows_with(self, k):
        """Rows with exactly ``k`` runs and their edges.

        Returns
        -------
        rows : (M,) ndarray of int
        left, right : (M, k) ndarray of float, px
        """
        rows = np.flatnonzero(self.count == k)
        idx = self.first[rows][:, None] + np.arange(k)[None, :]
        return rows, self.left[idx], self.right[idx]


def keep_runs(runs, keep):
    """The runs where ``keep`` (a (K,) bool mask over them) holds, as a RowRuns.

    Parameters
    ----------
    runs : RowRuns
    keep : (K,) ndarray of bool

    Returns
    -------
    RowRuns
    """
    keep = np.asarray(keep, bool)
    return RowRuns.from_rows(runs.row[keep], runs.left[keep], runs.right[keep],
                             n_rows=runs.count.size)


#: A run whose darkest (most filament-like) point stays below this share of the
#: way from the half level to the filaments' own peak level is not filament: a
#: lamp's shadow on the backdrop darkens it by the shadow's depth, not to the
#: filament's level (see :func:`faint_runs`).
FAINT_RUN_SHARE = 0.5


def run_peaks(n, runs):
    """The highest normalised level inside each run, (K,) (the run's own pixels,
    or its nearest pixel where it is narrower than one)."""
    if runs.row.size == 0:
        return np.empty(0)
    H, W = n.shape
    s = np.clip(np.ceil(runs.left).astype(np.int64), 0, W - 1)
    e = np.clip(np.floor(runs.right).astype(np.int64) + 1, 1, W)
    e = np.maximum(e, s + 1)
    flat = np.ascontiguousarray(n).ravel()
    base = runs.row.astype(np.int64) * W
    idx = np.empty(2 * s.size, np.int64)
    idx[0::2], idx[1::2] = base + s, base + e
    if idx[-1] >= flat.size:
        # reduceat needs every index inside the array: the last run ends at the end
        flat = np.concatenate([flat, flat[-1:]])
    return np.maximum.reduceat(flat, idx)[0::2].astype(np.float64)


def faint_runs(n, runs, *, clear_px=0.0, level=0.5):
    """Runs that never reach the level of the darkest run on their row, clear of
    their neighbours: a cast shadow beside the filaments, not filament.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (background 0, filament about 1).
    runs : RowRuns
        Runs of ``n > level``.
    clear_px : float
        Free space (px) a faint run must leave to the runs beside it: one nearer
        lies in what their edges are fitted on, and is not counted faint (its row
        keeps it, and a row of three runs is not read as two bands).

    Returns
    -------
    faint : (K,) ndarray of bool

    Notes
    -----
    A lamp's shadow on the backdrop a few mm behind dark filaments darkens the
    backdrop by the shadow's depth, a share of the backdrop's light: deep
    enough, it crosses the half level and becomes a run of its own beside each
    band, whose plateau lies at that depth. A filament's run reaches the
    filament's own level. Each run's peak is compared with the highest on its
    row (a filament's, wherever the row holds one; a frame darker or lighter
    than the one that set the levels moves both alike): a run whose peak stays
    below :data:`FAINT_RUN_SHARE` of the way from ``level`` up to it is faint.
    """
    peak = run_peaks(n, runs)
    if peak.size == 0:
        return np.zeros(0, bool)
    rows = np.flatnonzero(runs.count)
    top = np.maximum.reduceat(peak, runs.first[rows])
    ref = np.repeat(top, runs.count[rows])
    gap_l, gap_r = run_gaps(runs.row, runs.left, runs.right)
    return (peak < level + FAINT_RUN_SHARE * (ref - level)) & (np.minimum(gap_l, gap_r) > clear_px)


def highlight_merged(runs):
    """The runs with each pair of neighbours merged whose gap is narrower than
    the wider of them: one filament split by a highlight along it (a dark strip
    either side, the highlight narrower than the wider strip; a lamp aside moves
    it off the middle). None where nothing merges.

    Any two runs less than the wider one's width apart merge: a pair with W
    under twice the diameter, or a band and a ruler beside it, merge too.
    :func:`geomtrack.view.find_view` tries this reading only where the runs as
    they are disagree with the scene's W / D, and keeps whichever agrees better.
    """
    if runs.row.size < 2:
        return None
    w = runs.width
    gap = runs.left[1:] - runs.right[:-1]
    join = (runs.row[1:] == runs.row[:-1]) & (gap < np.maximum(w[1:], w[:-1]))
    if not join.any():
        return None
    row, left, right = _merge_runs(runs.row, runs.left, runs.right, join)
    return RowRuns.from_rows(row, left, right, n_rows=runs.count.size)


def _merge_runs(row, left, right, join):
    """Runs (sorted by row, then column) with each run merged into the one before it
    where ``join`` (K - 1,) says so and both lie on the same row."""
    merge = (row[1:] == row[:-1]) & join
    idx = np.flatnonzero(np.concatenate([[True], ~merge]))
    return row[idx], left[idx], np.maximum.reduceat(right, idx)


def row_runs(n, *, level=0.5, min_width_px=2.0, min_gap_px=0.0, subpixel=True,
             drop_border=False, local_inset_px=0.0, limb_sigma_px=0.0, limb_diameter_px=None,
             sharp_sigma_px=0.0, split_width_px=0.0):
    """Runs of ``n > level`` on every row, with interpolated sub-pixel ends.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (background 0, filament 1).
    level : float
        Crossing level; 0.5 is the unbiased edge of a blurred step.
    min_width_px : float
        Runs narrower than this (noise, dust) are dropped.
    min_gap_px : float
        Runs separated by a gap narrower than this are merged.
    split_width_px : float
        When > 0, the width of one filament: neighbouring runs whose gap is
        narrower than half of it and whose union is no wider than
        :data:`SPLIT_UNION_SHARE` of it are one filament split by a highlight
        brighter than the half level (a glossy filament), and are merged.
    subpixel : bool
        False places every edge on the pixel boundary of the mask (the binary
        mask alone, for comparison); True interpolates the crossing.
    drop_border : bool
        Drop the runs cut by the left or right border (their edge there is not
        an edge of the object).
    local_inset_px : float
        When > 0, each edge is moved to the half-way crossing between the levels
        found this far inside and outside it (:func:`local_level_edges`), for
        shaded (front-lit) filaments whose interior is not flat.
    limb_sigma_px : float
        When > 0, each edge is the limb of a fitted model of a round shaded
        filament's profile blurred by this sigma (:func:`limb_edges`), for
        front-lit filaments; the background windows stop at the neighbouring run.
    limb_diameter_px : float, optional
        The filament diameter expected, which bounds the limb search.
    sharp_sigma_px : float
        When > 0, the optics' blur sigma: an edge whose run starts with a soft,
        lower-contrast part (a cast shadow beside a front-lit filament) is moved
        to the sharp step inside it (:func:`sharp_edges`), before the other
        edge models.

    Returns
    -------
    runs : RowRuns

    Notes
    -----
    Fully vectorised: the transitions of the mask are found with one ``diff``
    over the whole array, and each crossing is placed by linear interpolation
    between the two pixels that straddle it,
    ``x = c + (level - n[c]) / (n[c+1] - n[c])``. Runs touching the left or
    right image border are closed at the border.
    """
    H, W = n.shape
    m = (n > level).view(np.uint8)
    # transitions inside rows, then the runs that touch the left/right borders
    d = m[:, 1:].astype(np.int8) - m[:, :-1].astype(np.int8)
    flat = np.flatnonzero(d)
    r_t, c_t = np.divmod(flat, W - 1)
    up = d.ravel()[flat] > 0
    # an up-transition between columns c and c+1: first filament pixel c+1
    r_up, c_up = r_t[up], c_t[up] + 1
    r_dn, c_dn = r_t[~up], c_t[~up] + 1      # first background pixel after a run
    lb = np.flatnonzero(m[:, 0])
    rb = np.flatnonzero(m[:, -1])
    if lb.size or rb.size:
        r_up = np.concatenate([r_up, lb])
        c_up = np.concatenate([c_up, np.zeros(lb.size, c_up.dtype)])
        r_dn = np.concatenate([r_dn, rb])
        c_dn = np.concatenate([c_dn, np.full(rb.size, W, c_dn.dtype)])
        ou = np.lexsort((c_up, r_up))
        od = np.lexsort((c_dn, r_dn))
        r_up, c_up, r_dn, c_dn = r_up[ou], c_up[ou], r_dn[od], c_dn[od]
    # row-major order, so ups and downs pair up in order
    left = c_up.astype(np.float64)
    inner = c_up > 0
    a = n[r_up[inner], c_up[inner] - 1].astype(np.float64)
    b = n[r_up[inner], c_up[inner]].astype(np.float64)
    left[inner] = c_up[inner] - 1 + (level - a) / np.where(b - a > 0, b - a, 1.0)
    left[~inner] = -0.5
    right = (c_dn - 1).astype(np.float64)
    inner = c_dn < W
    a = n[r_dn[inner], c_dn[inner] - 1].astype(np.float64)
    b = n[r_dn[inner], np.minimum(c_dn[inner], W - 1)].astype(np.float64)
    right[inner] = c_dn[inner] - 1 + (a - level) / np.where(a - b > 0, a - b, 1.0)
    right[~inner] = W - 0.5
    if not subpixel:
        left = c_up - 0.5
        right = c_dn - 0.5
    row = r_up
    if min_gap_px > 0 and row.size > 1:
        row, left, right = _merge_runs(row, left, right, left[1:] - right[:-1] < min_gap_px)
    if split_width_px > 0 and row.size > 1:
        row, left, right = _merge_runs(
            row, left, right, (left[1:] - right[:-1] < 0.5 * split_width_px)
            & (right[1:] - left[:-1] <= SPLIT_UNION_SHARE * split_width_px))
    keep = (right - left) >= min_width_px
    if drop_border:
        keep &= (left > -0.5) & (right < W - 0.5)
    row, left, right = row[keep], left[keep], right[keep]
    if sharp_sigma_px > 0 and subpixel and row.size:
        left, right = sharp_edges(n, row, left, right, sigma_px=sharp_sigma_px)
    if limb_sigma_px > 0 and subpixel and row.size:
        gap_l, gap_r = run_gaps(row, left, right)
        # half the free space to the neighbour: each edge's background window
        left, right = limb_edges(n, row, left, right, sigma_px=limb_sigma_px,
                                 diameter_px=limb_diameter_px, gap_left=0.5 * gap_l, gap_right=0.5 * gap_r)
    elif local_inset_px > 0 and subpixel and row.size:
        left, right = local_level_edges(n, row, left, right, inset_px=local_inset_px)
    return RowRuns.from_rows(row, left, right, n_rows=H)


def _sample(n, row, x):
    """Linear interpolation of n along rows at fractional columns x."""
    W = n.shape[1]
    x = np.clip(x, 0, W - 1)
    i = np.minimum(np.floor(x).astype(np.int64), W - 2)
    f = x - i
    return (1 - f) * n[row, i].astype(np.float64) + f * n[row, i + 1].astype(np.float64)


def _crossing_near(n, row, x_old, base, level, K):
    """Sub-pixel crossings of ``level`` in windows of K pixels from column ``base``,
    the one nearest ``x_old`` (NaN where there is none). Vectorised over edges."""
    H, W = n.shape
    cols = np.clip(base[:, None] + np.arange(K)[None, :], 0, W - 1)
    v = n[row[:, None], cols].astype(np.float64)
    a, b = v[:, :-1], v[:, 1:]
    lv = level[:, None]
    hit = ((a - lv) * (b - lv) <= 0) & (a != b)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = cols[:, :-1] + (lv - a) / (b - a)
    dist = np.where(hit, np.abs(x - x_old[:, None]), np.inf)
    j = np.argmin(dist, axis=1)
    out = x[np.arange(x.shape[0]), j]
    return np.where(np.isfinite(dist[np.arange(x.shape[0]), j]), out, np.nan)


def local_level_edges(n, row, left, right, *, inset_px):
    """Move edges to the half level between the grey levels on either side of them.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image.
    row : (K,) ndarray of int
    left, right : (K,) ndarray of float, px
        Edges from the global half-level crossing.
    inset_px : float
        How far inside (and outside) each edge the two local levels are read;
        about 2.5 blur standard deviations, so that the blurred step has reached
        them, and at most a quarter of the run.

    Returns
    -------
    left, right : (K,) ndarray of float, px

    Notes
    -----
    A blurred step crosses the half-way level between its two sides at the step,
    whatever the two levels are. Under front lighting a tube is shaded: its
    silhouette edge is darker or brighter than its middle, so the global half
    level (between background and the median interior) sits off the edge's own
    half-way point; the local levels put it back. For a flat backlit silhouette
    the local levels equal the global ones and nothing moves (beyond noise).
    """
    H, W = n.shape
    w = right - left
    k = np.minimum(inset_px, 0.25 * w)
    out = []
    for x, sgn in ((left, 1.0), (right, -1.0)):
        # levels read at exactly the same distance on both sides (interpolated), so
        # that a flat blurred step keeps its half-way point
        lvl = 0.5 * (_sample(n, row, x + sgn * k) + _sample(n, row, x - sgn * k))
        K = int(2 * math.ceil(inset_px) + 3)
        base = np.floor(x).astype(np.int64) - K // 2 + 1
        xn = _crossing_near(n, row, x, base, lvl, K)
        out.append(np.where(np.isfinite(xn), xn, x))
    return out[0], out[1]


#: Widest union (share of a filament's width) of two runs that are one filament
#: split by a highlight: its own width with the blur of the split's two edges and
#: a near filament's magnification through a pinhole lens to spare, and well short
#: of two filaments side by side (twice the width).
SPLIT_UNION_SHARE = 1.3

#: A run's edge moves to a sharper step inside it only when that step's steepest
#: point is more than this many blur sigmas inside the half-level crossing: a
#: blurred step's own steepest point lies within about a sigma of its crossing.
SHARP_STEP_INSET_SIGMAS = 2.5
#: The coarse scale (in blur sigmas) whose gradient is taken from the fine one's to
#: tell a step as sharp as the optics from one softened by a penumbra.
SHARP_COARSE_SCALE = 3.0


def sharp_edges(n, row, left, right, *, sigma_px):
    """Move edges past a soft, lower-contrast outer part of a run to the sharp step.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (background 0, filament about 1).
    row : (K,) ndarray of int
    left, right : (K,) ndarray of float, px
        Half-level crossings of each run.
    sigma_px : float
        The optics' blur sigma, px: the sharpest an edge can be.

    Returns
    -------
    left, right : (K,) ndarray of float, px
        Each edge, or, where its run starts with a soft part, the half-way
        crossing of the sharp step inside it.

    Notes
    -----
    A filament is in focus: its silhouette edge is a step blurred by the optics
    alone, whose steepest point (the gradient at the blur's scale) lies at its
    half-level crossing. A lamp's shadow on the backdrop beside it is blurred by
    its penumbra too, and darkens the backdrop by less than the filament's
    contrast; where it is deep enough to cross the half level it joins the
    filament's run, and the run's edge is then the shadow's soft outer edge. The
    run's steepest point (of the edge's sign) then lies well inside the
    crossing, at the filament's own step, and the profile between the two stays
    below the level beyond that step: the edge is moved to the step's steepest
    point (sub-pixel), which the levels on its two sides do not move. Where the
    shadow's own penumbra runs on under the filament the level beside the step
    slopes, and the edge is off by a fraction of a pixel (0.15-0.3 px for a
    penumbra of 4 px ending 4 px inside the filament). Where the steepest point is at the
    crossing (a silhouette, a shaded limb, whose steepest point is at the limb) or
    the outer part reaches the filament's level (a shaded filament's interior,
    a highlight), nothing moves.
    """
    row = np.asarray(row, np.int64)
    left = np.asarray(left, float)
    right = np.asarray(right, float)
    if row.size == 0:
        return left, right
    H, Wn = n.shape
    s = max(float(sigma_px), 0.5)
    rows_u, inv = np.unique(row, return_inverse=True)
    sub = np.asarray(n[rows_u], np.float32)
    k = 2 * int(math.ceil(3.0 * s)) + 1
    sm = cv2.GaussianBlur(sub, (k, 1), sigmaX=s, sigmaY=0.0, borderType=cv2.BORDER_REPLICATE)
    grad = np.gradient(sm.astype(np.float64), axis=1)
    # the gradient at the blur's scale less that at three times it: a step as
    # sharp as the optics keeps most of its peak, one softened by a penumbra of a
    # few sigmas almost none, whatever the two steps' contrasts
    s3 = SHARP_COARSE_SCALE * s
    k3 = 2 * int(math.ceil(3.0 * s3)) + 1
    sm3 = cv2.GaussianBlur(sub, (k3, 1), sigmaX=s3, sigmaY=0.0,
                           borderType=cv2.BORDER_REPLICATE)
    sharpness = grad - np.gradient(sm3.astype(np.float64), axis=1)
    width = right - left
    m = int(math.ceil(SHARP_STEP_INSET_SIGMAS * s))
    T = int(math.ceil(np.max(width))) + 2
    t = np.arange(-1, T + 1)
    out = []
    for x, sgn in ((left, 1), (right, -1)):
        x0 = np.rint(x).astype(np.int64)
        cols = x0[:, None] + sgn * t[None, :]
        # anywhere in the run short of the far edge's own step at the coarse scale
        valid = (t[None, :] <= (width - 3 * s3)[:, None]) & (cols >= 0) & (cols <= Wn - 1)
        cc = np.clip(cols, 0, Wn - 1)
        g = np.where(valid, sgn * sharpness[inv[:, None], cc], -np.inf)
        j = np.argmax(g, axis=1)
        K = np.arange(row.size)
        # the steepest point at the blur's scale, within a pixel of the sharpest
        jj = np.clip(j[:, None] + np.arange(-1, 2)[None, :], 0, t.size - 1)
        j = jj[K, np.argmax(np.where(valid[K[:, None], jj],
                                     sgn * grad[inv[:, None], cc[K[:, None], jj]], -np.inf),
                            axis=1)]
        p = cc[K, j]
        inset = t[j]
        lv = sm[inv[:, None], cc]                         # smoothed levels along the scan
        p_in = np.clip(p + sgn * m, 0, Wn - 1)
        p_out = np.clip(p - sgn * m, 0, Wn - 1)
        inside = sm[inv, p_in]
        outside = sm[inv, p_out]
        outer = np.where(valid & (t[None, :] >= 0) & (t[None, :] <= (inset - m)[:, None]),
                         lv, -np.inf).max(axis=1)
        move = (inset > SHARP_STEP_INSET_SIGMAS * s) & (sgn * grad[inv, p] > 0) & (outer < inside) \
            & (outside < inside)
        if not move.any():
            out.append(x)
            continue
        # the step is where the blurred profile is steepest, whatever the levels on
        # its two sides: a parabola through the gradient at the pixels around it
        gm = grad[inv, np.clip(p - 1, 0, Wn - 1)]
        g0 = grad[inv, p]
        gp = grad[inv, np.clip(p + 1, 0, Wn - 1)]
        den = gm - 2 * g0 + gp
        off = np.where(den != 0, 0.5 * (gm - gp) / np.where(den != 0, den, 1.0), 0.0)
        out.append(np.where(move, p + np.clip(off, -0.5, 0.5), x))
    return out[0], out[1]


#: A filament's level from :func:`normalise` is the median of its interior eroded
#: by :func:`level_erosion_px`: its plateau where those pixels lie at least this
#: many blur sigmas inside both edges (a blurred step is within 0.14 % of its
#: plateau there); a narrower flat silhouette never reaches its plateau, and the
#: median, below it, moves the half level outwards (a back-lit filament 4.5 px
#: across, blurred by 1.5 px: contrast 15 % low, diameter 12 % wide).
PLATEAU_SIGMAS = 3.0
#: Runs whose profiles :func:`bar_levels` fits (evenly spaced over those that
#: qualify): enough for the two levels to a few parts in a thousand.
BAR_SAMPLE_RUNS = 48
#: Fewest runs on which the levels are fitted (two levels and a blur in common).
BAR_MIN_RUNS = 8
#: Narrowest bar (in fitted blur sigmas) whose levels are trusted: below it the
#: contrast, the width and the blur trade for one another (analytic bars of
#: sigma 1.56 px: contrast within 0.5 % at 2.9 sigmas across, 16 % high at 1.9).
BAR_MIN_WIDTH_SIGMAS = 2.5
#: The fit is made again in windows sized by its own blur where that differs
#: from the one it started from by more than this share.
BAR_REFIT_SHARE = 0.2
#: How far beyond each edge a run's profile is fitted, in blur sigmas: the
#: blurred bar has settled on the backdrop there.
BAR_WINDOW_SIGMAS = 4.0


def plateau_reached(width_px, sigma_px, erosion_px):
    """Whether the eroded interior of a flat run ``width_px`` wide, blurred by
    ``sigma_px``, lies on its plateau (:data:`PLATEAU_SIGMAS`)."""
    return width_px / 2 - erosion_px >= PLATEAU_SIGMAS * sigma_px


def run_gaps(row, left, right):
    """Free space (px) from each run to its neighbour on the same row, on its left
    and on its right (inf where there is none)."""
    same_prev = np.concatenate([[False], row[1:] == row[:-1]])
    same_next = np.concatenate([row[:-1] == row[1:], [False]])
    gap_l = np.where(same_prev, left - np.concatenate([[-np.inf], right[:-1]]), np.inf)
    gap_r = np.where(same_next, np.concatenate([left[1:], [np.inf]]) - right, np.inf)
    return gap_l, gap_r


def _bar_windows(n, row, left, right, reach_l, reach_r):
    """Pixels of each run's profile from ``reach_l`` px left of its left edge to
    ``reach_r`` px right of its right edge, inside the image: columns, values and
    a validity mask, (K, M) each."""
    W = n.shape[1]
    lo = np.maximum(np.ceil(left - reach_l), 0).astype(np.int64)
    hi = np.minimum(np.floor(right + reach_r), W - 1).astype(np.int64)
    m = int(np.max(hi - lo)) + 1
    cols = lo[:, None] + np.arange(m)[None, :]
    valid = cols <= hi[:, None]
    cols = np.minimum(cols, W - 1)
    return cols.astype(np.float64), n[row[:, None], cols].astype(np.float64), valid


def _bar(x, a, c, s):
    """A unit bar from a to c blurred by a Gaussian of sigma s, at x, and its
    derivatives in a, c and s."""
    from scipy.special import ndtr

    u, w = (x - a) / s, (x - c) / s
    pu = np.exp(-0.5 * u * u) / math.sqrt(2 * math.pi)
    pw = np.exp(-0.5 * w * w) / math.sqrt(2 * math.pi)
    return (ndtr(u) - ndtr(w), -pu / s, pw / s, (-pu * u + pw * w) / s)


def bar_levels(n, runs, *, sigma_px):
    """Backdrop and filament levels of a flat silhouette from fitted blurred bars.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (the levels it was normalised with may be off).
    runs : RowRuns
        The silhouette's runs: their half-level edges start the fit.
    sigma_px : float
        Blur sigma (px) to start from; it is fitted.

    Returns
    -------
    levels : (float, float) or None
        Backdrop and filament levels in the units of ``n`` (0 and 1 where its
        levels were right); None where fewer than :data:`BAR_MIN_RUNS` runs
        can be fitted or the fit is not a bar (no positive contrast, a blur
        outside 0.3 to 3 times the start, bars narrower than
        :data:`BAR_MIN_WIDTH_SIGMAS`).
    sigma : float
        The fitted blur sigma (px; optics, pixel and smoothing together), NaN
        with None.

    Notes
    -----
    A flat silhouette of width D blurred by a Gaussian of sigma s is, across a
    row, ``b + A (Phi((x - a) / s) - Phi((x - c) / s))`` with edges a and c,
    c - a = D: the model of a back-lit filament of any width. Narrower than
    about 2 (3 s + erosion) its median interior lies below the plateau A
    (:data:`PLATEAU_SIGMAS`); the fit has every run's two edges and the common
    b, A and s as unknowns (least squares over up to :data:`BAR_SAMPLE_RUNS`
    runs, each fitted :data:`BAR_WINDOW_SIGMAS` sigmas beyond its edges and
    clear of its neighbours, by :func:`_bar_fit`).
    """
    if runs.row.size == 0 or not sigma_px > 0:
        return None, math.nan
    W = n.shape[1]
    h = BAR_WINDOW_SIGMAS * sigma_px + 1.0
    row, left, right = runs.row, runs.left, runs.right
    gap_l, gap_r = run_gaps(row, left, right)
    # the window is cut at the image's border, but keeps half of it outside each edge
    clear = ((gap_l > 2 * h) & (gap_r > 2 * h) & (left - h / 2 >= 0)
             & (right + h / 2 <= W - 1) & (right - left > 1.0))
    idx = np.flatnonzero(clear)
    if idx.size < BAR_MIN_RUNS:
        return None, math.nan
    idx = idx[np.unique(np.linspace(0, idx.size - 1, min(BAR_SAMPLE_RUNS, idx.size))
                        .round().astype(np.int64))]
    b, A, s, a, c = 0.0, 1.0, float(sigma_px), left[idx], right[idx]
    for _ in range(2):
        # the windows reach BAR_WINDOW_SIGMAS beyond the edges at the fitted blur:
        # fitted from a start far off, the fit is made again in its own windows
        h = BAR_WINDOW_SIGMAS * s + 1.0
        x, v, valid = _bar_windows(n, row[idx], a, c, h, h)
        fit = _bar_fit(x, v, valid, b, A, s, a, c)
        if fit is None:
            return None, math.nan
        b, A, s_new, a, c = fit
        done = abs(s_new - s) < BAR_REFIT_SHARE * s
        s = s_new
        if done:
            break
    if not (A > 0 and 0.3 * sigma_px < s < 3 * sigma_px
            and np.median(c - a) >= BAR_MIN_WIDTH_SIGMAS * s):
        return None, math.nan
    return (float(b), float(b + A)), float(s)


def _bar_fit(x, v, valid, b, A, s, a, c, *, iters=40):
    """Levenberg-Marquardt of blurred bars with common b, A, s and per-run edges
    a, c: the normal equations are block-diagonal in the runs but for the three
    common unknowns, and are solved through their Schur complement (a 3 x 3
    system per step, however many runs). Returns (b, A, s, a, c) or None."""
    a, c = a[:, None].astype(np.float64), c[:, None].astype(np.float64)
    w = valid.astype(np.float64)

    def resid(b, A, s, a, c):
        return w * (b + A * _bar(x, a, c, s)[0] - v)

    r = resid(b, A, s, a, c)
    cost = float(np.sum(r * r))
    lam = 1e-3
    for _ in range(iters):
        f, da, dc, ds = _bar(x, a, c, s)
        Jg = np.stack([w, w * f, w * A * ds], axis=-1)          # (K, M, 3)
        Jl = np.stack([w * A * da, w * A * dc], axis=-1)        # (K, M, 2)
        U = np.einsum("kmi,kmj->ij", Jg, Jg)
        V = np.einsum("kmi,kmj->kij", Jl, Jl)
        Wk = np.einsum("kmi,kmj->kij", Jg, Jl)                  # (K, 3, 2)
        eg = -np.einsum("kmi,km->i", Jg, r)
        el = -np.einsum("kmi,km->ki", Jl, r)
        while True:
            Ud = U + lam * np.diag(np.diag(U))
            Vd = V + lam * np.einsum("kii->ki", V)[:, :, None] * np.eye(2)
            Vi = np.linalg.inv(Vd + 1e-12 * np.eye(2))
            WV = np.einsum("kij,kjl->kil", Wk, Vi)              # (K, 3, 2)
            S = Ud - np.einsum("kil,kjl->ij", WV, Wk)
            rhs = eg - np.einsum("kil,kl->i", WV, el)
            try:
                dg = np.linalg.solve(S, rhs)
            except np.linalg.LinAlgError:
                return None
            dl = np.einsum("kij,kj->ki", Vi, el - np.einsum("kij,i->kj", Wk, dg))
            nb, nA, ns = b + dg[0], A + dg[1], s + dg[2]
            na, nc = a + dl[:, :1], c + dl[:, 1:]
            if ns > 0:
                nr = resid(nb, nA, ns, na, nc)
                ncost = float(np.sum(nr * nr))
            else:
                ncost = math.inf
            if ncost <= cost:
                break
            lam *= 10.0
            if lam > 1e8:
                return None
        small = cost - ncost <= 1e-12 * max(cost, 1e-300) + 1e-15
        b, A, s, a, c, r, cost = nb, nA, ns, na, nc, nr, ncost
        lam = max(lam / 10.0, 1e-9)
        if small:
            break
    return float(b), float(A), float(s), a[:, 0], c[:, 0]


#: Gauss-Newton steps of :func:`bar_edges` (from the half-level crossings, which
#: are within a few tenths of a pixel: three match six to 2e-6 px).
BAR_EDGE_STEPS = 3


def bar_edges(n, row, left, right, *, sigma_px, gap_left=None, gap_right=None):
    """Edges of a flat silhouette's runs from a fitted blurred bar, per run.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image at the silhouette's levels (backdrop 0, filament 1:
        :func:`bar_levels`).
    row : (K,) ndarray of int
    left, right : (K,) ndarray of float, px
        The runs' half-level crossings, where the fit starts.
    sigma_px : float
        Blur sigma (px) of the edges along the rows.
    gap_left, gap_right : (K,) ndarray of float, optional
        Free space (px) on either side of each run; its profile is fitted up to
        the middle of it.

    Returns
    -------
    left, right : (K,) ndarray of float, px
        The fitted edges (the crossings where a fit fails or moves an edge by
        more than a sigma).

    Notes
    -----
    A bar narrower than a few sigmas is not two blurred steps: each edge's
    profile carries the other's tail, and its half-level crossing, read by
    linear interpolation between pixels on a curved profile, lies inside the
    edge, and a level a little off moves it further than it moves a fitted edge
    (a back-lit filament 4.5 px across blurred by 1.6 px, at its fitted levels:
    crossings 2 % narrow, the fitted bars 1 %). Both edges are fitted with the levels
    and the blur fixed, :data:`BAR_EDGE_STEPS` Gauss-Newton steps vectorised
    over the runs.
    """
    left = np.asarray(left, np.float64)
    right = np.asarray(right, np.float64)
    if row.size == 0 or not sigma_px > 0:
        return left, right
    h = BAR_WINDOW_SIGMAS * sigma_px + 1.0
    inf = np.full(row.size, np.inf)
    gl = inf if gap_left is None else np.asarray(gap_left, float)
    gr = inf if gap_right is None else np.asarray(gap_right, float)
    x, v, valid = _bar_windows(n, row, left, right, np.minimum(h, 0.5 * gl),
                               np.minimum(h, 0.5 * gr))
    a, c = left[:, None].copy(), right[:, None].copy()
    for _ in range(BAR_EDGE_STEPS):
        f, da, dc, _ = _bar(x, a, c, sigma_px)
        r = np.where(valid, v - f, 0.0)
        da, dc = np.where(valid, da, 0.0), np.where(valid, dc, 0.0)
        aa, ac, cc = (da * da).sum(1), (da * dc).sum(1), (dc * dc).sum(1)
        ra, rc = (da * r).sum(1), (dc * r).sum(1)
        det = aa * cc - ac * ac
        ok = det > 1e-12
        det = np.where(ok, det, 1.0)
        a = a + np.where(ok, (cc * ra - ac * rc) / det, 0.0)[:, None]
        c = c + np.where(ok, (aa * rc - ac * ra) / det, 0.0)[:, None]
    a, c = a[:, 0], c[:, 0]
    good = (np.isfinite(a) & np.isfinite(c) & (np.abs(a - left) < sigma_px)
            & (np.abs(c - right) < sigma_px) & (c > a))
    return np.where(good, a, left), np.where(good, c, right)


def interior_flatness(n, runs, *, inset_frac=0.2, min_inset_px=0.0):
    """How much a filament's grey level varies across it (0 for a flat silhouette).

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image.
    runs : RowRuns
    min_inset_px : float
        The edge places are at least this far inside the edges (about 2.5 blur
        sigmas, so that they read the interior, not the blurred step); runs too
        narrow for that count as flat.

    Returns
    -------
    variation : float
        max - min over three places across the runs (the middle and ``inset_frac``
        of the width from each edge) of the median normalised level there over
        all runs: the shading, which every row of a band shares, without the
        noise, which the medians take out.
    """
    if runs.row.size == 0:
        return 0.0
    W = n.shape[1]
    inset = np.maximum(inset_frac * runs.width, min_inset_px)
    wide = runs.width > 2 * inset + 1
    if not wide.any():
        return 0.0
    row, left, right, inset = runs.row[wide], runs.left[wide], runs.right[wide], inset[wide]
    pts = [left + inset, 0.5 * (left + right), right - inset]
    v = np.stack([n[row, np.clip(np.rint(p), 0, W - 1).astype(np.int64)] for p in pts])
    m = np.median(v, axis=1)
    return float(m.max() - m.min())


# --- the edge of a round, shaded filament: a fitted limb model ----------------
#
# A round filament of radius r seen from the side shows, at a distance u inwards
# from its silhouette edge (the limb), the surface whose normal has the
# components 1 - u/r across the image and sqrt(u (2r - u))/r towards the camera.
# Lambert shading from a lamp that lights the whole visible face, with ambient
# light, is linear in the normal: the profile inside the limb is exactly
# c0 + c1 u/r + c2 sqrt(u (2r - u))/r, and the backdrop just outside is a
# constant. Blurred by the optics (a Gaussian of sigma px), the model is linear
# in its coefficients for a given limb position: the limb is the position whose
# best linear fit leaves the least squared residual (variable projection),
# searched on a grid and refined by a parabola. For a flat silhouette
# (c1 = c2 = 0) it is the blurred step, whose least squares position is the
# half-level crossing: backlit frames lose nothing.
#
# The radius is the filament's expected one (the diameter the caller gives, else
# the runs' median width). A series in powers of sqrt(u) (the same normal
# expanded about the limb, with a free fourth term) fits any smooth shading, but
# its extra freedom trades with the limb's position: on a 6 px/mm render of
# filaments 15 px wide with a faint highlight it put each limb 0.3 px outside
# (diameter +4.4 %, R +5 %), where this model is within 0.2 %.

#: Shading terms of the limb model (step, across, towards the camera).
LIMB_TERMS = 3
#: Pixels of background fitted outside the limb, in blur sigmas (plus 2 px):
#: enough for the blurred step to have settled on the background level.
LIMB_OUTSIDE_SIGMAS = 3.0
#: Pixels of filament fitted inside the half-level crossing while the limb is
#: searched: at most this share of the run's width (the far limb must stay out
#: of the window) and at least 4 px.
LIMB_INSIDE_SHARE = 0.4
#: Pixels of filament fitted inside a bright filament's limb once it is found
#: (the fine search), as a share of the diameter. Measured from the crossing,
#: the window reached as deep as the crossing lies inside the limb (a quarter
#: of the diameter on a shadow side), into the middle, where a lamp near the
#: camera's axis puts its highlight, which the model lacks: a bright filament
#: lit on the camera's axis with a Blinn-Phong highlight (0.35, exponent 60) had
#: its limbs 0.4 px inside (diameter -4.5 %), 0.1 px with this window from the
#: limb. A dark filament's crossing lies at its limb already.
LIMB_FIT_INSIDE_SHARE = 0.3
#: Step (px) of the coarse search for the limb, then of the fine one. The sum of
#: squares can have its least value in a basin a quarter of a pixel wide beside
#: a shallow false one a pixel and a half out (a lit limb's step traded for the
#: rise of its shading): a coarse step of 1 px straddled the true basin (a
#: bright filament's lit limb 1.35 px out at a blur of 1.3 px).
LIMB_COARSE_STEP_PX, LIMB_FINE_STEP_PX = 0.25, 0.2
#: Farthest a limb may lie outside the half-level crossing, as a share of the
#: run's width (plus two sigmas). Where the shaded side of a filament is darker
#: than half its lit level, the crossing lies at the terminator, as far in as
#: the middle under a lamp from the side: the run is then half the diameter and
#: the limb one run width outside (bright filaments lit from 58 degrees aside
#: measured 43 % narrow with a bound of 0.35, 2 % wide with this one).
LIMB_MAX_SHIFT_SHARE = 1.0
#: How far (blur sigmas) from the profile's steepest fall a dark filament's
#: limb is searched, inwards and outwards.
LIMB_STEEP_RANGE_SIGMAS = 2.5
#: Normalised level below which the profile counts as background when the
#: search range for the limb is set (the outermost pixel still above it bounds
#: the search); well above the noise of a smoothed normalised frame.
LIMB_BACKGROUND_LEVEL = 0.1

#: Edges of one group (one side of the helix where it is widest) fitted with
#: one shading shape when there are at least this many: fewer, and each edge's
#: own fit is kept.
LIMB_SHARED_MIN_ROWS = 8
#: Range (blur sigmas, plus 1 px) of the group's common shift searched from the
#: edges' own fits, and the passes of shift and realignment at most.
LIMB_SHARED_RANGE_SIGMAS, LIMB_SHARED_PASSES = 2.0, 6

#: Blur (px) that sizes the windows while the blur itself is estimated: the
#: windows then hold the blurred step of any sigma up to about this.
BLUR_WINDOW_SIGMA_PX = 2.5
#: Background run (blur sigmas, plus 2 px) that ends the outward scan for a limb.
LIMB_SETTLE_SIGMAS = 1.5

_LIMB_TABLE = {}
#: Tables of :func:`_limb_table` kept (one per radius in sigmas, to 0.01).
_LIMB_TABLE_MAX = 256


def _limb_table(rho):
    """Blurred basis functions of a limb on a fine grid of inward distances.

    Parameters
    ----------
    rho : float
        The filament's radius in blur sigmas.

    Returns
    -------
    y : (M,) ndarray
        Inward distance from the limb, blur sigmas.
    T : (LIMB_TERMS, M) ndarray
        int phi(y - s) f_j(s) ds for f = 1, s/rho and sqrt(s (2 rho - s))/rho on
        0 <= s <= 2 rho (phi: the unit normal density): the step (the normal
        cdf) and the first in closed form, the last by a discrete convolution.
    """
    from scipy.signal import fftconvolve
    from scipy.special import ndtr

    rho = round(float(rho), 2)
    if rho not in _LIMB_TABLE:
        if len(_LIMB_TABLE) >= _LIMB_TABLE_MAX:
            _LIMB_TABLE.clear()
        h = 0.01
        y = np.arange(-8.0, 2 * rho + 8.0 + h / 2, h)
        phi = np.exp(-0.5 * y * y) / math.sqrt(2 * math.pi)
        s = np.arange(0.0, 2 * rho + h / 2, h)
        g = np.arange(-8.0, 8.0 + h / 2, h)
        k = np.exp(-0.5 * g * g) / math.sqrt(2 * math.pi) * h
        w = np.sqrt(np.clip(s * (2 * rho - s), 0.0, None)) / rho
        # w on s = i h, blurred: at y = s_i + g_j, the full convolution's index i + j
        c = fftconvolve(w, k)                    # y from -8 to 2 rho + 8
        T2 = np.zeros_like(y)
        T2[: min(c.size, y.size)] = c[: y.size]
        T = np.stack([ndtr(y), (y * ndtr(y) + phi) / rho, T2])
        _LIMB_TABLE[rho] = (y, T)
    return _LIMB_TABLE[rho]


def _limb_basis(d_sigma, rho, slope=False):
    """Blurred basis (LIMB_TERMS, ...) at inward distances d (in sigmas) of a
    filament of radius ``rho`` sigmas, linearly interpolated in the table of
    :func:`_limb_table`; with ``slope``, a last term for the backdrop's slope
    outside the limb (max(-d, 0) blurred, in closed form)."""
    y, T = _limb_table(rho)
    i = np.clip((d_sigma - y[0]) / (y[1] - y[0]), 0, y.size - 1.001)
    i0 = i.astype(np.int64)
    i1 = i0 + 1
    f = i - i0
    g = 1 - f
    out = np.empty((len(T) + bool(slope),) + np.shape(d_sigma))
    if slope:
        from scipy.special import ndtr
        np.multiply(-d_sigma, ndtr(-d_sigma), out=out[-1])
        out[-1] += np.exp(-0.5 * d_sigma * d_sigma) / math.sqrt(2 * math.pi)
    for t, o in zip(T, out):
        np.multiply(g, t[i0], out=o)
        o += f * t[i1]
    # the linear term grows on past the table's end (beyond the far limb the
    # window never reaches; the others are constant there)
    far = d_sigma > y[-1]
    if np.any(far):
        out[1][far] = d_sigma[far] / rho
    return out


#: Rows of one block of the coarse limb search, the rows taken in order of their
#: search range (a block's candidates are its widest row's).
LIMB_SPAN_BLOCK_ROWS = 256
#: Elements (samples x candidates x rows) of one block of :func:`_limb_sse`: its
#: arrays then stay in the processor's cache (a speed knob, not a result's).
_LIMB_SSE_BLOCK = 48_000


def _limb_sse(prof, valid, q, qe, sigma, rho, slope=False):
    """Residual sum of squares of the best limb fit for candidate limbs qe.

    prof, valid, q : (K, P) samples, their mask, outward coordinates (px)
    qe : (K, G) candidate limb positions (outward coordinate, px)
    slope : whether the backdrop has a slope (:func:`_limb_basis`)
    Returns (K, G) SSE.
    """
    K, P = prof.shape
    G = qe.shape[1]
    step = max(1, _LIMB_SSE_BLOCK // max(P * G, 1))
    if K <= step:
        return _limb_sse_block(prof, valid, q, qe, sigma, rho, slope)
    out = np.empty((K, G))
    for a in range(0, K, step):
        b = slice(a, a + step)
        out[b] = _limb_sse_block(prof[b], valid[b], q[b], qe[b], sigma, rho, slope)
    return out


def _limb_sse_block(prof, valid, q, qe, sigma, rho, slope):
    # Each row's fits are its own, so rows go in blocks. The normal equations are
    # sums over the samples p, each one a reduction over the leading (sample) axis,
    # which NumPy adds in order, one term at a time: the same sums, to the bit, as
    # an einsum over a (K, G, P, 4) design matrix, without building one. The matrix
    # is symmetric, and its first column is the mask (1 or 0): its products are
    # the other columns' own values, its corner the count of samples.
    K, P = prof.shape
    G = qe.shape[1]
    J = LIMB_TERMS + bool(slope)
    d = (qe[None, :, :] - np.ascontiguousarray(q.T)[:, :, None]) / sigma   # (P, K, G), sigmas
    B = _limb_basis(d, rho, slope)                                           # (J, P, K, G)
    # scale the terms so that the normal equations stay well conditioned
    B /= np.maximum(np.abs(B).max(axis=1, keepdims=True), 1e-12)
    B *= valid.T[:, :, None]
    yv = prof * valid
    yT = np.ascontiguousarray(yv.T)[:, :, None]                           # (P, K, 1)
    M = np.empty((J + 1, J + 1, K, G))
    v = np.empty((J + 1, K, G))
    M[0, 0] = valid.sum(axis=1)[:, None]
    # + 0.0: a sum of signed zeros is +0, as when adding up from zero
    v[0] = np.add.reduce(yT, axis=0) + 0.0
    tmp = np.empty((P, K, G))
    for i in range(J):
        np.add.reduce(B[i], axis=0, out=M[0, i + 1])
        for j in range(i, J):
            np.multiply(B[i], B[j], out=tmp)
            np.add.reduce(tmp, axis=0, out=M[i + 1, j + 1])
        np.multiply(B[i], yT, out=tmp)
        v[i + 1] = np.add.reduce(tmp, axis=0) + 0.0
    low = np.tril_indices(J + 1, -1)
    M[low] = M[low[1], low[0]]
    M = np.ascontiguousarray(M.transpose(2, 3, 0, 1))                    # (K, G, J+1, J+1)
    M += 1e-9 * np.eye(J + 1)
    v = np.ascontiguousarray(v.transpose(1, 2, 0))                       # (K, G, J+1)
    coef = np.linalg.solve(M, v[..., None])[..., 0]
    y = yv[:, None, :]
    yy = np.sum(y * y, axis=-1)
    return yy - np.einsum("kgi,kgi->kg", coef, v)


def _shared_shape(prof, valid, q, qb, sigma, rho, shifts=(0.0,), slope=False):
    """One shading shape for a group of edges at limbs ``qb + shift`` (outward,
    px) for each of ``shifts``: the least-squares shape coefficients (across,
    towards the camera, and with ``slope`` the backdrop's slope) shared by every
    edge, each edge with its own backdrop level and step; returns ``(c, sse)``,
    c of shape (G, 2 or 3) and the group's residual sums of squares (G,)."""
    y = np.where(valid, prof, 0.0)
    Q = qb[None, :] + np.asarray(shifts, float)[:, None]                  # (G, K)
    B = _limb_basis((Q[:, :, None] - q[None]) / sigma, rho, slope) * valid  # (J, G, K, P)
    X = np.stack([np.broadcast_to(valid.astype(float), B[0].shape), B[0]])  # each edge's own
    Z = B[1:]                                                              # the shared ones
    XX = np.einsum("agkp,bgkp->gkab", X, X) + 1e-9 * np.eye(2)
    XZ = np.einsum("agkp,bgkp->gkab", X, Z)
    Xy = np.einsum("agkp,kp->gka", X, y)
    Zy = np.einsum("agkp,kp->ga", Z, y)
    XXi = np.linalg.inv(XX)
    # the edges' own coefficients eliminated (Schur complement)
    S = (np.einsum("agkp,bgkp->gab", Z, Z)
         - np.einsum("gkba,gkbc,gkcd->gad", XZ, XXi, XZ))
    r = Zy - np.einsum("gkba,gkbc,gkc->ga", XZ, XXi, Xy)
    tr = np.trace(S, axis1=1, axis2=2)[:, None, None]
    c = np.linalg.solve(S + 1e-12 * tr * np.eye(len(Z)), r[..., None])[..., 0]
    own = np.einsum("gkab,gkb->gka", XXi, Xy - np.einsum("gkab,gb->gka", XZ, c))
    sse = np.sum(y * y) - np.einsum("gka,gka->g", own, Xy) - np.einsum("ga,ga->g", c, Zy)
    return c, sse


def _aligned(prof, valid, q, qb, sigma, rho, c, *, half_px=1.0, step_px=0.1, slope=False):
    """Each edge's limb (outward, px) within ``half_px`` of ``qb`` for the shading
    shape ``c``: a least-squares backdrop level and step (and slope) per
    candidate, refined by a parabola."""
    K, _ = prof.shape
    y = np.where(valid, prof, 0.0)
    G = int(round(2 * half_px / step_px)) + 1
    qe = qb[:, None] + step_px * (np.arange(G) - (G - 1) / 2)[None, :]
    B = _limb_basis((qe[:, :, None] - q[:, None, :]) / sigma, rho, slope) * valid[:, None, :]
    yr = y[:, None, :] - np.einsum("j,jkgp->kgp", c, B[1:])             # (K, G, P)
    n1 = valid.sum(axis=1)[:, None]
    s0, s00 = B[0].sum(axis=-1), (B[0] * B[0]).sum(axis=-1)
    sy, s0y, syy = yr.sum(axis=-1), (B[0] * yr).sum(axis=-1), (yr * yr).sum(axis=-1)
    det = np.maximum(n1 * s00 - s0 * s0, 1e-12)
    sse = syy - (s00 * sy * sy - 2 * s0 * sy * s0y + n1 * s0y * s0y) / det
    j, off, best = _parabola_min(sse)
    return qe[np.arange(K), 0] + step_px * (j + off), best


def _parabola_min(sse):
    """Each row's least value of ``sse`` (K, G), refined by a parabola through
    it and its neighbours: the index j (kept off the ends), the offset from it
    (within one step) and the parabola's value there (its vertex beyond the
    three points, with a nearly flat parabola, would extrapolate to a negative
    sum of squares)."""
    K, G = sse.shape
    j = np.clip(np.argmin(sse, axis=1), 1, G - 2)
    k = np.arange(K)
    s0, s1, s2 = sse[k, j - 1], sse[k, j], sse[k, j + 1]
    den = s0 - 2 * s1 + s2
    off = np.clip(np.where(den > 0, 0.5 * (s0 - s2) / np.where(den > 0, den, 1.0), 0.0), -1, 1)
    return j, off, s1 + 0.5 * off * (s2 - s0) + 0.5 * off * off * den


def _shared_limbs(prof, valid, q, qb, sigma, rho, slope=False):
    """Limbs (outward, px) of a group of edges that share one shading shape, from
    their own fits ``qb``, and each edge's residual sum of squares; None where
    the data do not locate the group's shift.

    Each edge's own fit trades its limb's position against the shading terms,
    which at a few blur sigmas from the limb look alike, and noise then spreads
    the limbs and biases them (outwards: the median width 2.4 % wide, the mean
    7 %, for a dark filament 14 px across at a blur of 1.8 px and 2 % noise; the
    fit is not linear in the position). Edges that share the shading share those terms: with one shape
    for the group, each edge keeps only its position, backdrop level and step.
    The common shift, which the shape trades with, is searched for the group as
    a whole (a coarse grid, then a fine one) and each edge realigned to the
    shape, in turn, until the shift is below 0.01 px.
    """
    reach = LIMB_SHARED_RANGE_SIGMAS * sigma + 1.0

    def best_shift(half, step, centre=0.0):
        # the group's least sum of squares on a grid of common shifts, and
        # whether it lies inside the grid
        cand = centre + np.arange(-half, half + step / 2, step)
        j, off, _ = _parabola_min(
            _shared_shape(prof, valid, q, qb, sigma, rho, cand, slope)[1][None])
        j = j[0] + off[0]
        return float(np.interp(j, np.arange(cand.size), cand)), 1 <= j <= cand.size - 2

    for k in range(LIMB_SHARED_PASSES):
        c, _ = _shared_shape(prof, valid, q, qb, sigma, rho, slope=slope)
        qb, _ = _aligned(prof, valid, q, qb, sigma, rho, c[0], slope=slope)
        # after the first pass the shift is a few hundredths of a pixel: the fine
        # grid alone, unless its least value is at its end
        shift, inside = best_shift(0.25, 0.025) if k else (0.0, False)
        if not inside:
            coarse, inside = best_shift(reach, 0.25)
            if not inside:
                return None            # the group's shift runs to the range's end
            shift, _ = best_shift(0.25, 0.025, coarse)
        qb = qb + shift
        if abs(shift) < 0.01:
            break
    c, _ = _shared_shape(prof, valid, q, qb, sigma, rho, slope=slope)
    return _aligned(prof, valid, q, qb, sigma, rho, c[0], slope=slope)


def limb_edges(n, row, left, right, *, sigma_px, diameter_px=None, gap_left=None,
               gap_right=None, return_residual=False, window_sigma_px=None, cast_shadows=True,
               group=None):
    """Edges of shaded round filaments from a fitted limb model, vectorised over runs.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (background 0, filament interior about 1).
    row : (K,) ndarray of int
    left, right : (K,) ndarray of float, px
        Half-level crossings of each run (the starting point: under front
        lighting they may lie well inside the filament).
    sigma_px : float
        Gaussian blur of the edges in ``n`` (optics, pixel and smoothing), px.
    diameter_px : float, optional
        Expected filament diameter: bounds the search (a limb lies at most
        :data:`LIMB_MAX_SHIFT_SHARE` of it outside the crossing) and the window
        inside; its half is the radius of the shading model. Default the runs'
        width (each run's for the bounds, the median for the radius).
    gap_left, gap_right : (K,) ndarray of float, px, optional
        Free space outside each edge (to the neighbouring run), which bounds the
        background window; default unbounded.
    window_sigma_px : float, optional
        The sigma that sizes the data windows (default ``sigma_px``): fixed while
        sigma itself is searched (:func:`limb_blur`), so that the residuals of
        different sigmas are sums over the same pixels.
    cast_shadows : bool
        Whether the backdrop beside the limb may be a cast shadow's penumbra
        (True: dark filaments on a light backdrop, which a shadow darkens
        towards their level): the limb is then the steepest fall give or take
        :data:`LIMB_STEEP_RANGE_SIGMAS`, and the backdrop outside it a level
        and a slope over a window that ends where the blurred limb has settled.
        A shadow darkens a dark backdrop away from bright filaments' level, so
        for them (False) a plateau beside the filament is its own side in its
        attached shadow, lit by the ambient light: the limb is searched beyond
        it, and the backdrop is a constant.
    group : (K,) ndarray of int, optional
        Runs whose filaments are shaded alike (the helix where it is widest):
        the limbs of each side of a group of at least
        :data:`LIMB_SHARED_MIN_ROWS` runs are fitted with one shading shape
        (:func:`_shared_limbs`). Default: each run on its own.

    Returns
    -------
    left, right : (K,) ndarray of float, px
        The fitted limbs.
    res_left, res_right : (K,) ndarray of float
        Only with ``return_residual``: mean squared residual of each fit.

    Notes
    -----
    The limb model is described at :data:`LIMB_TERMS`. For each edge the search
    runs from the half-level crossing outwards to the outermost pixel above
    :data:`LIMB_BACKGROUND_LEVEL` (plus one px), so a rim darker than the
    background (a bright filament's shadow side) or at its level is found; with
    ``cast_shadows`` it spans :data:`LIMB_STEEP_RANGE_SIGMAS` either side of the
    steepest fall instead.
    """
    H, Wn = n.shape
    row = np.asarray(row, np.int64)
    width = np.asarray(right, float) - np.asarray(left, float)
    if group is not None:
        group = np.asarray(group)
        if group.shape != row.shape:
            raise MeasureError(f"group has shape {group.shape}: expected one group per run, "
                               f"shape {row.shape}")
    if diameter_px is not None:
        width = np.minimum(width, float(diameter_px))
    sigma = max(float(sigma_px), 0.3)
    wsig = sigma if window_sigma_px is None else max(float(window_sigma_px), 0.3)
    # the filament's radius in sigmas, for the shape of its shading
    d_exp = float(diameter_px) if diameter_px is not None else (
        float(np.median(width)) if width.size else 0.0)
    rho = max(0.5 * d_exp, 1.0) / sigma
    out_px = LIMB_OUTSIDE_SIGMAS * wsig + 2.0
    res = []
    for x_h, sgn, gap in ((np.asarray(left, float), -1.0, gap_left),
                          (np.asarray(right, float), 1.0, gap_right)):
        K = x_h.size
        if K == 0:
            res.append((x_h.copy(), x_h.copy()))
            continue
        # outermost pixel still above the background level, scanning outwards
        reach = int(math.ceil(out_px + LIMB_MAX_SHIFT_SHARE * np.max(width, initial=4.0) + 4))
        steps = np.arange(reach + 1)
        cols = np.rint(x_h)[:, None] + sgn * steps[None, :]
        inb = (cols >= 0) & (cols <= Wn - 1)
        vals = np.where(inb, np.abs(n[row[:, None], np.clip(cols, 0, Wn - 1).astype(np.int64)]),
                        0.0)
        lim = np.full(K, np.inf) if gap is None else np.asarray(gap, float)
        above = (vals > LIMB_BACKGROUND_LEVEL) & (steps[None, :] <= np.minimum(lim, reach)[:, None])
        # the scan stops at the first run of background pixels long enough that the
        # profile is not merely passing through the background level (a rim darker
        # than the background crosses it on the way down)
        below = (~above).astype(np.int32)
        m = int(math.ceil(LIMB_SETTLE_SIGMAS * wsig)) + 2
        csum = np.concatenate([np.zeros((K, 1), np.int32), np.cumsum(below, axis=1)], axis=1)
        stop = (csum[:, m:] - csum[:, :-m]) == m
        first_stop = np.where(stop.any(axis=1), np.argmax(stop, axis=1), reach)
        q_out = first_stop.astype(float) + 1.0         # outward coordinate from rint(x_h)
        q0 = sgn * (x_h - np.rint(x_h))                 # the crossing, same coordinate
        q_in = np.maximum(LIMB_INSIDE_SHARE * width, 4.0)
        q_far = np.minimum(q_out + out_px, np.where(np.isfinite(lim), lim, np.inf))
        q_far = np.maximum(q_far, q0 + 1.0)
        # samples: outward coordinates from q0 - q_in (a bright filament's: from a
        # window's depth inside the innermost limb searched, the crossing) to q_far
        q_first = q0 - q_in if cast_shadows else q0 - np.maximum(q_in,
                                                                  LIMB_FIT_INSIDE_SHARE * d_exp)
        P = int(math.ceil(np.max(q_far - q_first))) + 2
        lo = np.floor(q_first)
        q = lo[:, None] + np.arange(P)[None, :]
        c = np.rint(x_h)[:, None] + sgn * q
        # in the frame and in the window's outer bound; the inner bound is the
        # crossing's while the limb is searched (a bright filament's is moved later)
        inb = (q <= q_far[:, None]) & (c >= 0) & (c <= Wn - 1)
        valid = inb & (q >= q0[:, None] - q_in[:, None])
        raw = n[row[:, None], np.clip(c, 0, Wn - 1).astype(np.int64)].astype(np.float64)
        prof = np.where(valid, raw, 0.0)
        # coarse search between the crossing and just past the last object pixel
        q_hi = np.maximum(np.minimum(np.minimum(q_out + 1.0, q_far - 1.0),
                                     q0 + LIMB_MAX_SHIFT_SHARE * width + 2 * wsig), q0 + 0.5)
        q_lo = q0
        if cast_shadows:
            # A dark filament's limb is its steepest fall (its lit side stays
            # darker than the backdrop), within a sigma of it (a blurred step at
            # the step, the sqrt(u) rise of a limb at the background's level
            # 0.77 sigma inside it), and the half-level crossing may lie on
            # either side: outside where the filament is darker near its limb
            # than in the middle that normalises it (its shaded side), or against
            # a shadow whose level is a fair share of the filament's. So the limb
            # is searched within LIMB_STEEP_RANGE_SIGMAS of the steepest fall.
            # Beyond it a cast shadow's penumbra, far softer than the optics, or
            # a vignetted or textured backdrop, is a level and a slope over the
            # blurred limb's few pixels, not a constant: the model gains the
            # slope, and the window ends where the limb has settled (the
            # penumbra farther out is no line).
            fall = np.where(valid[:, :-1] & valid[:, 1:], prof[:, :-1] - prof[:, 1:], -np.inf)
            qm = 0.5 * (q[:, :-1] + q[:, 1:])
            fall = np.where((qm >= q0[:, None] - 2 * sigma) & (qm <= q_hi[:, None]), fall,
                            -np.inf)
            q_steep = qm[np.arange(K), np.argmax(fall, axis=1)]
            reach_in = LIMB_STEEP_RANGE_SIGMAS * sigma
            q_lo = np.minimum(q0, q_steep - reach_in)
            q_hi = np.maximum(np.minimum(q_hi, q_steep + reach_in), q_lo + 1.0)
            valid &= q <= (q_steep + out_px)[:, None]
        # Rows go in order of their search range, each block with as many
        # candidates as its widest row needs: a few rows with a long range
        # (a shaded side reaching far out) do not widen every row's search.
        # (_limb_sse bounds the memory of each block itself)
        span = np.ceil((q_hi - q_lo) / LIMB_COARSE_STEP_PX).astype(np.int64) + 1
        order = np.argsort(span, kind="stable")
        best = np.empty(K)
        for a in range(0, K, LIMB_SPAN_BLOCK_ROWS):
            blk = order[a:a + LIMB_SPAN_BLOCK_ROWS]
            qe = q_lo[blk, None] + LIMB_COARSE_STEP_PX * np.arange(span[blk[-1]])[None, :]
            sse = _limb_sse(prof[blk], valid[blk], q[blk], qe, sigma, rho, cast_shadows)
            sse[qe > q_hi[blk, None] + 1e-9] = np.inf
            best[blk] = qe[np.arange(blk.size), np.argmin(sse, axis=1)]
        if not cast_shadows:
            valid = inb & (q >= (best - LIMB_FIT_INSIDE_SHARE * d_exp)[:, None])
            prof = np.where(valid, raw, 0.0)
        # fine search around the best coarse position, then a parabola
        F = int(math.ceil(0.5 * LIMB_COARSE_STEP_PX / LIMB_FINE_STEP_PX)) + 1
        qf = best[:, None] + LIMB_FINE_STEP_PX * np.arange(-F, F + 1)[None, :]
        # (the residual at the limb, per sample, is for the blur estimate)
        j, off, sse_b = _parabola_min(_limb_sse(prof, valid, q, qf, sigma, rho, cast_shadows))
        qb = qf[np.arange(K), j] + LIMB_FINE_STEP_PX * off
        if group is not None:
            for g in np.unique(group):
                m = np.flatnonzero(group == g)
                if m.size >= LIMB_SHARED_MIN_ROWS:
                    fit = _shared_limbs(prof[m], valid[m], q[m], qb[m], sigma, rho,
                                        cast_shadows)
                    if fit is not None:
                        qb[m], sse_b[m] = fit
        res.append((np.rint(x_h) + sgn * qb, sse_b / np.maximum(valid.sum(axis=1), 1)))
    if return_residual:
        return res[0][0], res[1][0], res[0][1], res[1][1]
    return res[0][0], res[1][0]


def limb_blur(n, row, left, right, *, sigmas=None, diameter_px=None, cast_shadows=True):
    """The blur sigma (px) of the limbs in ``n``: the maximum-likelihood sigma of
    the limb fits on the edges given (a sample of a first frame's runs), each
    edge with its own residual variance.

    The limb model's term towards the camera (a sqrt(u) rise at the limb) can
    mimic part of a blurred step, so a wrong sigma moves the fitted limb (by about
    a pixel for a sigma 40 % off): the blur is estimated once per sequence,
    jointly with the limbs, rather than assumed.

    Parameters
    ----------
    n, row, left, right, diameter_px, cast_shadows
        The image and the runs whose limbs are fitted, and the limb model, as
        for :func:`limb_edges`.
    sigmas : (G,) array_like of float, px, optional
        The grid of sigmas searched (default 19 from 0.5 to 4 px, evenly in log).

    Returns
    -------
    sigma_px : float

    Notes
    -----
    The likelihood is searched downhill on the grid from its middle, and at the
    grid's two largest sigmas, each sigma's fits made once (a fit costs as much
    as a whole frame's limbs): the minimum of the whole grid wherever the
    likelihood has at most one minimum besides one at the grid's end, which
    holds on the first frames of the shaded fixtures and of the random
    appearances of the sweep, in about 6 fits instead of 19.
    """
    grid = np.geomspace(0.5, 4.0, 19) if sigmas is None else np.asarray(sigmas, float)
    res = {}

    def fit(j):
        if j not in res:
            _, _, rl, rr = limb_edges(n, row, left, right, sigma_px=float(grid[j]),
                                      return_residual=True,
                                      window_sigma_px=BLUR_WINDOW_SIGMA_PX,
                                      diameter_px=diameter_px, cast_shadows=cast_shadows)
            res[j] = np.concatenate([rl, rr])

    side = np.arange(2 * np.size(row)) < np.size(row)

    def totals(mask):
        # The likelihood of one sigma with each edge's own residual variance (the
        # misfit of a highlight or a texture speck is that edge's, not the
        # image's): -sum_e log(res_e), the windows being of one size. A plain sum
        # of the residuals lets the worst-fitting edges choose, and a highlight in
        # a few windows then drives sigma to the end of the grid. Unfitted sigmas
        # count as +inf.
        done = sorted(res)
        r = np.array([res[j] for j in done])
        good = np.all(np.isfinite(r) & (r > 0), axis=0) & mask
        tot = np.full(grid.size, np.inf)
        tot[done] = np.sum(np.log(r[:, good]), axis=1)
        return tot, bool(good.any())

    def descend(mask, j):
        while True:
            for i in (j - 1, j, j + 1):
                if 0 <= i < grid.size:
                    fit(i)
            tot, any_good = totals(mask)
            k = int(np.argmin(tot))
            if k == j:
                return tot, any_good
            j = k

    def minimum(mask):
        # downhill from the middle, then the grid's end too: the one other
        # minimum a likelihood shows is there (a side that no limb explains,
        # below), and it must be seen to be told
        descend(mask, grid.size // 2)
        fit(grid.size - 2)
        fit(grid.size - 1)
        return descend(mask, int(np.argmin(totals(mask)[0])))

    tot, any_good = minimum(np.ones(side.size, bool))
    if not any_good:
        raise MeasureError("no limb could be fitted to estimate the blur")
    # The optics blur both sides alike, but a cast shadow joined to one side is
    # fitted there as a limb of ever wider blur: that side's own estimate runs to
    # the grid's end (no limb explains it), its tail then outweighs the other
    # side, and the other side alone is kept.
    sides = {k: minimum(m) for k, m in (("left", side), ("right", ~side))}
    sides = {k: t for k, (t, g) in sides.items() if g}
    at_end = {k: int(np.argmin(t)) == grid.size - 1 for k, t in sides.items()}
    if len(sides) == 2 and at_end["left"] != at_end["right"]:
        return _ml_sigma(grid, sides["right" if at_end["left"] else "left"])
    return _ml_sigma(grid, minimum(np.ones(side.size, bool))[0])


def _ml_sigma(grid, tot):
    """The sigma of the grid minimising ``tot``, refined by a parabola in log sigma."""
    j = int(np.argmin(tot))
    if 0 < j < grid.size - 1:
        x = np.log(grid[j - 1: j + 2])
        c = np.polyfit(x, tot[j - 1: j + 2], 2)
        if c[0] > 0:
            return float(np.exp(np.clip(-c[1] / (2 * c[0]), x[0], x[2])))
    return float(grid[j])

