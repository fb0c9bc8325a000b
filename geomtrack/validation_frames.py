"""Independent validation frames of twisted filament pairs, with ground truth.

A frame generator that shares no appearance code with :mod:`geomtrack.synth`,
so that the measurement can be judged on frames its developers never tuned on.
Only the physics comes from the project: ``geomtrack.model.solve`` gives L_B,
R and lambda at each twist angle and ``geomtrack.model.theta_c`` the sequence's
contact angle. The centre lines are derived here from the paper's kinematics
(checked against ``geomtrack.synth.centerlines`` in the tests), and everything
else (rasterisation, shading, backdrop, clutter, optics, sensor) is this
module's own and deliberately different from the project's renderer:

* rasterisation: per-sample distance to the projected centre-line polylines
  (a k-d tree of the polyline's vertices, refined on the two adjacent
  segments), analytic edge coverage from that signed distance on a 2 x 2
  sub-pixel grid, coverage compositing of the two tubes in depth order, the
  surface normal rebuilt from the nearest centre-line point and its tangent;
* shading: Oren-Nayar rough diffuse or wrapped (half-Lambert) diffuse, area
  lamps (several point lamps spread over a disc, soft), coloured lamps, a rim
  lamp from behind, a Ward (Gaussian lobe) specular and a Schlick-Fresnel sheen;
* backdrops: paper fibres, woven fabric, a light box, a bright gradient or a
  dark card, the soft shadow of the objects, and clutter in the margins (a
  ruler with ticks and numbers, wires, screw heads, tape, printed text, a spare
  piece of cord of the filaments' colour);
* optics: disc (defocus) or two-Gaussian PSF, lateral chromatic shift, radial
  lens distortion (recorded), vignetting about an off-centre point;
* sensor: a Bayer mosaic with demosaicing or a mono sensor, shot, read, row and
  fixed-pattern noise, a 12-bit ADC, a tone curve, 8 or 16 bit, JPEG.

Frame of reference (mm): fixed clamp in the plane z = 0, turned clamp at z = L,
twist axis z; at theta = 0 filament 1 is clamped at (+W/2, 0), filament 2 at
(-W/2, 0). The camera looks along +y from y < 0, the fixed clamp at the top of
the image, z growing downwards, image right = world -x.

It lives in the package because tests need it; it imports nothing of
:mod:`geomtrack.synth` (only its tests compare the two). Save one PNG per
case::

    python scripts/validation_frames.py --png /tmp/validation_png
    python -m geomtrack.validation_frames --png /tmp/validation_png
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

import geomtrack.model as model

from .atomic import atomic_path, atomic_paths
from .units import M_PER_MM, PA_PER_MPA

__all__ = ["Case", "Shape", "CASES", "LOOK", "case_angles", "shapes", "centre_lines",
           "render_case", "sequence_truth", "scene_dict", "write_scene"]


# --------------------------------------------------------------------------
# Set-ups
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One validation set-up: the physics, the twist protocol, the camera and the look.

    Attributes
    ----------
    name, description : str
    R0_mm, L0_mm, L_mm, W_mm : float, mm
        Relaxed radius and length, clamp distance and separation.
    mu_MPa : float, MPa
    step_deg : float, degrees
        Motor step; every frame's angle is a multiple of it.
    before, after : int
        Frames below and from theta_c on (consecutive multiples of the step).
    extra_deg : tuple of float, degrees
        Further angles after contact, beyond theta_c (rounded to the step).
    px_per_mm : float
        Scale in the plane y = 0 through the axis.
    give_scale : bool
        Put ``camera.px_per_mm`` in the scene (else the pipeline calibrates).
    margin_mm : (float, float)
        Image margin beside the pair (left/right) and, with clamps in view,
        the length of clamp block in view.
    crop : (float, float) or None
        Axial range (fractions of L) the image covers; None: the whole pair
        and both clamps.
    look : dict
        Appearance: keys and defaults in :data:`LOOK`.
    seed : int
    """
    name: str
    description: str
    R0_mm: float = 1.27
    L0_mm: float = 172.0 / 1.14
    L_mm: float = 172.0
    W_mm: float = 40.0
    mu_MPa: float = 1.43
    step_deg: float = 2.0
    before: int = 5
    after: int = 6
    extra_deg: tuple = (60.0, 180.0, 360.0)
    px_per_mm: float = 5.0
    give_scale: bool = True
    margin_mm: tuple = (22.0, 10.0)
    crop: tuple | None = None
    look: dict = field(default_factory=dict)
    seed: int = 0

    def pair(self):
        """The SI ``model.FilamentPair`` of this set-up."""
        return model.FilamentPair(R0=self.R0_mm * M_PER_MM, L0=self.L0_mm * M_PER_MM,
                                  L=self.L_mm * M_PER_MM, W=self.W_mm * M_PER_MM,
                                  mu=self.mu_MPa * PA_PER_MPA)

    def theta_c_deg(self):
        """Contact angle of the sequence, ``model.theta_c`` (consistent radius), degrees."""
        return math.degrees(model.theta_c(self.pair()))


#: Appearance keys and their defaults.
LOOK = {
    "backdrop": "paper",        # paper | fabric | lightbox | gradient | dark | card
    "backdrop_rgb": (0.82, 0.80, 0.76),
    "texture": 0.06,            # relative strength of the backdrop texture
    "cord_rgb": (0.03, 0.03, 0.033),
    "diffuse": "oren_nayar",    # oren_nayar | half_lambert
    "roughness": 0.45,          # Oren-Nayar sigma, rad
    "lamps": (((-0.5, -1.0, -0.6), (1.0, 1.0, 1.0), 0.35, 2.2),),  # (dir, rgb, disc rad, power)
    "ambient": 0.10,
    "rim": None,                # (dir, rgb, power): a lamp behind the pair
    "specular": 0.05,           # Ward strength
    "spec_alpha": 0.25,         # Ward lobe width
    "sheen": 0.04,              # Schlick-Fresnel sheen strength
    "shadow": (0.0, 0.0, 0.0),  # (dx px, dy px, depth)
    "clamp_rgb": (0.16, 0.165, 0.175),
    "clutter": (),              # ruler, wires, screws, tape, text, spare_cord
    "psf": ("gauss2", 0.6, 2.5, 0.04),   # ("disc", radius) | ("gauss2", s1, s2, w2)
    "chroma": 0.0,              # lateral chromatic shift, relative, R +, B -
    "distortion": 0.0,          # radial displacement at the image corner, relative
    "vignetting": (0.15, 0.1, -0.05),    # (depth, centre dx, dy as fractions)
    "tilt_deg": 0.0,
    "offset_frac": 0.0,         # axis column off centre, fraction of the width
    "camera_mm": None,          # pinhole distance to the axis; None: orthographic
    "sensor": "bayer",          # bayer | mono
    "exposure": 0.75,           # fraction of the full well at radiance 1
    "full_well": 12000.0,
    "read_e": 6.0,
    "row_e": 3.0,
    "prnu": 0.008,
    "dsnu_e": 2.0,
    "tone": "srgb",             # srgb | linear
    "bits": 8,                  # 8 | 16 (16 only with tone linear, mono)
    "jpeg": 0,
}


def _look(case):
    unknown = set(case.look) - set(LOOK)
    if unknown:
        raise ValueError(f"case {case.name}: unknown look keys {sorted(unknown)}")
    out = dict(LOOK)
    out.update(case.look)
    return out


_SPARE = ("spare_cord",)
_PAPER_SETUP = dict(R0_mm=1.27, L0_mm=172.0 / 1.14, L_mm=172.0, W_mm=40.0)
_CLOSE_SETUP = dict(R0_mm=1.5, L0_mm=120.0 / 1.05, L_mm=120.0, W_mm=10.0)
_SHORT_SETUP = dict(R0_mm=1.0, L0_mm=100.0 / 1.2, L_mm=100.0, W_mm=30.0)
_THICK_SETUP = dict(R0_mm=2.5, L0_mm=150.0 / 1.1, L_mm=150.0, W_mm=25.0)
_THIN_SETUP = dict(R0_mm=0.6, L0_mm=120.0 / 1.08, L_mm=120.0, W_mm=20.0)

