"""Synthetic experiments: rendered twisted filament pairs with exact ground truth.

In the spirit of :mod:`trackpy.artificial`, this module draws camera frames of a
twisted pair whose geometry is known exactly, so that the measurement can be
checked against the truth it is supposed to recover.

Notation and frame of reference (lengths in mm, angles in degrees at the
interface, radians inside):

* The fixed clamp is the plane z = 0, the turned clamp the plane z = L, the twist
  axis is the z axis. At theta = 0 filament 1 is clamped at (x, y) = (+W/2, 0),
  filament 2 at (-W/2, 0). Filament 1 is held at polar angle 0 at the fixed clamp
  and theta at the turned clamp; filament 2 is filament 1 turned by pi about z.
* Before contact (theta < theta_c) the filaments are straight, clamp to clamp.
  After contact the middle is a double helix of radius R and axial length L_B over
  z in [L_T/2, L_T/2 + L_B] (L_T = L - L_B), along which the polar angle of
  filament 1 runs linearly from theta_c/2 to theta - theta_c/2; straight segments,
  tangent to the circle of radius R in the xy projection, join it to the clamps
  (eqs. (thetac), (LTs), (LBs) of the paper).
* The camera looks along +y. The fixed clamp is at the top of the image, z grows
  downwards, and the view is not mirrored: world +x points to the image's *left*
  (so at theta = 0 filament 1 is the left band). Pixel centres are at integer
  coordinates (column, row) = array indices.

The filaments are drawn as tubes of radius R by ray casting against a chain of
capsules (the set of points within R of a finely sampled polyline), with a
z-buffer for mutual occlusion and the true surface normal at the hit for shading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from geomtrack.model import contact_angle
from .errors import GeomtrackError

__all__ = ["RenderError", "FrameGeometry", "View", "FRAME_TRUTH_KEYS", "FLAG_TRUTH_KEYS",
           "FRONT_LIGHT", "light_direction",
           "AMBIENT", "SPECULAR", "SHININESS",
           "SEQUENCE_TRUTH_KEYS", "frame_geometry", "sequence_geometry",
           "centerlines", "view", "render_frame", "label_frame", "render_sequence",
           "sequence_truth", "torque_record", "write_torque_csv"]


class RenderError(GeomtrackError, ValueError):
    """A synthetic experiment that cannot be drawn as asked (bad scene or arguments)."""


#: Names of the per-frame truth values, in the order they are stored.
FRAME_TRUTH_KEYS = ("frame", "theta_deg", "contact", "L_B_mm", "R_mm", "z_top_mm",
                    "z_bottom_mm", "phase_deg", "lambda", "top_in_view", "bottom_in_view")
#: Names of the per-sequence truth values (attributes of ``/truth``).
SEQUENCE_TRUTH_KEYS = ("theta_c_deg", "px_per_mm", "axis_x_px", "axis_tilt_deg",
                       "z0_row_px", "zL_row_px", "camera", "distance_mm", "geometry",
                       "width_px", "height_px", "crop_z0_mm", "crop_z1_mm", "crop_x0_mm",
                       "crop_x1_mm", "objects")
#: Per-frame truth keys that are flags (stored as int8 0/1, like ``contact``).
FLAG_TRUTH_KEYS = ("contact", "top_in_view", "bottom_in_view")

_MM = 1e-3

#: Front lighting: unit vector from a surface towards the lamp (on the camera's side,
#: above, and to the image's left since world +x is the image's left), the ambient
#: fraction, and the Blinn-Phong specular strength and exponent.
FRONT_LIGHT = tuple(float(c) for c in np.array([0.35, -1.0, -0.45])
                    / np.linalg.norm([0.35, -1.0, -0.45]))
AMBIENT = 0.25
SPECULAR = 0.18
SHININESS = 40.0


# --------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Dims:
    """The set-up in mm: relaxed radius R0, relaxed length L0, clamp distance L, separation W."""
    R0: float
    L0: float
    L: float
    W: float


def _dims(pair_or_scene):
    """Dimensions in mm of a :class:`~geomtrack.scene.Scene` or an SI ``model.FilamentPair``."""
    if hasattr(pair_or_scene, "filament") and hasattr(pair_or_scene, "clamps"):
        s = pair_or_scene
        return _Dims(s.filament.radius_mm, s.filament.relaxed_length_mm,
                     s.clamps.distance_mm, s.clamps.separation_mm)
    try:
        p = pair_or_scene
        return _Dims(p.R0 / _MM, p.L0 / _MM, p.L / _MM, p.W / _MM)
    except AttributeError:
        raise RenderError(f"expected a Scene or a model.FilamentPair, not "
                          f"{type(pair_or_scene).__name__}") from None


@dataclass(frozen=True)
class FrameGeometry:
    """The shape of the pair at one twist angle (mm, degrees).

    Attributes
    ----------
    theta_deg : float
        Twist angle.
    contact : bool
        True when the double helix is present (theta >= theta_c).
    L_B_mm : float
        Axial length of the helix, 0 before contact.
    R_mm : float
        Filament radius R0/sqrt(lambda); after contact also the helix radius.
    theta_c_deg : float
        Contact angle computed with this frame's R, eq. (thetac); the helix starts
        at polar angle theta_c/2.
    lam : float
        Longitudinal stretch lambda.
    """
    theta_deg: float
    contact: bool
    L_B_mm: float
    R_mm: float
    theta_c_deg: float
    lam: float
    L_mm: float
    W_mm: float

    @property
    def z_top_mm(self):
        """Axial position of the helix's top end, L_T/2 (NaN before contact)."""
        return (self.L_mm - self.L_B_mm) / 2 if self.contact else math.nan

    @property
    def z_bottom_mm(self):
        """Axial position of the helix's bottom end, L_T/2 + L_B (NaN before contact)."""
        return (self.L_mm + self.L_B_mm) / 2 if self.contact else math.nan

    @property
    def phase_deg(self):
        """Polar angle of filament 1 at the helix's top end, theta_c/2 (NaN before contact).

        Negative for a negative twist, whose shape is the mirror image (y -> -y).
        """
        return math.copysign(self.theta_c_deg / 2, self.theta_deg) if self.contact else math.nan

    def truth(self, frame=0):
        """Per-frame truth as a dict of scalars named as in :data:`FRAME_TRUTH_KEYS`.

        All but the in-view flags, which depend on the camera (see :func:`render_frame`).
        """
        return {"frame": int(frame), "theta_deg": float(self.theta_deg),
                "contact": int(self.contact), "L_B_mm": float(self.L_B_mm),
                "R_mm": float(self.R_mm), "z_top_mm": float(self.z_top_mm),
                "z_bottom_mm": float(self.z_bottom_mm), "phase_deg": float(self.phase_deg),
                "lambda": float(self.lam)}


def _closed_form(d, theta):
    """Closed-form shape with the frozen radius R = R0/sqrt(lambda0).

    Eqs. (lambda1) before contact and (LB), (lambdaa) after; returns arrays
    (L_B mm, R mm, contact, theta_c rad of R, lambda, sequence theta_c rad).
    """
    lam0 = d.L / d.L0
    R = d.R0 / math.sqrt(lam0)
    tc = float(contact_angle(d.W, R))
    theta = np.asarray(theta, dtype=float)
    contact = np.abs(theta) >= tc  # a negative twist is the mirror image
    Dq = R * np.maximum(np.abs(theta) - tc, 0.0) / d.L
    Dw = math.sqrt(max((d.W - 2 * R) * (d.W + 2 * R), 0.0)) / d.L
    with np.errstate(invalid="ignore", divide="ignore"):
        lB = np.where(Dw + Dq > 0, Dq / (Dw + Dq), 1.0)  # eq. (LB)
    lam_after = lam0 * np.sqrt(1 + (Dw + Dq) ** 2)  # eq. (lambdaa)
    lam_before = lam0 * np.sqrt(1 + (d.W / d.L * np.sin(theta / 2)) ** 2)  # eq. (lambda1)
    lam = np.where(contact, lam_after, lam_before)
    L_B = np.where(contact, lB * d.L, 0.0)
    return L_B, np.full_like(theta, R), contact, np.full_like(theta, tc), lam, tc


def _model_shape(pair_or_scene, d, theta):
    """Shape from ``model.solve`` (consistent radius); None if the model is not there."""
    try:
        import geomtrack.model as model
        solve = model.solve
    except (ImportError, AttributeError):
        return None
    if hasattr(pair_or_scene, "pair"):
        pair = pair_or_scene.pair()
    else:
        pair = pair_or_scene
    theta = np.asarray(theta, dtype=float)
    sol = solve(pair, theta)
    L_B = np.broadcast_to(np.asarray(sol.L_B, dtype=float) / _MM, theta.shape)
    contact = np.broadcast_to(np.asarray(sol.contact, dtype=bool), theta.shape)
    lam = np.broadcast_to(np.asarray(sol.stretch, dtype=float), theta.shape)
    # Before contact the filament radius is R0/sqrt(lambda) whatever sol.R says.
    R = np.where(contact, np.asarray(sol.R, dtype=float) / _MM, d.R0 / np.sqrt(lam))
    tc_frame = contact_angle(d.W, R)
    tc_seq = float(np.ravel(np.asarray(sol.theta_c, dtype=float))[0])
    return np.where(contact, L_B, 0.0), R, contact, tc_frame, lam, tc_seq


