"""One frame: contact, L_B, R and the helix pitch, with uncertainties, to sub-pixel accuracy.

Geometry (mm, from the fixed clamp; see :mod:`geomtrack.synth` and the paper's
Fig. 1(c)): after contact the top straight segment of filament 1 runs from
(W/2, polar angle 0, z = 0) to the helix at radius R, polar angle theta_c/2,
z = z_top; the bottom one from (R, theta - theta_c/2, z_bottom) to
(W/2, theta, L); the helix in between has radius R and its polar angle is linear
in z. Filament 2 is filament 1 turned by pi. Seen from the side (along y), a
straight segment is a band whose centre is linear in z, and the half separation
``s(z)`` of the two bands (half the distance between their centres) is the
projected x of filament 1:

* top: ``s(z_top) = R cos(theta_c / 2) = 2 R^2 / W`` (eq. (thetac)), whatever theta;
* bottom: ``s(z_bottom) = R cos(theta - theta_c / 2)``, ``s(L) = (W/2) cos theta``.

The straight segments join the helix tangentially, so nothing marks the
junction in the image (no kink, and the binary gap between the bands closes
well before it, at a place that depends on the helix phase). The junction is
found geometrically instead: fit ``s(z)`` by a straight line on the rows where
the two bands are separate, and solve ``s(z) = 2 R^2 / W`` (top) and
``s(z) = R cos(theta - theta_c/2)`` (bottom). Before contact the top line
reaches ``2 R^2 / W`` only below mid-height (``W cos^2(theta/2) / 2 > 2R^2/W``
iff theta < theta_c), so ``L - 2 z_top`` changes sign at theta_c: it is the
contact test, and its smooth crossing is what :mod:`geomtrack.sequence` fits.

The bottom junction is ill-conditioned when the bottom band is nearly vertical
in projection (``(W/2) cos theta ~ R cos(theta - theta_c/2)``); the two ends are
therefore combined through the model's symmetry z_top + z_bottom = L (the
helix is centred; ``MeasureOptions(symmetric=False)`` drops this assumption),
each weighted by its inverse variance.

R comes from the helix envelope: the silhouette of the bundle spans
``2 R (1 + |cos phi(z)|)``, 4R where the filaments lie side by side (phi = 0 mod
pi); at those maxima the outline is exactly 2R from the axis on each side
(the projected tube is the set of points within R of the projected centre
line), so a quadratic fit around each maximum gives 4R to sub-pixel, and the
spacing of the maxima gives half the pitch. R is checked against the straight
bands' width (2R across the band, ``R_band_mm``).

Shaded (front-lit) filaments: edges are fitted limbs of a round filament's
shaded profile (:func:`geomtrack.segment.limb_edges`) -- one shift per band
edge and block for the straight bands, every row near the envelope maxima for
R -- and the limb model's systematic error (:data:`LIMB_SYSTEMATIC_PX`) enters
the junctions' variances.

A view without the clamps (a close-up): z is first placed by the view (the
frame centred on L/2); the fixed clamp is then located on the frame from the
top bands (half separation W/2), and where that is precise the symmetry holds
again. A frame whose helix end is outside the image gets the status
:data:`OUT_OF_VIEW` with L_B NaN, the visible end's z and R kept.

A pair in contact from the start (W ~ D0, see :class:`geomtrack.view.View`)
has straight parts that touch: there L_B is fitted to the whole silhouette
envelope (:func:`envelope_half_width`), whose phase runs from theta_c/2 to
theta - theta_c/2 over the helix.

Accuracy on the synthetic fixtures (``scripts/accuracy_measure.py``,
``docs/accuracy.md``): median |L_B error| below 0.03 mm and median |R error|
below 0.35 % on every fixture but the W ~ D0 one (0.12 mm, 0.13 %); the
renderer's 1/3-pixel anti-aliasing accounts for most of what remains there.
Per frame the cost is dominated by a handful of OpenCV passes over the
region around the axis (resample, background, normalisation, smoothing) and
one vectorised pass for the row transitions; about 10 rows per mm are
analysed (:attr:`MeasureOptions.row_step`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

import geomtrack.model as model

from .errors import check_real, wrong_type
from .segment import (LIMB_OUTSIDE_SIGMAS, MeasureError, RowRuns, faint_runs, flatten,
                      keep_runs, limb_edges, row_runs, run_gaps)
from .scene import Scene
from .view import (MIN_GAP_PX, SHADED_MIN_WIDTH_SHARE, View, ViewOptions,
                   band_limb_offsets, camera_move, correlation_time, deskew,
                   deskew_resamples, limb_sigma_in, narrow_flat_levels, robust_line,
                   stretched_radius_mm)

__all__ = ["MeasureError", "MeasureOptions", "measure_frame", "envelope_half_width", "STAGES",
           "RESULT_KEYS"]

#: Every stage :func:`measure_frame` may run, in order.
STAGES = ("flatten", "straight_fit", "bottom_fit", "helix_search")
#: Rows per mm analysed by default (``MeasureOptions.row_step``): plenty for the
#: line fits and for the helix maxima, whose period is about 10 mm or more.
ROWS_PER_MM = 10.0
#: Largest ``downsample`` and ``row_step``: at 16, a 2.4 mm filament filmed at
#: 20 px/mm is 3 px wide; coarser leaves too few pixels across it to fit an edge.
MAX_SUBSAMPLE = 16
#: Fewest pixels across a shaded (front-lit) filament after ``downsample``
#: (:func:`downsample_used`): the limb model fits the shading across it, and
#: with too few pixels the shading, the blur and the limb trade for one
#: another. Bright and dark pairs 11.2 px across met the targets (R 0.71 and
#: 0.25 %, docs/edge_model.md); a bright pair 19 px across downsampled by 2 (the
#: "fast" preset at 8 px/mm, 9.5 px) read R 3.9 % wide, every frame 'ok' at
#: 4 sigmas.
SHADED_MIN_DIAMETER_PX = 11.0


def downsample_used(view, downsample):
    """The ``downsample`` a frame of ``view`` is analysed at: the one asked for,
    but for shaded filaments at most what leaves them
    :data:`SHADED_MIN_DIAMETER_PX` across (a silhouette's half-level edge needs
    no more than a blurred step's few pixels)."""
    if not view.shaded:
        return downsample
    return max(1, min(downsample, int(view.diameter_px // SHADED_MIN_DIAMETER_PX)))
#: Chi-square (one degree of freedom) of the two helix-end estimates above which
#: they are not blended: 9 is three standard deviations.
BLEND_MAX_CHI2 = 9.0
#: Least clamp margin (px): rows this close to a clamp face hold the face's
#: blur and the filament's flare where it leaves the clamp.
CLAMP_MARGIN_PX = 12.0
#: Fewest pixel rows between the two clamp margins for a frame to be measured.
MIN_ROWS_PX = 10
#: Scale of the background estimate of a frame (``flatten``'s feature size), in
#: stretched diameters: wider than two filaments side by side (the bundle), so
#: that the bundle is kept as foreground. In contact from the start the pair's
#: outer width W + D plus this share of a diameter.
BUNDLE_FEATURE_DIAMETERS = 2.2
BUNDLE_FEATURE_EXTRA_DIAMETERS = 1.2
#: The inner edges of two bands closer than a few blur widths pull on each
#: other: rows whose gap is below max(px, sigmas x edge blur) are left out.
BAND_MIN_GAP_PX, BAND_MIN_GAP_SIGMAS = 6.0, 3.5
#: A row's band width, in stretched diameters, outside which it is not one
#: straight filament's (a speck, or two bands merged): the horizontal cut of a
#: segment inclined by up to 67 degrees is 2.6 diameters.
BAND_WIDTH_RANGE = (0.6, 2.6)
#: Most a row's one band may be wider than the other (the segments are mirror
#: images about the axis, so their cuts are equally wide): a band merged with a
#: clamp's cast shadow next to the clamp, 2.5 times its width, is not a band.
BAND_PAIR_WIDTH_RATIO = 1.5
#: Fewest rows of straight bands a line is fitted to (the top segment's, the
#: bottom segment's).
MIN_BAND_ROWS = 10
#: A full view's top straight bands start in this share of the clamp distance
#: below the fixed clamp; bands that start lower are not the top segment's.
TOP_BANDS_MAX_SHARE = 0.25
#: The outer-edge fit of the top segment stops at least this many analysed rows
#: (or a radius) short of the junction, where the helix begins to bend it.
JUNCTION_CLEAR_ROWS = 3
#: Rows of two bands below the helix count as the bottom segment's from this
#: many diameters above the top end's mirror image L - z_top.
BOTTOM_SLACK_DIAMETERS = 2.0
#: Fewest rows of one silhouette for the envelope fit of a pair in contact from
#: the start, and for the straight bands or the silhouette of a first frame.
MIN_SILHOUETTE_ROWS = 20
#: Bottom bands: blocks of fewer rows are dropped, and at most this many blocks
#: get a sign each (2^4 sign patterns are tried).
BOTTOM_MIN_BLOCK_ROWS, BOTTOM_MAX_BLOCKS = 5, 4
#: The bottom junction's root must lie between the clamps, or this far (mm)
#: beyond the turned clamp (a line fitted close to it).
BOTTOM_END_SLACK_MM = 5.0
#: Helix rows whose silhouette width (in R) is outside this range are neither
#: the envelope (2R at a crossing, 4R side by side) nor close to it.
HELIX_WIDTH_RANGE = (1.2, 5.0)
#: An envelope maximum must curve down at least this share of the envelope's
#: own curvature R k^2 (flat stretches of straight parts are no maxima).
HELIX_MIN_CURVATURE_SHARE = 0.3
#: Widths at the envelope's maxima (in R) accepted as 4R (side by side, within
#: 15 %), and at its minima as a crossing (2R / cos alpha for a tube inclined by
#: alpha: 0.8 to 1.7 times 2R, the blur's rounding of the cusp included).
HELIX_MAX_WIDTH_RANGE = (3.4, 4.6)
HELIX_MIN_WIDTH_RANGE = (1.6, 3.4)
#: Status of a frame whose helix has an end outside the image (L_B NaN).
OUT_OF_VIEW = "helix end out of view"
#: A cropped view's first block of two bands is the top straight segment only
#: when it starts this close to the top of the view (mm); otherwise the view
#: starts inside the helix.
TOP_BLOCK_SLACK_MM = 2.0
#: A cropped view's fixed clamp plane located from the top bands (where their
#: half separation reaches W/2) places the ends, and mirrors an unfitted bottom
#: end about L/2, when its variance is below this (mm^2).
CROP_ORIGIN_VAR_MM2 = 0.01
#: The start of the status of a frame whose two helix ends put the helix off the
#: middle of the clamps (the model's helix is centred between them).
ENDS_DISAGREE = "suspect: the helix ends disagree by"
#: ... and what of it follows another doubt's ("suspect: <doubt>; the helix ends ...").
ENDS_DISAGREE_MARK = ENDS_DISAGREE[len("suspect: "):]
#: Status of a cropped view's frame whose top end is seen and whose bottom end
#: lies inside the frame by the top bands' (imprecise) extrapolation, but is not
#: measured: the bottom straight bands overlap in projection or are too short.
BOTTOM_NOT_MEASURED = ("bottom helix end not measured: too few separate straight bands "
                       "below the helix in view")
#: Standard deviations by which that extrapolated bottom end must lie inside the
#: frame for the frame not to be called out of view.
BOTTOM_INSIDE_SIGMAS = 3.0
#: Keys of the :func:`measure_frame` result.
RESULT_KEYS = ("contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
               "z_top_mm", "z_bottom_mm", "status", "stages", "R_band_mm", "partial",
               "camera_shift_px", "bottom_mirrored", "ends")


@dataclass(frozen=True)
class MeasureOptions:
    """Accuracy and speed knobs of :func:`measure_frame`.

    Attributes
    ----------
    downsample : int
        Average ``downsample`` x ``downsample`` pixels (INTER_AREA) before the
        analysis; 1 (default) keeps the full resolution. Speed grows about as its
        square; edge precision degrades roughly in proportion. Shaded (front-lit)
        filaments are downsampled at most to :data:`SHADED_MIN_DIAMETER_PX`
        across (:func:`downsample_used`).
    subpixel : bool
        True (default): edges from the interpolated half-level crossing of the
        grey levels. False: edges on the mask's pixel boundaries (for comparison).
    roi : float or None
        Half-width (mm) of the band around the axis that is analysed; default
        W/2 plus three filament diameters.
    smooth_px : float
        Gaussian smoothing (px, after downsampling) of the normalised image; a
        symmetric blur does not move straight edges and keeps noise from
        splitting them.
    clamp_margin_mm : float or None
        Rows this close to a clamp plane are never measured; default one
        filament diameter (where the filaments leave the clamp blocks and may
        bend), at least 12 px.
    levels : {"frame", "view"}
        Re-estimate the grey levels on every frame (default, robust to lighting
        drift) or reuse those of the first frame (faster).
    symmetric : bool
        Combine the two helix ends through z_top + z_bottom = L (default True;
        see the module notes).
    row_step : int or None
        Analyse every ``row_step``-th row; default about :data:`ROWS_PER_MM`
        rows per mm (every second row at 20 px/mm). Rows are independent cuts
        across the axis: skipping some only reduces the averaging in the fits.
    view : ViewOptions
        Options of :func:`geomtrack.view.find_view` for the run's first frame.
    """
    downsample: int = 1
    subpixel: bool = True
    roi: float | None = None
    smooth_px: float = 1.0
    clamp_margin_mm: float | None = None
    levels: str = "frame"
    symmetric: bool = True
    row_step: int | None = None
    view: ViewOptions = ViewOptions()

    def __post_init__(self):
        if isinstance(self.downsample, bool) or not isinstance(self.downsample, int) \
                or not 1 <= self.downsample <= MAX_SUBSAMPLE:
            raise MeasureError(f"downsample = {self.downsample!r}: expected a whole number "
                               f"from 1 to {MAX_SUBSAMPLE}")
        if self.roi is not None and not (self.roi > 0 and math.isfinite(self.roi)):
            raise MeasureError(f"roi = {self.roi!r}: expected a positive half-width in mm")
        if not (self.smooth_px >= 0 and math.isfinite(self.smooth_px)):
            raise MeasureError(f"smooth_px = {self.smooth_px!r}: expected >= 0 px")
        if self.clamp_margin_mm is not None and not self.clamp_margin_mm >= 0:
            raise MeasureError(f"clamp_margin_mm = {self.clamp_margin_mm!r}: expected >= 0 mm")
        if self.levels not in ("frame", "view"):
            raise MeasureError(f"levels = {self.levels!r}: expected 'frame' or 'view'")
        if self.row_step is not None and (isinstance(self.row_step, bool)
                                          or not isinstance(self.row_step, int)
                                          or not 1 <= self.row_step <= MAX_SUBSAMPLE):
            raise MeasureError(f"row_step = {self.row_step!r}: expected None or a whole "
                               f"number from 1 to {MAX_SUBSAMPLE}")
        if not isinstance(self.view, ViewOptions):
            raise TypeError(f"view = {self.view!r}: expected a ViewOptions")

    def to_dict(self):
        """The options as a plain dict (for provenance)."""
        return asdict(self)


def _nan_result(status, stages, contact=False):
    """A frame's result dict with nothing measured: every value NaN, the given
    status, the stages run and whether the frame is in contact."""
    return {"contact": bool(contact), "L_B_mm": math.nan, "L_B_err_mm": math.nan,
            "R_mm": math.nan, "R_err_mm": math.nan, "pitch_mm": math.nan,
            "z_top_mm": math.nan, "z_bottom_mm": math.nan, "status": status,
            "stages": tuple(stages)}


def _no_contact(stages, L_B_err_mm=0.0):
    """The result of a frame before contact (written once: every path uses it)."""
    return {"contact": False, "L_B_mm": 0.0, "L_B_err_mm": float(L_B_err_mm),
            "R_mm": math.nan, "R_err_mm": math.nan, "pitch_mm": math.nan,
            "z_top_mm": math.nan, "z_bottom_mm": math.nan, "status": "ok",
            "stages": tuple(stages)}


def _out_of_view(stages, *, z_top=math.nan, z_bottom=math.nan):
    """A frame in contact whose helix has an end outside the image (a cropped view):
    status :data:`OUT_OF_VIEW`, L_B NaN, the visible end's z kept."""
    r = _nan_result(OUT_OF_VIEW, stages, contact=True)
    r.update(z_top_mm=float(z_top), z_bottom_mm=float(z_bottom), partial=True)
    return r


#: Reach of an edge's blur, in edge blur sigmas plus ``BORDER_EXTRA_PX``: rows
#: are kept this far off an image border that cuts the pair (a close-up), since
#: the rows nearer the border mix in what lies beyond it; and a run's outer edge
#: may lie this far beyond the pair's reach (:func:`_within_reach`).
BORDER_BLUR_SIGMAS = 3.0
BORDER_EXTRA_PX = 2.0


#: Magnification allowance of the pair's reach from the axis: the near
#: filament of a pair seen through a lens at d/W >= 20 is magnified by < 3 %.
REACH_LENS_SHARE = 0.03


def _within_reach(runs, u0, ds, view, W, R):
    """The runs that can be the pair's: neither their centre further from the axis
    than W/2 (W/2 + (1 - SHADED_MIN_WIDTH_SHARE) R in a bright shaded view, whose
    run may be its lit part alone, at one limb) nor their outer edge further than
    W/2 + R (and the blur), in any frame, at any twist. A ruler, a cable or a
    label in the margins is dropped, as are runs that merge the pair with one (a
    wrong band is worse than none).

    ``u0`` and ``ds`` place the ROI's columns (px, downsampled by ``ds``);
    ``W``, ``R`` in mm.
    """
    ppm = view.px_per_mm
    reach_c = (0.5 * W * (1 + REACH_LENS_SHARE)) * ppm
    reach_e = (reach_c + R * ppm * (1 + REACH_LENS_SHARE)
               + BORDER_BLUR_SIGMAS * view.edge_sigma_px + BORDER_EXTRA_PX)
    if view.shaded and view.polarity == "bright":
        # a bright filament's run may be its lit part alone, as narrow as
        # SHADED_MIN_WIDTH_SHARE of it and at either limb: its centre then lies
        # up to the rest of the radius from the filament's. (A dark filament's
        # cast shadow is a run of its own beside it, which this would let in; a
        # bright one's is darker than the backdrop, never a run.)
        reach_c += (1 - SHADED_MIN_WIDTH_SHARE) * R * ppm * (1 + REACH_LENS_SHARE)
    ul, ur = u0 + ds * runs.left, u0 + ds * runs.right
    keep = (np.abs(0.5 * (ul + ur)) <= reach_c) & (np.maximum(np.abs(ul), np.abs(ur)) <= reach_e)
    return runs if keep.all() else keep_runs(runs, keep)


def _filament_above(runs, to_z, z_lo, z_first):
    """Whether most analysed rows between ``z_lo`` and ``z_first`` (mm) hold filament:
    a helix (the view starts inside it), not a backdrop (the bands start at a
    clamp that is not in the picture as a block: a clamp of the backdrop's colour)."""
    z = to_z(np.arange(runs.count.size))
    sel = (z >= z_lo) & (z < z_first - 1.0)
    return bool(sel.any() and np.mean(runs.count[sel] > 0) > 0.5)


def _visible_z(view, L, margin):
    """Axial range (mm from the fixed clamp) that the image shows on the axis, less
    ``margin`` at a border of the image (the clamp planes bound it when visible)."""
    if view.clamps_visible:
        return 0.0, L
    H = view.image_shape[0]
    ct = math.cos(math.radians(view.axis_tilt_deg))
    z_at = lambda row: (row - view.z0_row_px) / ct / view.px_per_mm  # noqa: E731
    return max(0.0, z_at(-0.5) + margin), min(L, z_at(H - 0.5) - margin)


def _blocks(z, gap):
    """Split sorted positions into contiguous blocks: list of index arrays."""
    if z.size == 0:
        return []
    cut = np.flatnonzero(np.diff(z) > gap) + 1
    return np.split(np.arange(z.size), cut)


def _line_root(fit, target, target_var):
    """z where a + b z = target, and its variance (delta method)."""
    a, b, cov, _ = fit
    if b == 0:
        return math.inf, math.inf
    z = (target - a) / b
    var = (cov[0, 0] + z * z * cov[1, 1] + 2 * z * cov[0, 1] + target_var) / (b * b)
    return z, var


def _helix_peaks(z, w, *, z_lo, z_hi, period, dz, min_curv=0.0):
    """Maxima of the bundle width w(z) with sub-row refinement.

    Parameters
    ----------
    z, w : (N,) ndarray of float, mm
        Rows (sorted, spacing ``dz``) inside the helix and the silhouette width.
    period : float, mm
        Expected envelope period pi L_B / (theta - theta_c).
    min_curv : float, 1/mm
        A maximum must curve down at least this much (the envelope
        2R(1 + cos phi) curves by R k^2, k = pi/period): flat stretches (straight
        parts side by side) are not maxima.

    Returns
    -------
    zp, wp, wp_var : (K,) ndarrays
        Peak positions, peak widths (4R each) and their variances.
    """
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    if (z.size < HELIX_PEAK_MIN_ROWS or not np.isfinite(period)
            or period <= HELIX_PEAK_MIN_PERIOD_ROWS * dz):
        return np.empty(0), np.empty(0), np.empty(0)
    # A regular grid over the helix rows (missing rows are gaps, not zeros).
    idx = np.rint((z - z[0]) / dz).astype(int)
    grid = np.full(idx[-1] + 1, -np.inf)
    grid[idx] = w
    zg = z[0] + dz * np.arange(grid.size)
    good = np.isfinite(grid)
    k = HELIX_PEAK_SMOOTH_ROWS
    sm = np.where(good, uniform_filter1d(np.where(good, grid, 0.0), k, mode="nearest")
                  / np.maximum(uniform_filter1d(good.astype(float), k, mode="nearest"), 1e-9),
                  -np.inf)
    half = max(2, int(HELIX_PEAK_SEPARATION_PERIODS * period / dz))
    mx = maximum_filter1d(sm, 2 * half + 1, mode="constant", cval=-np.inf)
    cand = np.flatnonzero((sm == mx) & good)
    hw = max(HELIX_PEAK_FIT_MIN_HALF_ROWS, int(period / HELIX_PEAK_FIT_DIVISOR / dz))
    zp, wp, wv = [], [], []
    for k in cand:
        lo, hi = k - hw, k + hw + 1
        if lo < 0 or hi > grid.size or zg[lo] < z_lo or zg[hi - 1] > z_hi:
            continue
        sel = good[lo:hi]
        if sel.sum() < PEAK_FIT_MIN_ROWS:
            continue
        x = zg[lo:hi][sel] - zg[k]
        y = grid[lo:hi][sel]
        A = np.column_stack([np.ones_like(x), x, x * x])
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        c0, c1, c2 = coef
        if not c2 < -min_curv / 2:
            continue
        xv = -c1 / (2 * c2)
        if abs(xv) > hw * dz:
            continue
        res = y - A @ coef
        s2 = float(res @ res) / max(len(y) - 3, 1) * correlation_time(res)
        cov = np.linalg.inv(A.T @ A) * s2
        g = np.array([1.0, xv, xv * xv])
        zp.append(zg[k] + xv)
        wp.append(c0 + c1 * xv + c2 * xv * xv)
        wv.append(float(g @ cov @ g))
    return np.array(zp), np.array(wp), np.array(wv)


def measure_frame(image, view, scene, theta_deg, *, options=MeasureOptions()):
    """Measure one frame: contact, L_B, R, pitch and the helix ends, with errors.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray
        uint8, uint16 or float; the size of the sequence's first frame.
    view : View
        From :func:`geomtrack.view.find_view` on the first frame.
    scene : geomtrack.scene.Scene
    theta_deg : float, degrees
        Twist angle of this frame.
    options : MeasureOptions

    Returns
    -------
    result : dict
        ``contact`` (bool); ``L_B_mm``, ``L_B_err_mm`` (0 before contact);
        ``R_mm``, ``R_err_mm`` (NaN before contact); ``pitch_mm`` (axial length
        of one helix turn, NaN where fewer than two envelope maxima are seen);
        ``z_top_mm``, ``z_bottom_mm`` (helix ends from the fixed clamp, NaN
        before contact); ``status`` ("ok" or why the frame could not be
        measured, with NaNs); ``stages`` (names of the stages that ran, from
        :data:`STAGES`); ``R_band_mm`` (the radius from the top straight bands'
        width, 2R across a band: the check on R, NaN where no band was fitted);
        ``partial`` (True where the frame is not measured as a whole but what
        it shows is: a close-up's :data:`OUT_OF_VIEW` or
        :data:`BOTTOM_NOT_MEASURED`, with L_B NaN and the visible end's z and R
        kept); ``camera_shift_px`` (how far the camera has moved along the
        rows since the first frame, from the fixed clamp's face found in this
        frame: the clamp rows the frame was measured at are the view's plus
        this; NaN where the view does not follow the face or it was not found);
        ``bottom_mirrored`` (True in contact where the bottom end was not
        measured but is the top end's mirror image about L/2); ``ends`` (where
        the helix ends were fitted with the clamps in view and the helix taken
        as centred, ``MeasureOptions.symmetric``: the two end fits
        before they are combined, (z_top, its error, z_bottom, its error) in mm
        from the fixed clamp, the bottom NaN where it was not fitted, all NaN
        otherwise; the sequence combines them again about the helix's own
        middle, :func:`ends_about`).
        Errors are one standard deviation from the fits: residual variances
        scaled by the residuals' correlation time along the axis
        (:func:`geomtrack.view.correlation_time`), plus the edge model's
        systematic term for shaded filaments (:data:`LIMB_SYSTEMATIC_PX`) and,
        on L_B, that of a scale taken from a filament's width
        (:func:`scale_systematic`).

    Notes
    -----
    Pure function of its arguments; a frame that cannot be measured returns a
    reason in ``status`` instead of raising (bad arguments still raise:
    :class:`MeasureError` for a bad value, TypeError for a wrong type).
    """
    if not isinstance(view, View):
        raise wrong_type("view", view, "a geomtrack.view.View (from find_view)")
    if not isinstance(scene, Scene):
        raise wrong_type("scene", scene, "a geomtrack.Scene (from geomtrack.load_scene)")
    if not isinstance(options, MeasureOptions):
        raise wrong_type("options", options, "a MeasureOptions")
    theta_deg = float(check_real("theta_deg", theta_deg, "a twist angle in degrees"))
    if not math.isfinite(theta_deg):
        raise MeasureError(f"theta_deg = {theta_deg!r}: expected a finite angle")
    try:
        out = _measure(image, view, scene, theta_deg, options)
    except _StageFailed as exc:
        out = _nan_result(exc.reason, exc.stages)
        out["R_band_mm"] = exc.R_band_mm
        out["camera_shift_px"] = exc.camera_shift_px
    out.setdefault("R_band_mm", math.nan)
    out.setdefault("camera_shift_px", math.nan)
    out.setdefault("partial", False)
    out.setdefault("ends", (math.nan,) * 4)
    scale = scale_systematic(view)
    if scale > 0 and math.isfinite(out["L_B_mm"]) and math.isfinite(out["L_B_err_mm"]):
        # every length scales with px_per_mm; R does not get it, since its own
        # edges carry the same bias as the diameter the scale came from
        out["L_B_err_mm"] = math.hypot(out["L_B_err_mm"], scale * out["L_B_mm"])
    suspect = view.calibration.get("suspect")
    if suspect and out["status"] == "ok":
        out["status"] = suspect
    elif suspect and out["status"].startswith("suspect"):
        # the view's doubt comes first (it may be the cause of the frame's own);
        # the frame's own stays, so that a frame doubted by the view alone is told
        # from one that failed its own check too
        out["status"] = f"{suspect}; {out['status'][len('suspect: '):]}"
    return out


#: Shaded filaments: rows whose half-level bundle width is above this share of
#: the widest (98th percentile) get fitted limbs for the helix radius. The
#: envelope 2R (1 + |cos phi|) is above 0.92 of 4R within +-33 degrees of phase
#: of a maximum, which holds the +-30 degrees the peak fit uses (a sixth of the
#: period each side).
HELIX_REFINE_SHARE = 0.92
#: The envelope's maximum 4R, as the rows' width at this percentile: a few rows
#: widened by something crossing the pair do not set it.
HELIX_WIDTH_PERCENTILE = 98
#: Fewest helix rows a search for the envelope's maxima runs on, and fewest
#: rows of one maximum's parabola (three coefficients, two degrees of freedom
#: left for its variance).
HELIX_PEAK_MIN_ROWS, PEAK_FIT_MIN_ROWS = 8, 5
#: The envelope's maxima are searched on the width profile smoothed over this
#: many grid rows, at least HELIX_PEAK_SEPARATION_PERIODS of the pitch period
#: apart (maxima are half a period apart), each fitted by a parabola over
#: period / HELIX_PEAK_FIT_DIVISOR either side; a period under
#: HELIX_PEAK_MIN_PERIOD_ROWS grid rows is not resolved.
HELIX_PEAK_SMOOTH_ROWS = 5
HELIX_PEAK_SEPARATION_PERIODS = 0.3
HELIX_PEAK_FIT_DIVISOR = 6
HELIX_PEAK_MIN_PERIOD_ROWS = 4
#: Fewest grid rows either side of a maximum that its parabola is fitted over
#: (where period / HELIX_PEAK_FIT_DIVISOR is fewer): a window of 7 rows, which
#: still holds PEAK_FIT_MIN_ROWS with two of its rows missing.
HELIX_PEAK_FIT_MIN_HALF_ROWS = 3
#: Before contact, a meeting point of the top bands' line further than this
#: many L below the fixed clamp is a line nearly parallel to the axis (no L_B).
BEFORE_CONTACT_REACH_L = 1.5
#: Rows of the pair's outer edges whose centre lies within a diameter over this
#: of the median centre (one straight, symmetric silhouette).
OUTER_EDGE_CENTRE_TOL_DIVISOR = 3
#: Candidate L_B on [0, L] from which the envelope fit refines its minimum
#: (L/400 apart: the bounded search then needs only the neighbours).
ENVELOPE_LB_GRID = 401
#: Tolerance (mm) of the bounded search for the envelope fit's L_B: 0.1 um, far
#: below a pixel (50 um at 20 px/mm, the finest fixture) and the fit's error, so
#: that where the search stops does not show in L_B.
ENVELOPE_LB_XATOL_MM = 1e-4
#: Step of the second difference of the sum of squares at the fitted L_B (its
#: curvature, hence the error): this share of L, and at least
#: ENVELOPE_CURV_MIN_STEP_MM (ten times ENVELOPE_LB_XATOL_MM, so that the search's
#: tolerance does not set the difference); well inside the grid's L/400 spacing.
ENVELOPE_CURV_STEP_SHARE = 1e-3
ENVELOPE_CURV_MIN_STEP_MM = 1e-3
#: Fewest rows of one straight-band block whose limb offsets are fitted; a
#: shorter block keeps its half-level edges.
LIMB_BLOCK_MIN_ROWS = 5
#: Systematic error (px) of a shaded band's centre from the limb model, which
#: the row averaging does not reduce: the fitted limbs of front-lit bright and
#: dark filaments (blur 0.8 to 2 px, the renderer's lamp) lie within about half
#: a pixel of the truth per edge, a third of a pixel on a centre.
LIMB_SYSTEMATIC_PX = 0.3
#: What of it is left on the half separation of the two bands (px): one lamp
#: shifts both bands' centres alike, and the separation is their difference; the
#: value brought the L_B pulls of the shaded fixtures to about 1 with the series
#: limb model (0.3 px gave pull RMS 0.05 to 0.36). With the exact cylinder the
#: pulls are smaller (0.54 over the development set of LIMB_R_RESIDUAL_PX). At
#: 0.05 px they were 0.88, but the two ends' weights in L_B moved with it: two
#: sweep cases' median L_B error grew from 0.16 to 0.21 and 0.03 to 0.07 mm, so
#: it stays (docs/uncertainties.md).
LIMB_SEPARATION_SYSTEMATIC_PX = 0.1
#: Systematic error (px) of R from flat (back-lit) silhouettes, which neither the
#: rows nor the envelope maxima average out: the RMS of R's error over the
#: back-lit fixtures at 15 px/mm without JPEG or strong noise is 0.0025 to 0.0088 px
#: (``scripts/accuracy_measure.py``, "R error RMS px"; jpeg and noisy_blurry
#: 0.013; 0.0065 to 0.011 px while the renderer's chords lay inside
#: the helix, which made the truth's silhouette 0.01 px narrow), against
#: statistical errors of 0.001 to 0.003 px. Shaded filaments:
#: :func:`shaded_R_systematic_px`.
R_SYSTEMATIC_PX = 0.005
#: Shaded filaments, where the first frame measured the edge model's error on
#: this view (its straight filament's width against the stretched diameter at a
#: scale from elsewhere: the clamp separation W, or a given px_per_mm with the
#: clamps out of view): R's systematic error is that share of the relative
#: disagreement, times R, with :data:`LIMB_R_RESIDUAL_PX` in quadrature. Not a
#: correction: the size of the error the check found. The shares follow from the
#: geometry, each edge of a width moving by the same delta as in the first frame:
#: a band's half width (a frame's R until the helix is longer than a period of
#: its envelope, :func:`_helix`) moves by delta, a share of 1; the envelope's 4R
#: by 2 delta, R by delta / 2, a share of 0.5. Measured (R error / R over the
#: disagreement): 0.74 on front_bright's band frames, 0.52 and 0.56 on its two envelope frames,
#: 1.01 on front_shadow, 1.15 on front_colour, -0.06 on front_lit
#: (docs/uncertainties.md).
EDGE_BIAS_R_SHARE = 1.0
#: The same share for R from the helix envelope's maxima (4R): half.
ENVELOPE_EDGE_SHARE = 0.5
#: What of the limb model's error on R (px) the first frame's check does not
#: predict (its error moves with the twist: the lamp's angle across an inclined
#: band is another one): the value that gives R's pulls an RMS of 1 over the
#: development set (the shaded fixtures and the front-lit cases of
#: ``scripts/appearance_sweep.py``, 326 frames in contact): 0.99, against 0.67
#: with the bound it replaces (LIMB_SYSTEMATIC_PX / 2 = 0.15 px, or the check's
#: error where larger). The residual is far from Gaussian: its median over the
#: cases is 0.04 px, a few side-lit or shadowed cases reach 0.3 to 0.9 px, so
#: a case's own pull RMS still ranges from 0.14 to 2.9.
LIMB_R_RESIDUAL_PX = 0.08
#: Systematic error (px) of L_B from flat silhouettes, likewise: the RMS of L_B's
#: error over the back-lit fixtures at 15 px/mm with every row analysed is 0.030
#: to 0.046 px (0.056 to 0.066 px while the renderer's chords lay inside the
#: helix), and with this floor their pull RMS is 0.84 to 1.06 (the rest is the
#: junction fits' statistical error: the junction is an extrapolation of lines
#: whose edges share the grid's bias). Half its variance goes to each end.
LB_SYSTEMATIC_PX = 0.02
#: ... and where fewer rows are analysed, this much more per analysed row
#: spacing beyond the first (px, added in quadrature): with every 8th pixel row
#: analysed (the "fast" preset) the ends scattered 0.7 px (measured against the
#: inscribed chords, not since), and 0.42 px keeps its correctly measured frames
#: 'ok' (tests/test_calibration.py).
LB_SPARSE_ROWS_PX = 0.06


def scale_systematic(view):
    """Relative systematic error of a scale the image took from a filament's width.

    Parameters
    ----------
    view : View

    Returns
    -------
    share : float
        0 for a given scale or one from the clamp separation W (hundreds of
        pixels long); for a scale from the straight filament's diameter (clamps
        out of view) or the pair's outer width W + 2R (in contact from the
        start), the edge model's error on that width over the width: both edges
        move alike (one lamp), each by twice R's systematic error
        (:data:`LIMB_SYSTEMATIC_PX` / 2 per side for shaded filaments,
        :func:`flat_R_systematic_px` for silhouettes, since R is a quarter of a
        width).
    """
    cal = view.calibration or {}
    method = str(cal.get("method", ""))
    if "diameter" in method:
        width = float(cal.get("diameter_px", view.diameter_px))
    elif "outer width" in method:
        width = float(cal.get("outer_width_px", math.nan))
    else:
        return 0.0
    r_sys = LIMB_SYSTEMATIC_PX / 2 if view.shaded else flat_R_systematic_px(view)
    return 4 * r_sys / width if width > 0 else 0.0


def edge_check(view):
    """The first frame's relative diameter disagreement where it measured the
    edge model's error on this view (the width against the stretched diameter at
    a scale from elsewhere: the clamp separation W, or a given px_per_mm), else
    None (a scale from the width itself, or a pair in contact or nearly so from
    the start: the check then measured nothing, or not the edge alone).

    It is the RMS over the two straight bands of each one's disagreement
    (``calibration["band_disagreement"]``), signed as the pooled one: the bands
    are mirror images of one pair, and a lamp aside can light one's limbs and
    not the other's, so that one reads wide and the other narrow while their
    pooled width agrees (appearance_sweep case 29: -2.5 and +1.4 %, pooled
    +0.4 %, R then 4.4 % wide with pulls of 3.9)."""
    cal = view.calibration or {}
    if view.in_contact_at_start:
        # bands a few pixels apart pull on each other's centres: W's scale is
        # off too (0.7 % on a pair 0.4 mm apart), so the check is not the edge's
        return None
    if "px_per_mm_from_W" in cal or ("px_per_mm_from_diameter" in cal
                                     and str(cal.get("method", "")).startswith("given")):
        dis = float(cal.get("disagreement", 0.0))
        bands = cal.get("band_disagreement")
        if bands is None or not all(math.isfinite(b) for b in bands):
            return dis
        # RMS over the two bands: their mean is the pooled disagreement, and a
        # lamp aside can make one band read wide and its mirror narrow
        return math.copysign(math.sqrt(float(np.mean(np.square(bands)))), dis)
    return None


def shaded_R_systematic_px(view, R_px, *, share=EDGE_BIAS_R_SHARE):
    """R's systematic error (px) for fitted limbs of shaded filaments of radius
    ``R_px``: ``share`` times the error the first frame's check found on this
    view (:func:`edge_check`; :data:`EDGE_BIAS_R_SHARE` for a band's half width,
    :data:`ENVELOPE_EDGE_SHARE` for R from the helix envelope), with
    :data:`LIMB_R_RESIDUAL_PX` in quadrature; where the check measured nothing,
    the limb model's bound :data:`LIMB_SYSTEMATIC_PX` / 2 per side."""
    dis = edge_check(view)
    if dis is None:
        return LIMB_SYSTEMATIC_PX / 2
    return math.hypot(share * dis * R_px, LIMB_R_RESIDUAL_PX)


def flat_R_systematic_px(view):
    """R's systematic error (px) for half-level edges of a nearly flat silhouette.

    A band whose level near an edge differs from its median interior by a share f
    of the contrast moves that edge's half-level crossing by about f/2 of the
    blurred step's width sqrt(2 pi) sigma; both edges of a width move alike (one
    lamp), and R is a quarter of a width: f sqrt(2 pi) sigma / 4, with f the
    first frame's interior variation (``View.flatness``; 0.06 for a dark matte
    filament under a lamp, below 0.01 back-lit), added to
    :data:`R_SYSTEMATIC_PX`. Where the levels came from fitted blurred bars (a
    silhouette too narrow for its interior's median, ``View.bar_levels``), the
    edges rest on that fit's model of the blur, and the first frame's diameter
    check measured its error on this view: that relative disagreement times
    the radius is added too (:data:`EDGE_BIAS_R_SHARE`, as for shaded limbs).
    """
    shade = view.flatness * math.sqrt(2 * math.pi) * view.edge_sigma_px / 4
    bar = 0.0
    if view.bar_levels:
        dis = abs(float((view.calibration or {}).get("disagreement", 0.0)))
        bar = EDGE_BIAS_R_SHARE * dis * view.diameter_px / 2
    return math.hypot(R_SYSTEMATIC_PX, shade, bar)

#: Shaded filaments: gaps narrower than this share of the diameter inside the
#: bundle are a dark rim between two filaments side by side, not background.
SHADED_MERGE_GAP_SHARE = 0.5

#: Rows with two bands further apart than this many analysed rows (or
#: BLOCK_GAP_MM) start a new block: the top and bottom straight segments, or
#: the two sides of a crossing in projection.
BLOCK_GAP_ROWS = 6
BLOCK_GAP_MM = 0.6

#: Share of an integer frame's pixels at full scale (or at 0) above which the frame is
#: not measured: clipping flattens the edge profiles and moves the half-level
#: crossings, so widths and R come out biased (R 1.5 % low when 74 % of a backlit
#: frame is clipped, tests/test_hard_frames.py) with nothing else to show it.
SATURATED_FRACTION = 0.05
#: The clipped share is counted on every 4th row and column: to within a few 0.1 %
#: of the whole frame's, at a sixteenth of the cost of reading the whole frame twice.
SATURATION_SAMPLE_STRIDE = 4

#: Disagreement of the two helix-end estimates, in standard deviations, beyond which
#: a frame is "suspect" rather than "ok" (the ends are then kept apart, not blended).
SUSPECT_END_SIGMA = 5.0


def _check_saturation(image):
    """Raise MeasureError where more than :data:`SATURATED_FRACTION` of an integer
    frame's pixels sit at full scale or at zero (clipped edges bias the widths);
    float frames are not checked."""
    if not np.issubdtype(image.dtype, np.integer):
        return
    top = np.iinfo(image.dtype).max
    if image.ndim == 2 and image.dtype in (np.uint8, np.uint16):
        lo, hi = cv2.minMaxLoc(image)[:2]  # one fast pass: most frames clip nowhere
        if 0 < lo and hi < top:
            return
    s = SATURATION_SAMPLE_STRIDE
    sample = image[::s, ::s]
    for value, where in ((top, "full scale"), (0, "zero")):
        frac = np.count_nonzero(sample == value) / sample.size
        if frac > SATURATED_FRACTION:
            raise MeasureError(f"saturated: {100 * frac:.0f} % of the pixels at {where} "
                               f"({value}), more than {100 * SATURATED_FRACTION:.0f} %: "
                               "clipped edges would bias the widths")


@dataclass(frozen=True)
class _Frame:
    """One frame resampled on the axis grid, normalised, with its runs
    (:func:`_prepare`): ``runs`` (and ``limb``: the limb model's inputs, for
    shaded filaments), the scene's W, L (mm), the scale, the grid's origin
    (``u0``, ``v0``, px) and steps (``ds``, ``rs``), the twist (rad), the
    stretched radius before contact, the clamp margin and the visible z range
    (mm)."""
    runs: RowRuns
    limb: dict | None
    W: float
    L: float
    ppm: float
    ds: int
    rs: int
    u0: float
    v0: float
    v_mid: float
    theta: float
    d_mm: float
    R_pre: float
    margin: float
    z_vis: tuple
    crop: bool
    #: The runs with every shadow run dropped, however near a band (None where that
    #: drops no more than ``runs``): where the rows without a near one hold no
    #: segment to fit.
    shadowless: RowRuns | None = None
    #: How ``runs`` were cut from the normalised image (``row_runs``'s options).
    run_options: dict | None = None

    @property
    def dz(self):
        """Axial spacing of the analysed rows, mm."""
        return self.ds * self.rs / self.ppm

    def to_z(self, r):
        """z (mm from the fixed clamp) of analysed rows ``r``."""
        return self.L / 2 + (self.v0 + self.ds * self.rs * r - self.v_mid) / self.ppm

    def to_x(self, c):
        """x (mm across the axis) of analysed columns ``c``."""
        return (self.u0 + self.ds * c) / self.ppm


def _check_frame(image, view):
    """The frame as an array, if it is of the sequence's size and not clipped."""
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.shape[:2] != tuple(view.image_shape):
        h, w = (image.shape[:2] + (0, 0))[:2] if image.ndim >= 2 else (0, 0)
        raise MeasureError(f"frame of size {w} x {h} px, but the sequence's first frame is "
                           f"{view.image_shape[1]} x {view.image_shape[0]} px")
    _check_saturation(image)
    return image


def _with_fixed_face(image, view, scene):
    """``view`` moved with the camera since the first frame: its clamp rows
    shifted by as much as the fixed clamp's face has moved (found in this frame,
    :func:`~geomtrack.view.camera_move`), or as it is where no face is followed.

    The view is found once, and a camera that sinks by a few px over a run moves
    the helix's centre off the view's L/2: the two ends then disagree by twice
    that (6 px at 10 px/mm: frames suspect, L_B 0.14 mm off). Across the axis a
    drift cancels (s is a difference of the bands' centres). Returns the view and
    the move (px; NaN where the face is not followed or not found)."""
    move = camera_move(image, view, scene)
    return (view.moved(move) if math.isfinite(move) else view), move


def _prepare(image, view, scene, theta_deg, opt):
    """Stage "flatten": resample the axis region, normalise it and find the runs
    (dropping what cannot be the pair's)."""
    W = scene.clamps.separation_mm
    L = scene.clamps.distance_mm
    ppm = view.px_per_mm
    ds = downsample_used(view, opt.downsample)
    d_mm = view.diameter_px / ppm
    R_pre = stretched_radius_mm(scene, theta_deg)
    margin = (max(d_mm, CLAMP_MARGIN_PX / ppm) if opt.clamp_margin_mm is None
              else opt.clamp_margin_mm)
    v_mid = 0.5 * view.L_px
    if opt.roi is not None:
        view = _with_half_width(view, opt.roi * ppm)
    v_lo, v_hi = v_mid + (margin - L / 2) * ppm, v_mid + (L / 2 - margin) * ppm
    # at an image border there is no clamp to keep away from, only the blur of
    # the border rows (and the replicated rows of a tilted resampling)
    z_vis = _visible_z(view, L, (BORDER_BLUR_SIGMAS * view.edge_sigma_px + BORDER_EXTRA_PX)
                      / ppm)
    if not view.clamps_visible:
        # only what the image holds (a tilted resampling would replicate its border)
        v_lo = max(v_lo, z_vis[0] * ppm)
        v_hi = min(v_hi, z_vis[1] * ppm)
    if not v_hi - v_lo > MIN_ROWS_PX:
        raise MeasureError(f"clamp margin {margin:.3g} mm leaves no rows to measure")
    # a close-up shows a few mm of each straight segment: every row counts there
    rs = opt.row_step if opt.row_step is not None else (
        max(1, int(ppm // ROWS_PER_MM)) if view.clamps_visible else 1)
    roi, u0, v0 = deskew(image, view, v_range=(v_lo, v_hi), downsample=ds, row_step=rs)
    resampled = deskew_resamples(view, v_range=(v_lo, v_hi))
    bundle_px = (view.diameter_px * BUNDLE_FEATURE_DIAMETERS if not view.in_contact_at_start
                 else view.diameter_px * (W / d_mm + BUNDLE_FEATURE_EXTRA_DIAMETERS))
    n, _, frame_levels = flatten(roi, feature_px=bundle_px / ds, polarity=view.polarity,
                                 levels=view.levels if opt.levels == "view" else None,
                                 smooth_px=opt.smooth_px, row_step=rs)
    # in contact from the start, a gap of a few pixels between the straight parts is
    # not a second band: merge it so that every row gives the pair's outer width
    # a glossy filament's highlight can split its run in two: merged back
    ro = dict(min_width_px=SHADED_MIN_WIDTH_SHARE * view.diameter_px / ds,
              split_width_px=view.diameter_px / ds)
    if view.shadow_cut:
        ro["sharp_sigma_px"] = limb_sigma_in(view, downsample=ds, smooth_px=opt.smooth_px,
                                             resampled=resampled)
    if view.in_contact_at_start:
        ro["min_gap_px"] = 2 * MIN_GAP_PX / ds
    runs = _within_reach(row_runs(n, subpixel=opt.subpixel, drop_border=True, **ro),
                         u0, ds, view, W, R_pre)
    shadowless = None
    if view.polarity == "dark":
        # a lamp's shadow beside dark filaments, deep enough to be a run of its
        # own, is not a third band (a bright filament's shadow is darker than
        # the backdrop: never a run); one nearer a band than the limb model's
        # outside window lies in what that edge is fitted on, and its row is
        # left out, unless no segment is left to fit (_measure)
        faint = faint_runs(n, runs)
        gap_l, gap_r = run_gaps(runs.row, runs.left, runs.right)
        clear = faint & (np.minimum(gap_l, gap_r)
                         > (LIMB_OUTSIDE_SIGMAS * view.edge_sigma_px + 2.0) / ds)
        if (faint & ~clear).any():
            shadowless = keep_runs(runs, ~faint)
        if clear.any():
            runs = keep_runs(runs, ~clear)
    if view.bar_levels and opt.levels == "frame":
        # The first frame's levels came from fitted blurred bars (a silhouette too
        # narrow for the median of its interior): so do this frame's, or where its
        # bars do not fit, they are the first frame's
        n, _, runs, _ = narrow_flat_levels(
            n, frame_levels, runs,
            sigma_px=limb_sigma_in(view, downsample=ds, smooth_px=opt.smooth_px,
                                   resampled=resampled),
            run_options=dict(subpixel=opt.subpixel, drop_border=True, **ro),
            rows_with=1 if view.in_contact_at_start else 2, fallback=view.levels)
        runs = _within_reach(runs, u0, ds, view, W, R_pre)
        shadowless = None       # (cut at the levels before)
    # shaded filaments: the half-level crossings are moved to the fitted limbs
    # (per band edge for the straight bands, per row where R is read)
    limb = None
    if view.shaded and opt.subpixel:
        # a bright filament's shadow-side rim dips below the background, which
        # splits the bundle's run where the two lie side by side: the helix is
        # read on runs merged across such gaps
        merge = dict(ro, min_gap_px=max(ro.get("min_gap_px", 0.0),
                                        SHADED_MERGE_GAP_SHARE * view.diameter_px / ds))
        merged = _within_reach(row_runs(n, subpixel=True, drop_border=True, **merge),
                               u0, ds, view, W, R_pre)
        limb = dict(n=n, sigma_px=limb_sigma_in(view, downsample=ds, smooth_px=opt.smooth_px,
                                                resampled=resampled),
                    diameter_px=view.diameter_px / ds, merged=merged,
                    cast_shadows=view.cast_shadows)
    return _Frame(runs=runs, limb=limb, W=W, L=L, ppm=ppm, ds=ds, rs=rs, u0=u0, v0=v0,
                  v_mid=v_mid, theta=math.radians(theta_deg), d_mm=d_mm, R_pre=R_pre,
                  margin=margin, z_vis=z_vis, crop=not view.clamps_visible,
                  shadowless=shadowless, run_options=dict(subpixel=opt.subpixel,
                                                          drop_border=True, **ro))


def _band_rows(fr, view):
    """The rows with two separate straight bands: z, half separation s and band
    width (mm), sorted by z, and their contiguous blocks (top segment first)."""
    rows, left, right = fr.runs.on_rows_with(2)
    if fr.limb is not None and rows.size:
        left, right = _limb_bands(fr.limb, rows, left, right, fr.to_z(rows), fr.dz,
                                  fr.ds / fr.ppm)
    z = fr.to_z(rows)
    c = fr.to_x(0.5 * (left + right))
    wb = (right - left) * fr.ds / fr.ppm
    gap = (left[:, 1] - right[:, 0]) * fr.ds / fr.ppm
    # the inner edges of two bands closer than a few blur widths pull on each other
    min_gap = max(BAND_MIN_GAP_PX, BAND_MIN_GAP_SIGMAS * view.edge_sigma_px) / fr.ppm
    w_lo, w_hi = BAND_WIDTH_RANGE
    ok = ((wb > w_lo * fr.d_mm) & (wb < w_hi * fr.d_mm)).all(axis=1) & (gap > min_gap)
    # the two straight segments are mirror images about the axis: a row's two
    # bands are as wide as each other (a lens magnifies the nearer by a few %)
    ok &= np.abs(np.log(wb[:, 0] / wb[:, 1])) <= math.log(BAND_PAIR_WIDTH_RATIO)
    z, c, wb = z[ok], c[ok], wb[ok]
    s = 0.5 * (c[:, 1] - c[:, 0])
    order = np.argsort(z)
    z, s, wb = z[order], s[order], wb[order]
    return z, s, wb, _blocks(z, max(BLOCK_GAP_ROWS * fr.dz, BLOCK_GAP_MM))


@dataclass(frozen=True)
class _Junctions:
    """The fits that place the helix ends: the top bands' half separation
    (``fit_t``), optionally their merged outer edge (``fit_o``), the bottom
    bands' rows, the crop's origin ``shift`` (mm), the systematic variances and
    the last row analysed ``z_end`` (mm)."""
    fit_t: tuple
    fit_o: tuple | None
    z_after: np.ndarray
    s_after: np.ndarray
    shift: float
    s_sys_var: float
    end_sys_var: float
    W: float
    L: float
    theta: float
    dz: float
    z_end: float

    def top(self, R, R_var):
        """z of the top junction and its variance (without the grid's term)."""
        W = self.W
        J = 2 * R * R / W                      # R cos(theta_c/2), eq. (thetac)
        zc, vc = _line_root(self.fit_t, J, (4 * R / W) ** 2 * R_var + self.s_sys_var)
        if self.fit_o is not None:
            # the outer edge of the merged bands: |s| + R sqrt(1 + s'^2)
            q = math.sqrt(1 + self.fit_o[1] ** 2)
            zo, vo = _line_root(self.fit_o, J + R * q, (4 * R / W + q) ** 2 * R_var)
            if np.isfinite(zo) and 0 < zo - self.shift < self.L / 2:
                return zo, vo
        return zc, vc

    def ends(self, R, R_var):
        """Both junctions (z, variance; the bottom NaN, inf without bottom bands)."""
        zt, vt = self.top(R, R_var)
        zb, vb = math.nan, math.inf
        if self.z_after.size >= MIN_BAND_ROWS:
            zb, vb = _bottom_end(self.z_after, self.s_after, self.theta, self.W, self.L, R,
                                 R_var, self.dz, s_sys_var=self.s_sys_var, z_end=self.z_end)
        return zt, vt + self.end_sys_var, zb, vb + self.end_sys_var


class _StageFailed(Exception):
    """A stage could not measure the frame: why, the stages that ran, the
    straight bands' radius if that far was reached, and the camera's move."""

    def __init__(self, reason, stages, R_band_mm=math.nan, camera_shift_px=math.nan):
        super().__init__(reason)
        self.reason, self.stages, self.R_band_mm = reason, tuple(stages), float(R_band_mm)
        self.camera_shift_px = float(camera_shift_px)


def _measure(image, view, scene, theta_deg, opt):
    """The stages on one frame, in order; every failure is a :class:`_StageFailed`.

    Each stage is a function of what the earlier ones found. The names of the
    stages that ran go into the result (its ``stages``) and into a failure, with
    the straight bands' radius once they were measured.
    """
    ran = ()
    R_band = math.nan
    shift = math.nan
    try:
        image = _check_frame(image, view)
        if view.clamps_visible:
            view, shift = _with_fixed_face(image, view, scene)
        ran += ("flatten",)
        fr = _prepare(image, view, scene, theta_deg, opt)
        if view.in_contact_at_start:
            out = _in_contact_from_start(fr, ran, R_flat_sys_px=flat_R_systematic_px(view))
            return dict(out, camera_shift_px=shift)
        ran += ("straight_fit",)
        fr, top = _top_bands_read_again(fr, view)
        if top is None:
            # the view starts inside the helix: its top end is above the frame
            return dict(_out_of_view(ran, z_bottom=math.nan), camera_shift_px=shift)
        R_band = top.R_band
        ends = _helix_ends(fr, view, opt, top)
        if isinstance(ends, _BeforeContact):
            out = ends.result(ran)
        else:
            if ends.bottom_seen:
                ran += ("bottom_fit",)
            zt_c, zb_c = ends.combined[:2]
            if helix_searchable(fr.theta, fr.W, top.R_band, zb_c - zt_c):
                ran += ("helix_search",)
            ends, R, pitch = _helix(fr, top, ends)
            out = _frame_result(ran, crop=fr.crop, symmetric=ends.symmetric,
                                shift=ends.shift, z_vis=fr.z_vis, L=fr.L, ends=ends.ends,
                                combined=ends.combined, R=R, pitch=pitch,
                                origin=ends.origin, mirrored=ends.bottom_mirrored)
    except (MeasureError, np.linalg.LinAlgError) as exc:
        raise _StageFailed(str(exc) or type(exc).__name__, ran, R_band, shift) from exc
    if not fr.crop and (out["status"] == "ok" or out["status"].startswith(ENDS_DISAGREE)):
        # (top bands that miss the fixed clamp explain ends that disagree: the
        # frame is not what the view says, and that is the doubt to report)
        clamp = _top_clamp_status(top, fr)
        out["status"] = out["status"] if clamp == "ok" else clamp
    out["R_band_mm"] = R_band
    out["camera_shift_px"] = shift
    return out


#: The top bands' line must meet the fixed clamp's face W apart: farther than a
#: filament diameter (and this many of its own sigmas), it is not the segment
#: leaving that clamp. The fixtures' top lines meet it within 0.16 mm, the
#: appearance sweep's within 0.94 mm (a dark band pulled by its cast shadow) and
#: one glossy frame's at 1.41 +- 0.36 mm, against diameters of 2.0-3.4 mm;
#: frames upside down (the turned clamp at the top) miss it by
#: (W/2)(1 - |cos theta|) (the half separation is read as |s|).
TOP_CLAMP_SIGMAS = 3.0


def _top_bands_read_again(fr, view):
    """(frame, :func:`_top_bands`) of ``fr``, or of ``fr`` read with every shadow
    run dropped (``fr.shadowless``), or of its runs at each band's own level
    (:func:`_local_level_runs`), where the runs as they are give no segment.

    A shadow run a few px beside each band leaves every row three runs and no
    segment to fit (in a close-up: no band below the frame's top, read as a
    helix reaching out of it); without the shadow runs the edges are fitted
    against the shadow's level and slope. A shaded band that faces a lamp from
    low further away than its mirror does can stay below half the frame's
    filament level, taken from the brightest: then no row holds two bands. Where
    no reading finds a segment, the first one (its error, or None) stands.
    """
    try:
        top, failed = _top_bands(fr, view), None
    except MeasureError as exc:
        top, failed = None, exc
    if top is not None:
        return fr, top
    alts = [fr.shadowless] if fr.shadowless is not None else []
    if failed is not None and fr.limb is not None and view.polarity == "bright":
        # (not where a close-up starts inside the helix: there a dim strand cut at
        # its own level would pass for a band; and not for dark filaments, whose
        # cast shadow beside them is a run at its own level)
        alts.append(_local_level_runs(fr, view))
    for runs in alts:
        alt = replace(fr, runs=runs, shadowless=None)
        try:
            alt_top = _top_bands(alt, view)
        except MeasureError:
            alt_top = None
        if alt_top is not None:
            return alt, alt_top
    if failed is not None:
        raise failed
    return fr, top


#: Runs at a band's own level: the normalised image over its largest value
#: within a diameter along the row, or over this level where that is lower (a
#: backdrop's texture and noise, a few hundredths of the contrast on the sweep's
#: renders, stay below half of it).
LOCAL_LEVEL_FLOOR = 0.25


def _local_level_runs(fr, view):
    """The frame's runs cut at half of each band's own level (shaded frames).

    The limb model places a shaded edge and the runs only start its search (its
    levels are fitted per row), so the run of a band lit less than the brightest
    may be cut at half its own peak: the normalised image over its maximum within
    a diameter each way along the row (at least :data:`LOCAL_LEVEL_FLOOR`). Bands
    closer than that share the brighter one's peak. The whole frame is read on
    these runs (its bottom bands face the lamp as its top ones do)."""
    n = fr.limb["n"]
    reach = 2 * int(math.ceil(view.diameter_px / fr.ds)) + 1
    peak = cv2.dilate(n, np.ones((1, reach), np.uint8))
    local = (n / np.maximum(peak, LOCAL_LEVEL_FLOOR)).astype(np.float32)
    return _within_reach(row_runs(local, **(fr.run_options or {})), fr.u0, fr.ds, view, fr.W,
                         fr.R_pre)


def _top_clamp_status(tb, fr):
    """"ok", or suspect where the top bands' half separation at the fixed clamp's
    face (z = 0) is not W/2."""
    a, _, cov = tb.fit_t[:3]
    miss = abs(a - 0.5 * fr.W)
    if miss <= max(fr.d_mm, TOP_CLAMP_SIGMAS * math.sqrt(max(cov[0, 0], 0.0))):
        return "ok"
    return (f"suspect: the top bands meet the fixed clamp {2 * a:.2f} mm apart, not W = "
            f"{fr.W:g} mm; is the fixed clamp at the top of the frame?")


@dataclass(frozen=True)
class _TopBands:
    """The top straight bands (:func:`_top_bands`): the two-band rows (z, half
    separation ``s``, band width ``wb``, mm) and their blocks, the rows of the top
    block, the line fit of ``s`` on them, the bands' radius and its error (mm), the
    edge model's systematic error on R from the bands and on R from the helix
    envelope (mm, :func:`shaded_R_systematic_px`), and on a band centre (variance,
    mm^2)."""
    z: np.ndarray
    s: np.ndarray
    wb: np.ndarray
    blocks: list
    top: np.ndarray
    fit_t: tuple
    R_band: float
    R_band_err: float
    R_sys: float
    R_sys_envelope: float
    s_sys_var: float


def _top_bands(fr, view):
    """Stage "straight_fit": the top straight bands, their line and their radius;
    None when a close-up starts inside the helix (its top end above the frame)."""
    runs, z_vis, crop, L, ppm = fr.runs, fr.z_vis, fr.crop, fr.L, fr.ppm
    # the limb model's systematic error on a band centre (shaded views only): it
    # does not average out over rows, so it enters every junction's variance
    s_sys_var = (LIMB_SEPARATION_SYSTEMATIC_PX / ppm) ** 2 if fr.limb is not None else 0.0
    z, s, wb, blocks = _band_rows(fr, view)
    # a few rows of two bands above the top segment's (a band cut by the frame's
    # side just below the clamp, a speck beside one) are not a segment to fit,
    # where one follows that can be (a full view's: near the fixed clamp)
    first = next((k for k, b in enumerate(blocks) if b.size >= MIN_BAND_ROWS), None)
    if first and not crop and z[blocks[first][0]] <= TOP_BANDS_MAX_SHARE * L:
        blocks = blocks[first:]
    if crop and (not blocks or (z[blocks[0][0]] > z_vis[0] + TOP_BLOCK_SLACK_MM
                                and _filament_above(runs, fr.to_z, z_vis[0], z[blocks[0][0]]))):
        # with nothing above the bands, they start at a clamp the view did not see
        return None
    if not blocks or (not crop and z[blocks[0][0]] > TOP_BANDS_MAX_SHARE * L):
        raise MeasureError("no pair of straight bands below the fixed clamp")
    top = blocks[0]
    if top.size < MIN_BAND_ROWS:
        raise MeasureError(f"only {top.size} rows of the top straight bands: too few to fit")
    fit_t = robust_line(z[top], s[top])
    b_t = fit_t[1]
    # band width across the band: 2R (the horizontal cut is longer by sqrt(1 + b^2))
    R_band = float(np.median(wb[top]) / 2 / math.sqrt(1 + b_t * b_t))
    if fr.limb is not None:
        R_sys = shaded_R_systematic_px(view, R_band * ppm) / ppm
        R_sys_env = shaded_R_systematic_px(view, R_band * ppm, share=ENVELOPE_EDGE_SHARE) / ppm
    else:
        R_sys = R_sys_env = flat_R_systematic_px(view) / ppm
    half_w = wb[top] / 2
    R_band_err = float(1.4826 * np.median(np.abs(half_w - np.median(half_w)))
                       * math.sqrt(correlation_time(half_w - np.median(half_w)) / top.size))
    R_band_err = math.hypot(R_band_err, R_sys)
    return _TopBands(z=z, s=s, wb=wb, blocks=blocks, top=top, fit_t=fit_t, R_band=R_band,
                     R_band_err=R_band_err, R_sys=R_sys,
                     R_sys_envelope=R_sys_env, s_sys_var=s_sys_var)


@dataclass(frozen=True)
class _Ends:
    """The helix ends (:func:`_helix_ends`): the junction fits, the crop's origin
    ``shift`` (mm), whether L_B leans on the symmetry about L/2, the variance of
    the fixed clamp plane ``(z, variance)`` (frame coordinates, mm) about whose
    L/2 an unfitted bottom end is mirrored in a cropped view (None where not),
    that plane however imprecise (``origin``, None where the top bands give
    none), whether bottom bands were fitted, the two ends with their
    variances ``(z_t, v_t, z_b, v_b)`` and the combined ``(z_top, z_bottom, L_B,
    L_B variance)``."""
    jn: _Junctions
    shift: float
    symmetric: bool
    mirror: tuple | None
    origin: tuple | None
    bottom_seen: bool
    ends: tuple
    combined: tuple
    #: the bottom end not measured: the top end's mirror about L/2
    bottom_mirrored: bool = False


#: A frame whose bands meet below mid-height is out of contact; where the L_B
#: that meeting point gives (negative) is within this many of its sigmas of 0,
#: contact is not ruled out and the frame is suspect.
BEFORE_CONTACT_SIGMAS = 1.0


@dataclass(frozen=True)
class _BeforeContact:
    """Stage "bottom_fit" found no contact: the L_B (mm, <= 0, NaN where the
    top bands' line never reaches the junction) and the variance (mm^2) that the
    meeting point of the top bands gives."""
    L_B: float
    L_B_var: float

    def result(self, stages):
        """The frame's result: out of contact, or suspect where the L_B the top
        bands give is within :data:`BEFORE_CONTACT_SIGMAS` of its sigmas of 0."""
        sd = math.sqrt(self.L_B_var) if np.isfinite(self.L_B_var) else math.inf
        if not np.isfinite(self.L_B) or self.L_B + BEFORE_CONTACT_SIGMAS * sd <= 0:
            return _no_contact(stages)
        out = _no_contact(stages, sd)
        out["status"] = (f"suspect: no contact found, but the top bands give L_B = "
                         f"{self.L_B:.2f} +- {sd:.2f} mm, which does not rule it out")
        return out


def _helix_ends(fr, view, opt, tb):
    """Stage "bottom_fit": the helix ends from the straight bands at the bands'
    radius; a :class:`_BeforeContact` before contact."""
    W, L, dz, d_mm, crop = fr.W, fr.L, fr.dz, fr.d_mm, fr.crop
    z, s, blocks, top = tb.z, tb.s, tb.blocks, tb.top
    R_band, R_var = tb.R_band, tb.R_band_err ** 2
    # A cropped view: the clamp planes are out of the frame, so z is placed by
    # the view's assumption (the frame centred on L/2). The top bands themselves
    # say where the fixed clamp is: their half separation is W/2 there (z = 0);
    # where that extrapolation is precise the reported ends are moved to it.
    # L_B is z_b - z_t, both ends seen: the symmetry about L/2 would lean on an
    # extrapolation over the whole unseen half of the pair, whose error (a slope
    # fitted over a few mm, carried 80 mm) its variance does not hold.
    shift, symmetric, mirror, origin = 0.0, opt.symmetric and not crop, None, None
    if crop:
        z0_fit, v0_fit = _line_root(tb.fit_t, 0.5 * W, tb.s_sys_var)
        if np.isfinite(z0_fit) and np.isfinite(v0_fit):
            origin = (z0_fit, v0_fit)
        if np.isfinite(z0_fit) and v0_fit < CROP_ORIGIN_VAR_MM2:
            shift = z0_fit
            # an imprecise plane is a slope of a few mm carried over the unseen
            # half: its delta-method variance does not hold, so it mirrors nothing
            mirror = (z0_fit, v0_fit) if opt.symmetric else None
    # each end's share of the grid's systematic (independent ends), which grows
    # with the spacing of the analysed rows
    spacing = fr.ds * fr.rs
    end_sys_var = (math.hypot(LB_SYSTEMATIC_PX, LB_SPARSE_ROWS_PX * (spacing - 1))
                   / fr.ppm) ** 2 / 2
    none = np.empty(0)
    jn = _Junctions(fit_t=tb.fit_t, fit_o=None, z_after=none, s_after=none, shift=shift,
                    s_sys_var=tb.s_sys_var, end_sys_var=end_sys_var, W=W, L=L,
                    theta=fr.theta, dz=dz, z_end=min(L - fr.margin, fr.z_vis[1]))
    z_top, v_top = jn.top(R_band, R_var)
    if not (np.isfinite(z_top) and 0 < z_top - shift < L / 2):
        # before contact: the top line reaches 2R^2/W below mid-height, or never
        # (a meeting point further than L below the middle is a line nearly
        # parallel to the axis, far from contact whatever its variance says)
        near = np.isfinite(z_top) and L / 2 <= z_top - shift < BEFORE_CONTACT_REACH_L * L
        return _BeforeContact(L_B=L - 2 * (z_top - shift) if near else math.nan,
                              L_B_var=4 * v_top)
    # Closer to the junction the two bands merge in projection, but the outer
    # edges of the pair stay straight down to it: fitting them shortens the
    # extrapolation to the junction (the centre fit needs a visible gap).
    # Not for shaded (front-lit) filaments: their outer edges carry the shading's
    # bias, which the centres (differences of edges) do not.
    if not view.shaded:
        fit_o = _outer_edge_fit(fr.runs, fr.to_z, fr.ds / fr.ppm, z_first=float(z[top[0]]),
                                z_last=z_top - max(R_band, JUNCTION_CLEAR_ROWS * dz),
                                d_mm=d_mm)
        jn = replace(jn, fit_o=fit_o)
        z_top, _ = jn.top(R_band, R_var)
    after = np.concatenate(blocks[1:]) if len(blocks) > 1 else np.empty(0, int)
    after = after[z[after] > L - z_top - BOTTOM_SLACK_DIAMETERS * d_mm] if after.size else after
    jn = replace(jn, z_after=z[after], s_after=s[after])
    raw = jn.ends(R_band, R_var)
    ends, combined = _ends_combined(raw, shift=shift, L=L, symmetric=symmetric, mirror=mirror)
    return _Ends(jn=jn, shift=shift, symmetric=symmetric, mirror=mirror, origin=origin,
                 bottom_seen=after.size >= MIN_BAND_ROWS, ends=ends, combined=combined,
                 bottom_mirrored=_unmeasured(raw))


def _unmeasured(ends):
    """Whether the bottom end of raw ends (z_t, v_t, z_b, v_b) was not measured."""
    return not (np.isfinite(ends[2]) and np.isfinite(ends[3]))


def _ends_combined(ends, *, shift, L, symmetric, mirror):
    """The two ends ``(z_t, v_t, z_b, v_b)`` (frame coordinates, mm) and their
    combination (:func:`_combine`; coordinates from ``shift``).

    A cropped view whose bottom bands were not fitted -- where the turned
    clamp's pair plane is near the line of sight the two bottom segments
    overlap in projection -- has its bottom end as the top end's mirror image
    about L/2, as a full view has, with the fixed clamp plane located by the
    top bands (``mirror``: its z and variance). L_B = L - 2 (z_t - z_0) then
    rests on the top bands alone; z_t and z_0 are roots of one line, so the
    error of their difference is bounded by the sum of their standard
    deviations. A mirrored end below the frame leaves the frame out of view.
    """
    z_t, v_t, z_b, v_b = ends
    if np.isfinite(z_b) or mirror is None or not (np.isfinite(z_t) and np.isfinite(v_t)):
        return ends, _combine(z_t - shift, v_t, z_b - shift, v_b, L, symmetric)
    z0, v0 = mirror
    v_h = (math.sqrt(v_t) + math.sqrt(v0)) ** 2
    z_b = _mirrored(z_t, z0, L)
    return (z_t, v_t, z_b, v_h), (z_t - shift, z_b - shift, 2 * (L / 2 - (z_t - z0)), 4 * v_h)


def _mirrored(z_t, z0, L):
    """The image of the top end z_t about L/2 from the clamp plane z0 (mm)."""
    return z0 + L - (z_t - z0)


def _helix(fr, tb, e):
    """Stage "helix_search": R (and the pitch) from the helix between the ends,
    and the ends again at that R; returns (ends, (R, R_err), pitch)."""
    limb, ds, ppm = fr.limb, fr.ds, fr.ppm
    zt_c, zb_c = e.combined[:2]
    rows1, left1, right1 = (fr.runs if limb is None else limb["merged"]).on_rows_with(1)
    z1 = fr.to_z(rows1)
    w1 = (right1[:, 0] - left1[:, 0]) * ds / ppm
    if limb is not None:
        z1, w1 = _limb_widths_near_maxima(limb, rows1, left1[:, 0], right1[:, 0], z1, w1,
                                          ds / ppm, z_lo=zt_c, z_hi=zb_c)
    R_h, R_h_err, pitch = _helix_radius(z1, w1, fr.theta, fr.W, fr.L, zt_c, zb_c, tb.R_band,
                                        fr.dz, margin=fr.margin)
    R_h_err = math.hypot(R_h_err, tb.R_sys_envelope)
    if not np.isfinite(R_h):
        return e, (tb.R_band, tb.R_band_err), pitch
    raw = e.jn.ends(R_h, R_h_err ** 2)
    ends, combined = _ends_combined(raw, shift=e.shift, L=fr.L, symmetric=e.symmetric,
                                    mirror=e.mirror)
    return (replace(e, ends=ends, combined=combined, bottom_mirrored=_unmeasured(raw)),
            (R_h, R_h_err), pitch)


def _frame_result(stages, *, crop, symmetric, shift, z_vis, L, ends, combined, R, pitch,
                  origin=None, mirrored=False):
    """The result dict of a frame in contact, with its status: out of view (a
    close-up whose helix end left the frame), bottom end not measured (a
    close-up whose bottom end is in the frame by the top bands' extrapolation
    ``origin``, but has no bands to fit), suspect (ends too far apart for their
    errors) or ok."""
    z_t, v_t, z_b, v_b = ends
    zt_c, zb_c, LB, LB_var = combined
    R_out, R_err_out = R
    LB_err = math.sqrt(LB_var)
    status = "ok"
    if crop and not (np.isfinite(z_b) and z_vis[0] < z_t and z_b < z_vis[1]):
        # one end is outside the frame (or not measured): what is seen is kept,
        # L_B is not guessed
        top_seen = bool(z_vis[0] < z_t < z_vis[1])
        r = _out_of_view(stages,
                         z_top=z_t - shift if top_seen else math.nan,
                         z_bottom=(z_b - shift if np.isfinite(z_b) and z_b < z_vis[1]
                                   else math.nan))
        if top_seen and not np.isfinite(z_b) and origin is not None and np.isfinite(v_t):
            z0, v0 = origin
            reach = _mirrored(z_t, z0, L) + BOTTOM_INSIDE_SIGMAS * (2 * math.sqrt(v0)
                                                                   + math.sqrt(v_t))
            if reach < z_vis[1]:
                r["status"] = BOTTOM_NOT_MEASURED
        r.update(R_mm=float(R_out), R_err_mm=float(R_err_out), pitch_mm=float(pitch))
        return r
    if symmetric and np.isfinite(z_b) and np.isfinite(v_b):
        # The helix of the model is centred: ends far apart beyond their errors mean
        # a wrong frame angle or a pair that is not what the scene says.
        status = _centring_status(L / 2 - (z_t - shift), v_t, (z_b - shift) - L / 2, v_b)
    # the two fits as they are, for the sequence's own middle (run.py); a
    # close-up's bottom may be the top's mirror about its own clamp plane
    raw = ((math.nan,) * 4 if crop or not symmetric
           else (float(z_t), math.sqrt(v_t), float(z_b), math.sqrt(v_b)))
    if LB <= 0:
        # (ends that disagree leave no reason to believe the helix has no length)
        return dict(_no_contact(stages, LB_err), status=status, ends=raw)
    return {"contact": True, "L_B_mm": float(LB), "L_B_err_mm": float(LB_err),
            "R_mm": float(R_out), "R_err_mm": float(R_err_out), "pitch_mm": float(pitch),
            "z_top_mm": float(zt_c), "z_bottom_mm": float(zb_c), "status": status,
            "stages": tuple(stages), "bottom_mirrored": bool(mirrored), "ends": raw}


def _centring_status(h_t, v_t, h_b, v_b, extra_var=0.0):
    """"ok", or :data:`ENDS_DISAGREE` where the helix's half lengths measured from
    either end (``h_t``, ``h_b``, mm, with their variances, and ``extra_var`` of
    their difference) differ by more than :data:`SUSPECT_END_SIGMA`: the model's
    helix is centred, so a wrong frame angle or a pair that is not what the scene
    says."""
    gap = abs(h_t - h_b)
    n_sigma = gap / math.sqrt(v_t + v_b + extra_var)
    if not n_sigma > SUSPECT_END_SIGMA:
        return "ok"
    return f"{ENDS_DISAGREE} {gap:.2f} mm ({n_sigma:.0f} sigma); is the frame's angle right?"


def ends_about(ends, L, *, centre_mm=0.0, centre_var=0.0):
    """A frame's helix ends combined about a middle ``centre_mm`` from L/2.

    Parameters
    ----------
    ends : (4,) sequence of float
        The frame's two end fits as :func:`measure_frame` gives them (``ends``:
        z_top, its error, z_bottom, its error; mm from the fixed clamp; the
        bottom NaN where it was not fitted).
    L : float
        Clamp distance, mm.
    centre_mm, centre_var : float
        Where the helix's middle lies from L/2 (mm) and that middle's variance
        for this frame (mm^2): measured from the sequence's frames (``run.py``).

    Returns
    -------
    z_top, z_bottom, L_B, L_B_var : float
        As :func:`_combine` gives them about the middle given (mm, mm^2), the
        ends from a fixed clamp taken L/2 before that middle.
    status : str
        "ok" or :data:`ENDS_DISAGREE`: the ends' half lengths about that middle.

    Notes
    -----
    The offset moves both ends alike, so it cancels from an L_B of two measured
    ends that are kept apart; a bottom end mirrored from the top one about the
    middle carries its variance.
    """
    z_t, e_t, z_b, e_b = (float(x) for x in ends)
    v_t, v_b = e_t * e_t, e_b * e_b
    zt, zb, LB, var, share = _combine_share(z_t - centre_mm, v_t, z_b - centre_mm, v_b, L,
                                            True)
    var += 4 * centre_var * share * share
    if not (np.isfinite(z_b) and np.isfinite(v_b)):
        return zt, zb, LB, var, "ok"
    return zt, zb, LB, var, _centring_status(L / 2 - (z_t - centre_mm), v_t,
                                             (z_b - centre_mm) - L / 2, v_b, 4 * centre_var)


def envelope_half_width(z, L_B, *, theta, W, L, R, theta_c=None):
    """Model half-width (mm) of the pair's silhouette at axial positions z.

    Parameters
    ----------
    z : (N,) ndarray of float, mm from the fixed clamp
    L_B : float, mm
        Helix length (0: straight clamp to clamp), centred on L/2.
    theta : float, rad
    W, L, R : float, mm
    theta_c : float, rad, optional
        Contact angle setting the helix phase at its ends; default eq. (thetac)
        at this R.

    Returns
    -------
    hw : (N,) ndarray of float, mm

    Notes
    -----
    Straight parts: the outer edge of a band whose centre is at x(z) is
    ``|x| + R sqrt(1 + x'^2)``. Helix: ``R (1 + |cos phi|)`` with phi linear from
    theta_c/2 to theta - theta_c/2 (eq. (thetac) at this R), exact at the maxima and
    within R (1/cos(alpha) - 1) ~ 0.5 % at the crossings, where the tube is
    inclined by alpha.
    """
    z = np.asarray(z, float)
    if L_B <= 0:
        x1 = 0.5 * W * (1 + (math.cos(theta) - 1) * z / L)
        slope = 0.5 * W * (math.cos(theta) - 1) / L
        return np.abs(x1) + R * math.sqrt(1 + slope ** 2)
    tc = model.contact_angle(W, R) if theta_c is None else theta_c
    zt, zb = (L - L_B) / 2, (L + L_B) / 2
    hw = np.empty_like(z)
    top = z < zt
    bot = z > zb
    mid = ~top & ~bot
    if zt > 0:
        jt = R * math.cos(tc / 2)
        st = (jt - 0.5 * W) / zt
        hw[top] = np.abs(0.5 * W + st * z[top]) + R * math.sqrt(1 + st * st)
        jb = R * math.cos(theta - tc / 2)
        sb = (0.5 * W * math.cos(theta) - jb) / zt
        hw[bot] = np.abs(jb + sb * (z[bot] - zb)) + R * math.sqrt(1 + sb * sb)
    else:
        hw[top | bot] = 2 * R
    phi = tc / 2 + (theta - tc) * (z[mid] - zt) / L_B
    hw[mid] = R * (1 + np.abs(np.cos(phi)))
    return hw


def _fit_envelope_LB(z, hw, *, theta, W, L, R, offset=False):
    """L_B (mm) and its error by least squares of the silhouette half-width model.

    With ``offset`` a constant added to the model half-width is fitted too (by
    linear least squares at each L_B): the outline of shaded filaments from the
    limb model may sit a fraction of a pixel off all along, and at W ~ D0 the
    envelope's whole signal is a few pixels.
    """
    from scipy.optimize import minimize_scalar

    def sse(lb):
        r = hw - envelope_half_width(z, lb, theta=theta, W=W, L=L, R=R)
        if offset:
            r = r - np.mean(r)
        return float(r @ r)

    grid = np.linspace(0.0, L, ENVELOPE_LB_GRID)
    vals = np.array([sse(g) for g in grid])
    k = int(np.argmin(vals))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(sse, bounds=(lo, hi), method="bounded",
                          options={"xatol": ENVELOPE_LB_XATOL_MM})
    lb = float(res.x)
    # error from the curvature of the sum of squares, scaled by the residual variance
    h = max(ENVELOPE_CURV_MIN_STEP_MM, ENVELOPE_CURV_STEP_SHARE * L)
    curv = (sse(min(lb + h, L)) - 2 * sse(lb) + sse(max(lb - h, 0.0))) / (h * h)
    s2 = sse(lb) / max(z.size - 1, 1)
    r = hw - envelope_half_width(z, lb, theta=theta, W=W, L=L, R=R)
    s2 *= correlation_time(r[np.argsort(z, kind="stable")])
    err = math.sqrt(2 * s2 / curv) if curv > 0 else math.inf
    return lb, err


def _in_contact_from_start(fr, stages, *, R_flat_sys_px=R_SYSTEMATIC_PX):
    """Stage "helix_search" when W ~ D0: no straight-segment fit; L_B from the whole
    silhouette envelope of the frame ``fr`` (:class:`_Frame`).

    The straight parts are nearly parallel to the axis and touch or nearly touch,
    so their junction with the helix cannot be told from the bands. The
    silhouette's half-width along the whole length can: straight parts give a
    linear outer edge, the helix ``R (1 + |cos phi|)`` with a phase running from
    theta_c/2 to theta - theta_c/2 over L_B (:func:`envelope_half_width`); the one
    unknown L_B (centred on L/2, the model's symmetry) is fitted by least squares.
    R comes from the envelope maxima (4R), theta_c from eq. (thetac) at that R.
    Before theta_c(R) the filaments cannot touch: no contact.
    """
    limb = fr.limb
    runs = fr.runs if limb is None else limb["merged"]
    to_z, theta, W, L, R_pre = fr.to_z, fr.theta, fr.W, fr.L, fr.R_pre
    dz, ds, ppm, margin = fr.dz, fr.ds, fr.ppm, fr.margin
    shaded = limb is not None
    rows, left, right = runs.on_rows_with(1)
    if limb is not None and rows.size:
        # shaded: the silhouette's outline from fitted limbs on every row (its
        # shading changes with the helix phase, so no one shift per edge)
        fl, fr = limb_edges(limb["n"], rows, left[:, 0], right[:, 0],
                            sigma_px=limb["sigma_px"], diameter_px=limb["diameter_px"],
                            cast_shadows=limb["cast_shadows"])
        left, right = fl[:, None], fr[:, None]
    z = to_z(rows)
    w = (right[:, 0] - left[:, 0]) * ds / ppm
    inside = (z >= margin) & (z <= L - margin)
    z, w = z[inside], w[inside]
    if z.size < MIN_SILHOUETTE_ROWS:
        return _nan_result("in contact from the start: too few rows with one silhouette",
                           stages, contact=True)
    R = R_pre
    tc = model.contact_angle(W, R)
    if theta < tc:
        return _no_contact(stages)
    stages = tuple(stages) + ("helix_search",)
    LB, LB_sd = _fit_envelope_LB(z, w / 2, theta=theta, W=W, L=L, R=R, offset=shaded)
    R_h, R_err, pitch = _helix_radius(z, w, theta, W, L, (L - LB) / 2, (L + LB) / 2, R, dz,
                                      margin=margin)
    R_err = math.hypot(R_err, (LIMB_SYSTEMATIC_PX / 2 if shaded else R_flat_sys_px) / ppm)
    if np.isfinite(R_h):
        R = R_h
        LB, LB_sd = _fit_envelope_LB(z, w / 2, theta=theta, W=W, L=L, R=R, offset=shaded)
    else:
        R_err = math.nan
    # theta_c depends steeply on R when W ~ 2R: propagate R's error into L_B
    if np.isfinite(R_err) and R_err > 0:
        LB2, _ = _fit_envelope_LB(z, w / 2, theta=theta, W=W, L=L, R=R + R_err, offset=shaded)
        LB_sd = math.hypot(LB_sd, LB2 - LB)
    LB_err = math.hypot(LB_sd, LB_SYSTEMATIC_PX / ppm)
    if not LB > 0:
        return _no_contact(stages, LB_err)
    if not np.isfinite(R_h):
        R, R_err = math.nan, math.nan
    return {"contact": True, "L_B_mm": float(LB), "L_B_err_mm": float(LB_err),
            "R_mm": float(R), "R_err_mm": float(R_err), "pitch_mm": float(pitch),
            "z_top_mm": float((L - LB) / 2), "z_bottom_mm": float((L + LB) / 2),
            "status": "ok", "stages": tuple(stages)}


def _with_half_width(view, hw):
    """A copy of ``view`` whose ROI is ``hw`` px either side of the axis."""
    from dataclasses import replace
    return replace(view, half_width_px=float(hw))


def _outer_edge_fit(runs, to_z, mm_per_px, *, z_first, z_last, d_mm):
    """Line fit of the pair's outer half-width over the top straight segment, or None.

    Rows with one or two runs between ``z_first`` and ``z_last`` (mm); the
    half-width is half the distance between the outermost edges, which removes
    the axis position. Rows whose silhouette is off-centre by more than a third of
    a diameter (dust, a speck merged in) are left out.
    """
    cnt = runs.count
    r = np.flatnonzero((cnt >= 1) & (cnt <= 2))
    if r.size < MIN_BAND_ROWS:
        return None
    lo = runs.first[r]
    hi = lo + cnt[r] - 1
    z = to_z(r)
    left, right = runs.left[lo], runs.right[hi]
    hw = 0.5 * (right - left) * mm_per_px
    centre = 0.5 * (right + left)
    med = np.median(centre)
    sel = ((z >= z_first) & (z <= z_last)
           & (np.abs(centre - med) * mm_per_px < d_mm / OUTER_EDGE_CENTRE_TOL_DIVISOR))
    if sel.sum() < MIN_BAND_ROWS:
        return None
    try:
        fit = robust_line(z[sel], hw[sel])
    except MeasureError:
        return None
    return fit if fit[1] < 0 else None


def _limb_bands(limb, rows, left, right, z, dz, mm_per_col):
    """Shaded filaments: the two bands' edges moved to their fitted limbs, one shift
    per band edge and per contiguous block of rows (the top and the bottom
    straight segments are inclined differently, so their shading differs).

    A row crosses a band inclined by alpha to the axis obliquely: along the row
    the band's shading profile and its blur are both 1/cos(alpha) wider than
    across it, so the limb model is fitted with the diameter and the sigma
    stretched by that factor (sqrt(1 + b^2), b the bands' mean |dx/dz|).

    Returns
    -------
    left, right : (M, 2) ndarray of float, px
    """
    left, right = left.copy(), right.copy()
    for blk in _blocks(z, max(BLOCK_GAP_ROWS * dz, BLOCK_GAP_MM)):
        if blk.size < LIMB_BLOCK_MIN_ROWS:
            continue
        centre = 0.5 * (left[blk] + right[blk]) * mm_per_col
        b = np.mean([abs(np.polyfit(z[blk], centre[:, j], 1)[0])
                     for j in range(centre.shape[1])])
        stretch = math.sqrt(1 + b * b)
        off_l, off_r = band_limb_offsets(limb["n"], rows[blk], left[blk], right[blk],
                                         sigma_px=limb["sigma_px"] * stretch,
                                         diameter_px=limb["diameter_px"] * stretch,
                                         cast_shadows=limb["cast_shadows"], segment=True)
        left[blk] += off_l
        right[blk] += off_r
    return left, right


def _limb_widths_near_maxima(limb, rows, left, right, z, w, mm_per_px, *, z_lo, z_hi):
    """Shaded filaments: the bundle widths of the rows near the envelope's maxima,
    from fitted limbs (the only rows R is read from); the other rows are dropped.
    Each side's limbs there are fitted with one shading shape (the same side of
    a filament at the same phase of the helix, under the same lamp:
    ``limb_edges(..., group=...)``), which keeps the noise of each row's own
    fit from biasing R.

    Parameters
    ----------
    limb : dict
        ``n``, ``sigma_px``, ``diameter_px`` of the frame (see ``_measure``).
    rows : (M,) ndarray of int
    left, right : (M,) ndarray of float, px
        Half-level edges of the single run on each row.
    z, w : (M,) ndarray of float, mm
        Axial positions and half-level widths.
    z_lo, z_hi : float, mm
        The helix's extent (its ends so far).

    Returns
    -------
    z, w : (M',) ndarray of float, mm
    """
    inside = (z >= z_lo) & (z <= z_hi)
    if not inside.any():
        return z[:0], w[:0]
    near = inside & (w >= HELIX_REFINE_SHARE * np.percentile(w[inside], HELIX_WIDTH_PERCENTILE))
    if not near.any():
        return z[:0], w[:0]
    fl, fr = limb_edges(limb["n"], rows[near], left[near], right[near],
                        sigma_px=limb["sigma_px"], diameter_px=limb["diameter_px"],
                        cast_shadows=limb["cast_shadows"],
                        group=np.zeros(np.count_nonzero(near), int))
    return z[near], (fr - fl) * mm_per_px


def _bottom_end(z, s_abs, theta, W, L, R, R_var, dz, *, s_sys_var=0.0, z_end=math.inf):
    """z_bottom from the bottom bands' half separation |s(z)|, and its variance.

    The measured separation is |x1(z)|: where the bottom bands cross in
    projection, x1 changes sign. Each contiguous block of rows gets a sign; the
    sign pattern whose signed values are best fitted by one straight line wins,
    and the overall sign is the one that puts the line through the known clamp
    point x1(L) = (W/2) cos theta. Rows that stop above the middle of the span
    from the root to ``z_end`` (the last row analysed, mm) are not the bottom
    segment: no end (NaN, inf).
    """
    blocks = [b for b in _blocks(z, max(BLOCK_GAP_ROWS * dz, BLOCK_GAP_MM))
              if b.size >= BOTTOM_MIN_BLOCK_ROWS]
    if not blocks:
        return math.nan, math.inf
    keep = np.concatenate(blocks)
    z, s_abs = z[keep], s_abs[keep]
    blocks = _blocks(z, max(BLOCK_GAP_ROWS * dz, BLOCK_GAP_MM))[:BOTTOM_MAX_BLOCKS]
    best = None
    for pattern in range(2 ** (len(blocks) - 1)):
        sign = np.ones(z.size)
        for j, blk in enumerate(blocks[1:]):
            if pattern >> j & 1:
                sign[blk] = -1.0
        try:
            fit = robust_line(z, sign * s_abs)
        except MeasureError:
            continue
        a, b, cov, k = fit
        rms = float(np.sqrt(np.mean((sign * s_abs - a - b * z)[k] ** 2)))
        if best is None or rms < best[0]:
            best = (rms, fit)
    if best is None:
        return math.nan, math.inf
    a, b, cov, k = best[1]
    clamp = 0.5 * W * math.cos(theta)
    sgn = 1.0 if abs((a + b * L) - clamp) <= abs(-(a + b * L) - clamp) else -1.0
    tc = model.contact_angle(W, R)
    J = R * math.cos(theta - tc / 2)
    dJ = math.cos(theta - tc / 2) + R * math.sin(theta - tc / 2) * (
        -2.0 / math.sqrt(max(W * W - 4 * R * R, 1e-300)))
    zb, vb = _line_root((sgn * a, sgn * b, cov, k), J, dJ * dJ * R_var + s_sys_var)
    if not np.isfinite(zb) or not (0 < zb < L + BOTTOM_END_SLACK_MM):
        return math.nan, math.inf
    if z.max() < 0.5 * (zb + z_end):
        # The straight segment runs from its end to the clamp, and where it is
        # seen as two bands it is seen down to the clamp (their separation grows
        # towards it). Rows that stop short of the lower half of that span are two
        # strands of the helix seen apart while the segment is edge on (theta
        # near 270 deg, a bright filament's dark rim between them): its end from
        # them is mm off, and a frame whose segment is hidden there keeps the top.
        return math.nan, math.inf
    return zb, vb


def _combine(z_t, v_t, z_b, v_b, L, symmetric):
    """Helix ends and L_B from the two junction estimates (inverse-variance weights)."""
    return _combine_share(z_t, v_t, z_b, v_b, L, symmetric)[:4]


def _combine_share(z_t, v_t, z_b, v_b, L, symmetric):
    """:func:`_combine`'s (z_top, z_bottom, L_B, L_B variance) and the share of L_B / 2
    that a middle moved by c moves by c (+-1 where L_B rests on one end's mirror,
    0 where on the two ends' distance, the weights' difference in a blend)."""
    h_t = L / 2 - z_t
    if not np.isfinite(z_b) or not np.isfinite(v_b):
        return z_t, L - z_t, 2 * h_t, 4 * v_t, 1.0
    if not symmetric:
        return z_t, z_b, z_b - z_t, v_t + v_b, 0.0
    h_b = z_b - L / 2
    wt, wb = 1 / max(v_t, 1e-30), 1 / max(v_b, 1e-30)
    h = (wt * h_t + wb * h_b) / (wt + wb)
    var = 1 / (wt + wb)
    chi = (h_t - h_b) ** 2 / (v_t + v_b)
    if chi > BLEND_MAX_CHI2:
        # The two ends disagree more than their errors allow: one fit has failed (or
        # the helix is not centred). Keep the more precise end rather than a blend,
        # and widen the error to cover the other.
        h = h_t if v_t <= v_b else h_b
        var = max(min(v_t, v_b), ((h_t - h_b) / 2) ** 2)
        if not h > 0 and z_b > z_t:
            # that end's mirror leaves no helix, but there is one between the
            # two: a middle found off its place (a clamp face at its cast
            # shadow) moves both ends alike, and their distance not at all
            return z_t, z_b, z_b - z_t, 4 * var, 0.0
        return L / 2 - h, L / 2 + h, 2 * h, 4 * var, 1.0
    return L / 2 - h, L / 2 + h, 2 * h, 4 * var, (v_b - v_t) / (v_b + v_t)


def helix_searchable(theta, W, R_guess, LB):
    """Whether the helix's envelope can be searched: a positive length past theta_c."""
    return LB > 0 and theta - model.contact_angle(W, R_guess) > 0


def _helix_radius(z, w, theta, W, L, z_top, z_bottom, R_guess, dz, *, margin,
                  LB_guess=None):
    """R (mm), its error and the pitch from the maxima of the bundle width (NaN
    where :func:`helix_searchable` says no)."""
    tc = model.contact_angle(W, R_guess)
    LB = z_bottom - z_top if LB_guess is None else LB_guess
    if not helix_searchable(theta, W, R_guess, LB):
        return math.nan, math.nan, math.nan
    period = math.pi * LB / (theta - tc)    # envelope period, half a helix turn
    lo, hi = max(z_top, margin), min(z_bottom, L - margin)
    sel = ((z >= lo) & (z <= hi) & (w > HELIX_WIDTH_RANGE[0] * R_guess)
           & (w < HELIX_WIDTH_RANGE[1] * R_guess))
    zs, ws = z[sel], w[sel]
    order = np.argsort(zs)
    zp, wp, wv = _helix_peaks(zs[order], ws[order], z_lo=lo, z_hi=hi, period=period, dz=dz,
                              min_curv=HELIX_MIN_CURVATURE_SHARE * R_guess * (math.pi / period) ** 2)
    good = (wp > HELIX_MAX_WIDTH_RANGE[0] * R_guess) & (wp < HELIX_MAX_WIDTH_RANGE[1] * R_guess)
    zp, wp, wv = zp[good], wp[good], wv[good]
    if zp.size == 0:
        return math.nan, math.nan, math.nan
    R = float(np.mean(wp) / 4)
    # the larger of the peaks' own fit variance and their scatter: with two or
    # three peaks the scatter alone is too rough an estimate to trust
    var = float(np.mean(wv))
    if zp.size >= 2:
        var = max(var, float(np.var(wp, ddof=1)))
    R_err = math.sqrt(var / zp.size) / 4
    # the crossings (minima of the width) carry the phase too
    zm, wm, _ = _helix_peaks(zs[order], -ws[order], z_lo=lo, z_hi=hi, period=period, dz=dz,
                             min_curv=HELIX_MIN_CURVATURE_SHARE * R_guess * (math.pi / period) ** 2)
    zm = zm[(-wm > HELIX_MIN_WIDTH_RANGE[0] * R) & (-wm < HELIX_MIN_WIDTH_RANGE[1] * R)]
    pitch = _pitch(zp, zm, period)
    return R, R_err, pitch


def _pitch(z_max, z_min, period):
    """Helix pitch (axial length of one turn) from the envelope's extrema.

    Maxima sit at phi = m pi, minima (crossings) at phi = pi/2 + m pi: in units of
    pi/2 the phase index is even at a maximum and odd at a minimum. Each extremum
    gets the index of its position over a quarter of the expected ``period``,
    rounded to the right parity, and a line z = z0 + psi P/4 through them gives
    the pitch P = 2 pi / (d phi / dz). Extrema whose position disagrees with the
    expected spacing by more than a quarter period are dropped. NaN with fewer
    than two extrema spanning at least pi/2 of phase.
    """
    z = np.concatenate([z_max, z_min])
    kind = np.concatenate([np.zeros(z_max.size, int), np.ones(z_min.size, int)])
    if z.size < 2 or not np.isfinite(period) or period <= 0:
        return math.nan
    o = np.argsort(z)
    z, kind = z[o], kind[o]
    ref = z[kind == 0][0] if np.any(kind == 0) else z[0]
    ref_kind = 0 if np.any(kind == 0) else 1
    q = (z - ref) / (period / 2)                 # expected phase index (units of pi/2)
    psi = np.where((kind - ref_kind) % 2 == 0,
                   2 * np.round(q / 2), 2 * np.round((q - 1) / 2) + 1)
    keep = np.abs(q - psi) < 0.5
    z, psi = z[keep], psi[keep]
    if z.size < 2 or np.ptp(psi) < 1:
        return math.nan
    slope = np.polyfit(psi, z, 1)[0]
    return float(4 * slope)