#: The validation set-ups, by name.
CASES = {c.name: c for c in [
    Case("softbox_paper",
         "Black rubber cords in front of white drawing paper, two soft lamps "
         "(area lights) left and right, Oren-Nayar rough diffuse, a soft shadow "
         "on the paper, aluminium clamps in view, colour camera (Bayer, sRGB).",
         **_PAPER_SETUP, px_per_mm=5.0, step_deg=2.0,
         look=dict(backdrop="paper", texture=0.07, shadow=(9.0, 5.0, 0.35),
                   lamps=(((-0.7, -1.0, -0.5), (1.0, 0.98, 0.95), 0.5, 1.6),
                          ((0.8, -1.0, -0.3), (0.95, 0.97, 1.0), 0.5, 1.1))),
         seed=11),
    Case("lightbox_defocus",
         "A light box behind the cords (backlit silhouette with a dim front fill), "
         "slightly out of focus (disc PSF of radius 1.8 px), vignetting about an "
         "off-centre point, mono machine-vision camera, linear 16-bit output with "
         "row and fixed-pattern noise.",
         **_SHORT_SETUP, px_per_mm=8.0, step_deg=1.0, before=6, after=7,
         margin_mm=(14.0, 8.0),
         look=dict(backdrop="lightbox", backdrop_rgb=(0.92, 0.92, 0.92), texture=0.01,
                   cord_rgb=(0.06, 0.06, 0.06), ambient=0.06,
                   lamps=(((0.0, -1.0, -0.3), (0.12, 0.12, 0.12), 0.8, 1.0),),
                   psf=("disc", 1.8), vignetting=(0.30, 0.18, 0.1), sensor="mono",
                   tone="linear", bits=16, exposure=0.8, row_e=6.0, specular=0.0,
                   sheen=0.0),
         seed=12),
    Case("velvet_bright_cords",
         "White silicone cords on black velvet, a key lamp above left and a rim "
         "lamp from behind that lights the cords' edges, wrapped diffuse, "
         "black plastic clamps barely seen on the velvet, scale calibrated by the "
         "pipeline (not given), JPEG quality 90.",
         **_THICK_SETUP, px_per_mm=5.0, step_deg=3.0, give_scale=False,
         look=dict(backdrop="fabric", backdrop_rgb=(0.025, 0.022, 0.03), texture=0.35,
                   cord_rgb=(0.80, 0.80, 0.77), diffuse="half_lambert",
                   lamps=(((-0.6, -1.0, -0.8), (1.0, 0.97, 0.92), 0.25, 1.3),),
                   rim=((0.3, 1.0, -0.5), (0.9, 0.95, 1.0), 0.9), ambient=0.05,
                   clamp_rgb=(0.03, 0.03, 0.03), jpeg=90, specular=0.08),
         seed=13),
    Case("crop_middle",
         "Only the middle third of the pair in view (the clamps far out of the "
         "picture), front lit on a grey card with a gradient; at large twist the "
         "helix ends leave the view.",
         **_PAPER_SETUP, px_per_mm=6.0, step_deg=2.0, crop=(0.33, 0.67),
         extra_deg=(90.0, 270.0, 540.0, 900.0),
         look=dict(backdrop="card", backdrop_rgb=(0.55, 0.55, 0.53), texture=0.03,
                   shadow=(6.0, 4.0, 0.25), vignetting=(0.2, 0.0, 0.3)),
         seed=14),
    Case("tilted_ruler",
         "The twist axis tilted by 3.5 degrees and off centre, a steel ruler with "
         "ticks and numbers beside it, natural-latex (tan) cords on a bright "
         "gradient backdrop.",
         **_PAPER_SETUP, px_per_mm=5.0, step_deg=2.0, margin_mm=(30.0, 10.0),
         look=dict(backdrop="gradient", backdrop_rgb=(0.92, 0.92, 0.90), texture=0.02,
                   cord_rgb=(0.62, 0.45, 0.22), tilt_deg=3.5, offset_frac=0.08,
                   clutter=("ruler",), shadow=(7.0, 6.0, 0.3), specular=0.12),
         seed=15),
    Case("perspective_glossy",
         "A pinhole camera 260 mm from the axis (the near filament magnified by "
         "up to 8 per cent), glossy cords with a Ward highlight, JPEG quality 80.",
         **_PAPER_SETUP, px_per_mm=5.0, step_deg=2.0,
         look=dict(backdrop="paper", texture=0.04, camera_mm=260.0,
                   cord_rgb=(0.03, 0.05, 0.12), specular=0.5, spec_alpha=0.12,
                   sheen=0.08, jpeg=80, shadow=(8.0, 5.0, 0.3)),
         seed=16),
    Case("cluttered_bench",
         "A cluttered bench: wires, screw heads, tape, printed text and a spare "
         "piece of the same cord in the margins, a strongly textured woven "
         "backdrop, close clamps (W = 10 mm).",
         **_CLOSE_SETUP, px_per_mm=7.0, step_deg=2.0, margin_mm=(26.0, 8.0),
         look=dict(backdrop="fabric", backdrop_rgb=(0.62, 0.60, 0.55), texture=0.18,
                   clutter=("wires", "screws", "tape", "text", "spare_cord"),
                   shadow=(8.0, 6.0, 0.3)),
         seed=17),
    Case("coloured_lamps",
         "Red rubber cords under a warm key lamp and a cool fill lamp, a Fresnel "
         "sheen at grazing angles, lateral chromatic shift, a bright gradient "
         "backdrop.",
         **_SHORT_SETUP, px_per_mm=8.0, step_deg=1.5, margin_mm=(14.0, 8.0),
         look=dict(backdrop="gradient", backdrop_rgb=(0.95, 0.93, 0.9), texture=0.02,
                   cord_rgb=(0.55, 0.05, 0.04),
                   lamps=(((-0.8, -1.0, -0.4), (1.0, 0.8, 0.55), 0.4, 1.6),
                          ((0.9, -0.8, 0.2), (0.55, 0.7, 1.0), 0.4, 0.8)),
                   sheen=0.15, chroma=0.0012, shadow=(7.0, 4.0, 0.25)),
         seed=18),
    Case("lowlight_jpeg",
         "Dim lab light: 8 per cent of the full well, strong fixed-pattern and row "
         "noise, Bayer demosaic, JPEG quality 60, coarse 4 px/mm.",
         **_PAPER_SETUP, px_per_mm=4.0, step_deg=4.0, before=4, after=5,
         look=dict(backdrop="paper", texture=0.05, exposure=0.08, read_e=5.0,
                   row_e=4.0, prnu=0.02, dsnu_e=4.0, jpeg=60),
         seed=19),
    Case("thin_coarse",
         "Thin cords (R0 = 0.6 mm, 2.4 px radius) at 4 px/mm, mono camera, a PSF "
         "with a wide veiling-glare halo, front lit on grey card.",
         **_THIN_SETUP, px_per_mm=4.0, step_deg=2.0, margin_mm=(14.0, 8.0),
         look=dict(backdrop="card", backdrop_rgb=(0.70, 0.70, 0.70), texture=0.03,
                   sensor="mono", psf=("gauss2", 0.7, 6.0, 0.12)),
         seed=20),
    Case("distorted_dark",
         "Pale latex cords on a matte black card, barrel distortion of 0.25 per "
         "cent at the frame corner, strong vignetting, 5-degree steps.",
         **_PAPER_SETUP, px_per_mm=6.0, step_deg=5.0, before=4, after=5,
         look=dict(backdrop="dark", backdrop_rgb=(0.04, 0.04, 0.045),
                   cord_rgb=(0.78, 0.68, 0.45), distortion=0.0025, texture=0.12,
                   vignetting=(0.35, -0.05, 0.05), clamp_rgb=(0.25, 0.25, 0.27)),
         seed=21),
    Case("coarse_steps",
         "10-degree steps through contact, thick cords (R0 = 2.5 mm), front lit "
         "on paper with a ruler and printed labels in the margins.",
         **_THICK_SETUP, px_per_mm=5.0, step_deg=10.0, before=5, after=6,
         extra_deg=(120.0, 300.0), margin_mm=(30.0, 10.0),
         look=dict(backdrop="paper", texture=0.06, clutter=("ruler", "text"),
                   shadow=(8.0, 5.0, 0.3)),
         seed=22),
]}


