"""Optics: shading, the backdrop and its objects, blur, noise, quantisation, JPEG.

Radiance levels are fractions of full scale. Backlit, the filaments are opaque
silhouettes; front lit they are shaded by Lambert's law with an ambient part plus
a Blinn-Phong highlight from the true surface normals. The camera then blurs
(Gaussian PSF), adds shot and read noise from a generator seeded by (seed, frame),
quantises to 8 or 16 bits and optionally round-trips through JPEG.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .camera import _clamp_boxes
from .geometry import RenderError
from ..tone import encode, resolve

__all__ = ["FRONT_LIGHT", "AMBIENT", "SPECULAR", "SHININESS", "light_direction"]

#: Front lighting: unit vector from a surface towards the lamp (on the camera's side,
#: above, and to the image's left since world +x is the image's left), the ambient
#: fraction, and the Blinn-Phong specular strength and exponent.
FRONT_LIGHT = tuple(float(c) for c in np.array([0.35, -1.0, -0.45])
                    / np.linalg.norm([0.35, -1.0, -0.45]))
AMBIENT = 0.25
SPECULAR = 0.18
SHININESS = 40.0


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
    from ..scene import DEFAULT_LIGHT_AZIMUTH_DEG, DEFAULT_LIGHT_ELEVATION_DEG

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
    """The :class:`_Fields` of a scene (its render settings, camera and dimensions)."""
    try:
        return _fields_cached(r, v, d)
    except TypeError:  # something unhashable in the settings: no cache
        return _compute_fields(r, v, d)


def _compute_fields(r, v, d):
    return _Fields(_illumination(r, v.height_px, v.width_px), _backdrop(r, v, d, _optics(r)))


# The texture and the objects take seconds on a large frame and are the same for every
# frame of a scene: keep the last two scenes' (read only; nothing writes into them).
_fields_cached = functools.lru_cache(maxsize=2)(_compute_fields)


def _rng(seed, index):
    """The generator of frame ``index``: regenerable alone, identical across runs."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, int(index), 0x6E0])


_CHANNEL_GAIN = (1.0, 0.97, 0.91)  # a slightly warm lamp, R G B


def _camera_pipeline(rad, r, index, *, tone="auto"):
    """Radiance (H, W[, 3]) -> the camera's integer image: blur, noise, tone curve
    (``camera.tone``, "auto" resolved by the bit depth as the measurement resolves
    it: the noise is the sensor's, in light, before it), quantise, JPEG."""
    import cv2

    tone = resolve(tone, np.uint8 if r.bit_depth == 8 else np.uint16)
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
    if tone != "linear":
        img = encode(img, tone)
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