def sequence_geometry(pair_or_scene, theta_deg, *, geometry="model"):
    """Shape of the pair at each twist angle, from the model or the closed form.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta_deg : (N,) array_like of float, degrees
    geometry : {"model", "closed_form"}
        ``"model"``: L_B and R from ``model.solve`` (consistent radius; falls back to
        the closed form while the model package has no ``solve``). ``"closed_form"``:
        eq. (LB) with the frozen radius R0/sqrt(lambda0).

    Returns
    -------
    frames : list of FrameGeometry, one per angle
    theta_c_deg : float
        The sequence's contact angle.
    used : str
        ``"model"``, ``"closed_form"``, or ``"closed_form (model.solve unavailable)"``.
    """
    d = _dims(pair_or_scene)
    theta_deg = np.atleast_1d(np.asarray(theta_deg, dtype=float))
    if not np.all(np.isfinite(theta_deg)):
        raise RenderError(f"theta_deg = {theta_deg!r}: expected finite angles")
    theta = np.radians(theta_deg)
    if geometry == "model":
        out = _model_shape(pair_or_scene, d, theta)
        used = "model"
        if out is None:
            out = _closed_form(d, theta)
            used = "closed_form (model.solve unavailable)"
    elif geometry == "closed_form":
        out = _closed_form(d, theta)
        used = "closed_form"
    else:
        raise RenderError(f"geometry = {geometry!r}: expected 'model' or 'closed_form'")
    L_B, R, contact, tc, lam, tc_seq = out
    frames = [FrameGeometry(float(t), bool(c), float(lb), float(r), math.degrees(float(k)),
                            float(lm), d.L, d.W)
              for t, c, lb, r, k, lm in zip(theta_deg, contact, L_B, R, tc, lam)]
    return frames, math.degrees(tc_seq), used


def frame_geometry(pair_or_scene, theta_deg, *, L_B_mm=None, R_mm=None, geometry="model"):
    """Shape of the pair at one twist angle.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta_deg : float, degrees
    L_B_mm, R_mm : float, optional
        Explicit helix length and radius (mm). Given together they override
        ``geometry``; the pair is then in contact iff theta >= theta_c(R) (eq.
        (thetac) with this R), and lambda is the arc length over L0 (eqs. (LBs),
        (LTs)). ``R_mm`` alone before contact sets the straight filaments' radius.
    geometry : {"model", "closed_form"}

    Returns
    -------
    FrameGeometry
    """
    d = _dims(pair_or_scene)
    theta_deg = float(theta_deg)
    if not math.isfinite(theta_deg):
        raise RenderError(f"theta_deg = {theta_deg!r}: expected a finite angle")
    if L_B_mm is None and R_mm is None:
        return sequence_geometry(pair_or_scene, [theta_deg], geometry=geometry)[0][0]
    if R_mm is None or not (R_mm > 0) or not math.isfinite(R_mm):
        raise RenderError(f"R_mm = {R_mm!r}: expected a positive radius in mm "
                          "(give R_mm with L_B_mm)")
    if 2 * R_mm > d.W:
        raise RenderError(f"R_mm = {R_mm!r}: the filaments (diameter {2 * R_mm:g} mm) "
                          f"would overlap at the clamps, W = {d.W:g} mm")
    theta = abs(math.radians(theta_deg))  # a negative twist is the mirror image
    tc = float(contact_angle(d.W, R_mm))
    if L_B_mm is None:
        L_B_mm = 0.0
    if not (0 <= L_B_mm <= d.L) or not math.isfinite(L_B_mm):
        raise RenderError(f"L_B_mm = {L_B_mm!r}: expected a helix length between 0 and "
                          f"L = {d.L:g} mm")
    contact = theta >= tc and L_B_mm is not None and (L_B_mm > 0 or theta == tc)
    if contact:
        L_Bs = math.hypot(L_B_mm, R_mm * (theta - tc))  # eq. (LBs)
        L_Ts = math.hypot(d.L - L_B_mm, math.sqrt((d.W - 2 * R_mm) * (d.W + 2 * R_mm)))  # (LTs)
        lam = (L_Bs + L_Ts) / d.L0
    else:
        lam = math.hypot(d.L, d.W * math.sin(theta / 2)) / d.L0  # eq. (lambda1)
        L_B_mm = 0.0
    return FrameGeometry(theta_deg, contact, float(L_B_mm), float(R_mm), math.degrees(tc),
                         lam, d.L, d.W)


def _helix_phi(g, s):
    """Polar angle (rad) of filament 1 at helix parameter s in [0, 1]."""
    tc = math.radians(g.theta_c_deg)
    th = math.radians(g.theta_deg)
    return math.copysign(1.0, th) * (tc / 2 + max(abs(th) - tc, 0.0) * s)


def _filament1(g, *, n_helix, n_top=2, n_bottom=2):
    """Polyline (M, 3) of filament 1's centre line in mm: top straight, helix, bottom straight."""
    L, W, R = g.L_mm, g.W_mm, g.R_mm
    th = math.radians(g.theta_deg)
    top = np.array([W / 2, 0.0, 0.0])
    bottom = np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L])
    if not g.contact:
        s = np.linspace(0.0, 1.0, max(n_top + n_bottom + n_helix - 2, 2))[:, None]
        return top + s * (bottom - top)
    s = np.linspace(0.0, 1.0, max(n_helix, 2))
    phi = _helix_phi(g, s)
    z = g.z_top_mm + g.L_B_mm * s
    helix = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    st = np.linspace(0.0, 1.0, max(n_top, 2))[:-1, None]
    sb = np.linspace(0.0, 1.0, max(n_bottom, 2))[1:, None]
    return np.vstack([top + st * (helix[0] - top), helix, helix[-1] + sb * (bottom - helix[-1])])


def _both(line1):
    """(2, M, 3): filament 2 is filament 1 turned by pi about the z axis."""
    line2 = line1 * np.array([-1.0, -1.0, 1.0])
    return np.stack([line1, line2])


def centerlines(pair_or_scene, theta, *, L_B=None, R=None, geometry="model", n=721):
    """3-D centre lines of both filaments at one twist angle.

    Parameters
    ----------
    pair_or_scene : Scene or model.FilamentPair
    theta : float, degrees
    L_B, R : float, optional, mm
        Explicit helix length and radius (see :func:`frame_geometry`).
    geometry : {"model", "closed_form"}
    n : int
        Points per filament (>= 6), shared between the straight segments and the
        helix in proportion to their axial lengths; the helix ends are points.

    Returns
    -------
    lines : (2, n, 3) ndarray of float, mm
        ``lines[k, i] = (x, y, z)`` of filament k+1, from the fixed clamp (z = 0)
        to the turned clamp (z = L).
    geometry : FrameGeometry
        What was used (L_B, R, contact, theta_c, lambda, helix ends, phase).
    """
    if not isinstance(n, (int, np.integer)) or n < 6:
        raise RenderError(f"n = {n!r}: expected a whole number of points >= 6")
    g = frame_geometry(pair_or_scene, theta, L_B_mm=L_B, R_mm=R, geometry=geometry)
    if not g.contact:
        return _both(_filament1(g, n_helix=n - 2)), g
    L = g.L_mm
    zt = g.z_top_mm
    # Points to each part in proportion to axial length: n = n_top + n_helix + n_bottom - 2.
    n_h = max(2, int(round((n - 2) * g.L_B_mm / L)) + 2) if g.L_B_mm > 0 else 2
    n_h = min(n_h, n - 2)
    rest = n - n_h + 2
    n_t = max(2, min(rest - 2, int(round(rest * zt / (2 * zt))) if zt > 0 else 2))
    n_b = rest - n_t
    if n_b < 2:
        n_t, n_b = rest - 2, 2
    line = _filament1(g, n_helix=n_h, n_top=n_t, n_bottom=n_b)
    return _both(line), g