def case_angles(case, *, quick=False):
    """Twist angles of a case's frames, degrees.

    Frame 0 is the untwisted pair; then ``before`` consecutive multiples of the
    step below theta_c, ``after`` from theta_c on, and the extra angles (to the
    nearest multiple of the step). ``quick`` keeps 2 + 2 around theta_c and
    the last extra angle.

    Returns
    -------
    angles : (n,) ndarray of float, degrees, increasing
    """
    s = case.step_deg
    tc = case.theta_c_deg()
    k0 = math.ceil(tc / s)  # first multiple of the step at or after theta_c
    nb, na = (2, 2) if quick else (case.before, case.after)
    around = [s * k for k in range(k0 - nb, k0 + na)]
    extra = case.extra_deg[-1:] if quick else case.extra_deg
    far = [s * round((tc + e) / s) for e in extra]
    angles = sorted(set([0.0] + [a for a in around if a > 0] + far))
    return np.asarray(angles, dtype=float)


# --------------------------------------------------------------------------
# Geometry (own derivation from the paper's kinematics)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Shape:
    """The pair at one angle (mm, degrees), from ``model.solve``."""
    theta_deg: float
    contact: bool
    L_B_mm: float
    R_mm: float
    lam: float
    L_mm: float
    W_mm: float

    @property
    def z_top_mm(self):
        return (self.L_mm - self.L_B_mm) / 2 if self.contact else math.nan

    @property
    def z_bottom_mm(self):
        return (self.L_mm + self.L_B_mm) / 2 if self.contact else math.nan


def shapes(case, angles_deg):
    """Model shapes at each angle: one vectorised ``model.solve``.

    Before contact the filament radius is R0/sqrt(lambda) (volume conservation,
    eq. R); after contact ``solve``'s R, which is also the helix radius.
    """
    theta = np.radians(np.asarray(angles_deg, dtype=float))
    sol = model.solve(case.pair(), theta)
    lam = np.asarray(sol.stretch, dtype=float)
    contact = np.asarray(sol.contact, dtype=bool)
    R = np.where(contact, np.asarray(sol.R) / M_PER_MM, case.R0_mm / np.sqrt(lam))
    L_B = np.where(contact, np.asarray(sol.L_B) / M_PER_MM, 0.0)
    return [Shape(float(t), bool(c), float(lb), float(r), float(lm), case.L_mm, case.W_mm)
            for t, c, lb, r, lm in zip(angles_deg, contact, L_B, R, lam)]


def centre_lines(shape, *, ds_mm, into_mm=0.0):
    """Centre lines of both filaments, sampled every ``ds_mm`` of arc at most.

    Parameters
    ----------
    shape : Shape
    ds_mm : float, mm
    into_mm : float, mm
        Length by which the lines run on straight into the clamps (beyond z = 0
        and z = L).

    Returns
    -------
    lines : list of two (M, 3) ndarrays, mm, from z = -into_mm to z = L + into_mm

    Notes
    -----
    Filament 1 leaves the fixed clamp at (W/2, 0, 0) and reaches the turned
    clamp at (W/2 cos theta, W/2 sin theta, L). In contact the helix of radius
    R spans z in [(L - L_B)/2, (L + L_B)/2]. A straight segment from a clamp
    point C (|C| = W/2) to a helix point P (|P| = R) in the xy projection is
    tangent to the helix's circle at P when (C - P).P = 0, i.e. (W/2) R cos(phi
    - phi_C) = R^2: the helix starts at polar angle arccos(2R/W) = theta_c(R)/2
    past the clamp's (eq. thetac) and ends theta_c(R)/2 before the turned clamp's
    angle; in between the polar angle grows linearly with z (a uniform helix).
    Filament 2 is filament 1 turned by pi about z.
    """
    L, W, R = shape.L_mm, shape.W_mm, shape.R_mm
    th = math.radians(shape.theta_deg)
    C0 = np.array([W / 2, 0.0, 0.0])
    C1 = np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L])

    def straight(a, b):
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / ds_mm)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        return a + s * (b - a)

    if not shape.contact:
        f1 = straight(C0, C1)
    else:
        half = math.atan2(math.sqrt(max((W - 2 * R) * (W + 2 * R), 0.0)), 2 * R)
        sign = 1.0 if th >= 0 else -1.0
        phi0, phi1 = sign * half, th - sign * half
        z0, z1 = shape.z_top_mm, shape.z_bottom_mm
        arc = math.hypot(z1 - z0, R * (phi1 - phi0))
        n = max(2, int(math.ceil(arc / ds_mm)) + 1)
        s = np.linspace(0.0, 1.0, n)
        phi = phi0 + (phi1 - phi0) * s
        helix = np.column_stack([R * np.cos(phi), R * np.sin(phi), z0 + (z1 - z0) * s])
        f1 = np.vstack([straight(C0, helix[0])[:-1], helix, straight(helix[-1], C1)[1:]])
    # the filaments run on into the clamp blocks, so that their ends stay hidden
    if into_mm > 0:
        ext = np.array([0.0, 0.0, into_mm])
        f1 = np.vstack([straight(C0 - ext, C0)[:-1], f1, straight(C1, C1 + ext)[1:]])
    f2 = f1 * np.array([-1.0, -1.0, 1.0])
    return [f1, f2]


# --------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Camera:
    """World (mm) to image (px) mapping: pinhole or orthographic, tilt, axis position."""
    ppm: float
    cx: float          # column of the axis point z = L/2
    cy: float          # row of the axis point z = L/2
    tilt: float        # rad
    d_mm: float | None  # pinhole distance, None: orthographic
    L_mm: float
    width: int
    height: int

    def plane(self, p):
        """(a, b) camera-plane px (right, down, from the axis point), scale px/mm, depth y."""
        p = np.asarray(p, dtype=float)
        y = p[..., 1]
        s = np.full(y.shape, self.ppm) if self.d_mm is None else self.ppm * self.d_mm / (self.d_mm + y)
        return -p[..., 0] * s, (p[..., 2] - self.L_mm / 2) * s, s

    def to_pixel(self, a, b):
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        return self.cx + a * c + b * s, self.cy - a * s + b * c

    def to_plane(self, col, row):
        c, s = math.cos(self.tilt), math.sin(self.tilt)
        dc, dr = col - self.cx, row - self.cy
        return dc * c - dr * s, dc * s + dr * c

    def world_to_pixel(self, p):
        a, b, _ = self.plane(p)
        return self.to_pixel(a, b)


def _camera(case, lk):
    """Image size and the camera of a case."""
    ppm = case.px_per_mm
    side, clamp_len = case.margin_mm
    half_w_mm = case.W_mm / 2 + 2 * case.R0_mm + side
    if case.crop is None:
        zlo, zhi = -clamp_len, case.L_mm + clamp_len
    else:
        zlo, zhi = case.crop[0] * case.L_mm, case.crop[1] * case.L_mm
    width = int(round(2 * half_w_mm * ppm)) // 2 * 2
    height = int(round((zhi - zlo) * ppm)) // 2 * 2
    tilt = math.radians(lk["tilt_deg"])
    # room for the tilt: the pair's ends move sideways by (L/2) sin(tilt)
    width += int(round(abs(math.sin(tilt)) * (zhi - zlo) * ppm)) // 2 * 2
    cx = (width - 1) / 2 + lk["offset_frac"] * width
    cy = (height - 1) / 2 + ((zlo + zhi) / 2 - case.L_mm / 2) * -ppm
    return _Camera(ppm, cx, cy, tilt, lk["camera_mm"], case.L_mm, width, height)


# --------------------------------------------------------------------------
# Backdrop and clutter (fixed per case)
# --------------------------------------------------------------------------
def _smooth_noise(rng, h, w, sigma):
    n = rng.standard_normal((h, w)).astype(np.float32)
    if sigma > 0:
        n = cv2.GaussianBlur(n, (0, 0), sigma)
    return n / max(float(n.std()), 1e-9)


