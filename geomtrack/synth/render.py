"""Render frames of a synthetic experiment: one frame, its segmentation, a sequence."""

from __future__ import annotations

import math

import numpy as np

from ..errors import check_real
from ..interrupt import check as check_interrupt
from .camera import Camera, _check_scene
from .geometry import RenderError, _dims, frame_geometry, sequence_geometry
from .optics import _camera_pipeline, _fields, _object_mask, _optics
from .raycast import _Buffer, _cast, _dense_rays, _radiance, _solids
from .truth import _frame_truth

__all__ = ["render_frame", "label_frame", "render_sequence"]


def _render(scene, g, index, v=None, fields=None):
    r = _check_scene(scene)
    d = _dims(scene)
    if v is None:
        v = Camera.from_scene(scene)
    if fields is None:
        fields = _fields(r, v, d)
    obj = _solids(g, d, r, v.px_per_mm)
    opt = _optics(r)
    shadow = r.shadow_distance_mm > 0 and r.shadow_strength > 0
    if fields.backdrop is None and not shadow:
        rad = _radiance(v, obj, opt, r.supersample)
    else:
        # Where the rays miss the pair and the clamps they see the backdrop's own
        # radiance instead of the flat level (in proportion, in anti-aliased pixels).
        rad, miss = _radiance(v, obj, opt, r.supersample, miss=True)
        back = opt.bg if fields.backdrop is None else fields.backdrop
        if shadow:
            lit = 1.0 - _shadow(r, v, miss)       # (H, W)
            back = (np.multiply.outer(lit, back) if np.ndim(back) <= 1
                    else back * (lit[..., None] if np.ndim(back) == 3 else lit))
        rad = rad + (miss[..., None] if rad.ndim == 3 else miss) * (back - opt.bg)
    illum = fields.illum
    if illum is not None:
        rad = rad * (illum[..., None] if rad.ndim == 3 else illum)
    return _camera_pipeline(rad, r, index, tone=scene.camera.tone)


def _shadow(r, v, miss):
    """Share (H, W) of the backdrop's light that the pair and the clamps block.

    The front lamp (direction :func:`~geomtrack.synth.optics.light_direction`)
    casts the objects' outline on a backdrop plane ``shadow_distance_mm`` behind
    the axis, shifted by D cot(elevation) along the lamp's azimuth and softened by
    a Gaussian penumbra of ``shadow_softness_mm``; every object point is taken at
    the axis' depth, so the shadow of a twisted pair is that of its outline (an
    appearance, not a measured quantity). Only the backdrop is darkened: pixels
    that see an object keep their own shading.
    """
    import cv2

    a, e = math.radians(r.light_azimuth_deg), math.radians(r.light_elevation_deg)
    reach = r.shadow_distance_mm / math.tan(e)          # mm on the backdrop
    dx, dz = reach * math.sin(a), reach * math.cos(a)   # world x, z
    xs, zs = -dx * v.px_per_mm, dz * v.px_per_mm        # world +x is the image's left
    c, t = math.cos(math.radians(v.axis_tilt_deg)), math.sin(math.radians(v.axis_tilt_deg))
    d_col, d_row = xs * c + zs * t, -xs * t + zs * c
    cover = (1.0 - miss).astype(np.float32)
    h, w = cover.shape
    M = np.float32([[1, 0, d_col], [0, 1, d_row]])
    out = cv2.warpAffine(cover, M, (w, h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    soft = r.shadow_softness_mm * v.px_per_mm
    if soft > 0:
        out = cv2.GaussianBlur(out, (0, 0), sigmaX=soft, sigmaY=soft,
                               borderType=cv2.BORDER_REPLICATE)
    return r.shadow_strength * np.clip(out, 0.0, 1.0).astype(np.float64)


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

    Raises
    ------
    TypeError
        ``scene`` is not a Scene, or ``theta_deg`` not a number.
    RenderError
        A scene that cannot be rendered, or a bad value (message names it).
    """
    r = _check_scene(scene)
    check_real("theta_deg", theta_deg, "a twist angle in degrees")
    if L_B_mm is None and R_mm is None:
        frames, tc, used = sequence_geometry(scene, [theta_deg], geometry=r.geometry)
        g = frames[0]
    else:
        g = frame_geometry(scene, theta_deg, L_B_mm=L_B_mm, R_mm=R_mm)
        tc, used = g.theta_c_deg, "explicit"
    v = Camera.from_scene(scene)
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
        (``render.objects``, on the backdrop); for a ring of n filaments, 1 to n the
        filaments, n + 1 a clamp, n + 2 a margin object. The ray through each pixel
        centre, nearest hit first (no anti-aliasing, blur or noise).
    depth : (H, W) ndarray of float, mm
        Distance along the ray from its origin (the pinhole, or a plane in front of
        the set-up for the orthographic camera) to the hit; inf for background.
    """
    r = _check_scene(scene)
    check_real("theta_deg", theta_deg, "a twist angle in degrees")
    if L_B_mm is None and R_mm is None:
        g = sequence_geometry(scene, [theta_deg], geometry=r.geometry)[0][0]
    else:
        g = frame_geometry(scene, theta_deg, L_B_mm=L_B_mm, R_mm=R_mm)
    v = Camera.from_scene(scene)
    obj = _solids(g, _dims(scene), r, v.px_per_mm)
    h, w = v.height_px, v.width_px
    buf = _Buffer((h, w))

    _cast(v, obj, _dense_rays, buf, h, w)
    n_caps = len(obj.a)
    labels = np.zeros((h, w), dtype=np.uint8)
    caps = (buf.k >= 0) & (buf.k < n_caps)
    labels[caps] = obj.fil[buf.k[caps]]
    n_fil = g.n
    labels[buf.k >= n_caps] = n_fil + 1
    others = _object_mask(v, _dims(scene), r, h, w)
    if others is not None:
        labels[others & (buf.k < 0)] = n_fil + 2
    return labels, buf.t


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
    v = Camera.from_scene(scene)
    if workers == 1:
        fields = _fields(r, v, _dims(scene))
        images = (_render(scene, g, i, v, fields) for i, g in enumerate(frames))
    else:
        from .stacks import _render_parallel

        images = _render_parallel(scene, frames, int(workers))
    it = zip(frames, images)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, total=len(frames), unit="frame", desc="render")
    for i, (g, image) in enumerate(it):
        check_interrupt()    # a Ctrl-C that a garbage collector's callback swallowed
        yield image, _frame_truth(g, i, v, scene, tc, used)
