"""Ray casting against the pair's capsule chains and the clamp blocks.

Each filament is the set of points within R of its centre line, cast as a chain of
capsules by analytic ray-capsule intersection, with a z-buffer for mutual
occlusion; the clamps are boxes (slab method). Pixels at an edge are cast again
with supersample^2 rays on an n-rooks lattice shifted differently in every pixel
(anti-aliasing without a systematic bias of upright edges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import _clamp_boxes
from .geometry import _filament1, _turned
from .optics import _shade

__all__ = []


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


@dataclass(frozen=True)
class _Solids:
    """Everything the rays can hit: capsules (a[i], b[i], radius r) and clamp boxes."""
    a: np.ndarray        # (N, 3) mm
    b: np.ndarray        # (N, 3) mm
    fil: np.ndarray      # (N,) 1 or 2
    r: float
    boxes: tuple         # ((half, angle, zc), ...)


def _solids(g, d, r, ppm):
    """Capsule chain of both filaments plus the clamps, sampled finely enough.

    The helix is sampled so that the chord's sagitta kappa h^2/8 stays below
    0.02 px (eq. (kappa): kappa = sin^2(beta)/R), its vertices just outside the
    helix so that the chords lie on it on average; long straight segments are cut
    into pieces a few radii long, which changes nothing in their union but keeps
    each capsule's bounding box in the image small.
    """
    tol = 0.02 / ppm
    n_helix, out = 2, 1.0
    if g.contact and g.L_B_mm > 0:
        dth = math.radians(max(abs(g.theta_deg) - g.theta_c_deg, 0.0))
        arc = math.hypot(g.L_B_mm, g.r_mm * dth)
        kappa = (g.r_mm * dth) ** 2 / arc ** 2 / g.r_mm
        h = math.sqrt(8 * tol / kappa) if kappa > 0 else arc
        n_helix = max(2, int(math.ceil(arc / h)) + 1)
        # Each chord lies inside the helix, towards its axis, by up to its
        # sagitta s = kappa h^2 / 8 and by 2 s / 3 on average: the vertices are
        # moved out by that much, so that the tube's mean distance from the axis
        # is the helix's, but for the two ends, where the straight segments join
        # it tangentially (moved, they put a kink there). Inscribed, the
        # silhouette's widest rows were 0.01 px narrow on average (R -0.006 px on
        # paper_coarse, where R's whole error was 0.008 px RMS).
        h = arc / (n_helix - 1)
        out = 1.0 + (2.0 / 3.0) * kappa * h * h / 8.0 / g.r_mm
    line = _filament1(g, n_helix=n_helix)
    line[2:n_helix, :2] *= out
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
    if g.n == 2:
        a = np.vstack([a1, a1 * [-1, -1, 1]])
        b = np.vstack([b1, b1 * [-1, -1, 1]])
    else:               # a ring: filament k + 1 is filament 1 turned by 2 pi k/n
        a = np.vstack(list(_turned(a1, g.n)))
        b = np.vstack(list(_turned(b1, g.n)))
    fil = np.repeat(np.arange(1, g.n + 1), len(a1))
    boxes = ()
    if r.clamps_visible:
        th = math.radians(g.theta_deg)
        # the turned clamp's block sits at this frame's L (it slides under a load)
        boxes = (((hx, hy, hz / 2), 0.0, -hz / 2), ((hx, hy, hz / 2), th, g.L_mm + hz / 2))
    return _Solids(a, b, fil, g.R_mm, boxes)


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

    n_fil = int(obj.fil.max()) if len(obj.fil) else 2
    fil = np.concatenate([[0], obj.fil, n_fil + 1 + np.arange(len(obj.boxes))]).astype(np.uint8)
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