def _backdrop(case, lk, cam, rng):
    """Linear RGB radiance of the backdrop with its clutter, (H, W, 3) float32."""
    h, w = cam.height, cam.width
    base = np.array(lk["backdrop_rgb"], dtype=np.float32)
    t = lk["texture"]
    kind = lk["backdrop"]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == "paper":
        tex = (0.35 * _smooth_noise(rng, h, w, 0.6) + 0.45 * _smooth_noise(rng, h, w, 4.0)
               + 0.6 * _smooth_noise(rng, h, w, 30.0))
        # fibres: short thin strokes a little darker or brighter than the paper
        fib = np.zeros((h, w), np.float32)
        for _ in range(int(h * w / 900)):
            x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
            ang = rng.uniform(0, math.pi)
            ln = rng.uniform(3, 14)
            p0 = (int(x0 * 16), int(y0 * 16))
            p1 = (int((x0 + ln * math.cos(ang)) * 16), int((y0 + ln * math.sin(ang)) * 16))
            cv2.line(fib, p0, p1, float(rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5)),
                     1, cv2.LINE_AA, 4)
        tex = tex + 1.2 * cv2.GaussianBlur(fib, (0, 0), 0.5)
        img = base[None, None, :] * (1 + t * tex / 1.5)[..., None]
    elif kind == "fabric":
        p = 5.0 + rng.uniform(-0.5, 0.5)
        ang = rng.uniform(-0.2, 0.2)
        u = xx * math.cos(ang) + yy * math.sin(ang)
        v = -xx * math.sin(ang) + yy * math.cos(ang)
        warp = 0.6 * _smooth_noise(rng, h, w, 12.0)
        weave = np.sign(np.sin(2 * np.pi * u / p)) * np.sign(np.sin(2 * np.pi * v / p))
        # over-under threads: each cell shows the warp or the weft, rounded across
        thread = np.where(weave > 0, np.sin(np.pi * (v / p % 1.0)) ** 2,
                          np.sin(np.pi * (u / p % 1.0)) ** 2)
        thread = cv2.GaussianBlur(thread.astype(np.float32), (0, 0), 0.7)
        tex = 1.2 * (thread - 0.5) + 0.4 * _smooth_noise(rng, h, w, 1.0) + 0.5 * warp
        img = base[None, None, :] * np.clip(1 + t * tex, 0.05, None)[..., None]
    elif kind == "lightbox":
        tex = _smooth_noise(rng, h, w, 40.0)
        img = base[None, None, :] * (1 + t * tex)[..., None]
    elif kind == "gradient":
        g = 1.0 - 0.22 * (xx / w) - 0.12 * (yy / h)
        tex = _smooth_noise(rng, h, w, 2.0) * 0.5 + _smooth_noise(rng, h, w, 25.0)
        img = base[None, None, :] * (g * (1 + t * tex))[..., None]
    elif kind in ("dark", "card"):
        tex = 0.5 * _smooth_noise(rng, h, w, 0.8) + _smooth_noise(rng, h, w, 15.0)
        img = base[None, None, :] * np.clip(1 + t * tex, 0.2, None)[..., None]
    else:
        raise ValueError(f"backdrop = {kind!r}")
    img = img.astype(np.float32)
    spare = []
    for item in lk["clutter"]:
        spare += _CLUTTER[item](img, case, lk, cam, rng) or []
    return img, spare


def _margins(case, cam):
    """Column ranges (x0, x1) of the left and right margins, clear of the pair by 5 mm."""
    keep = (case.W_mm / 2 + 2 * case.R0_mm + 5.0) * cam.ppm
    shift = abs(math.sin(cam.tilt)) * cam.height / 2
    left = (4, int(cam.cx - keep - shift))
    right = (int(cam.cx + keep + shift), cam.width - 4)
    return left, right


