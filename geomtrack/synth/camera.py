"""The synthetic camera: image size, scale, axis position, projection and rays.

The camera looks along +y; the fixed clamp is at the top of the image, z grows
downwards, and the view is not mirrored: world +x points to the image's *left*.
Pixel centres are at integer coordinates (column, row) = array indices. An
orthographic camera has the scale ``px_per_mm`` everywhere; a pinhole camera on the
y axis at distance d from the twist axis has it in the plane y = 0 and magnifies a
point at depth y by d / (d + y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import RenderError, _dims

__all__ = ["Camera"]


@dataclass(frozen=True)
class Camera:
    """The synthetic camera: where the set-up lands in the image (pixels, centres at integers).

    Build it with :meth:`Camera.from_scene`. (Not the measurement's
    :class:`geomtrack.view.View`, which is what the measurement finds in a frame.)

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
        """The camera's truth values (part of :data:`SEQUENCE_TRUTH_KEYS`).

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

    @classmethod
    def from_scene(cls, scene):
        """The camera of a synthetic scene: image size, scale, axis position.

        Without ``render.width_px``/``height_px`` the image holds the pair, the
        visible part of the clamps and a small margin, for the given tilt and camera
        (and the margin objects, if any); ``render.crop_z_mm``/``crop_x_mm`` crop it.

        Parameters
        ----------
        scene : Scene
            With a ``[render]`` section or ``camera.px_per_mm``.

        Returns
        -------
        Camera
        """
        r = _render_opts(scene)
        if r is None:
            raise RenderError("the scene has no [render] section and no camera.px_per_mm: "
                              "expected a px_per_mm to render at")
        d = _dims(scene)
        ppm = scene.true_px_per_mm
        dist = r.distance_mm if r.camera == "perspective" else math.nan
        hx, hy, _, show = _clamp_boxes(d)
        provisional = cls(1, 1, ppm, 0.0, 0.0, r.axis_tilt_deg, r.camera,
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
                from .optics import _object_bands

                outer = _object_bands(d, r, ppm, dist)[1]
                width = max(width, int(math.ceil(2 * (outer + margin + height / 2 * abs(t)))))
        if r.width_px is None and r.crop_x_mm is None:
            width += int(math.ceil(2 * abs(r.axis_offset_px)))
        if r.crop_z_mm is None and r.crop_x_mm is None:
            return cls(width, height, ppm, (width - 1) / 2 + r.axis_offset_px, (height - 1) / 2,
                       r.axis_tilt_deg, r.camera, dist, d.L, objects=tuple(r.objects))
        # A crop window: the middle of the image sees the axis point at the window's middle
        # (or at L/2), shifted across by the middle of crop_x_mm (world +x is the left).
        zc = 0.5 * (r.crop_z_mm[0] + r.crop_z_mm[1]) if r.crop_z_mm is not None else d.L / 2
        xc = 0.5 * (r.crop_x_mm[0] + r.crop_x_mm[1]) if r.crop_x_mm is not None else 0.0
        mid_col = (width - 1) / 2 + r.axis_offset_px + xc * ppm * c
        mid_row = (height - 1) / 2 - xc * ppm * t
        dz = (zc - d.L / 2) * ppm
        return cls(width, height, ppm, mid_col - dz * t, mid_row - dz * c, r.axis_tilt_deg,
                   r.camera, dist, d.L, crop_z_mm=r.crop_z_mm, crop_x_mm=r.crop_x_mm,
                   objects=tuple(r.objects))


def _render_opts(scene):
    """The scene's [render] settings (defaults at camera.px_per_mm without), or None."""
    from ..scene import Render

    if scene.render is None:
        return Render(px_per_mm=scene.true_px_per_mm) if scene.true_px_per_mm else None
    return scene.render


def _clamp_boxes(d):
    """Half extents (x, y, z) of a clamp block and its visible height, mm."""
    hx = d.W / 2 + 2 * d.R0 + 1.0  # wider than the pair: the measurement must keep it out
    hy = 2 * d.R0 + 1.5
    show = max(3.0, 0.04 * d.L)
    return hx, hy, 10.0 + show, show


def _check_scene(scene):
    """The [render] settings of a scene that can be rendered: TypeError for an
    argument that is not a Scene, RenderError for a Scene that cannot be rendered."""
    from ..scene import Scene

    if not isinstance(scene, Scene):
        raise TypeError(f"scene is a {type(scene).__name__}: expected a geomtrack.Scene "
                        "(from geomtrack.load_scene)")
    r = _render_opts(scene)
    if r is None:
        raise RenderError("the scene has no [render] section and no camera.px_per_mm: "
                          "expected a px_per_mm to render at")
    return r
