"""The view geometry of a sequence: axis, tilt, clamps, scale and polarity, found once.

Notation
--------
Image coordinates are (column, row) with pixel centres at integers. The twist
axis runs down the image with a small tilt ``t``; axis coordinates are

* ``v`` (px): along the axis, 0 where the axis meets the fixed clamp plane
  (image row ``z0_row_px``), ``v = L px_per_mm`` at the turned clamp;
* ``u`` (px): across the axis, positive towards larger columns.

The image point of (u, v) is
``col = x0 + u cos t + v sin t``, ``row = z0 + v cos t - u sin t``,
with ``(x0, z0)`` the axis point on the fixed clamp plane. A positive tilt turns
the axis's lower end towards larger columns (the convention of
:mod:`geomtrack.synth`).

What is measured on the first frame (theta = start angle, before contact, where
each filament is a straight band and the pair is symmetric about the axis):

* the midline between the two bands, fitted over rows, is the axis: position
  and tilt;
* the clamps are where the silhouette becomes a wide block; their faces (the
  clamp planes) are located to sub-pixel by the half-level crossing of the grey
  profile along the axis;
* self-calibration: the centre-to-centre separation of the bands at the fixed
  clamp is W, the band width the stretched diameter 2 R0/sqrt(lambda) (eq. (R),
  lambda from eq. (lambda1)); both scale estimates are reported and a warning
  is raised when they disagree by more than 1 %. The separation is a
  difference of centres, free of edge bias, and W >> D0, so it is the one
  used; the diameter is the check. When the first frame is twisted past 90
  degrees the bands cross in projection, and only the block of rows next to
  the fixed clamp is used.
* the pair is selected by the geometry the scene gives (:func:`_pair_on_rows`,
  :func:`_consistent_pair`): two bands of one width, their centres W/D widths
  apart, on one straight axis; only the pair's columns are analysed further,
  so a ruler, a cable or a label in the margins is never taken for it;
* shaded (front-lit) filaments: the edges are the limbs of a fitted model of a
  round filament's profile (:func:`geomtrack.segment.limb_edges`), with the
  blur fitted jointly on this frame (:func:`geomtrack.segment.limb_blur`); the
  width found is compared with the stretched diameter as a check ("suspect"
  beyond :data:`SUSPECT_DIAMETER_SHARE`), never used as a correction;
* clamp blocks that do not stand out from the backdrop: the faces are where the
  bands end inside the frame (:func:`_band_end_rows`), if those ends are the
  clamp distance apart; the fixed face is then not followed frame by frame;
* clamps out of the frame (a close-up): the image's own scale is the
  filaments' diameter (the bands are W apart only at the clamp, out of view),
  so a given scale is checked against it; the clamp planes are placed
  symmetrically about the middle row; :mod:`geomtrack.measure` then locates the
  fixed clamp on each frame from the top bands where it can;
* a first frame showing one band, or two bands less than :data:`MIN_GAP_PX`
  apart (W ~ D0), marks the pair as in contact from the start: the
  measurement then skips the straight-segment fit. The scale then comes from
  the pair's outer width W + 2R.
* the interior flatness (front lighting shades the tubes) and the edge blur,
  which set how :mod:`geomtrack.measure` places its edges.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .errors import check_real, wrong_type
from .frames import CHANNELS, _grey_args, to_grey
from .tone import AUTO as AUTO_TONE
from .tone import resolve as resolve_tone
from .scene import Scene
from .segment import (LIMB_BACKGROUND_LEVEL, MeasureError, RowRuns, as_gray, bar_edges,
                      bar_levels, flatten, interior_flatness, keep_runs, level_erosion_px,
                      highlight_merged, limb_blur, limb_edges, otsu_level, plateau_reached,
                      row_runs, run_gaps)

__all__ = ["View", "find_view", "ViewOptions", "stretched_radius_mm", "deskew",
           "robust_line", "correlation_time", "shaded_run_options", "limb_sigma_in",
           "band_limb_offsets", "deskew_resamples",
           "MIN_GAP_PX"]

#: Gap (px) between the two bands at the first frame below which the straight
#: segments are not fitted (the pair is measured as in contact from the start).
MIN_GAP_PX = 8.0
#: Variance (px^2) of a pixel's box response, added to the optics' blur.
PIXEL_BOX_VAR = 1.0 / 12.0
#: Filaments narrower than this many edge sigmas (from the slope at the half-level
#: crossings): the 2.5-sigma insets of :func:`geomtrack.segment.interior_flatness`
#: then put its three places within the middle half of the width, where a round
#: filament's shading hardly varies, and whether it is shaded is asked of the limb
#: model instead (:data:`LIMB_BLUR_SHARE`).
SOFT_EDGE_WIDTHS = 10.0
#: A limb model whose fitted blur is below this share of the slope's sigma says the
#: soft edge is shading, not blur: for a blurred step the two agree (1.34 and
#: 1.34 px on the low-resolution fixture), for bright cords on black velvet lit by
#: a wrapping lamp 1.39 against 5.5 px. (Whether the limb model puts the edges
#: outside the crossings was tried as the test instead: it does so on a backlit
#: band 12 px wide too, by 12 % of its width.)
LIMB_BLUR_SHARE = 0.6
#: Runs narrower than this share of the diameter are not filament (the
#: half-level run of a front-lit bright filament is about 3/4 of it, a third
#: where a lamp low beside the backdrop lights one side only).
SHADED_MIN_WIDTH_SHARE = 0.3
#: Variation of the normalised level across a band (interior_flatness) above
#: which the filaments are shaded (front-lit) rather than flat silhouettes.
#: Backlit bands vary by the noise only (below 0.01 on every backlit fixture).
#: Both edge models are biased by a share of the blur sigma: the half-level
#: crossing of a shaded band by about 3 sigma F per edge for a variation F
#: (0.27 px at F = 0.083, sigma 1.22 px: front-lit red filaments on a pale
#: backdrop), the limb model on a flat silhouette by 0.06 to 0.2 sigma (the
#: low-resolution and the blurred backlit fixtures forced through it). The
#: crossing is the better edge below F of 0.02 to 0.06, the limb above.
SHADED_FLATNESS = 0.05
#: A given scale this many times the image's own (or its inverse) is refused:
#: crops, kernels and warps are sized from it, and at 1e5 times the image's they
#: would ask for terapixel arrays; a factor of 4 is no lens or binning mistake
#: worth measuring through. Only with both clamps in view: without them the
#: image's own scale comes from bands that need not be W apart.
MAX_SCALE_FACTOR = 4.0
#: A given px_per_mm further than this share from the image's own (from W) makes
#: every frame suspect: a wrong scale scales every length and radius by the same
#: factor. Not checked where the image's own scale comes from a diameter.
SUSPECT_SCALE_SHARE = 0.05
#: A first-frame diameter further than this from the stretched diameter makes
#: every frame suspect: the edges found are then not the silhouette, or the
#: scene is wrong (a check on the image model, never a correction factor).
SUSPECT_DIAMETER_SHARE = 0.05
#: Most runs on a row among which the pair's two bands are sought.
PAIR_MAX_RUNS = 12
#: Gaussian smoothing (px of the ~1 MP copy) before the coarse mask.
COARSE_SMOOTH_PX = 1.5
#: Tolerance factor of a pair's width ratio against 1: a ruler or a cable next
#: to a filament is rarely within a factor 1.8 of its width.
PAIR_RATIO_TOL = 1.8
#: Largest separation of a pair's two runs in the coarse mask, in their widths,
#: over W / D: a front-lit filament's run there may be a small share of its
#: width (a bright one lit from the side shows its lit half, 0.47 of it on a
#: random appearance at 8 px/mm, so a pair 40 mm apart looked like no pair),
#: down to the share below which a run is not filament at all.
PAIR_SEPARATION_TOL = 1 / SHADED_MIN_WIDTH_SHARE
#: Pair midpoints further than this share of the band width from the axis line
#: are not the pair.
PAIR_AXIS_TOL_SHARE = 0.5
#: Midpoints (evenly spread over the rows) through whose pairs the candidate axes
#: of :func:`_consistent_pair` are drawn: 276 lines, of which some pass through two
#: of the pair's own midpoints even where other objects won a third of the rows.
AXIS_CONSENSUS_POINTS = 24
#: Share of the rows with any run that must show the pair as two bands; fewer,
#: and the pair is taken as in contact from the start (one band).
PAIR_MIN_ROW_SHARE = 0.3
#: Columns kept either side of the pair's bands, in band widths: the edges,
#: their blur and a clamp's face, but not the margins where other objects lie.
PAIR_COLUMN_MARGIN = 1.5
#: Rows of the first frame used to estimate the limbs' blur (a sample is enough:
#: one sigma for the sequence).
BLUR_SAMPLE_ROWS = 300
#: Rows whose limbs are fitted to shift the crossings of straight bands
#: (:func:`band_limb_offsets`): the median of 80 fits is good to ~0.01 px.
LIMB_SAMPLE_ROWS = 80


#: The pair's reach from the axis in the view's region of interest: W/2 times
#: this (3 % for a lens's magnification of the near filament), plus
#: ``ROI_EXTRA_DIAMETERS`` diameters and ``ROI_EXTRA_PX`` px for the edges' blur.
ROI_HALF_W_SHARE = 0.515
ROI_EXTRA_DIAMETERS = 1.5
ROI_EXTRA_PX = 12
#: Narrowest run (px of the coarse copy) that can be a band there.
COARSE_MIN_WIDTH_PX = 2
#: Fewest rows of the coarse copy with a run, below which no filament is in the
#: frame.
MIN_FILAMENT_ROWS = 10
#: Percentiles of the bands' outer edges over the rows that bound the pair's
#: columns (a stray row from a speck does not widen them).
EDGE_PERCENTILES = (2, 98)
#: A first frame showing one band is a pair in contact from the start only if
#: W is at most this many filament diameters; a wider W with one band is a
#: wrong scene or frame.
ONE_BAND_MAX_DIAMETERS = 3.0
#: How wide (in the coarse width d_c) a row must be to be a clamp block: three
#: diameters for two separate bands; for one silhouette (W + D wide) 1.6 times it.
CLAMP_WIDE_SHARE, CLAMP_WIDE_SHARE_CONTACT = 3.0, 1.6
#: The median edge slope assumed where no edge was sampled, the smallest slope
#: taken as a slope, and the range (px) of the blur sigma the slope may give.
EDGE_SLOPE_DEFAULT, EDGE_SLOPE_MIN = 0.4, 1e-3
EDGE_SIGMA_RANGE_PX = (0.3, 20.0)
#: Rows kept off each clamp face in the first frame's band profile: this many
#: diameters, and at least ``BAND_MARGIN_PX`` px.
BAND_MARGIN_DIAMETERS, BAND_MARGIN_PX = 3.0, 8
#: Fewest rows between the clamps, and fewest rows showing two separate bands
#: (or one silhouette), for the first frame's fits.
MIN_VIEW_ROWS = 20
#: Background scale of the first frame's flattening, in diameters: separate
#: bands 2.5; one silhouette 1.6 times the pair's outer width in diameters.
BAND_FEATURE_DIAMETERS, CONTACT_FEATURE_SHARE = 2.5, 1.6
#: Narrowest run, as a share of the diameter, that is a band in the first frame.
MIN_RUN_SHARE = 0.3
#: Blur sigmas (plus 1 px) outside a flat silhouette's outer edges where the
#: level says whether a cast shadow lies beside it (:func:`_cast_shadow_beside`).
#: Beside the first frames of the flat fixtures the median level there is within
#: 0.01 of the backdrop's; beside a lamp's shadow on a backdrop close behind,
#: 0.13 to 0.19.
SHADOW_PROBE_SIGMAS = 3.0
#: A tilted axis that moves by less than this (px) over the crop is cropped on
#: whole pixels (the sub-pixel shear would change nothing measurable).
WHOLE_PIXEL_CROP_PX = 0.05
#: Variance (input px^2) that a bilinear resampling adds to every edge: f (1 - f)
#: for a sample at sub-pixel phase f, 1/6 over the phases a rotation visits.
BILINEAR_VAR = 1.0 / 6.0
#: Starts of the two-step fit of a clamp face beside its shadow: the face's
#: step as these shares of the whole step, placed these many step widths on
#: the clamp's side of the half level (the fit has several minima; the least
#: of the nine is kept).
FACE_START_SHARES = (0.15, 0.4, 0.7)
FACE_START_BACK_WIDTHS = (1.0, 2.0, 3.0)
#: The interior whose flatness is read starts this many edge sigmas inside each edge.
FLATNESS_INSET_SIGMAS = 2.5
#: A row's band width, in the bands' median width, outside which it is not one
#: straight filament's in the first frame.
VIEW_BAND_WIDTH_RANGE = (0.5, 2.0)
#: Clamp faces: the strip between the bands that is read (this share of the
#: gap, at least 1 px), and the window searched around the coarse row (this many
#: diameters, at least ``FACE_WINDOW_PX``).
FACE_STRIP_SHARE = 0.25
#: Pixels of the coarse copy the pair is first found on: enough for bands a few
#: pixels wide at any sensor size, and a fixed cost per frame however large it is.
COARSE_PIXELS = 1.0e6
#: Pixels sampled for Otsu's level: a histogram of 256 bins is settled long before.
OTSU_SAMPLE_PIXELS = 300_000
#: Pixels sampled to tell a colour frame from grey stored in three channels: a
#: colour picture differs between channels nearly everywhere.
COLOUR_SAMPLE_PIXELS = 250_000
#: Rows a clamp-face profile needs: its two levels come from the first and last
#: 1/FACE_LEVEL_PARTS of it, at least two rows each, with the step between.
FACE_MIN_ROWS = 6
FACE_LEVEL_PARTS = 6
#: A clamp-to-backdrop step smaller than this (grey levels on a 0-1 scale) is no
#: face: below 8-bit quantisation, the crossing would be noise.
FACE_MIN_STEP = 1e-4
#: The two-step face fit's start for the second (shadow or bevel) step: this many
#: half-level widths on the backdrop's side, and at least this many blur sigmas wide
#: (it is the softer of the two).
FACE_START_SHADOW_OFFSET = 0.3
FACE_START_SHADOW_SIGMAS = 1.5
#: A run wider than this many filament diameters is both filaments seen as one.
PAIR_RUN_MIN_DIAMETERS = 1.5
FACE_WINDOW_DIAMETERS, FACE_WINDOW_PX = 2.5, 12
#: The clamp faces found on the first frame are clamps.distance_mm apart at the
#: scale (along the axis); a distance off by more than this share is a face
#: found at another step (a clamp's cast shadow on the backdrop, which a lamp
#: from above puts below the fixed clamp, its far edge found as the face). On
#: the fixtures the two agree within 0.8 % (through a lens: the clamps sit off
#: the axis's plane), 0.05 % without one.
FACE_L_SHARE = 0.03
#: Rows of two bands further apart than this (diameters, at least
#: ``TOP_BLOCK_GAP_PX``) start another block: the self-calibration uses the
#: block nearest the fixed clamp.
TOP_BLOCK_GAP_DIAMETERS, TOP_BLOCK_GAP_PX = 4.0, 20


def stretched_radius_mm(scene, theta_deg=0.0):
    """Radius R0/sqrt(lambda) of a straight (pre-contact) filament, mm.

    Eqs. (R) and (lambda1): lambda = lambda0 sqrt(1 + (W/L)^2 sin^2(theta/2)).
    """
    R0 = scene.filament.radius_mm
    L0 = scene.filament.relaxed_length_mm
    L = scene.clamps.distance_mm
    W = scene.clamps.separation_mm
    lam = L / L0 * math.sqrt(1 + (W / L * math.sin(math.radians(theta_deg) / 2)) ** 2)
    return R0 / math.sqrt(lam)


@dataclass(frozen=True)
class ViewOptions:
    """Knobs of :func:`find_view`.

    Attributes
    ----------
    clamps : {"auto", "visible", "hidden"}
        Whether the clamp blocks are in the picture. ``"hidden"`` (or ``"auto"``
        finding none) places the clamp planes symmetrically about the image's
        middle row, ``L px_per_mm`` apart, and says so in ``calibration``.
    disagreement_warn : float
        Relative disagreement of the two self-calibration estimates, or of a
        given px_per_mm with the image's own from W, above which a warning is
        raised (the self-calibration tolerance: 1 %).
    smooth_px : float
        Gaussian smoothing of the normalised image before edge location, px.
    """
    clamps: str = "auto"
    disagreement_warn: float = 0.01
    smooth_px: float = 1.0

    def __post_init__(self):
        if self.clamps not in ("auto", "visible", "hidden"):
            raise MeasureError(f"clamps = {self.clamps!r}: expected 'auto', 'visible' "
                               "or 'hidden'")
        if not self.disagreement_warn > 0:
            raise MeasureError(f"disagreement_warn = {self.disagreement_warn!r}: expected "
                               "a positive fraction")
        if not self.smooth_px >= 0:
            raise MeasureError(f"smooth_px = {self.smooth_px!r}: expected >= 0 px")


@dataclass(frozen=True)
class View:
    """Where things are in the image of one sequence (found by :func:`find_view`).

    Attributes
    ----------
    axis_x_px : float
        Column of the axis at the row of z = L/2 (as in :mod:`geomtrack.synth`).
    axis_tilt_deg : float
        Tilt of the axis; positive turns its lower end towards larger columns.
    z0_row_px, zL_row_px : float
        Image rows where the axis meets the fixed and the turned clamp planes.
        Through a perspective lens the visible face edges are the clamp blocks'
        front edges, magnified by d/(d - depth): both rows then move outwards by
        the same amount, so the measurement uses only their midpoint (the row of
        z = L/2) and ``px_per_mm``, never their distance.
    px_per_mm : float
        Transverse scale (given, or self-calibrated from W).
    polarity : {"dark", "bright"}
    levels : (float, float)
        Background and filament contrast levels of the first frame.
    diameter_px : float
        Width of a straight filament across its axis on the first frame, px.
    half_width_px : float
        Half-width of the analysed band around the axis, px (the ROI).
    image_shape : (int, int)
    in_contact_at_start : bool
        True when the first frame shows one band (W ~ D0), or two bands less than
        :data:`MIN_GAP_PX` apart: the straight segments are not fitted.
    clamps_visible : bool
    calibration : dict
        How px_per_mm was obtained and both self-calibration estimates.
    shaded : bool
        The filaments' interior is not flat (front lighting): edges are then the
        limbs of a fitted model of a round shaded filament
        (:func:`geomtrack.segment.limb_edges`).
    edge_sigma_px : float
        Blur of the edges (Gaussian standard deviation, px, after the smoothing),
        from the steepest slope of the normalised profile, 1/(sqrt(2 pi) sigma),
        or, for shaded filaments, from the limb fits (:func:`limb_sigma_in`).
    psf_sigma_px : float
        The optics' part of that blur (without the pixel box and the smoothing),
        px of the full-resolution image.
    flatness : float
        Variation of the normalised level across a straight band of the first
        frame (:func:`geomtrack.segment.interior_flatness`): 0 for a uniform
        silhouette; below :data:`SHADED_FLATNESS` the half-level edges are kept,
        and their shift by that much shading enters R's error.
    shadow_cut : bool
        One side of the first frame's bands was soft and cut at the sharp step
        inside it (a cast shadow joined to the filaments,
        :func:`geomtrack.segment.sharp_edges`): every frame's runs are cut alike.
    channel : {"luma", "red", "green", "blue"}
        What grey a colour frame is measured in (:func:`geomtrack.frames.to_grey`):
        its luma, or, where the first frame's luma shows no pair, the channel in
        which the pair stands out most against its surroundings
        (:func:`pair_contrast`), or where a channel shows the bands markedly
        wider (the whole silhouette, where the luma shows only the shaded limbs);
        "luma" for grey frames.
    cast_shadows : bool
        The limbs are fitted against a backdrop that may slope (a lamp's soft
        shadow, vignetting) and searched about the profile's steepest fall
        (``cast_shadows`` of :func:`geomtrack.segment.limb_edges`): for dark
        filaments always, for bright ones where the first frame shows a cast
        shadow beside the bands (:func:`_soft_shadow_beside`).
    bar_levels : bool
        The first frame's levels came from fitted blurred bars
        (:func:`narrow_flat_levels`): a flat silhouette too narrow for its eroded
        interior to reach its plateau. Its edges then rest on that fit, whose
        error the diameter check measures (R's systematic term,
        :func:`geomtrack.measure.flat_R_systematic_px`).
    fixed_face_ref_px : float
        The fixed clamp's face row on the first frame as :func:`fixed_face_row`
        finds it (NaN without visible clamps, where it finds none, or in a view
        already moved to one frame's face): a frame's own row less this is how
        far the camera has moved along the rows (:func:`camera_move`).
    """
    axis_x_px: float
    axis_tilt_deg: float
    z0_row_px: float
    zL_row_px: float
    px_per_mm: float
    polarity: str
    levels: tuple
    diameter_px: float
    half_width_px: float
    image_shape: tuple
    in_contact_at_start: bool
    clamps_visible: bool
    calibration: dict = field(default_factory=dict)
    shaded: bool = False
    edge_sigma_px: float = 1.0
    psf_sigma_px: float = 0.8
    flatness: float = 0.0
    shadow_cut: bool = False
    channel: str = "luma"
    tone: str = "linear"
    cast_shadows: bool = True
    bar_levels: bool = False
    fixed_face_ref_px: float = math.nan

    @property
    def L_px(self):
        """Length of the axis between the clamp planes, px."""
        t = math.radians(self.axis_tilt_deg)
        return (self.zL_row_px - self.z0_row_px) / math.cos(t)

    @property
    def axis_origin(self):
        """Image (column, row) of the axis point on the fixed clamp plane."""
        t = math.radians(self.axis_tilt_deg)
        return self.axis_x_px - 0.5 * self.L_px * math.sin(t), self.z0_row_px

    def moved(self, rows):
        """This view with the camera moved by ``rows`` px along the image rows
        (:func:`camera_move`): both clamp rows moved, the axis' column at the
        middle row kept, which translates the axis with them."""
        return replace(self, z0_row_px=float(self.z0_row_px + rows),
                       zL_row_px=float(self.zL_row_px + rows))

    def with_turned_face(self, row):
        """This view with the turned clamp's face at image row ``row`` (load mode:
        the sliding face tracked in a frame), the axis kept where it is: its column
        at the middle row moves along it with the face."""
        t = math.radians(self.axis_tilt_deg)
        return replace(self, zL_row_px=float(row),
                       axis_x_px=float(self.axis_x_px + math.tan(t) * (row - self.zL_row_px) / 2))

    def to_image(self, u, v):
        """Image (col, row) of axis coordinates (u, v), px."""
        t = math.radians(self.axis_tilt_deg)
        x0, z0 = self.axis_origin
        u = np.asarray(u, float)
        v = np.asarray(v, float)
        return x0 + u * math.cos(t) + v * math.sin(t), z0 + v * math.cos(t) - u * math.sin(t)


def shaded_run_options(diameter_px, limb_sigma_px):
    """:func:`~geomtrack.segment.row_runs` options for shaded (front-lit) filaments:
    each edge is the limb of a fitted model of a round filament's shaded profile
    (:func:`~geomtrack.segment.limb_edges`), blurred by ``limb_sigma_px``.

    The half-level crossing is the edge of a flat silhouette only: a bright
    filament lit from the front has a shadow-side rim at or below the
    background's level, and the crossing then lies a quarter of the diameter
    inside. :func:`find_view` still compares the first frame's width with the
    stretched diameter and flags a disagreement ("suspect").
    """
    return dict(min_width_px=SHADED_MIN_WIDTH_SHARE * diameter_px,
                limb_sigma_px=float(limb_sigma_px), limb_diameter_px=float(diameter_px))


def band_limb_offsets(n, rows, left, right, *, sigma_px, diameter_px,
                      sample=LIMB_SAMPLE_ROWS, cast_shadows=True, segment=False):
    """Shift from each band edge's half-level crossing to its fitted limb, px.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image.
    rows : (M,) ndarray of int
    left, right : (M, k) ndarray of float, px
        Half-level edges of the k bands on each of the rows.
    sigma_px, diameter_px : float
        Blur and expected diameter (:func:`geomtrack.segment.limb_edges`).
    cast_shadows : bool
        Whether a plateau beside a band can be a cast shadow
        (:func:`geomtrack.segment.limb_edges`; False for bright filaments).
    sample : int
        Rows fitted (evenly spread over ``rows``).
    segment : bool
        The rows are one straight segment of each band. Where an edge's
        crossing wanders about its limb (the sampled shifts scatter by more than
        the blur ``sigma_px``), that edge is put on the line through its fitted
        limbs instead.

    Returns
    -------
    off_left, off_right : (k,) or (M, k) ndarray of float, px
        Median shift of each band's left and right edge (add to the crossings);
        per row, (M, k), where an edge was put on its limbs' line.

    Notes
    -----
    A straight filament's shading does not change along it, so the shift from
    the half-level crossing to the limb is one number per band edge: fitting
    the limb model on a sample of rows and shifting every row's crossing by the
    median costs a small share of fitting every row, and its precision is that
    of the median over the sample.
    """
    rows = np.asarray(rows)
    k = left.shape[1]
    if rows.size == 0:
        return np.zeros(k), np.zeros(k)
    pick = np.unique(np.linspace(0, rows.size - 1, min(sample, rows.size)).astype(int))
    r = np.repeat(rows[pick], k)
    lf, rt = left[pick].ravel(), right[pick].ravel()
    gap = np.full(lf.shape, np.inf)
    if k > 1:
        g = (left[pick][:, 1:] - right[pick][:, :-1])
        gl = np.concatenate([np.full((pick.size, 1), np.inf), g], axis=1).ravel()
        gr = np.concatenate([g, np.full((pick.size, 1), np.inf)], axis=1).ravel()
    else:
        gl = gr = gap
    fl, fr = limb_edges(n, r, lf, rt, sigma_px=sigma_px, diameter_px=diameter_px,
                        gap_left=0.5 * gl, gap_right=0.5 * gr, cast_shadows=cast_shadows)
    out = []
    for limbs, crossings, edges in ((fl, lf, left), (fr, rt, right)):
        d = (limbs - crossings).reshape(-1, k)
        off = np.median(d, axis=0)
        spread = 1.4826 * np.median(np.abs(d - off), axis=0)
        jumpy = segment & (spread > sigma_px) & (pick.size >= MIN_FILAMENT_ROWS)
        if jumpy.any():
            # A bright filament's shaded side near the half level (a large
            # diameter, photon noise) puts the crossing at the terminator on some
            # rows and at the limb on others: 19 or 29 px runs of a band 38 px
            # across at 16 px/mm, whose widths then came out bimodal with one
            # shift (a median 21 % narrow). The limb itself is a straight line.
            off = np.broadcast_to(off, edges.shape).copy()
            limbs = limbs.reshape(-1, k)
            for j in np.flatnonzero(jumpy):
                a, b = robust_line(rows[pick].astype(float), limbs[:, j])[:2]
                off[:, j] = a + b * rows - edges[:, j]
        out.append(off)
    return out[0], out[1]


def limb_sigma_in(view, *, downsample=1, smooth_px=1.0, resampled=False):
    """Blur sigma (px of an image downsampled by ``downsample`` and smoothed by
    ``smooth_px``) of the view's edges: the optics' blur scaled, plus the pixel
    box (1/12 px^2) and the smoothing, added in quadrature; with ``resampled``
    (a tilted axis: :func:`deskew` interpolates, :func:`deskew_resamples`), the
    bilinear interpolation's :data:`BILINEAR_VAR` too.

    The view fits the first frame's limbs and blur on the frame as it is; the
    frames are measured resampled, and a limb model blurred less than the
    resampled edges puts shaded limbs outwards (a dark front-lit pair at 5 px/mm
    tilted by 1 to 8 degrees: R from the straight bands 2.5 % wider than
    untilted before the interpolation was counted, ``tests/test_measure.py``)."""
    var = (view.psf_sigma_px / downsample) ** 2 + PIXEL_BOX_VAR + smooth_px ** 2
    if resampled:
        var += BILINEAR_VAR / downsample ** 2
    return math.sqrt(var)


def _psf_of(edge_sigma_px, smooth_px):
    """The optics' blur (px) in an edge blurred by ``edge_sigma_px``: what is left
    without the pixel box and the smoothing (the inverse of :func:`limb_sigma_in`)."""
    return math.sqrt(max(edge_sigma_px ** 2 - PIXEL_BOX_VAR - smooth_px ** 2, 0.0))


def deskew_resamples(view, *, v_range):
    """Whether :func:`deskew` interpolates the frame for ``v_range`` (a tilted axis)
    rather than cropping it on whole pixels."""
    t = math.radians(view.axis_tilt_deg)
    return abs(math.tan(t)) * max(v_range[1] - v_range[0], 2 * view.half_width_px) \
        >= WHOLE_PIXEL_CROP_PX


def _weighted_line(x, y, w):
    """Weighted least squares about the weighted mean of x: (coef, A, M, xm)."""
    xm = np.average(x, weights=w)
    A = np.column_stack([np.ones_like(x), x - xm])
    AtW = A.T * w
    M = AtW @ A
    return np.linalg.solve(M, AtW @ y), A, M, xm


#: Sokal's window for the integrated correlation time: the sum of the residuals'
#: autocorrelations stops at the first lag M >= CORRELATION_WINDOW * tau(M).
CORRELATION_WINDOW = 5.0
#: Fewer residuals than this give an autocorrelation that is mostly its own noise:
#: the correlation time is taken as 1 (independent rows) rather than estimated.
CORRELATION_MIN_RESIDUALS = 8


def correlation_time(res):
    """Integrated autocorrelation time of a residual sequence (>= 1).

    Parameters
    ----------
    res : (N,) ndarray of float
        Residuals in the order of the fit's variable (rows along the axis).

    Returns
    -------
    tau : float
        ``1 + 2 sum_k rho_k`` over lags up to Sokal's automatic window; the
        variance of a mean (or of a fitted coefficient) of correlated residuals
        is ``tau`` times that of independent ones. Clipped below at 1: an
        anticorrelation is not trusted to shrink an error bar.

    Notes
    -----
    Neighbouring rows share the blur, the pixel grid's phase and the shading: their
    edge errors are correlated over several rows, so the residual variance over
    N rows overstates the information by about tau.
    """
    r = np.asarray(res, float)
    r = r[np.isfinite(r)]
    n = r.size
    if n < CORRELATION_MIN_RESIDUALS:
        return 1.0
    r = r - r.mean()
    f = np.fft.rfft(r, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    if not ac[0] > 0:
        return 1.0
    rho = ac / ac[0]
    tau = 1.0
    for m in range(1, n // 2):
        tau += 2.0 * rho[m]
        if m >= CORRELATION_WINDOW * tau:
            break
    return float(max(tau, 1.0))


def robust_line(x, y, *, w=None, clip=3.5, iters=4):
    """Weighted least-squares line y = a + b x with iterative outlier rejection.

    Parameters
    ----------
    x, y : (N,) ndarray of float
    w : (N,) ndarray of float, optional
        Weights (inverse variances up to a common factor).
    clip : float
        Points further than ``clip`` robust standard deviations (1.4826 MAD) are
        dropped at each iteration.

    Returns
    -------
    a, b : float
    cov : (2, 2) ndarray
        Covariance of (a, b) scaled by the residual variance and by the
        residuals' correlation time along x (:func:`correlation_time`).
    keep : (N,) ndarray of bool
        Points used in the final fit.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    w = np.ones_like(x) if w is None else np.asarray(w, float)
    keep = np.isfinite(x) & np.isfinite(y) & (w > 0)
    if keep.sum() < 3:
        raise MeasureError(f"a line fit needs at least 3 points, got {int(keep.sum())}")
    for _ in range(iters):
        coef, _, _, xm = _weighted_line(x[keep], y[keep], w[keep])
        res = y - (coef[0] + coef[1] * (x - xm))
        scale = 1.4826 * np.median(np.abs(res[keep])) + 1e-12
        new = keep & (np.abs(res) <= clip * scale * np.sqrt(np.max(w) / np.maximum(w, 1e-300)))
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
    xs, ys, ws = x[keep], y[keep], w[keep]
    coef, A, M, xm = _weighted_line(xs, ys, ws)
    res = ys - A @ coef
    dof = max(len(xs) - 2, 1)
    s2 = float(np.sum(ws * res ** 2) / dof)
    s2 *= correlation_time((np.sqrt(ws) * res)[np.argsort(xs, kind="stable")])
    cov_c = np.linalg.inv(M) * s2
    # back from the centred parametrisation: a = c0 - c1 xm
    J = np.array([[1.0, -xm], [0.0, 1.0]])
    cov = J @ cov_c @ J.T
    return float(coef[0] - coef[1] * xm), float(coef[1]), cov, keep