def _ruler(img, case, lk, cam, rng):
    """A steel ruler along the left margin with mm ticks and cm numbers."""
    (x0, x1), _ = _margins(case, cam)
    ppm = cam.ppm
    wpx = min(int(12 * ppm), x1 - x0 - 4)
    if wpx < 20:
        return
    xr0 = x0 + 2
    steel = np.array([0.62, 0.63, 0.66], np.float32)
    band = np.linspace(0.9, 1.1, wpx, dtype=np.float32)[None, :, None]
    img[:, xr0:xr0 + wpx] = steel * band
    ink = (0.03, 0.03, 0.03)
    start = rng.uniform(0, 10) * ppm
    mm = 0
    y = start
    while y < cam.height:
        ln = 1.0 if mm % 10 == 0 else (0.7 if mm % 5 == 0 else 0.45)
        cv2.line(img, (xr0 * 16, int(y * 16)), (int((xr0 + ln * wpx * 0.45) * 16), int(y * 16)),
                 ink, 1, cv2.LINE_AA, 4)
        if mm % 10 == 0 and mm:
            _put_text(img, str(mm // 10), (int(xr0 + 0.5 * wpx), int(y + 4)), 0.06 * ppm, ink)
        mm += 1
        y += ppm


def _put_text(img, text, org, scale, rgb, thickness=1):
    """Anti-aliased text on a float image (OpenCV draws text on 8-bit images only)."""
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    h, w = img.shape[:2]
    x0, y0 = max(org[0] - 2, 0), max(org[1] - th - 2, 0)
    x1, y1 = min(org[0] + tw + 2, w), min(org[1] + base + 2, h)
    if x1 <= x0 or y1 <= y0:
        return
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.putText(m, text, (org[0] - x0, org[1] - y0), cv2.FONT_HERSHEY_SIMPLEX, scale, 255,
                thickness, cv2.LINE_AA)
    a = (m.astype(np.float32) / 255)[..., None]
    img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - a) + np.array(rgb, np.float32) * a


def _wires(img, case, lk, cam, rng):
    """Two insulated wires running through the right margin, shaded as round tubes."""
    _, (x0, x1) = _margins(case, cam)
    if x1 - x0 < 12:
        return
    for col, r in (((0.55, 0.05, 0.04), 1.2), ((0.05, 0.05, 0.06), 0.9)):
        ys = np.linspace(-20, cam.height + 20, 40)
        xc = rng.uniform(x0 + 0.3 * (x1 - x0), x1 - 0.2 * (x1 - x0))
        xs = xc + 0.25 * (x1 - x0) * np.sin(ys / cam.height * rng.uniform(2, 5)
                                            + rng.uniform(0, 6))
        xs = np.clip(xs, x0 + r * cam.ppm, x1 - r * cam.ppm)
        _draw_tube(img, np.column_stack([xs, ys]), r * cam.ppm, np.array(col, np.float32))


def _draw_tube(img, pts, r, rgb):
    """A shaded tube of radius r px along an image polyline (clutter, lying on the backdrop)."""
    h, w = img.shape[:2]
    dense = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.linalg.norm(b - a) / 0.5))
        dense += list(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    dense = np.asarray(dense)
    x0, y0 = np.floor(dense.min(0) - r - 2).astype(int)
    x1, y1 = np.ceil(dense.max(0) + r + 2).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 <= x0 or y1 <= y0:
        return
    yy, xx = np.mgrid[y0:y1, x0:x1]
    q = np.column_stack([xx.ravel(), yy.ravel()]).astype(float)
    dist, idx = cKDTree(dense).query(q, distance_upper_bound=r + 1.5)
    hit = np.isfinite(dist)
    cov = np.clip(r - np.where(hit, dist, r + 2) + 0.5, 0, 1)
    off = np.zeros_like(dist)
    off[hit] = ((q[hit] - dense[idx[hit]]) @ np.array([-0.6, -0.8]))
    nz = np.sqrt(np.clip(1 - (np.where(hit, dist, r) / r) ** 2, 0, 1))
    shade = np.clip(0.25 + 0.85 * (0.5 * nz + 0.5 * off / r), 0.05, None)
    col = (rgb[None, :] * shade[:, None] + 0.25 * nz[:, None] ** 40).astype(np.float32)
    sub = img[y0:y1, x0:x1].reshape(-1, 3)
    c = cov[:, None].astype(np.float32)
    img[y0:y1, x0:x1] = (sub * (1 - c) + col * c).reshape(y1 - y0, x1 - x0, 3)


def _screws(img, case, lk, cam, rng):
    """Three slotted screw heads in the margins (steel discs with a dark slot)."""
    (l0, l1), (r0, r1) = _margins(case, cam)
    rad = 3.0 * cam.ppm
    for x0, x1 in ((l0, l1), (r0, r1), (r0, r1)):
        if x1 - x0 < 2 * rad + 4:
            continue
        cx, cy = rng.uniform(x0 + rad + 2, x1 - rad - 2), rng.uniform(rad, cam.height - rad)
        r0, r1 = max(int(cy - rad - 2), 0), min(int(cy + rad + 3), cam.height)
        c0, c1 = max(int(cx - rad - 2), 0), min(int(cx + rad + 3), cam.width)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        d = np.hypot(xx - cx, yy - cy)
        cov = np.clip(rad - d + 0.5, 0, 1)[..., None].astype(np.float32)
        shade = (0.55 + 0.3 * (cx - xx) / rad * 0.5 - 0.2 * (d / rad) ** 4)[..., None]
        img[r0:r1, c0:c1] = (img[r0:r1, c0:c1] * (1 - cov)
                             + (np.array([0.55, 0.56, 0.6], np.float32) * shade) * cov)
        ang = rng.uniform(0, math.pi)
        dx, dy = rad * 0.8 * math.cos(ang), rad * 0.8 * math.sin(ang)
        cv2.line(img, (int((cx - dx) * 16), int((cy - dy) * 16)),
                 (int((cx + dx) * 16), int((cy + dy) * 16)), (0.05, 0.05, 0.05),
                 max(1, int(0.5 * cam.ppm)), cv2.LINE_AA, 4)


def _tape(img, case, lk, cam, rng):
    """A strip of translucent masking tape across the left margin."""
    (x0, x1), _ = _margins(case, cam)
    if x1 - x0 < 10:
        return
    y = rng.uniform(0.2, 0.8) * cam.height
    th = 18 * cam.ppm
    pts = np.array([[x0 - 5, y], [x1 - 3, y - 0.15 * th], [x1 - 3, y + 0.85 * th],
                    [x0 - 5, y + th]], np.float32)
    mask = np.zeros(img.shape[:2], np.float32)
    cv2.fillPoly(mask, [np.round(pts * 16).astype(np.int32)], 1.0, cv2.LINE_AA, 4)
    m = (0.6 * mask)[..., None]
    img[:] = img * (1 - m) + np.array([0.86, 0.80, 0.62], np.float32) * m


def _text(img, case, lk, cam, rng):
    """Printed labels in both margins (a sample name, a date, a scale note)."""
    (l0, l1), (r0, r1) = _margins(case, cam)
    words = ["run 7", "sample B", "L=172", "12/03", "mu 1.43", "W 40 mm", "latex #2"]
    for x0, x1 in ((l0, l1), (r0, r1)):
        if x1 - x0 < 30:
            continue
        for _ in range(3):
            s = str(rng.choice(words))
            y = int(rng.uniform(0.05, 0.95) * cam.height)
            _put_text(img, s, (int(x0 + 3), y), max(0.3, (x1 - x0) / 180.0), (0.04, 0.04, 0.05))


def _spare(img, case, lk, cam, rng):
    """A spare piece of the same cord, lying in the lower right corner (drawn per frame)."""
    _, (x0, x1) = _margins(case, cam)
    if x1 - x0 < 30:
        return []
    r = case.R0_mm * cam.ppm
    y = 0.85 * cam.height
    pts = np.array([[x0 + 0.2 * (x1 - x0), y + 10], [x0 + 0.5 * (x1 - x0), y - 15],
                    [x1 - 3 * r, y - 40]])
    return [(pts, r)]


_CLUTTER = {"ruler": _ruler, "wires": _wires, "screws": _screws, "tape": _tape,
            "text": _text, "spare_cord": _spare}


# --------------------------------------------------------------------------
# Shading
# --------------------------------------------------------------------------
def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _lamp_dirs(lk):
    """Point lamps (unit direction towards the lamp, RGB power), area lamps spread on a disc."""
    out = []
    for d, rgb, spread, power in lk["lamps"]:
        d = _unit(d)
        k = 5 if spread > 0 else 1
        e1 = _unit(np.cross(d, [0.0, 0.0, 1.0]) + 1e-9)
        e2 = np.cross(d, e1)
        for j in range(k):
            # a sunflower pattern over a disc of radius `spread` (soft shadows' cousin)
            rr = spread * math.sqrt((j + 0.5) / k)
            a = j * 2.39996
            out.append((_unit(d + rr * (math.cos(a) * e1 + math.sin(a) * e2)),
                        np.array(rgb) * power / k))
    return out


def _shade(n, v, lk, lamps):
    """Outgoing radiance (N, 3) of a cord at unit normals n (N, 3), view directions v (N, 3).

    Every angle comes from dot products: with c_i = n.l, c_r = n.v and l.v,
    Oren-Nayar's cos(phi_i - phi_r) = (l.v - c_i c_r) / (sin theta_i sin theta_r),
    sin(alpha) tan(beta) = sqrt(1 - min(c)^2) sqrt(1 - max(c)^2) / max(c), and
    Ward's n.h = (c_i + c_r) / |l + v|.
    """
    alb = np.array(lk["cord_rgb"])
    Lm = np.array([d for d, _ in lamps])          # (K, 3)
    rgb = np.array([c for _, c in lamps])         # (K, 3)
    nl = n @ Lm.T                                 # (N, K)
    lv = v @ Lm.T
    nv = np.clip(np.einsum("ij,ij->i", n, v), 1e-4, 1.0)[:, None]
    if lk["diffuse"] == "half_lambert":
        diff = (0.5 * nl + 0.5) ** 2
    else:  # Oren-Nayar
        sig2 = lk["roughness"] ** 2
        A = 1 - 0.5 * sig2 / (sig2 + 0.33)
        B = 0.45 * sig2 / (sig2 + 0.09)
        ci = np.clip(nl, 0, 1)
        si, sr = np.sqrt(1 - ci ** 2), np.sqrt(1 - nv ** 2)
        cphi = np.clip((lv - ci * nv) / np.maximum(si * sr, 1e-9), 0, None)
        cmin, cmax = np.minimum(ci, nv), np.maximum(ci, nv)
        sa_tb = np.sqrt(1 - cmin ** 2) * np.sqrt(1 - cmax ** 2) / np.maximum(cmax, 1e-4)
        diff = ci * (A + B * cphi * sa_tb)
    out = alb[None, :] * (lk["ambient"] + diff @ rgb)
    if lk["specular"] > 0:
        ci = np.clip(nl, 0, 1)
        nh = np.clip((nl + nv) / np.sqrt(np.maximum(2 + 2 * lv, 1e-9)), 1e-4, 1)
        a2 = lk["spec_alpha"] ** 2
        ward = np.exp(-(1 - nh ** 2) / (nh ** 2 * a2)) / (4 * math.pi * a2
                                                           * np.sqrt(np.maximum(ci * nv, 1e-6)))
        out += (lk["specular"] * ward * ci) @ rgb
    if lk["rim"] is not None:
        d, rim_rgb, power = lk["rim"]
        c = np.clip(n @ _unit(d), 0, 1)
        out += (c ** 1.5)[:, None] * (np.array(rim_rgb) * power * alb * 1.5)[None, :]
    if lk["sheen"] > 0:
        F = 0.04 + 0.96 * (1 - nv[:, 0]) ** 5
        out += (lk["sheen"] * F * 6)[:, None] * np.array([0.9, 0.92, 1.0])[None, :]
    return out


# --------------------------------------------------------------------------
# Rasterisation
# --------------------------------------------------------------------------
_SUB = np.array([[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]])
_H = 0.5  # sub-pixel size, px


def _nearest(pa, tree, q, upper):
    """Nearest point of a 2-D polyline to each query point.

    The k-d tree of the vertices gives the nearest vertex; the exact distance
    is then the smaller of the distances to the two segments that meet there.

    Returns
    -------
    hit : (N,) bool, within ``upper`` of a vertex
    j0, t, dist : (hit.sum(),) segment index, parameter in [0, 1], distance (px)
    """
    dist0, i = tree.query(q, distance_upper_bound=upper)
    hit = np.isfinite(dist0)
    qi, ii = q[hit], i[hit]
    best_d = np.full(qi.shape[0], np.inf)
    best_j = np.zeros(qi.shape[0], dtype=int)
    best_t = np.zeros(qi.shape[0])
    m = len(pa)
    for j0 in (ii - 1, ii):
        j0 = np.clip(j0, 0, m - 2)
        A = pa[j0]
        seg = pa[j0 + 1] - A
        L2 = np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-18)
        t = np.clip(np.einsum("ij,ij->i", qi - A, seg) / L2, 0, 1)
        d = np.hypot(*(qi - A - t[:, None] * seg).T)
        better = d < best_d
        best_d[better], best_j[better], best_t[better] = d[better], j0[better], t[better]
    return hit, best_j, best_t, best_d