# --------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class View:
    """Where the set-up lands in the image (pixels, with pixel centres at integers).

    Attributes
    ----------
    width_px, height_px : int
    px_per_mm : float
        Scale in the plane y = 0 through the axis.
    axis_x_px : float
        Column of the axis at the image row of z = L/2 (the pair is centred vertically).
    center_row_px : float
        Row of the point z = L/2 on the axis.
    axis_tilt_deg : float
        Tilt of the axis in the image plane; positive turns the axis's lower end
        towards larger columns.
    camera : {"orthographic", "perspective"}
    distance_mm : float
        Distance from the axis to the pinhole (NaN for orthographic).
    L_mm : float
    crop_z_mm, crop_x_mm : (2,) tuple of float or None, mm
        The crop window asked for (``render.crop_z_mm``, ``render.crop_x_mm``).
    objects : tuple of str
        The other objects drawn in the margins (``render.objects``).
    """
    width_px: int
    height_px: int
    px_per_mm: float
    axis_x_px: float
    center_row_px: float
    axis_tilt_deg: float
    camera: str
    distance_mm: float
    L_mm: float
    crop_z_mm: tuple | None = None
    crop_x_mm: tuple | None = None
    objects: tuple = ()

    @property
    def _cs(self):
        t = math.radians(self.axis_tilt_deg)
        return math.cos(t), math.sin(t)

    def project(self, p):
        """Image coordinates of 3-D points.

        Parameters
        ----------
        p : (..., 3) ndarray, mm

        Returns
        -------
        col, row : (...) ndarray of float, px
        scale : (...) ndarray of float, px per mm at each point's depth
        """
        p = np.asarray(p, dtype=float)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        if self.camera == "perspective":
            s = self.px_per_mm * self.distance_mm / (self.distance_mm + y)
        else:
            s = np.full_like(x, self.px_per_mm)
        xs = -x * s  # world +x is the image's left
        zs = (z - self.L_mm / 2) * s
        c, t = self._cs
        return self.axis_x_px + xs * c + zs * t, self.center_row_px - xs * t + zs * c, s

    def rays(self, col, row):
        """Rays through image points: origins and unit directions, each a tuple of 3 arrays."""
        c, t = self._cs
        du = col - self.axis_x_px
        dv = row - self.center_row_px
        xs = (du * c - dv * t) / self.px_per_mm
        zs = (du * t + dv * c) / self.px_per_mm
        if self.camera == "perspective":
            d = self.distance_mm
            nrm = np.sqrt(xs * xs + d * d + zs * zs)
            return ((0.0, -d, self.L_mm / 2), (-xs / nrm, d / nrm, zs / nrm))
        # Orthographic rays start on a plane in front of everything (y = -4 L).
        return ((-xs, -self._y_start, zs + self.L_mm / 2), (0.0, 1.0, 0.0))

    @property
    def _y_start(self):
        return 4.0 * self.L_mm

    def row_of(self, z_mm):
        """Image row of the point at axial position z on the axis."""
        c, _ = self._cs
        return self.center_row_px + (z_mm - self.L_mm / 2) * self.px_per_mm * c

    def col_of(self, z_mm):
        """Image column of the point at axial position z on the axis."""
        _, t = self._cs
        return self.axis_x_px + (z_mm - self.L_mm / 2) * self.px_per_mm * t

    def in_view(self, z_mm):
        """Whether the point at axial position z on the axis lands inside the image.

        Inside means within the pixels' outer edges: columns in [-0.5, width - 0.5]
        and rows in [-0.5, height - 0.5]. NaN is never in view.
        """
        if not math.isfinite(z_mm):
            return False
        col, row, _ = self.project(np.array([0.0, 0.0, float(z_mm)]))
        return bool(-0.5 <= col <= self.width_px - 0.5 and -0.5 <= row <= self.height_px - 0.5)

    def truth(self):
        """The view's truth values (part of :data:`SEQUENCE_TRUTH_KEYS`).

        ``crop_z0_mm``, ``crop_z1_mm``, ``crop_x0_mm``, ``crop_x1_mm`` are NaN without
        a crop window; ``objects`` is the comma-separated list of margin objects.
        """
        cz = self.crop_z_mm or (math.nan, math.nan)
        cx = self.crop_x_mm or (math.nan, math.nan)
        return {"px_per_mm": float(self.px_per_mm), "axis_x_px": float(self.axis_x_px),
                "axis_tilt_deg": float(self.axis_tilt_deg),
                "z0_row_px": float(self.row_of(0.0)), "zL_row_px": float(self.row_of(self.L_mm)),
                "camera": self.camera, "distance_mm": float(self.distance_mm),
                "width_px": int(self.width_px), "height_px": int(self.height_px),
                "crop_z0_mm": float(cz[0]), "crop_z1_mm": float(cz[1]),
                "crop_x0_mm": float(cx[0]), "crop_x1_mm": float(cx[1]),
                "objects": ",".join(self.objects)}


def _render_opts(scene):
    from .scene import Render

    if scene.render is None:
        return Render(px_per_mm=scene.true_px_per_mm) if scene.true_px_per_mm else None
    return scene.render


def _clamp_boxes(d):
    """Half extents (x, y, z) of a clamp block and its visible height, mm."""
    hx = d.W / 2 + 2 * d.R0 + 1.0  # wider than the pair: the measurement must keep it out
    hy = 2 * d.R0 + 1.5
    show = max(3.0, 0.04 * d.L)
    return hx, hy, 10.0 + show, show


def view(scene):
    """The :class:`View` of a synthetic scene: image size, scale, axis position.

    Without ``render.width_px``/``height_px`` the image holds the pair, the
    visible part of the clamps and a small margin, for the given tilt and camera.
    """
    r = _render_opts(scene)
    if r is None:
        raise RenderError("the scene has no [render] section and no camera.px_per_mm: "
                          "expected a px_per_mm to render at")
    d = _dims(scene)
    ppm = scene.true_px_per_mm
    dist = r.distance_mm if r.camera == "perspective" else math.nan
    hx, hy, _, show = _clamp_boxes(d)
    provisional = View(1, 1, ppm, 0.0, 0.0, r.axis_tilt_deg, r.camera,
                       dist if r.camera == "perspective" else math.nan, d.L)
    corners = np.array([[sx * hx, sy * hy, z] for sx in (-1, 1) for sy in (-1, 1)
                        for z in (-show, d.L + show)])
    u, v, _ = provisional.project(corners)
    margin = max(4.0, 1.5 * ppm)
    c, t = math.cos(math.radians(r.axis_tilt_deg)), math.sin(math.radians(r.axis_tilt_deg))
    if r.crop_z_mm is not None:
        z0, z1 = r.crop_z_mm
        height = max(8, int(math.ceil((z1 - z0) * ppm * c - 1e-9)))
    else:
        height = r.height_px or int(math.ceil(2 * (np.max(np.abs(v)) + margin)))
    if r.crop_x_mm is not None:
        x0, x1 = r.crop_x_mm
        width = max(8, int(math.ceil((x1 - x0) * ppm - 1e-9)))
    else:
        width = r.width_px or int(math.ceil(2 * (np.max(np.abs(u)) + margin)))
        if r.width_px is None and r.objects:
            # Room for the margin objects on both sides, the pair staying centred.
            outer = _object_bands(d, r, ppm, dist)[1]
            width = max(width, int(math.ceil(2 * (outer + margin + height / 2 * abs(t)))))
    if r.width_px is None and r.crop_x_mm is None:
        width += int(math.ceil(2 * abs(r.axis_offset_px)))
    if r.crop_z_mm is None and r.crop_x_mm is None:
        return View(width, height, ppm, (width - 1) / 2 + r.axis_offset_px, (height - 1) / 2,
                    r.axis_tilt_deg, r.camera, dist, d.L, objects=tuple(r.objects))
    # A crop window: the middle of the image sees the axis point at the window's middle
    # (or at L/2), shifted across by the middle of crop_x_mm (world +x is the left).
    zc = 0.5 * (r.crop_z_mm[0] + r.crop_z_mm[1]) if r.crop_z_mm is not None else d.L / 2
    xc = 0.5 * (r.crop_x_mm[0] + r.crop_x_mm[1]) if r.crop_x_mm is not None else 0.0
    mid_col = (width - 1) / 2 + r.axis_offset_px + xc * ppm * c
    mid_row = (height - 1) / 2 - xc * ppm * t
    dz = (zc - d.L / 2) * ppm
    return View(width, height, ppm, mid_col - dz * t, mid_row - dz * c, r.axis_tilt_deg,
                r.camera, dist, d.L, crop_z_mm=r.crop_z_mm, crop_x_mm=r.crop_x_mm,
                objects=tuple(r.objects))


# --------------------------------------------------------------------------
# Ray casting
# --------------------------------------------------------------------------
def _hit_capsule(o, dr, a, b, r):
    """Ray parameter of the first hit of rays o + t dr on the capsule [a, b] of radius r.

    ``o`` and ``dr`` are tuples of three arrays (or scalars) broadcasting together,
    ``dr`` unit vectors; returns t (inf where the ray misses). Analytic: the
    cylinder body, then the spherical cap on the side the body test fell off.
    """
    ox, oy, oz = o
    dx, dy, dz = dr
    bax, bay, baz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    if np.ndim(dx) == 0 and dx == 0.0 and dy == 1.0 and dz == 0.0 and np.ndim(oy) == 0:
        return _hit_capsule_y(ox, oy, oz, a, b, (bax, bay, baz), r)
    oax, oay, oaz = ox - a[0], oy - a[1], oz - a[2]
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * dx + bay * dy + baz * dz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = dx * oax + dy * oay + dz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    qa = baba - bard * bard
    qb = baba * rdoa - baoa * bard
    qc = baba * oaoa - baoa * baoa - r * r * baba
    h = qb * qb - qa * qc
    ok = h >= 0
    with np.errstate(invalid="ignore", divide="ignore"):
        t_body = (-qb - np.sqrt(np.where(ok, h, 0.0))) / qa
        y = baoa + t_body * bard
        body = ok & (y > 0) & (y < baba)
        first = ~(y > 0)  # also true where y is NaN (ray parallel to the axis)
        ocx = np.where(first, oax, ox - b[0])
        ocy = np.where(first, oay, oy - b[1])
        ocz = np.where(first, oaz, oz - b[2])
        b2 = dx * ocx + dy * ocy + dz * ocz
        h2 = b2 * b2 - (ocx * ocx + ocy * ocy + ocz * ocz - r * r)
        t_cap = -b2 - np.sqrt(np.where(h2 > 0, h2, 0.0))
    return np.where(body, t_body, np.where(ok & (h2 > 0), t_cap, np.inf))