def _frame_grey(image, view):
    """A frame as ``view`` measures it: colour in its channel, and the integer levels
    of an sRGB camera decoded to light (floats are light already: what
    :meth:`geomtrack.frames.FrameSource.grey` gives with the view's tone). A
    stand-in view without these fields is linear luma."""
    image = np.asarray(image)
    return to_grey(image, **_grey_args(view)) if _converted(image, view) else image


def _converted(image, view):
    """Whether :func:`_frame_grey` converts ``image`` (colour, or integer levels
    of an sRGB camera) rather than taking it as it is."""
    return image.ndim == 3 or (_grey_args(view)["tone"] != "linear"
                               and image.dtype.kind in "iu")


def deskew(gray, view, *, v_range, downsample=1, row_step=1):
    """Resample the image on the axis grid: rows along v, columns along u.

    Parameters
    ----------
    gray : (H, W) or (H, W, 3) ndarray
        Any dtype :func:`geomtrack.segment.as_gray` accepts: only the region of
        interest is converted to float, which keeps the cost of a large frame low.
        A colour frame (RGB) is taken in ``view.channel``.
    view : View
    v_range : (float, float)
        Axial range (px from the fixed clamp plane) to keep.
    downsample : int
        Output pixel = ``downsample`` input pixels (INTER_AREA averaging).
    row_step : int
        Keep every ``row_step``-th row (rows are independent cuts across the axis,
        so skipping some costs only their share of the averaging).

    Returns
    -------
    roi : (h, w) ndarray of float32, grey levels scaled to [0, 1]
        Output pixel (c, r) sits at u = u0 + c * downsample,
        v = v0 + r * downsample * row_step.
    u0, v0 : float, px

    Notes
    -----
    Without tilt this is a crop (no interpolation); with a tilt, one
    ``cv2.warpAffine`` (bilinear) makes the axis vertical so that every row of the
    result is a cut across the axis.
    """
    t = math.radians(view.axis_tilt_deg)
    x0, z0 = view.axis_origin
    hw = view.half_width_px
    v_lo, v_hi = v_range
    gray = np.asarray(gray)
    H, W = gray.shape[:2]
    # Colour, and an sRGB camera's levels, are converted pixel by pixel: only
    # the pixels the region needs are (the whole of a 9.6-megapixel frame
    # decoded cost more than the rest of the frame's measurement)
    convert = _converted(gray, view)
    if not convert and gray.dtype not in (np.uint8, np.uint16, np.float32):
        gray = as_gray(gray)
    if not deskew_resamples(view, v_range=v_range):
        # A crop on whole pixels: u, v offsets keep the fraction of the axis position.
        c0 = max(0, int(math.floor(x0 - hw)))
        c1 = min(W, int(math.ceil(x0 + hw)) + 1)
        r0 = max(0, int(math.floor(z0 + v_lo)))
        r1 = min(H, int(math.ceil(z0 + v_hi)) + 1)
        roi = gray[r0:r1:row_step, c0:c1]
        if convert:
            roi = _frame_grey(roi, view)
        u0, v0 = c0 - x0, r0 - z0
    else:
        n_u = int(math.ceil(2 * hw)) + 1
        n_v = int(math.ceil((v_hi - v_lo) / row_step)) + 1
        u0, v0 = -float(int(math.ceil(hw))), float(math.floor(v_lo))
        c, s = math.cos(t), math.sin(t)
        # output (cc, rr) -> u = u0 + cc, v = v0 + row_step rr -> image (col, row)
        M = np.array([[c, s * row_step, x0 + u0 * c + v0 * s],
                      [-s, c * row_step, z0 + v0 * c - u0 * s]], dtype=np.float64)
        if convert:
            # the source pixels the output grid reaches (bilinear: one more on
            # each side), converted, with the map shifted onto them
            cc = np.array([0, n_u - 1, 0, n_u - 1], float)
            rr = np.array([0, 0, n_v - 1, n_v - 1], float)
            xs = M[0, 0] * cc + M[0, 1] * rr + M[0, 2]
            ys = M[1, 0] * cc + M[1, 1] * rr + M[1, 2]
            bx0 = min(max(int(math.floor(xs.min())) - 2, 0), W - 1)
            by0 = min(max(int(math.floor(ys.min())) - 2, 0), H - 1)
            bx1 = max(min(int(math.ceil(xs.max())) + 3, W), bx0 + 1)
            by1 = max(min(int(math.ceil(ys.max())) + 3, H), by0 + 1)
            gray = _frame_grey(gray[by0:by1, bx0:bx1], view)
            M[0, 2] -= bx0
            M[1, 2] -= by0
        roi = cv2.warpAffine(gray, M, (n_u, n_v), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                             borderMode=cv2.BORDER_REPLICATE)
    if roi.size == 0:
        raise MeasureError("the region around the axis lies outside the image")
    roi = as_gray(roi)
    if downsample > 1:
        # whole blocks only: resizing h rows to h // d rows when d does not divide h
        # stretches the grid (by up to d - 1 rows over the image), and z with it
        h, w = roi.shape
        h, w = h - h % downsample, w - w % downsample
        roi = cv2.resize(roi[:h, :w], (w // downsample, h // downsample),
                         interpolation=cv2.INTER_AREA)
        # output pixel k averages input k*d .. k*d + d - 1: its centre is (d - 1)/2 further
        u0 += (downsample - 1) / 2
        v0 += (downsample - 1) / 2 * row_step
    return np.ascontiguousarray(roi), float(u0), float(v0)


def _coarse(gray):
    """Polarity, a coarse mask and its scale factor on a ~1 MP copy."""
    H, W = gray.shape
    f = max(1, int(round(math.sqrt(H * W / COARSE_PIXELS))))
    small = cv2.resize(gray, (W // f, H // f), interpolation=cv2.INTER_AREA) if f > 1 else gray
    # a light smoothing first: at a few % contrast the noise would cut the mask
    # into specks and the bands into pieces
    small = cv2.GaussianBlur(small, (0, 0), COARSE_SMOOTH_PX)
    t = otsu_level(small.ravel()[:: max(1, small.size // OTSU_SAMPLE_PIXELS)])
    dark = small < t
    # the filaments and clamps are the minority of the picture
    polarity = "dark" if dark.mean() < 0.5 else "bright"
    mask = dark if polarity == "dark" else ~dark
    return polarity, mask, f


def _pair_on_rows(runs, ratio, *, max_runs=PAIR_MAX_RUNS, axis=None):
    """On every row, the two runs that look most like the pair's two bands.

    Parameters
    ----------
    runs : RowRuns
    ratio : float
        Largest centre-to-centre separation over band width, W / D (the scene's).
    axis : (float, float), optional
        A first estimate of the axis, column = a + b row: pairs centred on it
        are preferred.

    Returns
    -------
    rows : (M,) ndarray of int
    i, j : (M,) ndarray of int
        Indices (into the run arrays) of the left and right band on each row.

    Notes
    -----
    The pair is what the scene says it is: two bands of about the same width,
    their centres W apart, W / D their widths. Every pair of runs on a row is
    scored by how far (in log) its width ratio is from 1 (and by its midpoint's
    distance from ``axis``), among the pairs whose separation lies between one
    width and ``ratio`` widths (within :data:`PAIR_RATIO_TOL`); the best wins. Other
    objects (a ruler, a cable, a label, texture specks) rarely make such a pair,
    and :func:`_consistent_pair` then keeps only the pairs on one straight axis.
    """
    cnt = runs.count
    rows = np.flatnonzero((cnt >= 2) & (cnt <= max_runs))
    if rows.size == 0:
        e = np.empty(0, int)
        return e, e, e
    k = cnt[rows]
    first = runs.first[rows]
    best = np.full(rows.size, np.inf)
    bi = np.zeros(rows.size, int)
    bj = np.zeros(rows.size, int)
    c = 0.5 * (runs.left + runs.right)
    w = runs.width
    for a in range(max_runs - 1):
        for b in range(a + 1, max_runs):
            ok = b < k
            if not ok.any():
                continue
            ia, ib = first[ok] + a, first[ok] + b
            wa, wb = w[ia], w[ib]
            sep = c[ib] - c[ia]
            wm = 0.5 * (wa + wb)
            wterm = np.abs(np.log(np.maximum(wa, 1e-9) / np.maximum(wb, 1e-9)))
            # the bands are at most W apart (|s(z)| <= W/2 at any twist: a first
            # frame past 90 degrees has them crossing in projection)
            score = np.where((wterm < math.log(PAIR_RATIO_TOL))
                             & (sep < ratio * PAIR_SEPARATION_TOL * wm) & (sep > wm), wterm,
                             np.inf)
            if axis is not None:
                mid = 0.5 * (c[ia] + c[ib])
                score = score + np.abs(mid - (axis[0] + axis[1] * runs.row[ia])) / wm
            idx = np.flatnonzero(ok)
            better = score < best[idx]
            best[idx[better]] = score[better]
            bi[idx[better]] = ia[better]
            bj[idx[better]] = ib[better]
    keep = np.isfinite(best)
    return rows[keep], bi[keep], bj[keep]


def _pair_middle(runs, i, j):
    """The middle between the bands ``i`` and ``j`` of ``runs`` on their rows (px)."""
    return 0.25 * (runs.left[i] + runs.right[i] + runs.left[j] + runs.right[j])


def _consistent_pair(runs, rows, i, j):
    """The pairs of :func:`_pair_on_rows` that lie on one straight axis with one
    width: the line through the most midpoints (:func:`_axis_consensus`), refined by
    a robust line through those, and a robust width; returns a mask over ``rows``.

    A least-squares start would not do: an object beside one band (a ruler's
    edge as wide as a filament) wins the rows where it pairs as well as the other
    band does, and those midpoints lie on a second line, half a separation away,
    that pulls a fit through all of them between the two."""
    if rows.size < 3:
        return np.zeros(rows.size, bool)
    mid = _pair_middle(runs, i, j)
    wm = 0.5 * (runs.width[i] + runs.width[j])
    w0 = float(np.median(wm))
    tol = max(PAIR_AXIS_TOL_SHARE * w0, 2.0)
    keep = _axis_consensus(rows.astype(float), mid, tol)
    try:
        a, b, _, _ = robust_line(rows[keep].astype(float), mid[keep])
    except MeasureError:
        return np.zeros(rows.size, bool)
    near = np.abs(mid - (a + b * rows)) < tol
    return near & (np.abs(np.log(wm / w0)) < math.log(PAIR_RATIO_TOL))


def _axis_consensus(x, y, tol):
    """The points within ``tol`` of the line through two of them that has the most
    such points (a deterministic RANSAC over :data:`AXIS_CONSENSUS_POINTS` points
    spread evenly in order); a mask over ``x``."""
    n = x.size
    pick = np.unique(np.linspace(0, n - 1, min(n, AXIS_CONSENSUS_POINTS)).round().astype(int))
    p, q = np.triu_indices(pick.size, 1)
    p, q = pick[p], pick[q]
    ok = x[q] != x[p]
    if not ok.any():
        return np.ones(n, bool)
    p, q = p[ok], q[ok]
    b = (y[q] - y[p]) / (x[q] - x[p])
    a = y[p] - b * x[p]
    best = None
    for k in range(a.size):
        inl = np.abs(y - (a[k] + b[k] * x)) < tol
        if best is None or inl.sum() > best.sum():
            best = inl
    return best


#: A pair whose separation over its width at the fixed clamp is within this factor
#: of the scene's W / D is the pair (two strips of one filament are 5 to 8 times
#: off; a shading or tone error moves a width by percents). Beyond it the reading
#: on runs merged across highlights is tried, and taken where it agrees
#: ``HIGHLIGHT_PREFERENCE`` times better; a frame on its side is recognised by
#: its columns agreeing within it.
SEPARATION_FACTOR, HIGHLIGHT_PREFERENCE = 2.0, 1.25
#: Share of the pair's rows, nearest the fixed clamp (the top), over which its
#: separation over its width is compared with W / D: there it is W / D at any
#: twist, where lower down twisted bands converge.
SEPARATION_TOP_SHARE = 0.1


def _separation_misfit(runs, rows, i, j, ratio):
    """|log| of the pair's separation over its width on its rows nearest the fixed
    clamp (the median over the top :data:`SEPARATION_TOP_SHARE` of them) against
    the scene's W / D; inf for no pair. A close-up without the clamps has no
    such rows: its twisted bands may agree with W / D nowhere."""
    if rows.size < MIN_VIEW_ROWS:
        return math.inf
    top = np.argsort(rows, kind="stable")[:max(MIN_VIEW_ROWS, int(SEPARATION_TOP_SHARE * rows.size))]
    i, j = i[top], j[top]
    c = 0.5 * (runs.left + runs.right)
    r = (c[j] - c[i]) / (0.5 * (runs.width[i] + runs.width[j]))
    return abs(math.log(max(float(np.median(r)), 1e-9) / ratio))


def _select_pair(runs, ratio):
    """The pair's two bands on the rows that show them: :func:`_pair_on_rows`,
    the axis through the consistent pairs, then the pairs nearest that axis.

    Returns
    -------
    rows, i, j : (M,) ndarray of int
    """
    rows, i, j = _pair_on_rows(runs, ratio)
    good = _consistent_pair(runs, rows, i, j)
    if good.sum() >= 3:
        mid = _pair_middle(runs, i, j)
        a, b, _, _ = robust_line(rows[good].astype(float), mid[good])
        rows, i, j = _pair_on_rows(runs, ratio, axis=(a, b))
        good = _consistent_pair(runs, rows, i, j)
    return rows[good], i[good], j[good]


def _coarse_axis(runs, prow, pi, pj, in_contact, col_off):
    """The twist axis on the coarse mask, (a, b, h): its column a + b row less
    ``col_off`` (the columns cut off the mask's left), through the middles of the
    pair's bands (or of the one silhouette in contact from the start), and h the
    bands' largest half separation (the silhouette's half width); None where too
    few rows show it."""
    if in_contact:
        rows, si = _single_on_rows(runs)
        mid = 0.5 * (runs.left[si] + runs.right[si])
        # (the rows nearest the centre include the blocks' own: the median is the
        # silhouette's)
        half = float(np.median(0.5 * runs.width[si])) if si.size else 0.0
    else:
        rows = prow
        mid = _pair_middle(runs, pi, pj)
        # the largest (at the fixed clamp), short of a row paired wrongly
        hs = 0.25 * (runs.left[pj] + runs.right[pj] - runs.left[pi] - runs.right[pi])
        half = float(np.percentile(hs, 95)) if hs.size else 0.0
    if rows.size < 3:
        return None
    a, b, _, _ = robust_line(rows.astype(float), mid)
    return a - col_off, b, half


def _single_on_rows(runs, *, centre=None):
    """On every row, the run nearest ``centre`` (a column; default the median of
    all run centres weighted by width): for a pair in contact from the start.

    Returns
    -------
    rows, i : (M,) ndarray of int
    """
    rows = np.flatnonzero(runs.count >= 1)
    if rows.size == 0:
        e = np.empty(0, int)
        return e, e
    c = 0.5 * (runs.left + runs.right)
    if centre is None:
        centre = float(np.median(c))
    # the run per row nearest the centre
    d = np.abs(c - centre)
    order = np.lexsort((d, runs.row))
    r_sorted = runs.row[order]
    first = np.concatenate([[True], r_sorted[1:] != r_sorted[:-1]])
    pick = order[first]
    return runs.row[pick], pick


def _clamp_rows(mask, f, wide, axis=None):
    """Coarse rows (full-resolution units) of the fixed and turned clamp faces, or None.

    A clamp block holds both filaments, so it reaches in between them: with
    ``axis`` (a, b, h: the axis' column a + b row in ``mask``'s coarse units, and
    the bands' half separation at its largest), a wide run counts only where it overlaps
    the columns within h of the axis. A ruler as dark as the blocks beside the
    pair, parallel to a tilted axis, lies inside the pair's columns on many rows,
    and taken for a block there it put the fixed face below the turned one. (A
    block's corner next to a tilted face still overlaps them, and stays its
    extreme row.)"""
    runs = row_runs(mask.astype(np.float32), min_width_px=2)
    H = mask.shape[0]
    wide_row = np.zeros(H, bool)
    blk = runs.width > wide
    if axis is not None:
        col = axis[0] + axis[1] * runs.row
        blk &= (runs.right >= col - axis[2]) & (runs.left <= col + axis[2])
    wide_row[runs.row[blk]] = True
    rows = np.flatnonzero(wide_row)
    if rows.size == 0:
        return None, None, runs
    top = rows[rows < H / 2]
    bot = rows[rows >= H / 2]
    z0 = (top.max() + 1) * f if top.size else None
    zL = bot.min() * f if bot.size else None
    return z0, zL, runs


def _face_row(gray, col, row_guess, strips, window, polarity, *, psf_sigma_px, slope=0.0,
              along_axis=False):
    """Sub-pixel row of a clamp face near ``row_guess``.

    The grey profile along rows, averaged over the column strips ``strips``
    (offsets (lo, hi) from the axis column ``col``, used symmetrically on both
    sides so that a tilted face is found where it crosses the axis), crosses
    half-way between its two plateaus at the face. Where the step is wider than
    a face in focus can be (a clamp's cast shadow on the backdrop beside it), the
    face is the step of the camera's own blur nearest the clamp
    (:func:`_face_beside_shadow`).

    Parameters
    ----------
    gray : (H, W) ndarray
    col, row_guess : float
        The axis' column on the coarse face row, and that row, px.
    strips : list of (float, float)
    window : float
        Rows searched on either side of ``row_guess``.
    polarity : {"dark", "bright"}
    psf_sigma_px : float
        The camera's blur (Gaussian sigma, px), from the filaments' edges.
    slope : float
        The axis' columns per row (its tilt's tangent). A face square to a tilted
        axis crosses the averaged columns at rows ``slope * offset`` apart: each
        column's profile is read along the face, so that their mean is the
        face's step, as sharp as the optics make it.
    along_axis : bool
        Read each strip down along the tilted axis rather than down its image
        column (see the code); the row returned is then where the face meets the
        axis directly.
    """
    H, W = gray.shape
    r0 = max(0, int(row_guess - window))
    r1 = min(H, int(row_guess + window) + 1)
    # the columns of every strip on both sides, as one set (a load-mode frame's
    # strips are single columns, about 900 of them at 20 px/mm)
    st = np.asarray(strips, dtype=np.float64).reshape(-1, 2)
    ends = np.sort(np.concatenate([col - st, col + st]), axis=1)          # (2S, 2)
    first = np.maximum(np.rint(ends[:, 0]).astype(np.int64), 0)
    stop = np.minimum(np.rint(ends[:, 1]).astype(np.int64) + 1, W)
    live = stop > first
    mark = np.zeros(W + 1, np.int64)
    np.add.at(mark, first[live], 1)
    np.add.at(mark, stop[live], -1)
    cols = np.flatnonzero(np.cumsum(mark[:W]) > 0)
    if r1 - r0 < FACE_MIN_ROWS or cols.size < 1:
        raise MeasureError(f"clamp face near row {row_guess:.0f} is too close to the image border")
    if slope and along_axis:
        # The sliding clamp's block turns, and its sides run along the axis: each
        # strip is read on a grid square to the axis, across along the face and
        # down along the axis (the sample k rows down is slope k columns over), so
        # that a column near the block's side stays on one side of it. Read down an
        # image column it crosses the side, and where the turned block is edge on
        # (load_short tilted 15 degrees, 1350 degrees) the ramp took the half-level
        # crossing 16 px off. Sample k meets the axis at row r0 + k. (The first
        # frame's faces keep the reading below: through a lens, read this way the
        # turned block's face moved to another edge, front_perspective_tilt's by
        # 3.6 px, and its L_B by 0.6 mm.)
        k = np.arange(r0, r1, dtype=np.float64)[:, None]
        rr = np.clip(k - slope * (cols - col)[None, :], 0, H - 1)
        cc = np.clip(cols[None, :] + slope * (k - row_guess), 0, W - 1)
        i0 = np.minimum(np.floor(rr).astype(np.int64), H - 2)
        j0 = np.minimum(np.floor(cc).astype(np.int64), max(W - 2, 0))
        f, e = rr - i0, cc - j0
        g = gray.astype(np.float64, copy=False)
        j1 = np.minimum(j0 + 1, W - 1)
        p = ((1 - f) * ((1 - e) * g[i0, j0] + e * g[i0, j1])
             + f * ((1 - e) * g[i0 + 1, j0] + e * g[i0 + 1, j1])).mean(axis=1)
    elif slope:
        # a face square to a tilted axis lies at rows - slope * (column offset):
        # each column is read along the face (linear interpolation along rows), so
        # the averaged step is the face's own, not spread over the offsets' rows
        rr = np.arange(r0, r1, dtype=np.float64)[:, None] - slope * (cols - col)[None, :]
        rr = np.clip(rr, 0, H - 1)
        i0 = np.minimum(np.floor(rr).astype(np.int64), H - 2)
        f = rr - i0
        g = gray.astype(np.float64, copy=False)
        p = ((1 - f) * g[i0, cols[None, :]] + f * g[i0 + 1, cols[None, :]]).mean(axis=1)
    else:
        p = gray[r0:r1][:, cols].mean(axis=1).astype(np.float64)
    if polarity == "bright":
        p = -p
    n = len(p)
    q = max(2, n // FACE_LEVEL_PARTS)
    lo_side, hi_side = np.median(p[:q]), np.median(p[-q:])
    half = 0.5 * (lo_side + hi_side)
    s = np.sign(p - half)
    cross = np.flatnonzero(s[:-1] * s[1:] <= 0)
    if cross.size == 0 or abs(hi_side - lo_side) < FACE_MIN_STEP:
        raise MeasureError(f"no clamp face found near row {row_guess:.0f}")
    # the crossing nearest the guess
    k = cross[np.argmin(np.abs(cross + r0 - row_guess))]
    a, b = p[k], p[k + 1]
    frac = (half - a) / (b - a) if b != a else 0.5
    row = r0 + k + frac
    # the clamp is the darker side once the polarity is undone
    clamp_first = lo_side < hi_side
    beside = _face_beside_shadow(p if clamp_first else p[::-1], psf_sigma_px)
    if beside is not None:
        row = r0 + (beside if clamp_first else n - 1 - beside)
    if along_axis:
        return row
    # the step is the face line through (col, row), which meets the axis
    # (through (col, row_guess), slope columns per row) slope^2 (row - row_guess)
    # / (1 + slope^2) nearer the guess: 5 px at 15 degrees, 70 px from the guess
    return (row + slope * slope * row_guess) / (1 + slope * slope)


#: Clamp faces beside a cast shadow. A clamp face in focus is a step as wide as
#: the camera's blur (with the pixel's box); the penumbra of a shadow the clamp
#: casts on the backdrop is wider (the lamp's size, the backdrop's distance), and
#: where it adjoins the face the half level falls in the penumbra.
#: The face step of the two-step model may be this much narrower or wider than the
#: camera's blur (a face seen slightly tilted, a blur that is not Gaussian); a
#: fitted face outside the range is not a face in focus and the half level stays.
#: A whole step (amplitude over the steepest slope) wider than the upper bound is
#: therefore not one face in focus, and the two steps are tried.
FACE_WIDTH_RANGE = (0.5, 1.5)
FACE_SOFT_WIDTHS = FACE_WIDTH_RANGE[1]
#: The two-step model must beat one step by this F ratio (3 more parameters; at
#: 40 rows, a chance of about 1e-5 for a single step with Gaussian noise).
FACE_SHADOW_F = 10.0


def _face_beside_shadow(p, psf_sigma_px):
    """The face's index in a clamp-first profile beside a soft shadow, or None.

    Parameters
    ----------
    p : (n,) ndarray
        The face profile from the clamp's plateau (low) to the backdrop (high).
    psf_sigma_px : float
        The camera's blur, px.

    Returns
    -------
    float or None
        Sub-pixel index of the face: the sharp step (the camera's width) of a fit of
        two blurred steps, the other one wider and on the backdrop's side; None
        where the profile is one step as sharp as a face in focus, or where the
        two steps do not fit markedly better than one.
    """
    n = len(p)
    q = max(2, n // FACE_LEVEL_PARTS)
    lo, hi = float(np.median(p[:q])), float(np.median(p[-q:]))
    amp = hi - lo
    sig = math.sqrt(psf_sigma_px ** 2 + PIXEL_BOX_VAR)
    slope = float(np.max(np.diff(p)))
    if amp <= 0 or slope <= 0:
        return None
    # the step's width: a Gaussian-blurred step of this amplitude and slope
    w_mid = amp / (slope * math.sqrt(2 * math.pi))
    if w_mid <= FACE_SOFT_WIDTHS * sig:
        return None
    from scipy.optimize import least_squares
    from scipy.special import ndtr

    r = np.arange(n, dtype=np.float64)
    mid = float(np.argmin(np.abs(p - 0.5 * (lo + hi))))

    def one(x):
        return x[0] + x[1] * ndtr((r - x[2]) / math.exp(x[3])) - p

    def two(x):
        return (x[0] + x[1] * ndtr((r - x[2]) / (sig * math.exp(x[3])))
                + x[4] * ndtr((r - x[5]) / math.exp(x[6])) - p)

    cost1 = 2 * least_squares(one, [lo, amp, mid, math.log(w_mid)]).cost
    lw = math.log(FACE_WIDTH_RANGE[0]), math.log(FACE_WIDTH_RANGE[1])
    lb = [-np.inf, -np.inf, 0.0, lw[0], -np.inf, 0.0, math.log(sig)]
    ub = [np.inf, np.inf, n - 1.0, lw[1], np.inf, n - 1.0, math.log(n)]
    best = None
    # the face somewhere on the clamp's side of the half level, a share of the step,
    # or at the steepest slope (the sharp step is steeper than any penumbra, which
    # may hold the half level many face widths away)
    faces = [mid - back * w_mid for back in FACE_START_BACK_WIDTHS]
    faces.append(float(np.argmax(np.diff(p))) + 0.5)
    for share in FACE_START_SHARES:
        for face in faces:
            x0 = np.clip([lo, share * amp, face, 0.0, (1 - share) * amp,
                          mid + FACE_START_SHADOW_OFFSET * w_mid,
                          math.log(max(w_mid, FACE_START_SHADOW_SIGMAS * sig))], lb, ub)
            fit = least_squares(two, x0, bounds=(lb, ub))
            if best is None or fit.cost < best.cost:
                best = fit
    x = best.x
    cost2 = 2 * best.cost
    w_face, w_soft = sig * math.exp(x[3]), math.exp(x[6])
    F = (cost1 - cost2) / 3 / max(cost2 / max(n - 7, 1), 1e-300)
    ok = (F > FACE_SHADOW_F and x[1] > 0 and x[4] > 0 and x[2] < x[5] and w_soft > w_face
          and lw[0] + 1e-6 < x[3] < lw[1] - 1e-6)
    return float(x[2]) if ok else None


def _scale_source(calib):
    """Which estimate the image's own scale is (the doubt about a given scale is
    then the diameter check's, not repeated as a clamp-separation one)."""
    return "px_per_mm_from_W" if "px_per_mm_from_W" in calib else (
        "px_per_mm_from_outer_width" if "px_per_mm_from_outer_width" in calib
        else "px_per_mm_from_diameter")


def find_view(image, scene, *, px_per_mm=None, options=None):
    """Find the axis, the clamps and the scale on the first frame of a sequence.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray
        The first frame (theta = ``scene.twist.start_deg``, before contact or with
        W ~ D0); a colour frame in RGB order is measured in the channel (or luma)
        where its pair stands out most (``View.channel``).
    scene : geomtrack.scene.Scene
    px_per_mm : float, optional
        Scale to use; default ``scene.camera.px_per_mm``; when neither is given the
        scale is self-calibrated from W.
    options : ViewOptions, optional
        (or a ``MeasureOptions``, whose ``view`` is used)

    Returns
    -------
    View

    Raises
    ------
    MeasureError
        No filament, no pair of bands, or clamps that cannot be located.
    TypeError
        ``scene`` is not a Scene, ``px_per_mm`` not a number (or None), or
        ``options`` neither a ViewOptions nor a MeasureOptions.

    Warns
    -----
    UserWarning
        The self-calibration estimates from W and from the diameter disagree by
        more than ``options.disagreement_warn``; or a given px_per_mm differs
        from the image's own from W by more than that (above
        :data:`SUSPECT_SCALE_SHARE` every frame is also suspect).
    """
    opt = ViewOptions() if options is None else options
    if not isinstance(opt, ViewOptions) and isinstance(getattr(opt, "view", None), ViewOptions):
        opt = opt.view      # a MeasureOptions carries the view options
    if not isinstance(opt, ViewOptions):
        raise wrong_type("options", opt, "a ViewOptions (or a MeasureOptions)")
    if not isinstance(scene, Scene):
        raise wrong_type("scene", scene, "a geomtrack.Scene (from geomtrack.load_scene)")
    if px_per_mm is not None:
        check_real("px_per_mm", px_per_mm, "a scale in px/mm, or None")
    theta0 = float(scene.twist.start_deg) if scene.twist.angles_from_csv is None \
        else float(scene.twist.angles_from_csv[0])
    Rmm = stretched_radius_mm(scene, theta0)
    given = px_per_mm if px_per_mm is not None else scene.camera.px_per_mm
    if given is not None and not (given > 0 and math.isfinite(given)):
        raise MeasureError(f"px_per_mm = {given!r}: expected a positive scale")
    args = dict(given=given, Rmm=Rmm, theta0=theta0)
    if opt.clamps != "auto":
        return _find_view(image, scene, px_per_mm, opt, **args)
    # A first try may read the faces where the bands end: its warnings wait
    # until it is kept
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            view = _find_view(image, scene, px_per_mm, opt, **args)
        except _NotFaces:
            view = None
    if view is None:
        # the bands end inside the frame where no clamp stands out, but not at two
        # faces the clamp distance apart: a close-up after all
        return _find_view(image, scene, px_per_mm, replace(opt, clamps="hidden"), **args)
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return view


class _NotFaces(MeasureError):
    """The first frame's bands do not end at two clamp faces (``clamps = "auto"``)."""


def _tentative_faces(pair, opt):
    """Whether a face of ``pair`` was read where the bands end, to be confirmed
    (``clamps = "auto"``; told the clamps are in view, the view takes them)."""
    return opt.clamps == "auto" and any(pair.faces_at_band_ends)


def _find_view(image, scene, px_per_mm, opt, *, given, Rmm, theta0):
    """:func:`find_view` once its arguments are checked."""
    Wmm = scene.clamps.separation_mm
    Lmm = scene.clamps.distance_mm
    stated = scene.camera.tone
    dtype = np.asarray(image).dtype
    tone = resolve_tone(stated, dtype)
    pair = None
    try:
        channel, gray, pair = _pick_channel(image, Wmm, Rmm, opt, tone)
        H, W = gray.shape
        prof = _band_profile(gray, pair, Wmm, Rmm, opt)
        if not pair.in_contact:
            geo = _straight_bands(prof, pair, Wmm / (2 * Rmm))
        else:
            geo = _one_silhouette(prof, pair)
    except MeasureError as exc:
        if pair is not None and _tentative_faces(pair, opt):
            raise _NotFaces(str(exc)) from exc
        if _pair_runs_across(as_gray(to_grey(np.asarray(image), tone=tone)), Wmm / (2 * Rmm)):
            raise MeasureError(
                "the filaments run across the image, not from top to bottom: the frames "
                "must show the twist axis top to bottom with the fixed clamp at the top "
                "(rotate them)") from exc
        raise
    a, b, tilt = geo["a"], geo["b"], geo["tilt"]
    ended = pair.faces_at_band_ends
    tentative = _tentative_faces(pair, opt)
    # for the warning's hint: the other curve, where the tone was not stated as
    # sRGB on 8-bit frames, and what the filaments look like
    hint = None
    if dtype == np.uint8 and stated in ("linear", AUTO_TONE):
        hint = ("shaded" if prof.shaded else prof.polarity,
                "srgb" if tone == "linear" else "linear")
    try:
        if pair.clamps_visible:
            z0, zL = _clamp_faces(gray, pair, geo, prof.d_full, Wmm, Rmm, prof.psf_sigma)
        else:
            z0 = zL = None
        calib, self_ppm, diameter_px, across = _self_scale(geo, pair, z0, Wmm, Rmm, given,
                                                           untwisted=theta0 % 360.0 == 0.0)
        ppm, doubts, calib = _scale_and_doubts(calib, self_ppm, given, px_per_mm, pair, opt,
                                               hint)
    except MeasureError as exc:
        if tentative:
            raise _NotFaces(str(exc)) from exc
        raise
    if tentative and (scene.clamps.load_mode or doubts or abs(
            (zL - z0) / (Lmm * ppm * math.cos(tilt)) - 1) > FACE_L_SHARE):
        # a face is read where the bands end only if that end is the clamp's: the
        # two faces are the clamp distance apart at a scale nothing doubts (W's
        # scale is read at the fixed face; in load mode the distance is the
        # model's, not known here)
        raise _NotFaces("the bands' ends are not two clamp faces")
    if pair.clamps_visible and not scene.clamps.load_mode and not doubts:
        # (in load mode the untwisted distance is the model's, not measured; a
        # scale the image contradicts would hold the faces to a wrong length)
        z0_L, zL_L, doubt = _faces_at_L(gray, pair, geo, prof, Wmm, Rmm, z0, zL,
                                        Lmm * ppm * math.cos(tilt))
        if doubt:
            doubts.append(doubt)
        elif (z0_L, zL_L) != (z0, zL):
            # W's scale is read at the fixed face on a twisted first frame
            z0, zL = z0_L, zL_L
            calib, self_ppm, diameter_px, across = _self_scale(
                geo, pair, z0, Wmm, Rmm, given, untwisted=theta0 % 360.0 == 0.0)
            ppm, doubts, calib = _scale_and_doubts(calib, self_ppm, given, px_per_mm, pair,
                                                   opt, hint)
    calib["tone"] = (tone if stated != AUTO_TONE else
                     f"{tone}: camera.tone not stated, and {dtype} frames are taken as "
                     f"{'sRGB-encoded' if tone == 'srgb' else 'linear light'}")
    if not pair.clamps_visible:
        mid = (H - 1) / 2
        Lpx = Lmm * ppm * math.cos(tilt)
        z0, zL = mid - Lpx / 2, mid + Lpx / 2
        calib["clamps"] = "not visible: clamp planes assumed symmetric about the middle row"
    else:
        calib["clamps"] = ("visible: faces located on the first frame, the fixed one again in "
                           "every frame (the rows move with the camera)")
        if any(ended):
            which = ("either clamp" if all(ended) else "the fixed clamp" if ended[0]
                     else "the turned clamp")
            calib["clamps"] += (f"; no block stood out from the backdrop at {which} in the "
                                "first frame: its face was looked for where the bands end")
        calib["px_per_mm_from_L"] = (zL - z0) / math.cos(tilt) / Lmm
    if doubts:
        calib["suspect"] = "suspect: " + "; ".join(doubts)
    if geo["close"]:
        calib["in_contact_at_start"] = (f"the bands are only {geo['gap_px']:.1f} px apart (< "
                                        f"{MIN_GAP_PX:g} px): measured as in contact")
    calib = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in calib.items()}
    axis_x = a + b * 0.5 * (z0 + zL)
    # The edges' blur was read along the frame's rows, which cross the bands
    # obliquely (the axis's tilt, and the bands' own slope to it once twisted):
    # every part of it (optics, pixel box, smoothing) is wider there than across
    # the band by the factor the diameter is (`across`), and the frames' limbs
    # are fitted where the filaments run along the axis (the helix at its widest)
    # or across their bands' own slope. (Twisted 110 degrees, the paper's bands
    # lean 8.9 degrees: a blur 1.2 % wide, R 0.4 % narrow in every frame.)
    edge_sigma = prof.edge_sigma * across
    psf_sigma = _psf_of(edge_sigma, opt.smooth_px)
    # the pair never reaches beyond W/2 + R from the axis; 3 % for a lens's magnification
    half_width = ROI_HALF_W_SHARE * Wmm * ppm + ROI_EXTRA_DIAMETERS * diameter_px + ROI_EXTRA_PX
    view = View(axis_x_px=float(axis_x), axis_tilt_deg=math.degrees(tilt),
                z0_row_px=float(z0), zL_row_px=float(zL), px_per_mm=ppm,
                polarity=prof.polarity, levels=tuple(prof.levels),
                diameter_px=float(diameter_px), half_width_px=float(half_width),
                image_shape=(H, W), in_contact_at_start=bool(pair.in_contact or geo["close"]),
                clamps_visible=bool(pair.clamps_visible), calibration=calib,
                shaded=bool(prof.shaded), flatness=float(prof.flatness),
                edge_sigma_px=float(edge_sigma), psf_sigma_px=float(psf_sigma),
                shadow_cut=prof.shadow_cut, channel=channel, tone=tone,
                cast_shadows=bool(prof.cast_shadows), bar_levels=bool(prof.bar_levels))
    if view.clamps_visible and ended[0]:
        # a block that does not stand out gives no face to follow between the bands
        calib = dict(view.calibration, clamps=view.calibration["clamps"] + "; the fixed face "
                     "is not followed (the camera is taken to stay still)")
        view = replace(view, calibration=calib)
    elif view.clamps_visible:
        try:
            view = replace(view, fixed_face_ref_px=float(fixed_face_row(image, view, scene)))
        except MeasureError:
            calib = dict(view.calibration, clamps="visible: faces located on the first "
                         "frame (the fixed one not found again there: not followed)")
            view = replace(view, calibration=calib)
    return view


def _pair_runs_across(gray, ratio):
    """Whether the first frame's coarse mask shows the pair along its rows (a
    camera on its side): its columns then hold two bands W / D of their widths
    apart (within a factor 2) on most columns with anything on them, the way the
    rows of an upright frame do."""
    _, mask, _ = _coarse(gray)
    runs = row_runs(np.ascontiguousarray(mask.T).astype(np.float32),
                    min_width_px=COARSE_MIN_WIDTH_PX)
    rows, i, j = _select_pair(runs, ratio)
    n_any = int(np.sum(runs.count >= 1))
    if not (rows.size >= max(MIN_VIEW_ROWS, PAIR_MIN_ROW_SHARE * n_any)
            and _separation_misfit(runs, rows, i, j, ratio) < math.log(SEPARATION_FACTOR)):
        return False
    # and more plainly so than along the rows: in a noisy frame of low contrast
    # the speckle pairs up either way, and an upright pair was told to be
    # rotated (contrast 0.1, 500 photo-electrons, a new user's run)
    upright = row_runs(mask.astype(np.float32), min_width_px=COARSE_MIN_WIDTH_PX)
    return rows.size > 2 * _select_pair(upright, ratio)[0].size


def _has_colour(image):
    """Whether an (H, W, 3) frame's channels differ anywhere (a grey picture stored
    in three channels is measured in luma, as a grey frame)."""
    a = np.asarray(image)
    step = max(1, int(math.sqrt(a.shape[0] * a.shape[1] / COLOUR_SAMPLE_PIXELS)))
    s = a[::step, ::step]
    return bool(np.any(s[..., 0] != s[..., 1]) or np.any(s[..., 1] != s[..., 2]))


def _pick_channel(image, Wmm, Rmm, opt, tone="linear"):
    """Stage 0: the grey to measure in, and the pair located in it.

    A grey frame is its own grey, and a colour frame is measured in its luma
    (the broadband response the edge models are made for) wherever the luma
    shows the whole filament. A filament whose luma matches its backdrop's (tan
    cords on a light card) may stand out in one of the camera's channels only,
    or show in the luma only where its shading darkens it (the limbs, a few px
    of a 12 px cord): then each channel is tried, and among those whose located
    pair is a silhouette (bands wider than the luma's by more than
    :data:`PAIR_RATIO_TOL`, the spread of one object's widths; any not read across
    gaps in its runs, where the luma shows no pair or its pair was read across
    such gaps) the one with the largest contrast-to-noise ratio
    (:func:`pair_contrast`) is kept. (Taking a channel whenever its ratio beats
    the luma's was tried and made the radius of red cords under coloured lamps
    30 times worse: a single channel carries the lens's lateral colour and the
    albedo's spectrum, which the luma averages.)

    Returns
    -------
    channel : str
    gray : (H, W) ndarray of float32
    pair : _Pair
    """
    a = np.asarray(image)
    colour = a.ndim == 3 and a.shape[2] == 3
    gray = as_gray(to_grey(a, tone=tone))
    luma, luma_error = None, None
    try:
        luma = "luma", gray, _locate_pair(gray, Wmm, Rmm, opt)
    except MeasureError as exc:
        luma_error = exc
    if not (colour and _has_colour(a)):
        if luma is None:
            raise luma_error
        return luma
    best = None
    # a luma pair read across gaps in its runs (a highlight's, or a lit middle at
    # the backdrop's level between two shaded limbs) does not show the whole
    # filament: a channel that shows it as one silhouette is taken instead
    whole = luma is not None and not luma[2].highlight_split
    for channel in CHANNELS[1:]:
        gray = as_gray(to_grey(a, channel=channel, tone=tone))
        try:
            pair = _locate_pair(gray, Wmm, Rmm, opt)
        except MeasureError:
            continue
        if pair.highlight_split or (whole and not pair.d_c > PAIR_RATIO_TOL * luma[2].d_c):
            continue
        score = pair_contrast(gray, pair)
        if best is None or score > best[0]:
            best = (score, channel, gray, pair)
    if best is None:
        if luma is None:
            raise luma_error
        return luma
    return best[1], best[2], best[3]


#: The contrast of a located pair is read between the clamp rows less this many
#: coarse widths, on at least ``CONTRAST_MIN_ROWS`` rows, away from the mask's
#: edges (an erosion by ``CONTRAST_ERODE_PX``), on at least
#: ``CONTRAST_MIN_PIXELS`` pixels of each side.
CONTRAST_MARGIN_DIAMETERS = 3
CONTRAST_MIN_ROWS = 4
CONTRAST_ERODE_PX = 5
CONTRAST_MIN_PIXELS = 10


def pair_contrast(gray, pair):
    """Contrast-to-noise ratio of a located pair against its surroundings.

    Parameters
    ----------
    gray : (H, W) ndarray of float32
    pair : _Pair
        From :func:`_locate_pair` on ``gray``.

    Returns
    -------
    cnr : float
        ``|median(filament) - median(surroundings)|`` over the robust standard
        deviation (1.4826 MAD) of the surroundings, on the smoothed coarse copy
        between the clamp rows and within the pair's columns: the surroundings'
        texture, shading and shadows count as noise, since they are what the
        bands have to be told from. Pixels within two coarse pixels of the mask's
        edges are left out, so the blur does not count as either.
    """
    _, mask, f = _coarse(gray)
    if pair.polarity != ("dark" if mask.mean() < 0.5 else "bright"):
        return 0.0
    H, W = gray.shape
    small = cv2.resize(gray, (W // f, H // f), interpolation=cv2.INTER_AREA) if f > 1 else gray
    small = cv2.GaussianBlur(small, (0, 0), COARSE_SMOOTH_PX)
    margin = int(math.ceil(CONTRAST_MARGIN_DIAMETERS * pair.d_c))
    r0 = int(pair.z0c // f) + margin
    r1 = int(pair.zLc // f) - margin
    c0, c1 = pair.col0 // f, pair.col1 // f + 1
    if r1 - r0 < CONTRAST_MIN_ROWS:
        return 0.0
    win = small[r0:r1, c0:c1]
    m = mask[r0:r1, c0:c1].astype(np.uint8)
    k = np.ones((CONTRAST_ERODE_PX, CONTRAST_ERODE_PX), np.uint8)
    fg = win[cv2.erode(m, k).astype(bool)]
    bg = win[cv2.erode(1 - m, k).astype(bool)]
    if fg.size < CONTRAST_MIN_PIXELS or bg.size < CONTRAST_MIN_PIXELS:
        return 0.0
    b = float(np.median(bg))
    noise = 1.4826 * float(np.median(np.abs(bg - b))) + 1e-6
    return abs(float(np.median(fg)) - b) / noise


@dataclass(frozen=True)
class _Pair:
    """Where the pair is on the coarse mask of the first frame (:func:`_locate_pair`):
    polarity, whether it shows one silhouette, its width on the coarse copy
    (``d_c``, px of the copy, ``f`` times smaller), the columns kept (full
    resolution) and the coarse rows of the clamp faces (the image's first and
    last rows when no clamp block is seen), and whether the bands were read on
    runs merged across a highlight (:func:`geomtrack.segment.highlight_merged`)."""
    polarity: str
    f: int
    in_contact: bool
    d_c: float
    col0: int
    col1: int
    z0c: float
    zLc: float
    clamps_visible: bool
    highlight_split: bool = False
    #: (fixed, turned): the face's coarse row is where the bands end, no block seen
    faces_at_band_ends: tuple = (False, False)


def _band_end_rows(prow, H_c, f, d_c):
    """Coarse face rows (full resolution) where the pair's bands end inside the
    frame, (top, bottom), each None where the bands reach the frame's border.

    The filaments run into the clamp blocks, so a face is where they stop even
    when its block stands out from nothing (an aluminium clamp on white paper, a
    grey block under a lamp from low). A band that leaves the frame is no face:
    the rows beyond an end must hold a face's window of rows."""
    if prow.size == 0:
        return None, None
    room = max(FACE_WINDOW_DIAMETERS * d_c, FACE_WINDOW_PX / f) + 1
    top, bottom = int(prow.min()), int(prow.max())
    return (top * f if top >= room else None,
            (bottom + 1) * f if H_c - 1 - bottom >= room else None)


def _locate_pair(gray, Wmm, Rmm, opt):
    """Stage 1: polarity, the pair's bands (or one silhouette) and the clamp blocks
    on a ~1 MP copy; anything else in the frame is not looked at again."""
    H, W = gray.shape
    polarity, mask, f = _coarse(gray)
    runs_c = row_runs(mask.astype(np.float32), min_width_px=COARSE_MIN_WIDTH_PX)
    # The pair: two bands W apart on most rows, or one (W ~ D0: in contact from
    # the start).
    ratio = Wmm / (2 * Rmm)
    prow, pi, pj = _select_pair(runs_c, ratio)
    # A glossy dark filament lit from near the camera shows a highlight down its
    # middle as bright as the backdrop: each filament is two dark strips, and
    # two strips of one filament pair as well as the two filaments do. The
    # scene tells them apart: at the fixed clamp the bands are W apart, W / D of
    # their widths.
    misfit = _separation_misfit(runs_c, prow, pi, pj, ratio)
    split = highlight_merged(runs_c) if misfit > math.log(SEPARATION_FACTOR) else None
    if split is not None:
        alt = _select_pair(split, ratio)
        if _separation_misfit(split, *alt, ratio) + math.log(HIGHLIGHT_PREFERENCE) < misfit:
            runs_c, (prow, pi, pj) = split, alt
        else:
            split = None
    n_any = int(np.sum(runs_c.count >= 1))
    if n_any < MIN_FILAMENT_ROWS:
        raise MeasureError("no filament found in the first frame")
    in_contact = prow.size < PAIR_MIN_ROW_SHARE * n_any
    if not in_contact:
        d_c = float(np.median(0.5 * (runs_c.width[pi] + runs_c.width[pj])))
        c_lo = float(np.percentile(runs_c.left[pi], EDGE_PERCENTILES[0]))
        c_hi = float(np.percentile(runs_c.right[pj], EDGE_PERCENTILES[1]))
    else:
        _, si = _single_on_rows(runs_c)
        d_c = float(np.median(runs_c.width[si]))   # the pair's outer width
        c_lo = float(np.percentile(runs_c.left[si], EDGE_PERCENTILES[0]))
        c_hi = float(np.percentile(runs_c.right[si], EDGE_PERCENTILES[1]))
    if in_contact and Wmm > ONE_BAND_MAX_DIAMETERS * (2 * Rmm):
        # a band that runs into the frame's side may be a filament leaving it (a
        # framing too tight, a camera turned far), or only a dark margin read as
        # an object (sweep case 34: a bright pair's shadows): asked, not said
        side = (runs_c.width < CLAMP_WIDE_SHARE * d_c) & (
            (runs_c.left <= 1) | (runs_c.right >= mask.shape[1] - 1))
        n_side = np.unique(runs_c.row[side]).size
        hint = (f"; a band runs into the frame's side on {n_side} rows: is the pair inside "
                "the frame from clamp to clamp?" if n_side >= MIN_FILAMENT_ROWS else "")
        raise MeasureError(f"the first frame shows one band, but clamps.separation_mm = "
                           f"{Wmm:g} is {Wmm / (2 * Rmm):.1f} filament diameters: expected "
                           f"two separate straight filaments{hint}")
    # columns of the pair (full resolution), with room for the edges and a tilt
    d_pair = d_c if not in_contact else d_c * 2 * Rmm / (Wmm + 2 * Rmm)
    col0 = max(0, int(math.floor((c_lo - PAIR_COLUMN_MARGIN * d_pair) * f)))
    col1 = min(W, int(math.ceil((c_hi + PAIR_COLUMN_MARGIN * d_pair) * f)) + 1)
    mask = mask[:, max(0, col0 // f): col1 // f + 1]
    wide = CLAMP_WIDE_SHARE * d_c if not in_contact else CLAMP_WIDE_SHARE_CONTACT * d_c
    axis = _coarse_axis(runs_c, prow, pi, pj, in_contact, max(0, col0 // f))
    z0c, zLc, _ = (_clamp_rows(mask, f, wide, axis) if opt.clamps != "hidden"
                   else (None, None, None))
    ended = (False, False)
    if opt.clamps != "hidden" and not in_contact and (z0c is None or zLc is None):
        t, b = _band_end_rows(prow, mask.shape[0], f, d_c)
        ended = (z0c is None and t is not None, zLc is None and b is not None)
        z0c = t if ended[0] else z0c
        zLc = b if ended[1] else zLc
    clamps_visible = z0c is not None and zLc is not None
    if opt.clamps == "visible" and not clamps_visible:
        raise MeasureError("clamps = 'visible' but no clamp block was found in the first frame")
    if not clamps_visible:
        z0c, zLc, ended = 0, H - 1, (False, False)
    return _Pair(polarity=polarity, f=f, in_contact=in_contact, d_c=d_c, col0=col0, col1=col1,
                 z0c=z0c, zLc=zLc, clamps_visible=clamps_visible,
                 highlight_split=split is not None, faces_at_band_ends=ended)


@dataclass(frozen=True)
class _Profile:
    """The normalised band between the clamps (:func:`_band_profile`): ``n`` (rows
    ``r0`` on, columns ``col0`` on), its runs, levels and polarity, the diameter
    on the full frame, and how the edges look (blur, flatness, shaded)."""
    n: np.ndarray
    runs: RowRuns
    r0: int
    polarity: str
    levels: tuple
    d_full: float
    edge_sigma: float
    psf_sigma: float
    flatness: float
    shaded: bool
    smooth_px: float
    shadow_cut: bool = False
    cast_shadows: bool = True
    bar_levels: bool = False


def _edge_sigma(n, runs, *, side):
    """Blur sigma (px) of the runs' edges from the median slope at their crossings
    (a unit step blurred by sigma has the slope 1 / (sqrt(2 pi) sigma)): of the left
    edges, or of whichever side is sharper."""
    W_n = n.shape[1]

    def sigma(x, sgn):
        c = np.clip(np.floor(x).astype(np.int64), 0, W_n - 2)
        sl = sgn * (n[runs.row, c + 1].astype(float) - n[runs.row, c].astype(float))
        sl = float(np.median(np.abs(sl))) if sl.size else EDGE_SLOPE_DEFAULT
        return float(np.clip(1 / (math.sqrt(2 * math.pi) * max(sl, EDGE_SLOPE_MIN)),
                             *EDGE_SIGMA_RANGE_PX))

    if side == "left":
        return sigma(runs.left, 1.0)
    return min(sigma(runs.left, 1.0), sigma(runs.right, -1.0))


def _band_profile(gray, pair, Wmm, Rmm, opt):
    """Stage 2: flatten the pair's columns between the clamps, find the runs, and
    say how the edges look: blur, flatness and, for shaded filaments, the blur of
    the fitted limbs."""
    d_full = pair.d_c * pair.f
    margin = int(max(BAND_MARGIN_DIAMETERS * d_full, BAND_MARGIN_PX))
    r0, r1 = int(pair.z0c + margin), int(pair.zLc - margin)
    if r1 - r0 < MIN_VIEW_ROWS:
        # (a close-up 14 mm tall said "only -11 rows": the margins alone are wider)
        span = int(pair.zLc - pair.z0c)
        raise MeasureError(f"only {max(r1 - r0, 0)} rows between the clamps (or the frame's "
                           f"edges, {span} px apart, less {margin} px kept clear of each): "
                           f"cannot find the axis on fewer than {MIN_VIEW_ROWS}")
    band = gray[r0:r1, pair.col0:pair.col1]
    feature = (BAND_FEATURE_DIAMETERS * d_full if not pair.in_contact
               else CONTACT_FEATURE_SHARE * (Wmm + 2 * Rmm) / (2 * Rmm) * d_full)
    n, polarity, levels = flatten(band, feature_px=feature, polarity=pair.polarity,
                                  smooth_px=opt.smooth_px)
    # a glossy filament's highlight can split its run in two: merged back, as
    # every frame's runs are, at one filament's width (d_full is the pair's
    # outer width when it is in contact from the start)
    split = dict(split_width_px=d_full if not pair.in_contact
                 else d_full * 2 * Rmm / (Wmm + 2 * Rmm))
    runs = row_runs(n, min_width_px=MIN_RUN_SHARE * d_full, **split)
    # The optics blur every edge alike; a cast shadow joined to one side of the
    # bands softens that side only: the sharper side's slope is the blur's, and
    # the runs are found again with their soft outer parts cut at the sharp step.
    sharp = _edge_sigma(n, runs, side="sharper")
    cut = row_runs(n, min_width_px=MIN_RUN_SHARE * d_full, sharp_sigma_px=sharp, **split)
    # edge blur from the steepest slope at the crossings (the sharper side's where
    # a soft side was cut), and interior flatness
    if np.array_equal(cut.left, runs.left) and np.array_equal(cut.right, runs.right):
        edge_sigma, sharp = _edge_sigma(n, runs, side="left"), 0.0
    else:
        # the coarse mask's width held the shadow too
        runs, edge_sigma = cut, sharp
        d_full = float(np.median(cut.width))
    # one silhouette of two filaments: the flatness of each, not of the line
    # between them (light through a gap of a pixel or two is not shading)
    own = (runs if not pair.in_contact
           else _filaments_of_pair(runs, d_full * 2 * Rmm / (Wmm + 2 * Rmm)))
    flatness = interior_flatness(n, own, min_inset_px=FLATNESS_INSET_SIGMAS * edge_sigma)
    shaded = flatness > SHADED_FLATNESS
    # Dark filaments' limbs are always fitted against a sloping backdrop; a bright
    # filament's own shading falls to the backdrop's level at its limb, and a
    # shadow beside it, darker than the backdrop, is taken for that fall unless
    # the model has the slope too
    cast = polarity == "dark" or _soft_shadow_beside(
        n, runs, _edge_sigma(n, runs, side="sharper"), reach_px=SHADOW_REACH_DIAMETERS * d_full)
    if not shaded and polarity == "dark":
        # A flat dark silhouette beside a lamp's soft shadow: the half-level
        # crossing keeps part of the shadow (the limb model, with the backdrop's
        # slope, does not)
        shaded = _cast_shadow_beside(n, runs, edge_sigma)
    limb_sigma = None
    if not shaded and d_full < SOFT_EDGE_WIDTHS * edge_sigma:
        # Edges this soft leave no interior to read the flatness on, and a round
        # filament's limb falling to a dark backdrop's level (a bright filament lit
        # from the front) is as soft as a blur of several pixels. A bright filament
        # on a dark backdrop is lit from the camera's side (a backlit silhouette is
        # dark), so wherever a limb fits, it is shaded. A dark one may be either:
        # the limb model tells them apart, its blur being the optics', that of a
        # blurred step its slope's.
        try:
            limb_sigma = _limb_sigma(n, runs, d_full, cast)
        except MeasureError:
            # no limb fits (a defocused disc's edge): nothing says it is shaded
            limb_sigma = math.inf
        shaded = (math.isfinite(limb_sigma) if polarity == "bright"
                  else limb_sigma < LIMB_BLUR_SHARE * edge_sigma)
        limb_sigma = limb_sigma if shaded else None
    if shaded:
        # the blur of the limbs, fitted jointly with them on a sample of rows
        edge_sigma = (_limb_sigma(n, runs, d_full, cast) if limb_sigma is None
                      else limb_sigma)
        runs = row_runs(n, min_width_px=SHADED_MIN_WIDTH_SHARE * d_full, sharp_sigma_px=sharp,
                        **split)
    bar = False
    if not shaded and not plateau_reached(d_full, edge_sigma, level_erosion_px(feature)):
        # a flat silhouette too narrow for its eroded interior to reach the plateau:
        # the levels from fitted blurred bars, and the runs at their half level
        fitted = narrow_flat_levels(
            n, levels, runs, sigma_px=edge_sigma,
            run_options=dict(min_width_px=MIN_RUN_SHARE * d_full, sharp_sigma_px=sharp))
        bar = fitted[1] != tuple(levels)
        n, levels, runs, edge_sigma = fitted
    psf_sigma = _psf_of(edge_sigma, opt.smooth_px)
    return _Profile(n=n, runs=runs, r0=r0, polarity=polarity, levels=tuple(levels),
                    d_full=d_full, edge_sigma=edge_sigma, psf_sigma=psf_sigma,
                    flatness=flatness, shaded=shaded, smooth_px=opt.smooth_px,
                    shadow_cut=bool(sharp > 0), cast_shadows=cast, bar_levels=bar)


def narrow_flat_levels(n, levels, runs, *, sigma_px, run_options, rows_with=None,
                       fallback=None):
    """Normalise a narrow flat silhouette again at the levels of fitted blurred bars.

    Parameters
    ----------
    n : (H, W) ndarray of float32
        Normalised image (:func:`geomtrack.segment.flatten`) at ``levels``.
    levels : (float, float)
        Its backdrop and filament contrast levels.
    runs : RowRuns
        Its runs.
    sigma_px : float
        Blur sigma (px) of its edges, where the fit starts.
    run_options : dict
        Keywords of :func:`geomtrack.segment.row_runs` to find the runs again.
    rows_with : int, optional
        Fit only the runs of rows with this many runs, and give only those the
        bars' edges (2: a twisted pair's straight bands, whose rows cross both at
        one inclination and so one blur along the row; the helix's strands lean
        by the pitch angle and are softer along a row, and where the pair's
        outline is widest, two filaments across, its crossings need no bar; 1:
        a pair in contact from the start, all of whose rows are its outline).
    fallback : (float, float), optional
        Contrast levels to normalise at where no bar fits (a frame's: its first
        frame's fitted ones).

    Returns
    -------
    n, levels, runs, sigma_px
        As given where no bar fits (:func:`geomtrack.segment.bar_levels`) and
        there is no ``fallback``; else ``n`` mapped to the fitted (or the
        fallback) levels (an affine map, which commutes with the smoothing
        already applied), those levels as contrast levels, the runs found again,
        with the edges of fitted bars where they fitted and the runs are
        sub-pixel (:func:`geomtrack.segment.bar_edges`), and the fitted blur.
    """
    fit_runs = runs if rows_with is None else keep_runs(runs, runs.count[runs.row] == rows_with)
    fit, s = bar_levels(n, fit_runs, sigma_px=sigma_px)
    b0, f0 = levels
    if fit is None and fallback is None:
        return n, levels, runs, sigma_px
    if fit is None:
        # n at the fallback levels: the same affine map, from contrast levels
        b1, f1 = ((fallback[0] - b0) / (f0 - b0), (fallback[1] - b0) / (f0 - b0))
        s = sigma_px
    else:
        b1, f1 = fit
    n = ((n - np.float32(b1)) / np.float32(f1 - b1)).astype(np.float32)
    levels = (b0 + b1 * (f0 - b0), b0 + f1 * (f0 - b0))
    runs = row_runs(n, **run_options)
    bars = np.ones(runs.row.size, bool) if rows_with is None else runs.count[runs.row] == rows_with
    if fit is not None and run_options.get("subpixel", True) and bars.any():
        gap_l, gap_r = run_gaps(runs.row, runs.left, runs.right)
        left, right = runs.left.copy(), runs.right.copy()
        left[bars], right[bars] = bar_edges(n, runs.row[bars], left[bars], right[bars],
                                            sigma_px=s, gap_left=gap_l[bars],
                                            gap_right=gap_r[bars])
        runs = RowRuns.from_rows(runs.row, left, right, n_rows=runs.count.size)
    return n, levels, runs, s


def _filaments_of_pair(runs, d_px):
    """The runs of each filament of a pair seen as one silhouette: from each outer
    edge, ``d_px`` (one filament's diameter) inwards and never past the middle.
    Runs narrower than :data:`PAIR_RUN_MIN_DIAMETERS` diameters (one filament, or
    the pair already split) are kept as they are."""
    pair = runs.width > PAIR_RUN_MIN_DIAMETERS * d_px
    mid = 0.5 * (runs.left + runs.right)
    row = np.concatenate([runs.row[~pair], runs.row[pair], runs.row[pair]])
    left = np.concatenate([runs.left[~pair], runs.left[pair],
                           np.maximum(runs.right - d_px, mid)[pair]])
    right = np.concatenate([runs.right[~pair], np.minimum(runs.left + d_px, mid)[pair],
                            runs.right[pair]])
    order = np.lexsort((left, row))
    return RowRuns.from_rows(row[order], left[order], right[order], n_rows=runs.count.size)


def _outer_crossings(runs):
    """The rows holding runs, and per side ``(crossings, outward sign)``: the first
    run's left edges (-1) and the last run's right edges (+1) on those rows; no
    side where no row holds a run."""
    rows = np.flatnonzero(runs.count > 0)
    if rows.size == 0:
        return rows, ()
    first = runs.first[rows]
    last = first + runs.count[rows] - 1
    return rows, ((runs.left[first], -1.0), (runs.right[last], 1.0))


def _cast_shadow_beside(n, runs, sigma):
    """Whether a cast shadow lies beside the pair: the normalised level
    :data:`SHADOW_PROBE_SIGMAS` blur sigmas (plus 1 px) outside the outermost
    crossing of each row, its median over the rows on either side, above
    :data:`geomtrack.segment.LIMB_BACKGROUND_LEVEL` (a blurred step has settled
    on the backdrop there; a shadow's penumbra, far softer, has not)."""
    W = n.shape[1]
    rows, sides = _outer_crossings(runs)
    for x, sgn in sides:
        c = np.clip(np.rint(x + sgn * (SHADOW_PROBE_SIGMAS * sigma + 1)).astype(np.int64), 0,
                    W - 1)
        if float(np.median(n[rows, c])) > LIMB_BACKGROUND_LEVEL:
            return True
    return False


#: How far beyond the bands' outer crossings (in their widths) a bright
#: filament's shadow is looked for: the lamp's offset of a shadow on a backdrop a
#: few mm behind is a diameter or two.
SHADOW_REACH_DIAMETERS = 3.0


def _soft_shadow_beside(n, runs, sigma, *, reach_px):
    """Whether bright filaments have a cast shadow beside them: outside either
    outer crossing, the rows' median profile dips below the backdrop by
    :data:`geomtrack.segment.LIMB_BACKGROUND_LEVEL` of the contrast and rises
    back to it more softly than a face in focus (:data:`FACE_SOFT_WIDTHS` blur
    widths, ``sigma`` px: the sharpest edges' blur).

    A bright filament lit from low on one side shows only its lit part in the
    runs; its unlit part, darker than the backdrop where the ambient light is
    weak, dips as deep, but its limb returns to the backdrop as sharply as any
    edge in focus. A shadow's far side is its penumbra, wider than the blur."""
    W = n.shape[1]
    rows, sides = _outer_crossings(runs)
    k = np.arange(int(math.ceil(reach_px)) + 1)
    for x, sgn in sides:
        c = np.clip(np.rint(x)[:, None].astype(np.int64) + int(sgn) * k[None, :], 0, W - 1)
        p = np.median(n[rows[:, None], c], axis=0)
        j = int(np.argmin(p))
        far = float(np.median(p[-max(2, p.size // FACE_LEVEL_PARTS):]))
        if not (far - p[j] > LIMB_BACKGROUND_LEVEL and p[j] < -LIMB_BACKGROUND_LEVEL):
            continue
        slope = float(np.max(np.diff(p[j:]), initial=0.0))
        if slope > 0 and (far - p[j]) / (slope * math.sqrt(2 * math.pi)) > FACE_SOFT_WIDTHS * sigma:
            return True
    return False


def _limb_sigma(n, runs, d_full, cast_shadows):
    """The limbs' blur (px), fitted jointly with them on a sample of the runs' rows
    (with the limb model ``cast_shadows`` says, :class:`View`)."""
    pick = np.unique(runs.row)
    pick = pick[:: max(1, pick.size // BLUR_SAMPLE_ROWS)]
    sel = np.isin(runs.row, pick) & (runs.width >= SHADED_MIN_WIDTH_SHARE * d_full)
    return limb_blur(n, runs.row[sel], runs.left[sel], runs.right[sel], diameter_px=d_full,
                     cast_shadows=cast_shadows)


def _frame_edges(prof, pair, rows, left, right):
    """Band edges (M, k) in full-frame columns: the half-level crossings, moved to
    the fitted limbs for shaded filaments."""
    if prof.shaded and rows.size:
        off_l, off_r = band_limb_offsets(prof.n, rows, left, right, sigma_px=prof.edge_sigma,
                                         diameter_px=prof.d_full,
                                         cast_shadows=prof.cast_shadows)
        left, right = left + off_l, right + off_r
    return left + pair.col0, right + pair.col0


def _straight_bands(prof, pair, ratio):
    """Stage 3, two bands: their edges (fitted limbs when shaded), the axis line
    ``col = a + b row`` through their midline, the tilt, the half separation and
    the width per row, and whether the gap is too narrow to fit them apart."""
    runs, d_full = prof.runs, prof.d_full
    rows, i, j = _select_pair(runs, ratio)
    left = np.column_stack([runs.left[i], runs.left[j]])
    right = np.column_stack([runs.right[i], runs.right[j]])
    left, right = _frame_edges(prof, pair, rows, left, right)
    if rows.size < MIN_VIEW_ROWS:
        raise MeasureError(f"only {rows.size} rows show two separate bands in the first "
                           "frame: expected two straight filaments")
    c = 0.5 * (left + right)
    w = right - left
    # against the bands' own median: a side-lit bright filament's limbs are
    # twice as far apart as its half-level run (d_full) is wide
    d_med = float(np.median(w)) if w.size else d_full
    ok = ((w > VIEW_BAND_WIDTH_RANGE[0] * d_med).all(axis=1)
          & (w < VIEW_BAND_WIDTH_RANGE[1] * d_med).all(axis=1))
    rows, c, w = rows[ok] + prof.r0, c[ok], w[ok]
    a, b, _, keep = robust_line(rows, 0.5 * (c[:, 0] + c[:, 1]))
    tilt = math.atan(b)
    ct = math.cos(tilt)
    half_sep = 0.5 * (c[:, 1] - c[:, 0]) * ct
    diam = float(np.median(w[keep]) * ct)
    # A gap of a few pixels closes as soon as the pair twists: the straight
    # segments cannot be told apart, so the pair is measured as in contact.
    gap_px = 2 * float(np.median(half_sep[keep])) - diam
    return dict(a=a, b=b, tilt=tilt, rows=rows, keep=keep, half_sep=half_sep, w=w,
                gap_px=gap_px, close=gap_px < MIN_GAP_PX, d_full=d_full)


def _one_silhouette(prof, pair):
    """Stage 3, one silhouette (in contact from the start): its edges, the axis line
    through its middle, the tilt and the pair's outer width W + 2R (px)."""
    n, d_full = prof.n, prof.d_full
    # a gap of a few pixels between the filaments (W ~ D0) that the coarse
    # mask's smoothing closed is still open here: the pair is one silhouette
    runs = row_runs(n, min_width_px=SHADED_MIN_WIDTH_SHARE * d_full if prof.shaded
                    else MIN_RUN_SHARE * d_full, min_gap_px=2 * MIN_GAP_PX)
    rows, i = _single_on_rows(runs)
    left, right = runs.left[i][:, None], runs.right[i][:, None]
    left, right = _frame_edges(prof, pair, rows, left, right)
    if rows.size < MIN_VIEW_ROWS:
        raise MeasureError("no band found in the first frame")
    rows = rows + prof.r0
    c = 0.5 * (left[:, 0] + right[:, 0])
    a, b, _, keep = robust_line(rows, c)
    tilt = math.atan(b)
    outer = float(np.median((right[:, 0] - left[:, 0])[keep]) * math.cos(tilt))
    return dict(a=a, b=b, tilt=tilt, outer=outer, close=False)


def _face_strips(in_contact, sep_px, d_px):
    """The column strips (offsets from the axis, px) and the window (rows either
    side) that a clamp face is read in, for bands ``sep_px`` apart (centre to
    centre) of width ``d_px`` at the clamp."""
    if not in_contact:
        # between the bands, where only the clamp is dark
        strips = [(0.0, max(1.0, FACE_STRIP_SHARE * (sep_px - d_px)))]
    else:
        # just outside the pair (the axis itself is inside it)
        outer = sep_px + d_px
        strips = [(0.5 * outer + 0.5 * d_px, 0.5 * outer + d_px)]
    return strips, max(FACE_WINDOW_DIAMETERS * d_px, FACE_WINDOW_PX)


#: Columns (both sides of the axis together) a frame's fixed face is read in.
FACE_TRACK_COLUMNS = 32


def fixed_face_row(image, view, scene):
    """Sub-pixel row where the axis meets the fixed clamp's face in ``image``; the
    fixed clamp does not turn, so its face looks the same in every frame and
    moves only with the camera.

    The face is read as on the first frame (:func:`_face_row`), in strips
    between the bands (outside the pair where they touch) sized from W and the
    view's diameter: first in a window about the view's row, then in a window
    about that row reaching less far below it, where the bands run in towards
    the axis as the pair twists and would enter the strips (a short pair twisted
    far: 1.9 px off in the first window alone).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) ndarray
        A frame of the sequence ``view`` was found on.
    view : View
        With ``clamps_visible``.
    scene : geomtrack.scene.Scene

    Returns
    -------
    float
        The row, px. Not the view's ``z0_row_px`` (the second window's plateaus
        differ: a few hundredths of a px on the fixtures, 0.1 px on clutter): a
        frame's move is this less ``view.fixed_face_ref_px``.

    Raises
    ------
    MeasureError
        No face step in a window.
    """
    b = math.tan(math.radians(view.axis_tilt_deg))
    x0, z0 = view.axis_origin
    strips, win = _face_strips(view.in_contact_at_start,
                               scene.clamps.separation_mm * view.px_per_mm, view.diameter_px)
    # every frame pays for this: the strips are read at FACE_TRACK_COLUMNS columns
    # spread over them rather than at every one (the paper's pair at 20 px/mm:
    # 380 columns, 3.2 ms a frame; 32: 1.4 ms, against 26 ms for the rest of the
    # frame), and only what the two windows can read is converted to grey (a
    # 9.6-megapixel sRGB frame whole: 40 ms)
    strips = [(o, o) for lo, hi in strips
              for o in np.unique(np.linspace(lo, hi, FACE_TRACK_COLUMNS // 2).round())]
    image = np.asarray(image)
    H, W = image.shape[:2]
    across = max(hi for _, hi in strips) + abs(b) * 2 * win + 2
    along = 2 * win + abs(b) * across + 2
    r0, r1 = max(0, int(z0 - along)), min(H, int(z0 + along) + 1)
    c0, c1 = max(0, int(x0 - across)), min(W, int(x0 + across) + 1)
    if r1 - r0 < 2 or c1 - c0 < 1:
        raise MeasureError(f"clamp face near row {z0:.0f} is outside the frame")
    gray = _frame_grey(image[r0:r1, c0:c1], view)
    row = z0 - r0
    for first in (True, False):
        g = row if first else row - win / 3
        row = _face_row(gray, x0 - c0 + b * (g - (z0 - r0)), g, strips,
                        win if first else 2 * win / 3, view.polarity,
                        psf_sigma_px=view.psf_sigma_px, slope=b)
    return row + r0


def camera_move(image, view, scene):
    """How far (px, along the rows) the camera has moved since the first frame;
    NaN where the face is not followed (NaN reference) or not found in this frame,
    whose rows are then the first frame's.

    :func:`fixed_face_row` is where the face meets the first frame's axis. A
    picture moved down by d rows moves the face square to an axis tilted by t,
    and that point moves by d / (1 + tan^2 t) along it: the move is the reading's
    difference times 1 + tan^2 t (at 15 degrees the difference alone fell 7 %
    short, and the ends of a frame 8 px down disagreed by 9 sigma)."""
    if not math.isfinite(view.fixed_face_ref_px):
        return math.nan
    try:
        found = fixed_face_row(image, view, scene) - view.fixed_face_ref_px
    except MeasureError:
        return math.nan
    return found * (1.0 + math.tan(math.radians(view.axis_tilt_deg)) ** 2)


def _clamp_faces(gray, pair, geo, d_full, Wmm, Rmm, psf_sigma, *, rows=None):
    """Stage 4: the clamp faces' rows, sub-pixel, where the axis meets them
    (searched about the coarse rows of the clamp blocks, or about ``rows``,
    (fixed, turned) px, where one is given: NaN where it is None)."""
    a, b = geo["a"], geo["b"]
    col_at = lambda row: a + b * row  # noqa: E731
    if not pair.in_contact:
        sep, diam_guess = 2 * float(np.median(geo["half_sep"])), d_full
    else:
        diam_guess = geo["outer"] * 2 * Rmm / (Wmm + 2 * Rmm)
        sep = geo["outer"] - diam_guess
    strips, win = _face_strips(pair.in_contact, sep, diam_guess)

    def face(row_c, inward):
        # The coarse row is the block's wide rows' extreme, which a tilted face
        # reaches at the far side of the pair's columns, not on the axis: the
        # axis meets it up to the tilt times that reach further into the block
        # (15 degrees: 90 px, more than the window). Beyond half the window the
        # window moves and grows by what is missing; within it, it stays where
        # it was (a window reaching deeper into a block seen through a lens moves
        # the plateau's level, and front_perspective_tilt's face by 1.1 px).
        col = col_at(row_c)
        extra = max(abs(b) * max(col - pair.col0, pair.col1 - col, 0.0) - win / 2, 0.0)
        guess = row_c - inward * extra / 2
        return _face_row(gray, col_at(guess), guess, strips, win + extra / 2, pair.polarity,
                         psf_sigma_px=psf_sigma, slope=b)

    def band_end(row_c, inward):
        # No block stood out: the face is where the bands end, read down the
        # middle half of each band next to it (at the face they are the clamp's
        # W apart, whatever the twist; a block that barely stands out between
        # them would leave the half level to the noise). The bands' fitted
        # widths size it (a side-lit bright band's half-level run can be a third
        # of it); the coarse row is where both bands show, and a face square to a
        # tilted axis meets the axis |b| h rows further out than the nearer end.
        # (The strips are column offsets read along the face line, square to the
        # axis: a band half_sep across from the axis sits half_sep cos(tilt)
        # columns over, and its width across, w cos(tilt), spans w cos^2(tilt).)
        ct = math.cos(geo["tilt"])
        near = np.argsort(np.abs(geo["rows"] - row_c))[:max(3, geo["rows"].size // 10)]
        h = float(np.median(geo["half_sep"][near])) * ct
        d = float(np.median(geo["w"])) * ct
        band = [(max(0.0, h - d * ct / 4), h + d * ct / 4)]
        guess = row_c - inward * abs(b) * h
        # (each strip read down along the axis, so that it stays on its band)
        return _face_row(gray, col_at(guess), guess, band,
                         max(FACE_WINDOW_DIAMETERS * d, FACE_WINDOW_PX), pair.polarity,
                         psf_sigma_px=psf_sigma, slope=b, along_axis=True)

    ended = pair.faces_at_band_ends
    if rows is None:
        return tuple((band_end if e else face)(r, sgn)
                     for r, sgn, e in ((pair.z0c, 1, ended[0]), (pair.zLc, -1, ended[1])))
    return tuple(math.nan if r is None else face(r, sgn) for r, sgn in zip(rows, (1, -1)))


def _block_beyond(gray, row, outward, pair, psf_sigma):
    """Whether the rows beyond ``row`` (``outward``: -1 up, +1 down) look more
    like the clamp block (the filaments' polarity) than the rows on the pair's
    side, over the pair's columns: a face has its block outside it, where the
    far edge of a block has it inside."""
    H = gray.shape[0]
    k = int(math.ceil(3 * psf_sigma)) + 2
    r = int(round(row))
    beyond = sorted((r + outward * k, r + outward * 2 * k))
    inside = sorted((r - outward * k, r - outward * 2 * k))
    if min(beyond + inside) < 0 or max(beyond + inside) > H - 1:
        return False
    cols = slice(pair.col0, pair.col1)
    out = float(np.mean(gray[beyond[0]:beyond[1] + 1, cols]))
    inn = float(np.mean(gray[inside[0]:inside[1] + 1, cols]))
    return out < inn if pair.polarity == "dark" else out > inn


def _faces_at_L(gray, pair, geo, prof, Wmm, Rmm, z0, zL, Lpx):
    """The clamp faces held to their distance ``Lpx`` (px along the rows):
    (z0, zL, None) as found where they agree with it within
    :data:`FACE_L_SHARE`; else each face searched again where the other puts it
    (a clamp's shadow found as its face leaves the real face a shadow's length
    away, outside the first search's window), the pair of faces that agrees
    taken; else (z0, zL, the doubt)."""
    def agrees(a, b):
        return math.isfinite(a) and math.isfinite(b) and abs((b - a) / Lpx - 1) <= FACE_L_SHARE
    if agrees(z0, zL):
        return z0, zL, None
    found = []
    # the fixed face where the turned one puts it (its block above it), then the
    # turned face where the fixed one puts it (its block below)
    for side, guess, outward in ((0, zL - Lpx, -1), (1, z0 + Lpx, 1)):
        if not 0 <= guess < gray.shape[0]:
            continue
        try:
            face = _clamp_faces(gray, pair, geo, prof.d_full, Wmm, Rmm, prof.psf_sigma,
                                rows=(guess, None) if side == 0 else (None, guess))[side]
        except MeasureError:
            continue
        faces = (face, zL) if side == 0 else (z0, face)
        if agrees(*faces) and _block_beyond(gray, face, outward, pair, prof.psf_sigma):
            found.append(faces)
    if len(found) == 1:
        return found[0][0], found[0][1], None
    share = (zL - z0) / Lpx - 1
    return z0, zL, (f"the clamp faces are {abs(100 * share):.0f} % "
                    f"{'further apart' if share > 0 else 'closer'} than clamps.distance_mm "
                    "at the scale: a face found is not the clamp's (its shadow, or another "
                    "edge)")


def _self_scale(geo, pair, z0, Wmm, Rmm, given, *, untwisted=False):
    """Stage 5: the image's own scale (from W, from the diameter, or from the outer
    width), the straight filament's diameter (px), the calibration record, and
    the factor from a length along the rows to one across the bands.
    ``untwisted``: the first frame is at a twist of 0 (mod 360 degrees), where the
    bands are parallel at the separation W whether the clamps are in view or not."""
    calib = {}
    if pair.in_contact:
        outer = geo["outer"]
        ppm_o = outer / (Wmm + 2 * Rmm)
        calib.update(px_per_mm_from_outer_width=ppm_o, outer_width_px=outer,
                     disagreement=0.0)
        return calib, ppm_o, outer * 2 * Rmm / (Wmm + 2 * Rmm), math.cos(geo["tilt"])
    ct = math.cos(geo["tilt"])
    d_full = geo["d_full"]
    # the half separation is linear in z from W/2 at the fixed clamp, but only
    # down to where the bands cross in projection (theta0 > 90 deg): use the
    # block of rows nearest the fixed clamp
    keep = geo["keep"]
    v_rows, hs, wk = geo["rows"][keep], geo["half_sep"][keep], geo["w"][keep]
    order = np.argsort(v_rows)
    v_rows, hs, wk = v_rows[order], hs[order], wk[order]
    cut = np.flatnonzero(np.diff(v_rows) > max(TOP_BLOCK_GAP_DIAMETERS * d_full, TOP_BLOCK_GAP_PX))
    # the first block long enough to fit (a few rows cut off by a gap near the
    # clamp are not the straight segment)
    starts, ends = np.r_[0, cut + 1], np.r_[cut + 1, v_rows.size]
    long = np.flatnonzero(ends - starts >= MIN_VIEW_ROWS)
    first = long[0] if long.size else int(np.argmax(ends - starts))
    top = slice(starts[first], ends[first])
    s_line = robust_line(v_rows[top], hs[top])
    slope = s_line[1] / ct      # ds/dv along the axis
    # across the band: a horizontal cut through a band inclined by ds/dz is
    # longer by sqrt(1 + (ds/dz)^2)
    diam = float(np.median(wk[top]) * ct / math.sqrt(1 + slope * slope))
    across = ct / math.sqrt(1 + slope * slope)     # the same factor, for the blur
    # each band's own width: mirror images of one pair under one lamp, whose
    # edges the model may err on by different amounts (the lamp's side)
    bands = np.median(wk[top], axis=0) * across
    ppm_D = diam / (2 * Rmm)
    if pair.clamps_visible or untwisted:
        # Untwisted, the half separation is W/2 at every z (s_line's slope is the
        # tilt's residue): the middle of the rows fitted stands for the clamp the
        # image may not show. Two filaments under one lamp are shaded alike, so
        # their centre lines move less than their widths (a front-lit bright
        # pair's close-up: W 0.7 % off, its diameter 1.3 %; on the validation's
        # velvet cords the diameter's scale was 2.2 % off).
        v_ref = z0 if pair.clamps_visible else float(np.median(v_rows[top]))
        W_px = 2 * (s_line[0] + s_line[1] * v_ref)
        ppm_W = W_px / Wmm
        calib.update(px_per_mm_from_W=ppm_W, px_per_mm_from_diameter=ppm_D,
                     disagreement=ppm_D / ppm_W - 1, W_px=W_px, diameter_px=diam,
                     band_disagreement=[float(w / (2 * Rmm * ppm_W) - 1) for w in bands])
        return calib, ppm_W, diam, across
    # Without the fixed clamp in view the twisted bands' separation is W only at
    # a z the image does not show (and the slope of s(z) is scale-free): the
    # filaments' own diameter is the only scale in the picture.
    calib.update(px_per_mm_from_diameter=ppm_D, diameter_px=diam,
                 disagreement=0.0 if given is None else ppm_D / float(given) - 1)
    if given is not None:
        calib["band_disagreement"] = [float(w / (2 * Rmm * float(given)) - 1) for w in bands]
    return calib, ppm_D, diam, across


def _tone_hint_text(tone_hint, dis):
    """The diameter warning's words on the tone curve: ``tone_hint`` None (no
    hint: the frames are not 8-bit, or their tone is stated as sRGB) or (what
    the filaments look like: "dark", "bright" or "shaded"; the other ``curve``).
    sRGB values read as light make a flat dark silhouette narrower and a bright
    one wider, linear values decoded as sRGB the opposite; the hint is given
    only where the disagreement ``dis`` has that sign (for shaded filaments,
    whose fitted limbs the curve moves either way, always)."""
    if tone_hint is None:
        return ""
    look, curve = tone_hint
    sign = 0 if look == "shaded" else (-1 if (look == "dark") == (curve == "srgb") else 1)
    if sign * dis < 0:
        return ""
    if curve == "srgb":
        why, then = ("8-bit frames from most cameras are sRGB-encoded, and these are read "
                     "as linear light, which "), "if this camera's are, set"
    else:
        why, then = ("these 8-bit frames are decoded as sRGB (camera.tone not stated), "
                     "and if the camera wrote linear values (gamma off) that "), "then set"
    if sign == 0:
        return f"; {why}moves a shaded filament's fitted limbs: {then} camera.tone = '{curve}'"
    return (f"; {why}makes {look} filaments look {'narrower' if sign < 0 else 'wider'}: "
            f"{then} camera.tone = '{curve}'")


def _scale_and_doubts(calib, self_ppm, given, px_per_mm, pair, opt, tone_hint=None):
    """Stage 6: the scale used (given, or the image's own), every reason to doubt
    the view, none overwriting another, and the calibration record with the
    scale's method (a new dict); warns as :func:`find_view` documents."""
    calib = dict(calib)
    doubts = []
    if given is not None:
        ppm = float(given)
        calib["method"] = "given (camera.px_per_mm)" if px_per_mm is None else "given (argument)"
        off = ppm / float(self_ppm) - 1
        calib["given_vs_image"] = float(off)
        ratio = ppm / float(self_ppm)
        if pair.clamps_visible and not 1 / MAX_SCALE_FACTOR <= ratio <= MAX_SCALE_FACTOR:
            raise MeasureError(f"camera.px_per_mm = {ppm:g} is {ratio:.3g} times the "
                               f"scale the image itself shows ({float(self_ppm):.4g} "
                               "px/mm from the clamp separation): check "
                               "camera.px_per_mm, or leave it out to calibrate")
        if abs(off) > SUSPECT_SCALE_SHARE and "px_per_mm_from_diameter" != _scale_source(calib):
            # The image measures W (or W + 2R) itself: a scale that contradicts it
            # makes every length and radius wrong by the same factor.
            what = ("the clamp separation" if pair.clamps_visible
                    else "the untwisted bands' separation")
            doubts.append(f"px_per_mm = {ppm:g} given, but {what} in the image says "
                          f"{float(self_ppm):.4g}")
            warnings.warn(f"the given px_per_mm = {ppm:g} disagrees with the image's "
                          f"{float(self_ppm):.4g} (from W) by {100 * off:+.1f} %: check "
                          "camera.px_per_mm", UserWarning, stacklevel=3)
        elif abs(off) > opt.disagreement_warn and _scale_source(calib) == "px_per_mm_from_W":
            # Below the share that makes frames suspect, a given scale 2 % off gave
            # every frame 'ok' and theta_c 0.14 degrees off without a word; W is
            # measured to a few hundredths of a per cent (0.4 % through the
            # fixtures' lens at 30 cm)
            warnings.warn(f"the given px_per_mm = {ppm:g} differs from the image's "
                          f"{float(self_ppm):.4g} (from W) by {100 * off:+.1f} %: it is used, "
                          "and every length and radius scales with it; check "
                          "camera.px_per_mm", UserWarning, stacklevel=3)
    else:
        ppm = float(self_ppm)
        calib["method"] = ("self-calibrated from the pair's outer width W + 2R" if pair.in_contact
                           else "self-calibrated from the clamp separation W"
                           if pair.clamps_visible
                           else "self-calibrated from the untwisted bands' separation W "
                                "(clamps out of view)" if "px_per_mm_from_W" in calib
                           else "self-calibrated from the filament diameter (clamps out of "
                                "view)")
    calib["px_per_mm"] = ppm
    dis = float(calib.get("disagreement", 0.0))
    calib["disagreement"] = dis
    if abs(dis) > SUSPECT_DIAMETER_SHARE:
        # Every frame inherits this, whichever scale is used (given, or W's: the
        # same comparison of the width with the diameter): R and L_B from such
        # edges are not to be trusted.
        doubts.append(f"the filaments look {abs(100 * dis):.0f} % "
                      f"{'wider' if dis > 0 else 'narrower'} than their stretched "
                      "diameter (edges may not be the silhouette)")
        if given is not None:
            warnings.warn(f"the filaments look {abs(100 * dis):.1f} % "
                          f"{'wider' if dis > 0 else 'narrower'} than the stretched diameter "
                          f"at the given px_per_mm = {given:g}: the edges found may not be "
                          "the silhouette (front lighting of bright filaments leaves a "
                          "shadow-side edge with little contrast), or the scene is wrong"
                          + _tone_hint_text(tone_hint, dis), UserWarning, stacklevel=3)
    if given is None and abs(dis) > opt.disagreement_warn:
        warnings.warn(f"self-calibration: px_per_mm from W = {calib['px_per_mm_from_W']:.4f} "
                      f"and from the filament diameter = "
                      f"{calib['px_per_mm_from_diameter']:.4f} disagree by {100 * dis:.2f} % "
                      f"(more than {100 * opt.disagreement_warn:g} %); using the one from W",
                      UserWarning, stacklevel=3)
    return ppm, doubts, calib