class _Tube:
    """A tube of radius R (mm) around a 3-D polyline, seen by a camera."""

    def __init__(self, P, R_mm, cam):
        self.P = P
        a, b, self.s = cam.plane(P)
        self.pa = np.column_stack([a, b])
        self.rpx = R_mm * self.s
        self.tree = cKDTree(self.pa)
        self.cam = cam

    def signed_distance(self, q):
        """Distance outside the tube's outline (px, negative inside) of plane points (N, 2)."""
        hit, j0, t, d = _nearest(self.pa, self.tree, q, float(self.rpx.max()) + 2.0)
        out = np.full(q.shape[0], np.inf)
        r = self.rpx[j0] + t * (self.rpx[j0 + 1] - self.rpx[j0])
        out[hit] = d - r
        return out

    def samples(self, q):
        """Coverage (N,), depth (N,), unit normal (N, 3), surface point (N, 3) mm and
        signed distance outside the outline (N,) px.

        The normal is rebuilt from the nearest centre-line point c and the
        tangent there: the sample's offset from c in the image is the projection
        of R n with n perpendicular to the tangent, which fixes n's component
        along that offset; the rest points towards the camera.
        """
        P, pa, rpx, s = self.P, self.pa, self.rpx, self.s
        hit, j0, t, dd = _nearest(pa, self.tree, q, float(rpx.max()) + 2.0)
        N = q.shape[0]
        cov = np.zeros(N)
        depth = np.full(N, np.inf)
        normal = np.zeros((N, 3))
        point = np.zeros((N, 3))
        sdist = np.full(N, np.inf)
        if not hit.any():
            return cov, depth, normal, point, sdist
        r = rpx[j0] + t * (rpx[j0 + 1] - rpx[j0])
        ss = s[j0] + t * (s[j0 + 1] - s[j0])
        c3 = P[j0] + t[:, None] * (P[j0 + 1] - P[j0])
        tan = _unit(P[j0 + 1] - P[j0])
        off = q[hit] - (pa[j0] + t[:, None] * (pa[j0 + 1] - pa[j0]))
        dn = np.maximum(dd, 1e-9)
        sfrac = np.clip(dd / r, 0, 1)
        # image right is world -x, image down world +z
        m3 = np.column_stack([-off[:, 0] / dn, np.zeros_like(dn), off[:, 1] / dn])
        m3 -= tan * np.einsum("ij,ij->i", m3, tan)[:, None]
        # beyond a polyline's end the offset runs along the tangent: use the
        # in-image perpendicular of the tangent there (the cap is under a clamp)
        perp = np.column_stack([tan[:, 2], np.zeros_like(dn), tan[:, 0]])
        small = np.linalg.norm(m3, axis=1) < 1e-6
        m3[small] = perp[small] + 1e-9
        m3 = _unit(m3)
        k3 = np.cross(tan, m3)
        k3 *= np.where(k3[:, 1] > 0, -1.0, 1.0)[:, None]  # towards the camera (-y)
        k3 = _unit(k3)
        nrm = sfrac[:, None] * m3 + np.sqrt(1 - sfrac ** 2)[:, None] * k3
        surf = c3 + (r / ss)[:, None] * nrm
        cov[hit] = np.clip((r - dd) / _H + 0.5, 0, 1)
        depth[hit] = surf[:, 1]
        normal[hit] = nrm
        point[hit] = surf
        sdist[hit] = dd - r
        return cov, depth, normal, point, sdist


def _clamp_samples(case, theta_deg, cam, cols, rows):
    """Coverage and face normals of the two clamp blocks at the sample points."""
    a, b = cam.to_plane(cols, rows)
    hx = case.W_mm / 2 + 2 * case.R0_mm + 3.0
    hy = 4.0 + case.R0_mm
    depth_len = 40.0
    cov = np.zeros(a.shape)
    nrm = np.zeros(a.shape + (3,))
    nrm[:, 1] = -1.0
    for zface, ang, up in ((0.0, 0.0, True), (case.L_mm, math.radians(theta_deg), False)):
        c, s = math.cos(ang), math.sin(ang)
        corners = np.array([[sx * hx, sy * hy] for sx in (-1, 1) for sy in (-1, 1)])
        xy = corners @ np.array([[c, s], [-s, c]])
        # the face's row where the filaments enter it (y = 0): a pinhole sees the
        # block's underside between its front and back edges, drawn as part of it
        sc = cam.ppm
        b_face = (zface - case.L_mm / 2) * sc
        x = -a / sc
        xmin, xmax = xy[:, 0].min(), xy[:, 0].max()
        if up:
            sd_b = b_face - b
        else:
            sd_b = b - b_face
        sd = np.minimum(np.minimum(sd_b, (x - xmin) * sc), (xmax - x) * sc)
        sd = np.minimum(sd, (depth_len * sc) - np.abs(b - b_face))
        cv = np.clip(sd + 0.5, 0, 1)  # one sample per pixel: a 1-px box across the edge
        # the face a ray along +y meets first: of the two faces turned towards the
        # camera, the one whose outward normal points to -x left of the front corner
        normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) \
            @ np.array([[c, s], [-s, c]])
        front = normals[normals[:, 1] < -1e-9]
        x_front = xy[np.argmin(xy[:, 1]), 0]
        if len(front) == 1:
            nw = np.repeat(front, len(x), axis=0)
        else:
            left = front[np.argmin(front[:, 0])]
            right = front[np.argmax(front[:, 0])]
            nw = np.where((x < x_front)[:, None], left[None, :], right[None, :])
        m = cv > cov
        cov = np.maximum(cov, cv)
        nrm[m, 0], nrm[m, 1], nrm[m, 2] = nw[m, 0], nw[m, 1], 0.0
    return cov, nrm


def _object_mask(tubes, cam, case, spare):
    """Pixels that can hold each tube (a thick drawing of its outline), and the clamps'.

    Returns
    -------
    masks : (n_tubes, H, W) bool
    clamp : (H, W) bool
    """
    h, w = cam.height, cam.width
    masks = np.zeros((len(tubes), h, w), bool)
    for k, t in enumerate(tubes):
        m = np.zeros((h, w), np.uint8)
        col, row = cam.to_pixel(t.pa[:, 0], t.pa[:, 1])
        pts = np.round(np.column_stack([col, row]) * 16).astype(np.int32)
        th = int(math.ceil(2 * t.rpx.max() + 3))
        cv2.polylines(m, [pts], False, 1, th, cv2.LINE_8, 4)
        masks[k] = m > 0
    clamp = np.zeros((h, w), np.uint8)
    half = (case.W_mm / 2 + 2 * case.R0_mm + 3.0 + 4.0 + case.R0_mm) * cam.ppm * 1.15 + 3
    for zf, sign in ((0.0, -1), (case.L_mm, 1)):
        b0 = (zf - case.L_mm / 2) * cam.ppm - sign * 3
        quad = []
        for a_, b_ in ((-half, b0), (half, b0), (half, b0 + sign * 60 * cam.ppm),
                       (-half, b0 + sign * 60 * cam.ppm)):
            quad.append(cam.to_pixel(a_, b_))
        cv2.fillPoly(clamp, [np.round(np.array(quad) * 16).astype(np.int32)], 1, cv2.LINE_8, 4)
    return masks, clamp > 0


def _composite(layers, bg, lk, lamps, cam, case):
    """Shade the tubes' samples and composite them over the backdrop, farthest first.

    Parameters
    ----------
    layers : list of (coverage (N,), depth (N,), normal (N, 3), point (N, 3))
        The first two are the pair's filaments (they count in the coverage
        returned, which casts the shadow); any others lie on the backdrop.
    bg : (N, 3) backdrop radiance

    Returns
    -------
    rgb : (N, 3), alpha : (N,) coverage of the pair
    """
    n = bg.shape[0]
    rgbs = []
    for cov, depth, nrm, pt in layers:
        col = np.zeros((n, 3))
        hit = cov > 0
        if hit.any():
            if cam.d_mm is None:
                vv = np.tile([0.0, -1.0, 0.0], (int(hit.sum()), 1))
            else:
                vv = _unit(np.array([0.0, -cam.d_mm, case.L_mm / 2])[None, :] - pt[hit])
            col[hit] = _shade(nrm[hit], vv, lk, lamps)
        rgbs.append(col)
    order = np.argsort(-np.stack([l[1] for l in layers]), axis=0)
    covs = np.stack([l[0] for l in layers])
    rgbs = np.stack(rgbs)
    idx = np.arange(n)
    acc = bg.astype(float).copy()
    a_all = np.zeros(n)
    for k in range(len(layers)):
        li = order[k]
        c = covs[li, idx]
        acc = acc * (1 - c[:, None]) + rgbs[li, idx] * c[:, None]
        a_all = a_all + (1 - a_all) * np.where(li < 2, c, 0.0)
    return acc, a_all


def _subset(fn, q, keep):
    """fn(q[keep]) scattered back to len(q) rows (coverage 0, depth inf elsewhere)."""
    n = q.shape[0]
    cov, depth, nrm, pt, sd = fn(q[keep])
    out = (np.zeros(n), np.full(n, np.inf), np.zeros((n, 3)), np.zeros((n, 3)),
           np.full(n, np.inf))
    for o, v in zip(out, (cov, depth, nrm, pt, sd)):
        o[keep] = v
    return out


