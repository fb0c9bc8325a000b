"""Contact geometry of two discretised rods: surface gaps and the contact length.

The numpy-facing side of :mod:`geomtrack.rods_kernels`: shapes are checked here,
the loops run there.
"""

from __future__ import annotations

import math

import numpy as np

from .rods_kernels import compiled_kernels
from .rods_table import RodsError

__all__ = ["node_segment_gaps", "contact_length"]


def node_segment_gaps(xa, ra, xb, rb):
    """Surface gap from every node of rod a to the closest segment of rod b.

    Parameters
    ----------
    xa : (3, na) ndarray of float, m
        Node positions of rod a.
    ra : (na - 1,) ndarray of float, m
        Element radii of rod a (a node has the mean radius of its elements).
    xb : (3, nb + 1) ndarray of float, m
        Node positions of rod b.
    rb : (nb,) ndarray of float, m
        Element radii of rod b.

    Returns
    -------
    gap : (na,) ndarray of float, m
        Centre-line distance minus the two radii (negative: penetration).
    segment : (na,) ndarray of int
        Index of the closest segment of rod b.
    t : (na,) ndarray of float
        Position of the closest point along that segment, in [0, 1].
    normal : (3, na) ndarray of float
        Unit vector from the closest point on rod b to the node of rod a.
    """
    xa = np.ascontiguousarray(xa, dtype=float)
    xb = np.ascontiguousarray(xb, dtype=float)
    ra = np.ascontiguousarray(ra, dtype=float)
    rb = np.ascontiguousarray(rb, dtype=float)
    if xa.ndim != 2 or xa.shape[0] != 3 or ra.shape != (xa.shape[1] - 1,):
        raise RodsError(f"rod a: positions of shape {xa.shape} and radii of shape "
                        f"{ra.shape}: expected (3, n + 1) and (n,)")
    if xb.ndim != 2 or xb.shape[0] != 3 or rb.shape != (xb.shape[1] - 1,):
        raise RodsError(f"rod b: positions of shape {xb.shape} and radii of shape "
                        f"{rb.shape}: expected (3, n + 1) and (n,)")
    n = xa.shape[1]
    gap = np.empty(n)
    seg = np.empty(n, dtype=np.int64)
    par = np.empty(n)
    normal = np.empty((3, n))
    compiled_kernels()["gaps"](xa, ra, xb, rb, gap, seg, par, normal)
    return gap, seg, par, normal


def contact_length(z, gap, *, tol=0.0):
    """Axial length of the contact region along one rod, m.

    The contact region runs from the first to the last node whose gap is at most
    ``tol``. Where the filaments part, the gap grows quadratically with the distance
    from the end of contact (they separate tangentially), so each end is placed where
    the straight line through sqrt(gap) at the first two outside nodes reaches zero,
    kept between the last touching node and the first outside one. With fewer than
    two outside nodes the gap is interpolated linearly instead.

    Parameters
    ----------
    z : (n,) ndarray of float, m
        Axial coordinate of the nodes.
    gap : (n,) ndarray of float, m
        Surface gap of each node (:func:`node_segment_gaps`).
    tol : float, m
        Gap below which a node counts as touching.

    Returns
    -------
    L_B : float, m
        0 when no node touches.
    """
    z = np.asarray(z, dtype=float)
    g = np.asarray(gap, dtype=float) - tol
    inside = np.flatnonzero(g <= 0)
    if inside.size == 0:
        return 0.0
    i0, i1 = inside[0], inside[-1]

    def edge(i, step):
        j, k = i + step, i + 2 * step
        if j < 0 or j >= z.size:
            return z[i]
        if 0 <= k < z.size and g[k] > g[j] > 0:
            # sqrt(g) is linear in z outside a tangential parting: extrapolate it to 0
            sj, sk = math.sqrt(g[j]), math.sqrt(g[k])
            ze = z[j] - sj * (z[k] - z[j]) / (sk - sj)
            lo, hi = sorted((z[i], z[j]))
            return min(max(ze, lo), hi)
        w = g[i] / (g[i] - g[j])
        return z[i] + w * (z[j] - z[i])

    return float(abs(edge(i1, +1) - edge(i0, -1)))