def _hit_capsule_y(ox, oy, oz, a, b, ba, r):
    """:func:`_hit_capsule` for rays along +y from the plane y = oy (orthographic)."""
    bax, bay, baz = ba
    oax, oay, oaz = ox - a[0], oy - a[1], oz - a[2]
    baba = bax * bax + bay * bay + baz * baz
    baoa = bax * oax + baz * oaz + bay * oay
    oaoa_xz = oax * oax + oaz * oaz
    qa = baba - bay * bay
    qb = baba * oay - baoa * bay
    qc = baba * (oaoa_xz + oay * oay) - baoa * baoa - r * r * baba
    h = qb * qb - qa * qc
    ok = h >= 0
    with np.errstate(invalid="ignore", divide="ignore"):
        t_body = (-qb - np.sqrt(np.where(ok, h, 0.0))) / qa
        y = baoa + t_body * bay
        body = ok & (y > 0) & (y < baba)
        first = ~(y > 0)
        ocx = np.where(first, oax, ox - b[0])
        ocy = np.where(first, oay, oy - b[1])
        ocz = np.where(first, oaz, oz - b[2])
        h2 = r * r - ocx * ocx - ocz * ocz  # b2^2 - |oc|^2 + r^2 with b2 = ocy
        t_cap = -ocy - np.sqrt(np.where(h2 > 0, h2, 0.0))
    return np.where(body, t_body, np.where(ok & (h2 > 0), t_cap, np.inf))


def _hit_box(o, dr, half, angle, zc):
    """First hit t of rays on a box of half extents ``half`` centred on (0, 0, zc),
    turned by ``angle`` about z; inf where missed. Slab method in the box's frame."""
    ca, sa = math.cos(angle), math.sin(angle)
    ox, oy, oz = o
    dx, dy, dz = dr
    lo = (ca * ox + sa * oy, -sa * ox + ca * oy, oz - zc)
    ld = (ca * dx + sa * dy, -sa * dx + ca * dy, dz)
    tnear = -np.inf
    tfar = np.inf
    miss = False
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(3):
            dk = np.asarray(ld[k], dtype=float)
            ok = np.asarray(lo[k], dtype=float)
            inv = 1.0 / dk
            t1 = (-half[k] - ok) * inv
            t2 = (half[k] - ok) * inv
            # A ray parallel to a slab is inside it for all t, or never.
            par = dk == 0
            miss = miss | (par & (np.abs(ok) > half[k]))
            t1 = np.where(par, -np.inf, t1)
            t2 = np.where(par, np.inf, t2)
            tnear = np.maximum(tnear, np.minimum(t1, t2))
            tfar = np.minimum(tfar, np.maximum(t1, t2))
    return np.where((tnear <= tfar) & (tfar > 0) & ~miss, tnear, np.inf)


def _box_normal(p, half, angle, zc):
    """Outward normal (world frame) of the box face nearest to surface points p (3 arrays)."""
    ca, sa = math.cos(angle), math.sin(angle)
    x, y, z = p
    lp = np.stack([ca * x + sa * y, -sa * x + ca * y, z - zc])
    frac = np.abs(lp) / np.asarray(half, dtype=float)[:, None]
    k = np.argmax(frac, axis=0)
    sign = np.sign(lp[k, np.arange(lp.shape[1])])
    n_local = np.zeros_like(lp)
    n_local[k, np.arange(lp.shape[1])] = sign
    return (ca * n_local[0] - sa * n_local[1], sa * n_local[0] + ca * n_local[1], n_local[2])


@dataclass(frozen=True)
class _Objects:
    """Everything the rays can hit: capsules (a[i], b[i], radius r) and clamp boxes."""
    a: np.ndarray        # (N, 3) mm
    b: np.ndarray        # (N, 3) mm
    fil: np.ndarray      # (N,) 1 or 2
    r: float
    boxes: tuple         # ((half, angle, zc), ...)


def _objects(g, d, r, ppm):
    """Capsule chain of both filaments plus the clamps, sampled finely enough.

    The helix is sampled so that the chord's sagitta kappa h^2/8 stays below
    0.02 px (eq. (kappa): kappa = sin^2(beta)/R); long straight segments are cut
    into pieces a few radii long, which changes nothing in their union but keeps
    each capsule's bounding box in the image small.
    """
    tol = 0.02 / ppm
    n_helix = 2
    if g.contact and g.L_B_mm > 0:
        dth = math.radians(max(abs(g.theta_deg) - g.theta_c_deg, 0.0))
        arc = math.hypot(g.L_B_mm, g.R_mm * dth)
        kappa = (g.R_mm * dth) ** 2 / arc ** 2 / g.R_mm
        h = math.sqrt(8 * tol / kappa) if kappa > 0 else arc
        n_helix = max(2, int(math.ceil(arc / h)) + 1)
    line = _filament1(g, n_helix=n_helix)
    piece = max(4 * g.R_mm, 24.0 / ppm)
    pts = [line[0]]
    for p0, p1 in zip(line[:-1], line[1:]):
        k = max(1, int(math.ceil(np.linalg.norm(p1 - p0) / piece)))
        s = np.linspace(0, 1, k + 1)[1:, None]
        pts.append(p0 + s * (p1 - p0))
    line = np.vstack([line[:1], *pts[1:]])
    # The filaments run on, straight, into the clamp blocks (or out of the picture).
    hx, hy, hz, show = _clamp_boxes(d)
    ext = show + hz
    head = line[0] - np.array([0, 0, ext])
    tail = line[-1] + np.array([0, 0, ext])
    line = np.vstack([head, line, tail])
    a1, b1 = line[:-1], line[1:]
    a = np.vstack([a1, a1 * [-1, -1, 1]])
    b = np.vstack([b1, b1 * [-1, -1, 1]])
    fil = np.repeat([1, 2], len(a1))
    boxes = ()
    if r.clamps_visible:
        th = math.radians(g.theta_deg)
        boxes = (((hx, hy, hz / 2), 0.0, -hz / 2), ((hx, hy, hz / 2), th, d.L + hz / 2))
    return _Objects(a, b, fil, g.R_mm, boxes)


def _bboxes(v, pts, pad_mm, h, w, pad_px=1.5):
    """Pixel bounding boxes of groups of points padded by pad_mm at their depth.

    Parameters
    ----------
    pts : (N, M, 3) ndarray, mm
        N groups of M points (a capsule's two ends, a box's eight corners).

    Returns
    -------
    r0, r1, c0, c1 : (N,) ndarray of int
        Rows r0:r1 and columns c0:c1 of each group, clipped to the image.
    """
    u, row, s = v.project(pts)
    grow = 1.02
    if v.camera == "perspective":
        # A sphere off the optical axis projects to an ellipse stretched by up to
        # 1/cos^2 of the off-axis angle (and by 1/sqrt(1 - (r/D)^2) close up).
        depth = v.distance_mm + pts[..., 1]
        near = np.maximum(depth - pad_mm, 1e-6 * v.distance_mm)
        tan2 = np.max((pts[..., 0] ** 2 + (pts[..., 2] - v.L_mm / 2) ** 2) / near ** 2, axis=1)
        grow = grow * (1.0 + tan2) / np.sqrt(np.maximum(
            1.0 - (pad_mm / np.min(near, axis=1)) ** 2, 1e-6))
        s = s * depth / near  # the scale at the near side of the sphere
    rp = pad_mm * np.max(s, axis=1) * grow + pad_px
    c0 = np.clip(np.floor(np.min(u, axis=1) - rp), 0, w).astype(int)
    c1 = np.clip(np.ceil(np.max(u, axis=1) + rp) + 1, 0, w).astype(int)
    r0 = np.clip(np.floor(np.min(row, axis=1) - rp), 0, h).astype(int)
    r1 = np.clip(np.ceil(np.max(row, axis=1) + rp) + 1, 0, h).astype(int)
    return r0, r1, c0, c1


class _Buffer:
    """A z-buffer over a set of samples: nearest t and the object index hit."""

    def __init__(self, shape):
        self.t = np.full(shape, np.inf)
        self.k = np.full(shape, -1, dtype=np.int32)

    def update(self, where, t, k):
        tb = self.t[where]
        closer = t < tb
        if np.any(closer):
            self.t[where] = np.where(closer, t, tb)
            self.k[where] = np.where(closer, k, self.k[where])