def _render_linear(case, lk, cam, shape, backdrop, spare, lamps, clamps):
    """Linear RGB radiance of one frame (H, W, 3) float32, and the objects' coverage (H, W)."""
    ds = 0.4 / (case.px_per_mm * (1.1 if cam.d_mm else 1.0))
    tubes = [_Tube(P, shape.R_mm, cam)
             for P in centre_lines(shape, ds_mm=ds, into_mm=case.margin_mm[1] + 5.0)]
    flat = replace(cam, d_mm=None)
    for pts, r in spare:  # the spare cord lies on the backdrop, far behind the pair
        a, b = cam.to_plane(pts[:, 0], pts[:, 1])
        P = np.column_stack([-a / cam.ppm, np.full(len(a), 60.0), b / cam.ppm + case.L_mm / 2])
        tubes.append(_Tube(_resample(P, ds), r / cam.ppm, flat))
    masks, cmask = _object_mask(tubes, cam, case, spare)
    img = backdrop.copy()
    alpha = np.zeros(img.shape[:2], np.float32)
    mask = np.any(masks, axis=0)
    rr, cc = np.nonzero(mask)
    if rr.size:
        # one sample at the centre of pixels away from every outline, 2 x 2 at the
        # others (a sub-sample's coverage changes within 0.5 px of it); each tube
        # is only asked about the pixels of its own mask
        q0 = np.column_stack(cam.to_plane(cc.astype(float), rr.astype(float)))
        mine = [m[rr, cc] for m in masks]
        centre = [_subset(t.samples, q0, k) for t, k in zip(tubes, mine)]
        sd = np.stack([c[4] for c in centre])
        edge = np.any(np.abs(sd) < 0.9, axis=0)
        inner = ~edge & np.any(sd < 0, axis=0)
        sub = [tuple(x[inner] for x in c[:4]) for c in centre]
        pix, a_pix = _composite(sub, backdrop[rr[inner], cc[inner]], lk, lamps, cam, case)
        img[rr[inner], cc[inner]] = pix
        alpha[rr[inner], cc[inner]] = a_pix
        re, ce = rr[edge], cc[edge]
        cols = (ce[:, None] + _SUB[None, :, 0]).ravel()
        rows = (re[:, None] + _SUB[None, :, 1]).ravel()
        q = np.column_stack(cam.to_plane(cols, rows))
        near = [np.repeat(sdk[edge] < 1.6, 4) for sdk in sd]
        layers = [_subset(t.samples, q, k)[:4] for t, k in zip(tubes, near)]
        bg = np.repeat(backdrop[re, ce].astype(float), 4, axis=0)
        pix, a_pix = _composite(layers, bg, lk, lamps, cam, case)
        img[re, ce] = pix.reshape(-1, 4, 3).mean(axis=1)
        alpha[re, ce] = a_pix.reshape(-1, 4).mean(axis=1)
    if clamps:
        rr, cc = np.nonzero(cmask)
        ccov, cn = _clamp_samples(case, shape.theta_deg, cam, cc.astype(float), rr.astype(float))
        on = ccov > 0
        rr, cc, ccov, cn = rr[on], cc[on], ccov[on], cn[on]
        alb = np.array(lk["clamp_rgb"])
        ccol = np.tile(alb * lk["ambient"], (rr.size, 1))
        for ldir, rgb in lamps:
            ccol += alb[None, :] * np.clip(cn @ ldir, 0, 1)[:, None] * rgb[None, :]
        c = ccov[:, None]
        img[rr, cc] = img[rr, cc] * (1 - c) + ccol * c
        alpha[rr, cc] = alpha[rr, cc] + (1 - alpha[rr, cc]) * ccov
    return img, alpha


def _resample(P, ds):
    """Resample a 3-D polyline (M, 3) so that no segment exceeds ds."""
    out = [P[:1]]
    for a, b in zip(P[:-1], P[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / ds)))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)


# --------------------------------------------------------------------------
# Optics and sensor
# --------------------------------------------------------------------------
def _psf(img, lk):
    p = lk["psf"]
    if p[0] == "disc":
        r = float(p[1])
        n = int(math.ceil(r)) + 1
        yy, xx = np.mgrid[-n:n + 1, -n:n + 1]
        # anti-aliased disc: coverage of each kernel pixel by the circle
        k = np.clip(r - np.hypot(xx, yy) + 0.5, 0, 1).astype(np.float32)
        k /= k.sum()
        return cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)
    _, s1, s2, w2 = p
    a = cv2.GaussianBlur(img, (0, 0), s1, borderType=cv2.BORDER_REFLECT)
    b = cv2.GaussianBlur(img, (0, 0), s2, borderType=cv2.BORDER_REFLECT)
    return (1 - w2) * a + w2 * b


def _warp_maps(lk, h, w):
    """Per-channel source maps for radial distortion and lateral chromatic shift."""
    k = lk["distortion"]
    ch = lk["chroma"]
    if k == 0 and ch == 0:
        return None
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    cx, cy = (w - 1) / 2, (h - 1) / 2
    rc2 = cx ** 2 + cy ** 2
    dx, dy = xx - cx, yy - cy
    rho2 = (dx ** 2 + dy ** 2) / rc2
    maps = []
    for c in (ch, 0.0, -ch):
        f = 1 + k * rho2 + c  # barrel: the scene point shown at p lies farther out
        maps.append(((cx + dx * f).astype(np.float32), (cy + dy * f).astype(np.float32)))
    return maps


