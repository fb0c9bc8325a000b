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
           "normalise", "otsu_level", "flatten", "RowRuns", "row_runs", "local_level_edges",
           "interior_flatness"]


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


def flatten(gray, *, feature_px, polarity=None, levels=None, smooth_px=1.0):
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
    n, levels = normalise(gray, bg, polarity, levels=levels)
    if smooth_px > 0:
        # a kernel truncated at 2.5 sigma: still symmetric, so still unbiased, and faster
        k = 2 * int(math.ceil(2.5 * smooth_px)) + 1
        n = cv2.GaussianBlur(n, (k, k), sigmaX=smooth_px, sigmaY=smooth_px)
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


def row_runs(n, *, level=0.5, min_width_px=2.0, min_gap_px=0.0, subpixel=True,
             drop_border=False, local_inset_px=0.0):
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
        same = row[1:] == row[:-1]
        merge = same & (left[1:] - right[:-1] < min_gap_px)
        start = np.concatenate([[True], ~merge])
        idx = np.flatnonzero(start)
        row = row[idx]
        left = left[idx]
        right = np.maximum.reduceat(right, idx)
    keep = (right - left) >= min_width_px
    if drop_border:
        keep &= (left > -0.5) & (right < W - 0.5)
    row, left, right = row[keep], left[keep], right[keep]
    if local_inset_px > 0 and subpixel and row.size:
        left, right = local_level_edges(n, row, left, right, inset_px=local_inset_px)
    count = np.bincount(row, minlength=H)
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    return RowRuns(row=row, left=left, right=right, count=count, first=first)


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


def interior_flatness(n, runs, *, inset_frac=0.2):
    """How much a filament's grey level varies across it (0 for a flat silhouette).

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image.
    runs : RowRuns

    Returns
    -------
    variation : float
        Median over runs of max - min of the normalised level at the run's middle
        and at ``inset_frac`` of its width from each edge.
    """
    if runs.row.size == 0:
        return 0.0
    W = n.shape[1]
    pts = [runs.left + f * runs.width for f in (inset_frac, 0.5, 1 - inset_frac)]
    v = np.stack([n[runs.row, np.clip(np.rint(p), 0, W - 1).astype(np.int64)] for p in pts])
    return float(np.median(v.max(axis=0) - v.min(axis=0)))
