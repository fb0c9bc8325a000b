"""Compiled inner loops of the rod simulation: contact search, penalty forces, clamps.

Each kernel is a plain Python function of numpy arrays and scalars, written as
loops so that numba can compile it (:func:`compiled_kernels`; PyElastica brings
numba). Without numba they run as they are, slowly but identically, which is how
the tests exercise them. Outputs are written into the buffers passed in.

Arrays: node positions ``(3, n + 1)`` and element radii ``(n,)``, in m, for the
rod whose nodes are searched (a) and the rod whose segments are searched (b);
``gap, seg, par, normal`` are ``(na,)``, ``(na,)`` int64, ``(na,)`` and
``(3, na)`` buffers for the surface gap, the closest segment of b, the position
along it in [0, 1] and the unit normal from b to a.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["gaps_core", "gaps_all", "gaps_window", "penalty_forces", "clamp_values",
           "clamp_rates", "compiled_kernels", "warm_up"]


def gaps_core(xa, ra, xb, rb, cut, gap, seg, par, normal):
    """For every node of rod a, the closest segment of rod b and the surface gap.

    Only segments of rod b whose z-range comes within ``cut`` of the node's z
    are searched (found by bisection; rod b's nodes must rise in z unless
    ``cut`` is infinite). Pure loops so that numba can compile it; see
    :func:`node_segment_gaps`. A node with no segment in reach gets ``gap = +inf``.
    """
    na = xa.shape[1]
    nn = xb.shape[1]
    for i in range(na):
        zi = xa[2, i]
        # first node of b with z >= zi - cut
        lo = 0
        hi = nn
        while lo < hi:
            mid = (lo + hi) // 2
            if xb[2, mid] < zi - cut:
                lo = mid + 1
            else:
                hi = mid
        j0 = lo - 1
        if j0 < 0:
            j0 = 0
        if i == 0:
            rai = ra[0]
        elif i == na - 1:
            rai = ra[na - 2]
        else:
            rai = 0.5 * (ra[i - 1] + ra[i])
        best = np.inf
        bj = 0
        bt = 0.0
        bn0 = 0.0
        bn1 = 0.0
        bn2 = 0.0
        j = j0
        while j < nn - 1 and xb[2, j] <= zi + cut:
            e0 = xb[0, j + 1] - xb[0, j]
            e1 = xb[1, j + 1] - xb[1, j]
            e2 = xb[2, j + 1] - xb[2, j]
            d0 = xa[0, i] - xb[0, j]
            d1 = xa[1, i] - xb[1, j]
            d2 = xa[2, i] - xb[2, j]
            ee = e0 * e0 + e1 * e1 + e2 * e2
            t = (d0 * e0 + d1 * e1 + d2 * e2) / ee
            if t < 0.0:
                t = 0.0
            elif t > 1.0:
                t = 1.0
            c0 = d0 - t * e0
            c1 = d1 - t * e1
            c2 = d2 - t * e2
            dist = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            g = dist - rai - rb[j]
            if g < best:
                best = g
                bj = j
                bt = t
                bn0 = c0 / dist
                bn1 = c1 / dist
                bn2 = c2 / dist
            j += 1
        gap[i] = best
        seg[i] = bj
        par[i] = bt
        normal[0, i] = bn0
        normal[1, i] = bn1
        normal[2, i] = bn2


def gaps_all(xa, ra, xb, rb, gap, seg, par, normal):
    """Every segment of rod b against every node of rod a (see :func:`gaps_core`)."""
    gaps_core(xa, ra, xb, rb, np.inf, gap, seg, par, normal)


def gaps_window(xa, ra, xb, rb, gap, seg, par, normal):
    """As :func:`gaps_all`, but only against the segments of rod b near in z.

    When the nodes of rod b rise monotonically in z (always so for a twisted pair
    under tension) a node of rod a can only touch segments whose z-range comes
    within the two largest radii of its own z. Falls back to the full search when
    rod b is not monotonic.
    """
    nn = xb.shape[1]
    for j in range(nn - 1):
        if xb[2, j + 1] <= xb[2, j]:
            gaps_core(xa, ra, xb, rb, np.inf, gap, seg, par, normal)
            return
    gaps_core(xa, ra, xb, rb, ra.max() + rb.max(), gap, seg, par, normal)


def penalty_forces(xa, ra, va, ma, la, fa, xb, rb, vb, mb, fb, k, zeta, gap, seg, par,
                    normal):
    """Frictionless penalty forces of rod b on the nodes of rod a, and the reaction.

    Each node gets the line stiffness ``k`` times half its Voronoi length (the other
    half comes from the pass with the rods swapped), a normal damping of ``zeta``
    times critical, and never pulls (no adhesion).
    """
    gaps_window(xa, ra, xb, rb, gap, seg, par, normal)
    na = xa.shape[1]
    for i in range(na):
        g = gap[i]
        if g >= 0.0:
            continue
        j = seg[i]
        t = par[i]
        kn = 0.5 * k * la[i]
        c = 2.0 * zeta * math.sqrt(kn * ma[i])
        vn = 0.0
        for d in range(3):
            vrel = va[d, i] - ((1.0 - t) * vb[d, j] + t * vb[d, j + 1])
            vn += vrel * normal[d, i]
        f = -kn * g - c * vn
        if f <= 0.0:
            continue
        for d in range(3):
            fd = f * normal[d, i]
            fa[d, i] += fd
            fb[d, j] -= (1.0 - t) * fd
            fb[d, j + 1] -= t * fd


def clamp_values(pos, q, p_bottom, p_top, q_bottom, q_top, c, s):
    """Impose both clamps of a rod: the first node and element turned by (c, s) about z,
    the last node and element fixed."""
    n = pos.shape[1] - 1
    m = q.shape[2] - 1
    pos[0, 0] = c * p_bottom[0] - s * p_bottom[1]
    pos[1, 0] = s * p_bottom[0] + c * p_bottom[1]
    pos[2, 0] = p_bottom[2]
    for d in range(3):
        pos[d, n] = p_top[d]
    # director rows are d1, d2, d3, each turned by R_z: Q -> Q R^T
    for i in range(3):
        q[i, 0, 0] = c * q_bottom[i, 0] - s * q_bottom[i, 1]
        q[i, 1, 0] = s * q_bottom[i, 0] + c * q_bottom[i, 1]
        q[i, 2, 0] = q_bottom[i, 2]
        for j in range(3):
            q[i, j, m] = q_top[i, j]


def clamp_rates(pos, q, vel, omega, w):
    """Rates of both clamps: rigid rotation at w about z below, at rest above."""
    n = pos.shape[1] - 1
    m = q.shape[2] - 1
    vel[0, 0] = -w * pos[1, 0]
    vel[1, 0] = w * pos[0, 0]
    vel[2, 0] = 0.0
    for d in range(3):
        vel[d, n] = 0.0
        # angular velocity lives in the material frame: Q (0, 0, w)
        omega[d, 0] = w * q[d, 2, 0]
        omega[d, m] = 0.0


_COMPILED = {}


def compiled_kernels():
    """The kernels, compiled with numba when it is there (it comes with PyElastica).

    Returns
    -------
    kernels : dict
        ``"core"``: :func:`gaps_core`, ``"gaps"``: :func:`gaps_all`, ``"window"``:
        :func:`gaps_window`, ``"penalty"``: :func:`penalty_forces`,
        ``"clamp_values"``: :func:`clamp_values`, ``"clamp_rates"``:
        :func:`clamp_rates`; the plain Python functions when numba is absent.
        Compiled once per process.
    """
    if not _COMPILED:
        try:
            from numba import njit
        except ImportError:
            _COMPILED.update(core=gaps_core, gaps=gaps_all, window=gaps_window,
                             penalty=penalty_forces, clamp_values=clamp_values,
                             clamp_rates=clamp_rates)
        else:
            # each kernel calls the previous one: compile it against the jitted one
            ns = {"math": math, "np": np}
            out = {}
            for key, fn in (("core", gaps_core), ("gaps", gaps_all),
                            ("window", gaps_window),
                            ("penalty", penalty_forces),
                            ("clamp_values", clamp_values),
                            ("clamp_rates", clamp_rates)):
                jitted = njit(cache=False)(type(fn)(fn.__code__, dict(ns)))
                ns[fn.__name__] = jitted
                out[key] = jitted
            _COMPILED.update(out)
    return _COMPILED


def warm_up():
    """Call every kernel once on a tiny pair of rods (numba compiles on first call),
    so that a timed run does not time the compilation."""
    k = compiled_kernels()
    x = np.zeros((3, 3))
    x[2] = (0.0, 1.0, 2.0)
    y = x.copy()
    y[0] = 1.0
    r = np.full(2, 0.6)
    n3 = np.zeros(3)
    bufs = (np.empty(3), np.empty(3, dtype=np.int64), np.empty(3), np.empty((3, 3)))
    k["gaps"](x, r, y, r, *bufs)
    k["penalty"](x, r, np.zeros((3, 3)), np.ones(3), np.ones(3), np.zeros((3, 3)),
                 y, r, np.zeros((3, 3)), np.ones(3), np.zeros((3, 3)), 1.0, 0.1, *bufs)
    q = np.zeros((3, 3, 2))
    k["clamp_values"](x.copy(), q, n3, n3, np.eye(3), np.eye(3), 1.0, 0.0)
    k["clamp_rates"](x, q, np.zeros((3, 3)), np.zeros((3, 2)), 1.0)