def _vignette(lk, h, w):
    depth, fx, fy = lk["vignetting"]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    cx, cy = (w - 1) * (0.5 + fx), (h - 1) * (0.5 + fy)
    rr = ((xx - cx) ** 2 + (yy - cy) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    return (1 - depth * rr / (1 + 0.5 * rr)).astype(np.float32)


def _srgb(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _sensor(lin, lk, fixed, rng):
    """Electrons, noise, ADC, demosaic, tone curve, quantisation and JPEG."""
    h, w = lin.shape[:2]
    fw = lk["full_well"]
    if lk["sensor"] == "mono":
        sig = (lin @ np.array([0.3, 0.55, 0.15], np.float32))
    else:
        sig = np.empty((h, w), np.float32)  # RGGB mosaic
        sig[0::2, 0::2] = lin[0::2, 0::2, 0]
        sig[0::2, 1::2] = lin[0::2, 1::2, 1]
        sig[1::2, 0::2] = lin[1::2, 0::2, 1]
        sig[1::2, 1::2] = lin[1::2, 1::2, 2]
    e = np.clip(sig, 0, None) * fw * lk["exposure"] * fixed["prnu"]
    e = e + rng.standard_normal(e.shape, dtype=np.float32) * np.sqrt(e + lk["read_e"] ** 2)
    e = e + fixed["dsnu"] + rng.standard_normal((h, 1), dtype=np.float32) * lk["row_e"]
    dn = np.clip(np.round(e / fw * 4000 + 64), 0, 4095).astype(np.uint16)  # 12-bit ADC
    gain = 1.0 / lk["exposure"]
    if lk["sensor"] == "mono":
        x = (dn.astype(np.float32) - 64) / 4000 * gain
    else:
        raw = (dn.astype(np.uint16) * 16)
        rgb = cv2.cvtColor(raw, cv2.COLOR_BayerBG2RGB).astype(np.float32) / 16
        x = (rgb - 64) / 4000 * gain
        x = x * np.array(fixed["wb"], np.float32)
    if lk["bits"] == 16:
        return np.round(np.clip(x, 0, 1) * 65535).astype(np.uint16)
    # the tone curve through a 16384-entry table (finer than the 12-bit ADC)
    table = np.linspace(0, 1, 16384)
    table = np.round(255 * (_srgb(table) if lk["tone"] == "srgb" else table)).astype(np.uint8)
    out = table[np.clip(np.round(x * 16383), 0, 16383).astype(np.int32)]
    if lk["jpeg"]:
        enc = out if out.ndim == 2 else cv2.cvtColor(out, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".jpg", enc, [cv2.IMWRITE_JPEG_QUALITY, int(lk["jpeg"])])
        dec = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        out = dec if dec.ndim == 2 else cv2.cvtColor(dec, cv2.COLOR_BGR2RGB)
    return out


# --------------------------------------------------------------------------
# Public: render a case
# --------------------------------------------------------------------------
def _in_view(cam, case, z_mm):
    """True when the axis point at height z lies inside the frame, 1.5 mm from its edges."""
    if not math.isfinite(z_mm):
        return False
    col, row = cam.world_to_pixel(np.array([0.0, 0.0, z_mm]))
    m = 1.5 * cam.ppm
    return bool(m <= col <= cam.width - 1 - m and m <= row <= cam.height - 1 - m)


def sequence_truth(case, *, quick=False):
    """Ground truth of a case without rendering.

    Returns
    -------
    frames : dict of (n,) ndarrays
        ``theta_deg``, ``contact``, ``L_B_mm``, ``R_mm``, ``z_top_mm``,
        ``z_bottom_mm``, ``top_in_view``, ``bottom_in_view``, ``lambda``.
    sequence : dict
        ``theta_c_deg`` (``model.theta_c``), ``px_per_mm`` (true scale in the
        plane through the axis, at the image centre), ``step_deg``,
        ``width_px``, ``height_px``, ``axis_tilt_deg``, ``axis_x_px`` (column of
        the axis at z = L/2), ``camera_mm``, ``distortion`` (relative radial
        displacement at the corner), ``clamps_in_view``, ``scale_given``.
    """
    lk = _look(case)
    cam = _camera(case, lk)
    angles = case_angles(case, quick=quick)
    sh = shapes(case, angles)
    fr = {
        "theta_deg": angles,
        "contact": np.array([s.contact for s in sh]),
        "L_B_mm": np.array([s.L_B_mm for s in sh]),
        "R_mm": np.array([s.R_mm for s in sh]),
        "z_top_mm": np.array([s.z_top_mm for s in sh]),
        "z_bottom_mm": np.array([s.z_bottom_mm for s in sh]),
        "top_in_view": np.array([_in_view(cam, case, s.z_top_mm) for s in sh]),
        "bottom_in_view": np.array([_in_view(cam, case, s.z_bottom_mm) for s in sh]),
        "lambda": np.array([s.lam for s in sh]),
    }
    seq = {"theta_c_deg": case.theta_c_deg(), "px_per_mm": case.px_per_mm,
           "step_deg": case.step_deg, "width_px": cam.width, "height_px": cam.height,
           "axis_tilt_deg": lk["tilt_deg"], "axis_x_px": cam.cx,
           "camera_mm": lk["camera_mm"], "distortion": lk["distortion"],
           "clamps_in_view": case.crop is None, "scale_given": case.give_scale}
    return fr, seq


def render_case(case, *, quick=False, only=None):
    """Render every frame of a case.

    Parameters
    ----------
    case : Case
    quick : bool, keyword-only
        Fewer frames (see :func:`case_angles`).
    only : sequence of int, optional, keyword-only
        Render only these frames (the truth still lists every frame).

    Returns
    -------
    frames : (n, H, W[, 3]) ndarray of uint8 or uint16
        RGB for a Bayer sensor, grey for a mono one.
    truth : (dict, dict)
        As :func:`sequence_truth`.

    Notes
    -----
    Deterministic: the backdrop, clutter and fixed-pattern noise are drawn from
    ``numpy.random.default_rng([case.seed, 0])``, frame k's noise from
    ``default_rng([case.seed, 1, k])``.
    """
    lk = _look(case)
    cam = _camera(case, lk)
    rng = np.random.default_rng([case.seed, 0])
    backdrop, spare = _backdrop(case, lk, cam, rng)
    lamps = _lamp_dirs(lk)
    h, w = cam.height, cam.width
    fixed = {"prnu": (1 + lk["prnu"] * rng.standard_normal((h, w))).astype(np.float32),
             "dsnu": (lk["dsnu_e"] * rng.standard_normal((h, w))).astype(np.float32),
             "wb": (1.0, 1.0, 1.0)}
    maps = _warp_maps(lk, h, w)
    vig = _vignette(lk, h, w)
    truth = sequence_truth(case, quick=quick)
    out = []
    dx, dy, sdepth = lk["shadow"]
    for k, theta in enumerate(truth[0]["theta_deg"]):
        if only is not None and k not in only:
            continue
        shape = shapes(case, [theta])[0]
        lin, alpha = _render_linear(case, lk, cam, shape, backdrop, spare, lamps,
                                    case.crop is None)
        if sdepth > 0:
            # the objects' shadow on the backdrop: their outline, offset and softened;
            # the backdrop shows through each pixel by (1 - alpha) (coverage compositing)
            M = np.float32([[1, 0, dx], [0, 1, dy]])
            sh = cv2.warpAffine(alpha, M, (w, h), borderMode=cv2.BORDER_CONSTANT)
            sh = cv2.GaussianBlur(sh, (0, 0), 2.5 + 0.4 * math.hypot(dx, dy))
            lin = lin - ((1 - alpha) * sdepth * sh)[..., None] * backdrop
        lin = _psf(lin, lk)
        if maps is not None:
            lin = np.stack([cv2.remap(lin[..., c], mx, my, cv2.INTER_CUBIC,
                                      borderMode=cv2.BORDER_REFLECT)
                            for c, (mx, my) in enumerate(maps)], axis=-1)
        lin = lin * vig[..., None]
        out.append(_sensor(lin, lk, fixed, np.random.default_rng([case.seed, 1, k])))
    return np.stack(out), truth


def scene_dict(case, *, state_tone=False):
    """The scene of a case as a TOML-shaped dict, angles in ``angles.csv``; with
    ``state_tone`` its ``[camera] tone`` says how the camera wrote the frames
    (otherwise left out, as a user who does not know would)."""
    d = {"filament": {"radius_mm": case.R0_mm, "relaxed_length_mm": case.L0_mm,
                      "shear_modulus_MPa": case.mu_MPa},
         "clamps": {"separation_mm": case.W_mm, "distance_mm": case.L_mm},
         "twist": {"angles_csv": "angles.csv"}}
    camera = {}
    if case.give_scale:
        camera["px_per_mm"] = case.px_per_mm
    if state_tone:
        camera["tone"] = _look(case)["tone"]
    if camera:
        d["camera"] = camera
    return d


def write_scene(case, folder, *, quick=False, state_tone=False):
    """Write ``scene.toml`` and ``angles.csv`` of a case into ``folder``; return the TOML
    path (``state_tone``: see :func:`scene_dict`).

    Both files are written beside their targets and moved into place together
    (:func:`geomtrack.atomic.atomic_paths`), replacing earlier ones.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    angles = case_angles(case, quick=quick)
    lines = []
    for sec, kv in scene_dict(case, state_tone=state_tone).items():
        lines.append(f"[{sec}]")
        for k, v in kv.items():
            lines.append(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v!r}")
        lines.append("")
    path = folder / "scene.toml"
    with atomic_paths([folder / "angles.csv", path], force=True) as (tmp_angles, tmp_scene):
        Path(tmp_angles).write_text("theta_deg\n" + "".join(f"{a:.6f}\n" for a in angles))
        Path(tmp_scene).write_text("\n".join(lines))
    return path


def _main(argv=None):
    import argparse
    import time
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--png", default="/tmp/validation_png", help="folder for the PNGs")
    p.add_argument("--case", action="append", help="only these cases")
    p.add_argument("--frame", type=int, default=-1, help="which frame (default: contact+2)")
    p.add_argument("--quick", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.png)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.case or CASES:
        case = CASES[name]
        t = time.perf_counter()
        fr, seq = sequence_truth(case, quick=args.quick)
        k = args.frame if args.frame >= 0 else int(np.argmax(fr["contact"])) + 2
        k = min(k, len(fr["theta_deg"]) - 1)
        frames, _ = render_case(case, quick=args.quick, only=[k])
        img = frames[0]
        if img.dtype == np.uint16:
            img = (img >> 8).astype(np.uint8)
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        # encoded in memory (the same bytes cv2.imwrite writes) and written beside
        # the PNG, then moved into place: the temporary's name has no .png for cv2
        ok, png = cv2.imencode(".png", img)
        if not ok:
            raise RuntimeError(f"cannot encode {name}.png")
        with atomic_path(out / f"{name}.png", force=True) as tmp:
            Path(tmp).write_bytes(png.tobytes())
        print(f"{name}: {frames.shape} {frames.dtype}, {time.perf_counter() - t:.1f} s, "
              f"theta_c {seq['theta_c_deg']:.2f} deg, frame {k} at "
              f"{fr['theta_deg'][k]:g} deg")


if __name__ == "__main__":
    _main()