def _cast(v, obj, sample_fn, buf, h, w):
    """Cast the rays of every sample into the scene and fill the z-buffer.

    ``sample_fn(r0, r1, c0, c1)`` returns (where, col, row): an index into
    ``buf`` and the image coordinates of the samples whose pixels lie in the box,
    or None when there are none.
    """
    n_caps = len(obj.a)
    boxes = np.stack(_bboxes(v, np.stack([obj.a, obj.b], axis=1), obj.r, h, w), axis=1)
    a_list, b_list = obj.a.tolist(), obj.b.tolist()
    for i, (r0, r1, c0, c1) in enumerate(boxes.tolist()):
        if r0 >= r1 or c0 >= c1:
            continue
        got = sample_fn(r0, r1, c0, c1)
        if got is None:
            continue
        where, col, row = got
        o, dr = v.rays(col, row)
        t = _hit_capsule(o, dr, a_list[i], b_list[i], obj.r)
        buf.update(where, t, i)
    for j, (half, angle, zc) in enumerate(obj.boxes):
        ca, sa = math.cos(angle), math.sin(angle)
        corners = np.array([[ca * sx * half[0] - sa * sy * half[1],
                             sa * sx * half[0] + ca * sy * half[1], zc + sz * half[2]]
                            for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        box = [int(q[0]) for q in _bboxes(v, corners[None], 0.0, h, w)]
        if box[0] >= box[1] or box[2] >= box[3]:
            continue
        got = sample_fn(*box)
        if got is None:
            continue
        where, col, row = got
        o, dr = v.rays(col, row)
        buf.update(where, _hit_box(o, dr, half, angle, zc), n_caps + j)


@dataclass(frozen=True)
class _Optics:
    """Radiance levels and lighting of one scene (fractions of full scale).

    ``bg`` and ``obj`` are floats (grey) or (3,) arrays (colour albedos).
    """
    bg: float
    obj: float
    front: bool
    light: tuple
    ambient: float = AMBIENT
    specular: float = SPECULAR
    shininess: float = SHININESS


def light_direction(azimuth_deg, elevation_deg):
    """Unit vector from a surface towards the front lamp, in world coordinates.

    Parameters
    ----------
    azimuth_deg : float, degrees
        Direction of the lamp about the camera's line of sight, from -z (towards
        the fixed clamp: the image's top without tilt) towards -x (the image's
        right).
    elevation_deg : float, degrees
        Angle of the lamp above the image plane, towards the camera (90: on the
        camera's axis).

    Returns
    -------
    light : tuple of 3 float
        (-cos(e) sin(a), -sin(e), -cos(e) cos(a)). The defaults of ``[render]``
        give :data:`FRONT_LIGHT` exactly.
    """
    from .scene import DEFAULT_LIGHT_AZIMUTH_DEG, DEFAULT_LIGHT_ELEVATION_DEG

    if (azimuth_deg, elevation_deg) == (DEFAULT_LIGHT_AZIMUTH_DEG, DEFAULT_LIGHT_ELEVATION_DEG):
        # The stored vector, not its round trip through the angles (one ulp off),
        # so that the default lamp renders as it always has, bit for bit.
        return FRONT_LIGHT
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (-math.cos(e) * math.sin(a), -math.sin(e), -math.cos(e) * math.cos(a))


def _levels(r):
    """(background, object) radiance levels: grey floats, or (3,) arrays for colour albedo."""
    hi = 0.8
    lo = hi * (1.0 - r.contrast)
    bg, ob = (hi, lo) if r.polarity == "dark" else (lo, hi)
    if r.filament_rgb is None and r.background_rgb is None:
        return bg, ob
    # Colour albedo: the lamp makes albedo 1 read 0.8 of full scale, as the grey levels.
    bg = hi * np.asarray(r.background_rgb) if r.background_rgb is not None else np.full(3, bg)
    ob = hi * np.asarray(r.filament_rgb) if r.filament_rgb is not None else np.full(3, ob)
    return bg, ob


def _optics(r):
    bg, ob = _levels(r)
    return _Optics(bg, ob, r.lighting == "front",
                   light_direction(r.light_azimuth_deg, r.light_elevation_deg),
                   r.ambient, r.specular, r.specular_exponent)


def _shade(v, obj, opt, coords, t, k):
    """Radiance of samples (1-D arrays t, k: their z-buffer entries).

    ``coords(idx)`` gives the image coordinates (col, row) of samples ``idx``;
    only front lighting needs them.
    """
    hit = k >= 0
    colour = np.ndim(opt.bg) > 0
    if not opt.front:
        # An opaque silhouette against the backlight.
        return np.where(hit[:, None] if colour else hit, opt.obj, opt.bg)
    out = np.empty(t.shape + np.shape(opt.bg))
    out[...] = opt.bg
    if not np.any(hit):
        return out
    idx = np.nonzero(hit)[0]
    kk = k[idx]
    o, dr = v.rays(*coords(idx))
    o = [np.broadcast_to(np.asarray(c, dtype=float), idx.shape) for c in o]
    dr = [np.broadcast_to(np.asarray(c, dtype=float), idx.shape) for c in dr]
    p = [o[m] + t[idx] * dr[m] for m in range(3)]
    n = [np.zeros(idx.shape) for _ in range(3)]
    caps = kk < len(obj.a)
    if np.any(caps):
        a = obj.a[kk[caps]]
        ba = obj.b[kk[caps]] - a
        pa = np.stack([p[m][caps] for m in range(3)], axis=1) - a
        s = np.clip(np.sum(pa * ba, axis=1) / np.sum(ba * ba, axis=1), 0.0, 1.0)
        nn = pa - s[:, None] * ba
        nn /= np.linalg.norm(nn, axis=1, keepdims=True)
        for m in range(3):
            n[m][caps] = nn[:, m]
    for j, (half, angle, zc) in enumerate(obj.boxes):
        sel = kk == len(obj.a) + j
        if np.any(sel):
            nb = _box_normal([p[m][sel] for m in range(3)], half, angle, zc)
            for m in range(3):
                n[m][sel] = nb[m]
    lx, ly, lz = opt.light
    ndl = np.maximum(n[0] * lx + n[1] * ly + n[2] * lz, 0.0)
    # Blinn-Phong half vector between the lamp and the viewer (-dr).
    hx, hy, hz = lx - dr[0], ly - dr[1], lz - dr[2]
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    ndh = np.maximum((n[0] * hx + n[1] * hy + n[2] * hz) / hn, 0.0)
    if colour:  # a white highlight on a coloured albedo
        rad = (opt.obj * (opt.ambient + (1 - opt.ambient) * ndl)[:, None]
               + (opt.specular * ndh ** opt.shininess)[:, None])
    else:
        rad = opt.obj * (opt.ambient + (1 - opt.ambient) * ndl) \
            + opt.specular * ndh ** opt.shininess
    out[idx] = rad
    return out


# Generator a of the rank-1 lattice (k/n, k a/n), n = ss^2, with the smallest rms
# error of the covered fraction over random straight edges (searched once).
_LATTICE = {3: 4, 4: 5, 5: 7, 6: 31, 7: 29, 8: 19}


def _subpixel_offsets(ss):
    """Offsets (du, dv), each (ss*ss,), of the anti-aliasing rays from the pixel centre.

    A rank-1 lattice of n = ss^2 points whose columns and rows are all distinct
    ("n-rooks"): a vertical or horizontal edge is resolved to 1/n of a pixel, not
    1/ss as on a regular grid (which biases the edges of upright filaments by up
    to 1/(2 ss) px), for about the same error on edges at other angles. For ss = 2
    the rotated-grid pattern.
    """
    n = ss * ss
    if ss == 1:
        return np.zeros(1), np.zeros(1)
    if ss == 2:
        return np.array([-3, -1, 1, 3]) / 8, np.array([-1, 3, -3, 1]) / 8
    k = np.arange(n)
    return (k + 0.5) / n - 0.5, ((k * _LATTICE[ss]) % n + 0.5) / n - 0.5


def _pixel_shifts(rows, cols):
    """A toroidal shift (su, sv) in [0, 1) of the sample pattern for each pixel.

    A function of the pixel's position (Roberts' R2 sequence), so a render is
    deterministic, that spreads the pattern's residual error over the pixels
    along an edge instead of repeating it: no systematic bias of an edge's position.
    """
    g1, g2 = 0.7548776662466927, 0.5698402909980532
    r = rows.astype(np.float64)
    c = cols.astype(np.float64)
    return np.modf(g1 * r + g2 * c + 0.5)[0], np.modf(g2 * r + g1 * c + 0.5)[0]


def _dense_rays(r0, r1, c0, c1):
    """One ray per pixel centre of the block [r0, r1) x [c0, c1): (index, cols, rows)."""
    row = np.arange(r0, r1, dtype=float)[:, None]
    col = np.arange(c0, c1, dtype=float)[None, :]
    return (slice(r0, r1), slice(c0, c1)), col, row


def _radiance(v, obj, opt, ss, *, miss=False):
    """Noise-free radiance image (H, W[, 3]) with edge pixels anti-aliased by ss x ss samples.

    With ``miss`` also returns the fraction (H, W) of each pixel's rays that see the
    backdrop (hit nothing).
    """
    h, w = v.height_px, v.width_px
    buf = _Buffer((h, w))
    chan = np.shape(opt.bg)

    _cast(v, obj, _dense_rays, buf, h, w)
    img = _shade(v, obj, opt, lambda i: ((i % w).astype(float), (i // w).astype(float)),
                 buf.t.ravel(), buf.k.ravel()).reshape((h, w) + chan)
    frac = (buf.k < 0).astype(float) if miss else None
    if ss <= 1:
        return (img, frac) if miss else img
    # Anti-alias the pixels whose 3x3 neighbourhood holds an edge: any edge crossing
    # a pixel separates its centre from a neighbour's. An edge is a change of
    # radiance, of object (which also catches a gap between two tubes narrower than
    # a pixel, which no pixel centre sees), or a jump in depth (a tube passing in
    # front of itself); front lit, shading varies smoothly inside a tube, so there
    # only the last two count.
    import cv2

    def spread(a):  # max - min over the 3x3 neighbourhood (edges replicated)
        kern = np.ones((3, 3), np.uint8)
        return cv2.dilate(a, kern, borderType=cv2.BORDER_REPLICATE) \
            - cv2.erode(a, kern, borderType=cv2.BORDER_REPLICATE)

    fil = np.concatenate([[0], obj.fil, 3 + np.arange(len(obj.boxes))]).astype(np.uint8)
    cls = fil[buf.k + 1]
    tf = np.where(np.isfinite(buf.t), buf.t, 0.0).astype(np.float32)
    edge = (spread(cls) > 0) | (spread(tf) > obj.r / 2)
    if not opt.front:
        jump = spread(img.astype(np.float32)) > 1e-6
        edge |= jump.any(axis=-1) if chan else jump
    er, ec = np.nonzero(edge)
    if er.size == 0:
        return (img, frac) if miss else img
    kmap = np.full((h, w), -1, dtype=np.int64)
    kmap[er, ec] = np.arange(er.size)
    du0, dv0 = _subpixel_offsets(ss)
    su, sv = _pixel_shifts(er, ec)
    du = np.mod(du0[None, :] + 0.5 + su[:, None], 1.0) - 0.5  # (edge pixels, ss^2)
    dv = np.mod(dv0[None, :] + 0.5 + sv[:, None], 1.0) - 0.5
    sub = _Buffer((er.size, ss * ss))

    def sparse(r0, r1, c0, c1):
        sel = kmap[r0:r1, c0:c1]
        sel = sel[sel >= 0]
        if sel.size == 0:
            return None
        return sel, ec[sel][:, None] + du[sel], er[sel][:, None] + dv[sel]

    _cast(v, obj, sparse, sub, h, w)
    n_sub = ss * ss

    def coords(i):
        return ec[i // n_sub] + du.ravel()[i], er[i // n_sub] + dv.ravel()[i]

    rad = _shade(v, obj, opt, coords, sub.t.ravel(), sub.k.ravel())
    img[er, ec] = rad.reshape((er.size, ss * ss) + chan).mean(axis=1)
    if miss:
        frac[er, ec] = (sub.k < 0).mean(axis=1)
        return img, frac
    return img


# --------------------------------------------------------------------------
# Optics of the camera: illumination, backdrop, blur, noise, quantisation, JPEG
# --------------------------------------------------------------------------
def _texture(r, h, w):
    """The backdrop's texture field (H, W), mean about 1, fixed for a scene.

    Smooth mottling (Gaussian noise smoothed over max(H, W)/80 px, rms
    ``texture_rms``) plus, optionally, fine grain (smoothed over 0.7 px, rms
    ``texture_grain``), from the scene's seed only so that it is the same in every
    frame of the sequence; clipped at 0 (a strong texture has no negative albedo).
    """
    from scipy import ndimage

    rng = np.random.default_rng([int(r.seed) & 0xFFFFFFFF, 0x7E57])
    noise = ndimage.gaussian_filter(rng.standard_normal((h, w)), sigma=max(h, w) / 80)
    noise /= max(np.std(noise), 1e-12)
    field = 1.0 + r.texture_rms * noise
    if r.texture_grain > 0:
        rng = np.random.default_rng([int(r.seed) & 0xFFFFFFFF, 0x6A1])
        grain = ndimage.gaussian_filter(rng.standard_normal((h, w)), sigma=0.7)
        grain /= max(np.std(grain), 1e-12)
        field = field + r.texture_grain * grain
    return np.clip(field, 0.0, None)


def _illumination(r, h, w):
    """Relative illumination field (H, W) multiplying the whole image, or None."""
    if r.background == "flat":
        return None
    yy = (np.arange(h) - (h - 1) / 2)[:, None] / (max(h, w) / 2)
    xx = (np.arange(w) - (w - 1) / 2)[None, :] / (max(h, w) / 2)
    if r.background == "gradient":
        return 1.0 + 0.12 * (0.6 * xx + 0.8 * yy)
    if r.background == "vignetting":
        # cos^4 fall-off of a lens whose image corners are at 35 degrees off axis.
        rr2 = (xx ** 2 + yy ** 2) * math.tan(math.radians(35)) ** 2 / 2
        return 1.0 / (1.0 + rr2) ** 2
    if r.texture_on == "backdrop":  # "texture" on the backdrop's albedo instead
        return None
    # "texture" on the whole image: a mottled light, also on the filaments.
    return _texture(r, h, w)


# Layout of the margin objects across the axis, mm beyond the guard band: the ruler
# (right of the pair) and the cable and the label (left of it) fit in _BAND_MM.
_BAND_MM = 14.0


def _object_bands(d, r, ppm, dist):
    """Inner and outer distance (px, across the axis) of the band the objects live in.

    The inner edge clears everything the pair can reach: the turned clamp's corners
    (radius hypot(hx, hy) about the axis, more than the filaments' W/2 + R), as
    magnified by a pinhole camera at its nearest, plus 2 mm, three blur sigmas and
    3 px so that not even the blurred edges meet.
    """
    hx, hy, _, _ = _clamp_boxes(d)
    reach = math.hypot(hx, hy)
    mag = 1.0
    if r.camera == "perspective":
        mag = dist / max(dist - reach, 0.05 * dist)
    inner = reach * ppm * mag + 2.0 * ppm + 3.0 * r.blur_px + 3.0
    return inner, inner + _BAND_MM * ppm


def _paint_objects(s, z, inner, ppm, z_label):
    """Which part of which object each sample sees.

    Parameters
    ----------
    s : (N,) ndarray of float, px
        Distance across the axis, positive towards the image's right.
    z : (N,) ndarray of float, mm
        Axial position along the axis from the fixed clamp.
    inner : float, px
        Inner edge of the objects' band (:func:`_object_bands`).
    z_label : float, mm
        Axial position of the label's centre.

    Returns
    -------
    part : dict of str -> (N,) bool
        ``ruler``, ``tick``, ``cable``, ``label``, ``mark``: the sample is on it
        (later ones drawn over earlier ones).
    q : (N,) ndarray of float
        Across the cable, its signed distance from the cable's centre line over the
        cable's radius, in [-1, 1] on the cable (for its shading).
    """
    mm = ppm
    a = s - inner  # right band: distance beyond the inner edge, px
    b = -s - inner  # left band
    ruler = (a >= 0) & (a <= 12.0 * mm)
    # Ticks every mm from the fixed clamp, on the ruler's edge towards the pair:
    # 2 mm long, 3.5 mm every 5 mm, 5 mm every 10 mm.
    k = np.rint(z)
    length = np.where(k % 10 == 0, 5.0, np.where(k % 5 == 0, 3.5, 2.0)) * mm
    half_w = max(0.12, 0.6 / ppm)  # mm, at least a pixel wide
    tick = ruler & (np.abs(z - k) <= half_w) & (a <= length)
    # A cable hanging in gentle waves (60 mm period, 4 mm amplitude), radius 1.1 mm.
    phase = 2 * np.pi * z / 60.0 + 0.7
    centre = 7.0 * mm + 4.0 * mm * np.sin(phase)
    slope = 4.0 * (2 * np.pi / 60.0) * np.cos(phase)  # d(centre)/dz, px per px
    q = (b - centre) / np.sqrt(1.0 + slope ** 2) / (1.1 * mm)
    cable = np.abs(q) <= 1.0
    # A label 11 mm x 24 mm with four printed lines.
    label = (b >= 1.5 * mm) & (b <= 12.5 * mm) & (np.abs(z - z_label) <= 12.0)
    mark = np.zeros_like(label)
    for j, line_mm in enumerate((8.0, 6.0, 7.5, 4.5)):
        z0 = z_label - 9.0 + 5.0 * j
        mark |= label & (z >= z0) & (z <= z0 + 1.5) & (b >= 3.0 * mm) \
            & (b <= (3.0 + line_mm) * mm)
    return {"ruler": ruler, "tick": tick, "cable": cable, "label": label, "mark": mark}, q


def _object_samples(v, d, r, col, row):
    """:func:`_paint_objects` at image points (col, row), for the objects ``r`` asks for."""
    c, t = v._cs
    du, dv = col - v.axis_x_px, row - v.center_row_px
    s = du * c - dv * t
    z = (du * t + dv * c) / v.px_per_mm + v.L_mm / 2
    inner, _ = _object_bands(d, r, v.px_per_mm, v.distance_mm)
    z_label = (0.3 * (v.height_px - 1) - v.center_row_px) / (v.px_per_mm * c) + v.L_mm / 2
    part, q = _paint_objects(s, z, inner, v.px_per_mm, z_label)
    wanted = set(r.objects)
    for name, owner in (("ruler", "ruler"), ("tick", "ruler"), ("cable", "cable"),
                        ("label", "label"), ("mark", "label")):
        if owner not in wanted:
            part[name] = np.zeros_like(part[name])
    return part, q


def _object_mask(v, d, r, h, w):
    """(H, W) bool: the pixel centres that see a margin object (for :func:`label_frame`)."""
    if not r.objects:
        return None
    row, col = np.mgrid[0:h, 0:w].astype(float)
    part, _ = _object_samples(v, d, r, col.ravel(), row.ravel())
    hit = part["ruler"] | part["cable"] | part["label"]
    return hit.reshape(h, w)


def _backdrop(r, v, d, opt):
    """Radiance (H, W[, 3]) of what lies behind the pair where it is not flat, or None.

    The backdrop's level, times its texture when ``texture_on = "backdrop"``, with
    the margin objects drawn on it, sampled at the pixel centres and, where a part
    of an object ends within a pixel's 3x3 neighbourhood, as the mean of ss x ss
    samples on a regular grid (anti-aliased edges). The objects' levels: the ruler
    has the filaments' level with ticks at the backdrop's; the cable and the label
    have the opposite polarity (2 bg - obj, within [0.03, 0.95]) with the label's
    printed lines at the filaments' level; front lit, the cable is shaded as a
    tube across its width with the filaments' lamp.
    """
    h, w = v.height_px, v.width_px
    textured = r.background == "texture" and r.texture_on == "backdrop"
    if not textured and not r.objects:
        return None
    chan = np.shape(opt.bg)
    bg = np.asarray(opt.bg, dtype=float)
    base = np.broadcast_to(bg, (h, w) + chan).copy()
    if textured:
        tex = _texture(r, h, w)
        base = base * (tex[..., None] if chan else tex)
    if not r.objects:
        return base
    inner, _ = _object_bands(d, r, v.px_per_mm, v.distance_mm)
    c, t = v._cs
    row, col = np.mgrid[0:h, 0:w].astype(float)
    s = (col - v.axis_x_px) * c - (row - v.center_row_px) * t
    near = np.abs(s) >= inner - 2.0  # only pixels that can see an object
    pr, pc = np.nonzero(near)
    if pr.size == 0:
        return base
    # Every such pixel at its centre, then the pixels at an object's edge (a change
    # of part within their 3x3 neighbourhood) again with ss x ss samples.
    plain = base[pr, pc]
    level, code = _object_levels(v, d, r, opt, pc.astype(float), pr.astype(float), plain)
    under = base.copy()
    base[pr, pc] = level
    ss = max(int(r.supersample), 1)
    if ss <= 1:
        return base
    import cv2

    cmap = np.zeros((h, w), np.uint8)
    cmap[pr, pc] = code
    kern = np.ones((3, 3), np.uint8)
    edge = (cv2.dilate(cmap, kern, borderType=cv2.BORDER_REPLICATE)
            != cv2.erode(cmap, kern, borderType=cv2.BORDER_REPLICATE)) & near
    er, ec = np.nonzero(edge)
    if er.size == 0:
        return base
    off = (np.arange(ss) + 0.5) / ss - 0.5
    du, dv = np.meshgrid(off, off)
    n_sub = ss * ss
    cols = (ec[:, None] + du.ravel()[None, :]).ravel()
    rows = (er[:, None] + dv.ravel()[None, :]).ravel()
    level, _ = _object_levels(v, d, r, opt, cols, rows, np.repeat(under[er, ec], n_sub, axis=0))
    base[er, ec] = level.reshape((er.size, n_sub) + chan).mean(axis=1)
    return base


_PARTS = ("ruler", "tick", "cable", "label", "mark")  # drawing order, codes 1 to 5


def _object_levels(v, d, r, opt, col, row, under):
    """Radiance of samples at image points (col, row) over the backdrop levels ``under``.

    Returns the levels (N[, 3]) and the code (N,) of the topmost part seen (0 none,
    then 1 + the index in :data:`_PARTS`).
    """
    part, q = _object_samples(v, d, r, col, row)
    bg = np.asarray(opt.bg, dtype=float)
    obj = np.asarray(opt.obj, dtype=float)
    opp = np.clip(2 * bg - obj, 0.03, 0.95)
    chan = np.shape(opt.bg)
    level = np.array(under, dtype=float, copy=True)
    code = np.zeros(col.shape, np.uint8)
    for j, (name, lev) in enumerate(zip(_PARTS, (obj, bg, opp, opp, obj))):
        sel = part[name]
        if not np.any(sel):
            continue
        code[sel] = j + 1
        if name == "cable" and opt.front:
            qq = q[sel]
            nrm = np.stack([-qq, -np.sqrt(np.clip(1 - qq * qq, 0, 1)), np.zeros_like(qq)], axis=1)
            lamp = np.asarray(opt.light)
            half = lamp + [0.0, -1.0, 0.0]
            half = half / np.linalg.norm(half)
            shade = opt.ambient + (1 - opt.ambient) * np.maximum(nrm @ lamp, 0.0)
            spec = opt.specular * np.maximum(nrm @ half, 0.0) ** opt.shininess
            level[sel] = (lev * shade[:, None] + spec[:, None]) if chan else lev * shade + spec
        else:
            level[sel] = lev
    return level, code


@dataclass(frozen=True)
class _Fields:
    """What is the same in every frame of a scene: the illumination and the backdrop."""
    illum: np.ndarray | None
    backdrop: np.ndarray | None


def _fields(r, v, d):
    return _Fields(_illumination(r, v.height_px, v.width_px), _backdrop(r, v, d, _optics(r)))


def _rng(seed, index):
    """The generator of frame ``index``: regenerable alone, identical across runs."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, int(index), 0x6E0])


_CHANNEL_GAIN = (1.0, 0.97, 0.91)  # a slightly warm lamp, R G B


def _camera_pipeline(rad, r, index):
    """Radiance (H, W[, 3]) -> the camera's integer image: blur, noise, quantise, JPEG."""
    import cv2

    img = rad.astype(np.float32)
    if r.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=r.blur_px, sigmaY=r.blur_px,
                               borderType=cv2.BORDER_REFLECT)
    img = img.astype(np.float64)
    if img.ndim == 3:  # colour albedo: the radiance has its three channels already
        img = img * np.asarray(_CHANNEL_GAIN)
    elif r.channels == 3:
        img = np.stack([img * g for g in _CHANNEL_GAIN], axis=-1)
    rng = _rng(r.seed, index)
    if r.photons > 0:
        img = rng.poisson(np.clip(img, 0, None) * r.photons) / r.photons
    if r.read_noise > 0:
        img = img + rng.normal(0.0, r.read_noise, size=img.shape)
    top = 255 if r.bit_depth == 8 else 65535
    out = np.clip(np.rint(img * top), 0, top).astype(np.uint8 if r.bit_depth == 8 else np.uint16)
    if r.jpeg_quality:
        src = out[..., ::-1] if out.ndim == 3 else out  # cv2 speaks BGR
        ok, enc = cv2.imencode(".jpg", np.ascontiguousarray(src),
                               [cv2.IMWRITE_JPEG_QUALITY, int(r.jpeg_quality)])
        if not ok:  # pragma: no cover - cv2 failure
            raise RenderError("JPEG encoding failed")
        dec = cv2.imdecode(enc, cv2.IMREAD_UNCHANGED)
        out = dec[..., ::-1] if dec.ndim == 3 else dec
        out = np.ascontiguousarray(out)
    return out


# --------------------------------------------------------------------------
# Public rendering API
# --------------------------------------------------------------------------
def _check_scene(scene):
    if not (hasattr(scene, "filament") and hasattr(scene, "render")):
        raise RenderError(f"expected a geomtrack Scene, not {type(scene).__name__}")
    r = _render_opts(scene)
    if r is None:
        raise RenderError("the scene has no [render] section and no camera.px_per_mm: "
                          "expected a px_per_mm to render at")
    return r


def _render(scene, g, index, v=None, fields=None):
    r = _check_scene(scene)
    d = _dims(scene)
    if v is None:
        v = view(scene)
    if fields is None:
        fields = _fields(r, v, d)
    obj = _objects(g, d, r, v.px_per_mm)
    opt = _optics(r)
    if fields.backdrop is None:
        rad = _radiance(v, obj, opt, r.supersample)
    else:
        # Where the rays miss the pair and the clamps they see the backdrop's own
        # radiance instead of the flat level (in proportion, in anti-aliased pixels).
        rad, miss = _radiance(v, obj, opt, r.supersample, miss=True)
        rad = rad + (miss[..., None] if rad.ndim == 3 else miss) * (fields.backdrop - opt.bg)
    illum = fields.illum
    if illum is not None:
        rad = rad * (illum[..., None] if rad.ndim == 3 else illum)
    return _camera_pipeline(rad, r, index)


def _in_view_truth(g, v):
    """``top_in_view``, ``bottom_in_view``: is each helix end's axis point in the image?

    Before contact both refer to the point where the helix will start, the middle
    z = L/2 of the axis.
    """
    zt, zb = (g.z_top_mm, g.z_bottom_mm) if g.contact else (g.L_mm / 2, g.L_mm / 2)
    return {"top_in_view": int(v.in_view(zt)), "bottom_in_view": int(v.in_view(zb))}


def _frame_truth(g, index, v, scene, tc_deg, used):
    out = g.truth(index)
    out.update(_in_view_truth(g, v))
    out.update(v.truth())
    out["theta_c_deg"] = float(tc_deg)
    out["geometry"] = used
    return out


def render_frame(scene, theta_deg, *, index=0, L_B_mm=None, R_mm=None):
    """Render one frame of a synthetic experiment and its ground truth.

    Parameters
    ----------
    scene : Scene
        With a ``[render]`` section (or at least ``camera.px_per_mm``).
    theta_deg : float, degrees
        Twist angle.
    index : int
        Frame index: seeds the noise (with ``render.seed``), so that frame k of a
        sequence can be regenerated alone, bit for bit.
    L_B_mm, R_mm : float, optional
        Explicit helix length and radius instead of ``render.geometry``.

    Returns
    -------
    image : (H, W) or (H, W, 3) ndarray of uint8 or uint16
    truth : dict of scalars
        :data:`FRAME_TRUTH_KEYS` for this frame, plus the view and
        ``theta_c_deg`` of :data:`SEQUENCE_TRUTH_KEYS` (for explicit L_B/R, the
        contact angle of that R).
    """
    r = _check_scene(scene)
    if L_B_mm is None and R_mm is None:
        frames, tc, used = sequence_geometry(scene, [theta_deg], geometry=r.geometry)
        g = frames[0]
    else:
        g = frame_geometry(scene, theta_deg, L_B_mm=L_B_mm, R_mm=R_mm)
        tc, used = g.theta_c_deg, "explicit"
    v = view(scene)
    return _render(scene, g, index, v), _frame_truth(g, index, v, scene, tc, used)


def label_frame(scene, theta_deg, *, L_B_mm=None, R_mm=None):
    """Which object each pixel centre sees: a segmentation with exact truth.

    Parameters
    ----------
    scene : Scene
    theta_deg : float, degrees
    L_B_mm, R_mm : float, optional
        Explicit helix length and radius, as for :func:`render_frame`.

    Returns
    -------
    labels : (H, W) ndarray of uint8
        0 background, 1 filament 1, 2 filament 2, 3 a clamp, 4 a margin object
        (``render.objects``, on the backdrop); the ray through each pixel centre,
        nearest hit first (no anti-aliasing, blur or noise).
    depth : (H, W) ndarray of float, mm
        Distance along the ray from its origin (the pinhole, or a plane in front of
        the set-up for the orthographic camera) to the hit; inf for background.
    """
    r = _check_scene(scene)
    if L_B_mm is None and R_mm is None:
        g = sequence_geometry(scene, [theta_deg], geometry=r.geometry)[0][0]
    else:
        g = frame_geometry(scene, theta_deg, L_B_mm=L_B_mm, R_mm=R_mm)
    v = view(scene)
    obj = _objects(g, _dims(scene), r, v.px_per_mm)
    h, w = v.height_px, v.width_px
    buf = _Buffer((h, w))

    _cast(v, obj, _dense_rays, buf, h, w)
    n_caps = len(obj.a)
    labels = np.zeros((h, w), dtype=np.uint8)
    caps = (buf.k >= 0) & (buf.k < n_caps)
    labels[caps] = obj.fil[buf.k[caps]]
    labels[buf.k >= n_caps] = 3
    others = _object_mask(v, _dims(scene), r, h, w)
    if others is not None:
        labels[others & (buf.k < 0)] = 4
    return labels, buf.t


def sequence_truth(scene):
    """The truth of the whole sequence, without rendering.

    Returns
    -------
    truth : dict
        Per-frame keys (:data:`FRAME_TRUTH_KEYS`) map to (N,) arrays, one entry
        per angle of ``scene.angles_deg()``; sequence keys
        (:data:`SEQUENCE_TRUTH_KEYS`) map to scalars (or strings).
    """
    r = _check_scene(scene)
    try:
        angles = scene.angles_deg()
    except ValueError as exc:
        raise RenderError(f"cannot render the sequence: {exc}") from None
    frames, tc, used = sequence_geometry(scene, angles, geometry=r.geometry)
    v = view(scene)
    rows = [{**g.truth(i), **_in_view_truth(g, v)} for i, g in enumerate(frames)]
    out = {k: np.array([row[k] for row in rows]) for k in FRAME_TRUTH_KEYS}
    out["frame"] = out["frame"].astype(np.int64)
    for k in FLAG_TRUTH_KEYS:
        out[k] = out[k].astype(np.int8)
    out.update(v.truth())
    out["theta_c_deg"] = float(tc)
    out["geometry"] = used
    return out


def render_sequence(scene, *, progress=False, workers=1):
    """Render every frame of ``scene.angles_deg()`` lazily.

    Parameters
    ----------
    scene : Scene
        ``twist.count`` (or ``twist.angles_csv``) fixes the number of frames.
    progress : bool
        Show a tqdm progress bar.
    workers : int
        Processes rendering frames in parallel. Each frame's noise is seeded by
        (seed, frame index), so the frames are the same whatever the number of
        workers; at most ``2 * workers`` frames are in flight.

    Yields
    ------
    image : (H, W) or (H, W, 3) ndarray of uint8 or uint16
    truth : dict of scalars, as :func:`render_frame` returns
    """
    r = _check_scene(scene)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise RenderError(f"workers = {workers!r}: expected a whole number >= 1")
    try:
        angles = scene.angles_deg()
    except ValueError as exc:
        raise RenderError(f"cannot render the sequence: {exc}") from None
    frames, tc, used = sequence_geometry(scene, angles, geometry=r.geometry)
    v = view(scene)
    if workers == 1:
        fields = _fields(r, v, _dims(scene))
        images = (_render(scene, g, i, v, fields) for i, g in enumerate(frames))
    else:
        images = _render_parallel(scene, frames, int(workers))
    it = zip(frames, images)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, total=len(frames), unit="frame", desc="render")
    for i, (g, image) in enumerate(it):
        yield image, _frame_truth(g, i, v, scene, tc, used)


_WORKER = {}


def _init_render_worker(scene):
    r = _check_scene(scene)
    v = view(scene)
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


# --------------------------------------------------------------------------
# Torque records
# --------------------------------------------------------------------------
def torque_record(scene, *, noise_Nmm=None, drift_Nmm=None, seed=None):
    """A synthetic torque record: the model torque, sensor noise and a slow drift.

    Parameters
    ----------
    scene : Scene
    noise_Nmm : float, optional
        Standard deviation of the white sensor noise, N mm (default 1 % of the
        record's largest torque).
    drift_Nmm : float, optional
        Amplitude of a slow offset drift, N mm: a random smooth curve of a few
        oscillations over the record (default 0.5 % of the largest torque).
    seed : int, optional
        Default ``render.seed``.

    Returns
    -------
    theta_deg : (N,) ndarray of float, degrees
    torque_Nmm : (N,) ndarray of float, N mm
    """
    try:
        theta_deg = np.asarray(scene.angles_deg(), dtype=float)
    except ValueError as exc:
        raise RenderError(f"cannot make a torque record: {exc}") from None
    M = _model_torque_Nmm(scene, np.radians(theta_deg))
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    noise = 0.01 * scale if noise_Nmm is None else float(noise_Nmm)
    drift = 0.005 * scale if drift_Nmm is None else float(drift_Nmm)
    for name, val in (("noise_Nmm", noise), ("drift_Nmm", drift)):
        if not (val >= 0) or not math.isfinite(val):
            raise RenderError(f"{name} = {val!r}: expected a non-negative number of N mm")
    if seed is None:
        r = scene.render
        seed = r.seed if r is not None else 0
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x70_8C])
    n = theta_deg.size
    s = np.linspace(0.0, 1.0, n)
    # Slow drift: three random low harmonics, zero at the start (the sensor is tared).
    k = np.arange(1, 4)
    amp = rng.normal(size=3) / k
    ph = rng.uniform(0, 2 * np.pi, size=3)
    curve = np.sum(amp[:, None] * (np.sin(np.pi * k[:, None] * s + ph[:, None])
                                   - np.sin(ph[:, None])), axis=0)
    curve = curve / max(np.max(np.abs(curve)), 1e-300)
    return theta_deg, M + noise * rng.standard_normal(n) + drift * curve


def _model_torque_Nmm(scene, theta):
    """Model torque (N mm) at theta (rad): ``model.solve(...).torque`` if it exists."""
    try:
        import geomtrack.model as model

        sol = model.solve(scene.pair(), theta)
        M = np.asarray(sol.torque, dtype=float)
        return M * 1e3  # N m -> N mm
    except (ImportError, AttributeError):
        pass
    # Fallback until the model lands: the Hookean closed forms, eq.
    # (MHookbeforecontact) and eq. (torque_analin_aftercontact) (with Dq kept).
    d = _dims(scene)
    lam0 = d.L / d.L0
    mu = scene.filament.shear_modulus_MPa  # N/mm^2
    V = math.pi * d.R0 ** 2 * d.L0  # mm^3, one filament
    dl = lam0 - 1
    R = d.R0 / math.sqrt(lam0)
    tc = float(contact_angle(d.W, R))
    Dw = math.sqrt((d.W - 2 * R) * (d.W + 2 * R)) / d.L
    Dq = R * np.maximum(theta - tc, 0) / d.L
    q0 = d.R0 * theta / d.L0
    before = 1.5 * (d.W / d.L0) ** 2 * dl * np.sin(theta) + (d.R0 / d.L0) ** 2 * theta
    after = (d.R0 / d.L0) * (6 * dl * (Dw + Dq) + q0)
    return mu * V * np.where(theta >= tc, after, before)


def write_torque_csv(path, theta_deg, torque_Nmm):
    """Write a torque record as the ``[torque]`` CSV of SCENE.md.

    Parameters
    ----------
    path : path-like
    theta_deg, torque_Nmm : (N,) array_like of float
        Header ``theta_deg,torque_Nmm``, one row per sample, full precision.
    """
    from pathlib import Path

    th = np.asarray(theta_deg, dtype=float).ravel()
    M = np.asarray(torque_Nmm, dtype=float).ravel()
    if th.shape != M.shape:
        raise RenderError(f"theta_deg has {th.size} values but torque_Nmm has {M.size}: "
                          "expected one torque per angle")
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        fh.write("theta_deg,torque_Nmm\n")
        for a, m in zip(th, M):
            fh.write(f"{float(a)!r},{float(m)!r}\n")
    tmp.replace(p)
