"""The global minimiser of E_tot over the bundle length after contact.

:func:`minimise_bundle` finds, at each twist angle, the l_B in [0, 1] that minimises
E_tot (grid, bracket, safeguarded secant on dE/dl_B, bound comparison: see the Notes
of :func:`model.solve`). It works in real arithmetic on the energy, its slope
dE/dl_B written out by hand (through the consistent-radius fixed point by implicit
differentiation, dE/dl_B = dE/dl_B|_s + dE/ds ds/dl_B with ds/dl_B = -G_l/G_s) and
the fixed point's Newton iteration, every quantity that depends on theta alone
computed once per angle. The grid is swept in blocks of a few thousand values:
numpy's temporaries then stay small enough to be recycled by the allocator instead
of being mapped and faulted in afresh for every operation.

The formulas are those of :mod:`model.kinematics` and :mod:`model.energy` (which
stay the reference and carry the complex-step torque); tests check the two against
each other and against an independent high-precision evaluation.
"""

from __future__ import annotations

import copy
import math

import numpy as np

__all__ = ["GRID", "minimise_bundle"]

#: Uniform nodes of the bracketing grid over l_B in [0, 1] (both bounds included).
GRID = 33
_EPS = np.finfo(float).eps
_TINY = 1e-300
# Grid values evaluated together: below the allocator's trim threshold (~128 KiB of
# float64), so that a block's temporaries are reused, not mapped and faulted in anew.
_BLOCK = 6000
# Half-width of the bracket a hint of the minimiser opens, relative to its distance
# from the nearer bound: a few hundred times the prescribed-load iteration's spline
# error of l_B (median 4e-13 on the paper's pair)
_HINT_WIDTH = 1e-11


class _Const:
    """The pair's scalars, the options and the derived constants, in one place.

    The clamp distance may be one per angle (``pair.L`` an (n,) array, the
    prescribed-load mode): the constants that depend on it are then arrays aligned
    with the angles, and every function that takes a subset of the angles takes the
    same subset of them (:meth:`take`). With a scalar L nothing changes.
    """

    #: the constants that depend on the clamp distance
    _VARY = ("L", "lam0", "b", "g0", "g0l", "Rf", "sf", "thf", "Dwf", "kb", "kc")

    def __init__(self, pair, radius, terms, nb):
        self.pair = pair
        self.W, self.L, self.R0 = pair.W, pair.L, pair.R0
        self.lam0, self.b, self.muV = pair.lambda0, pair.strain0, pair.muV
        self.g0 = pair.gap0
        self.c = 0.25 / pair.R0 ** 2
        self.g0l = self.g0 / self.lam0
        self.frozen = radius == "frozen"
        self.per_angle = np.ndim(pair.L) > 0
        if self.per_angle:
            # (under a load the clamps can come closer than the untwisted pair would
            # touch, g0 < 0; the fixed point's bracket then starts at s = 0)
            self.Rf = pair.R0 / np.sqrt(self.lam0)
            self.sf = np.sqrt(np.maximum(self.g0, 0.0) / self.lam0)
            self.thf = 2.0 * np.arctan2(self.sf, 2.0 * self.Rf)
        else:
            self.Rf = pair.R0 / math.sqrt(self.lam0)
            self.sf = math.sqrt(self.g0 / self.lam0)
            self.thf = 2.0 * math.atan2(self.sf, 2.0 * self.Rf)
        self.Dwf = self.sf / self.L
        self.kt = 0.5 * self.muV * (pair.R0 / pair.L0) ** 2 if "twist" in terms else 0.0
        self.stretch = "stretch" in terms
        self.has_bend = "bend" in terms
        self.has_contact = "contact" in terms
        self.kb = nb * 0.375 * self.muV * self.lam0 if self.has_bend else 0.0
        self.kc = 0.5 * self.muV * self.lam0 if self.has_contact else 0.0
        self.shape = self.has_bend or self.has_contact

    def take(self, f):
        """The constants for a subset (or reshape) of the angles: ``f`` applied to each
        per-angle array (f(a) = a[idx], a[i:j, None], ...); self when L is a scalar."""
        if not self.per_angle:
            return self
        new = copy.copy(self)
        for name in self._VARY:
            v = getattr(self, name)
            if np.ndim(v):
                setattr(new, name, f(v))
        return new

    # --- the consistent fixed point's bracket (kinematics._solve_s) -------------
    def s_hi(self, th):
        """Upper end of the fixed point's bracket at each angle (see _solve_s)."""
        W, L, lam0 = self.W, self.L, self.lam0
        lam_hi = lam0 * (1.0 + W / L + self.R0 * (th + np.pi) / L)
        hi = np.minimum(np.sqrt(np.maximum(self.g0 + W * W * (lam_hi - lam0), 0.0)
                                / lam_hi), W)
        if self.per_angle:
            s_geo = W * np.sin(0.5 * np.minimum(th, np.pi))
            hi = np.where((th < np.pi) & (self.g0 > 0),
                          np.maximum(np.minimum(hi, s_geo), self.sf), hi)
        elif self.g0 > 0:
            s_geo = W * np.sin(0.5 * np.minimum(th, np.pi))
            hi = np.where(th < np.pi, np.maximum(np.minimum(hi, s_geo), self.sf), hi)
        return hi


def _take_pair(pair, idx):
    """The pair for a subset of the angles (itself when its L is a scalar)."""
    return pair.take(idx) if np.ndim(pair.L) else pair


def _nz(v):
    """v with exact zeros replaced by a tiny number of either sign's magnitude: for a
    denominator that vanishes only with its numerator (and B may be negative: at
    l_B = 0 it is Dq, the analytic branch)."""
    return np.where(v == 0, _TINY, v)


def _state(k, th, x, s):
    """R, theta_c, Dq, Dw, l_T, A, B, lambda - lambda0 at (theta, l_B, s), real."""
    L = k.L
    if s is None:
        R, thc, Dw = k.Rf, k.thf, k.Dwf
        Dq = (k.Rf / L) * (th - k.thf)
    else:
        R = 0.5 * np.sqrt((k.W - s) * (k.W + s))
        thc = 2.0 * np.arctan(s / (2.0 * R))
        Dq = R * (th - thc) / L
        Dw = s / L
    lT = 1.0 - x
    Dw2 = Dw * Dw
    Dq2 = Dq * Dq
    A = np.sqrt(lT * lT + Dw2)
    B = np.sqrt(x * x + Dq2)
    if not np.all(x):
        # at l_B = 0, B = Dq (kinematics._helix_terms: the analytic branch)
        B = np.where(x == 0, Dq, B)
    # (a denominator vanishes only with its numerator: Dw = l_T = 0, Dq = l_B = 0)
    d = k.lam0 * (Dw2 / np.maximum(A + lT, _TINY) + Dq2 / _nz(B + x))
    return R, thc, Dq, Dw, lT, A, B, d


def _residual(k, th, x, s):
    """G(s) and dG/ds of kinematics._residual, real, with the state at s."""
    st = R, thc, Dq, Dw, lT, A, B, d = _state(k, th, x, s)
    L, lam0 = k.L, k.lam0
    lam = lam0 + d
    G = (k.g0l - s * s) * k.c + d / (lam0 * lam)
    Dqs = -(s * (th - thc) / (4.0 * R) + 1.0) / L
    As = s / (L * L * np.maximum(A, _TINY))
    Bs = Dq * Dqs / _nz(B)
    Gs = -2.0 * k.c * s + lam0 * (As + Bs) / (lam * lam)
    return G, Gs, st


def _fixed_point(k, th, x, s, hi, *, maxiter=60):
    """Root s of the consistent fixed point at 1-D (th, x), from s in [lo, hi].

    The iteration of kinematics._solve_s: Newton safeguarded by bisection on the
    bracket, stopping per value once a step is below 1e-9 relative (the next error
    is then at rounding) or the bracket has collapsed. Returns s and the state at it.
    """
    s = np.array(s, dtype=float)
    lo = np.array(np.broadcast_to(k.sf, s.shape), dtype=float)
    hi = np.array(np.broadcast_to(hi, s.shape), dtype=float)
    idx = None
    t_, x_, s_, lo_, hi_, k_ = th, x, s, lo, hi, k
    for _ in range(maxiter):
        G, Gs, _st = _residual(k_, t_, x_, s_)
        lo_ = np.where(G >= 0, s_, lo_)
        hi_ = np.where(G <= 0, s_, hi_)
        with np.errstate(invalid="ignore", divide="ignore"):
            new = s_ - G / Gs
        bad = ~((new >= lo_) & (new <= hi_))          # NaN fails both: bisect
        new = np.where(bad, 0.5 * (lo_ + hi_), new)
        done = ((~bad & (np.abs(new - s_) <= 1e-9 * np.abs(new)))
                | (hi_ - lo_ <= 8 * _EPS * hi_) | (G == 0))
        if idx is None:
            s[:] = new
            lo, hi = lo_, hi_
        else:
            s[idx] = new
            lo[idx], hi[idx] = lo_, hi_
        if done.all():
            break
        keep = np.flatnonzero(~done)
        idx = keep if idx is None else idx[keep]
        t_, x_, s_, lo_, hi_ = th[idx], x[idx], s[idx], lo[idx], hi[idx]
        k_ = k.take(lambda a: a[idx])
    return s, _state(k, th, x, s)


def _guess(k, th, x, hi):
    """Start of the fixed point: the frozen stretch and one explicit pass (as in
    kinematics._solve_s), clipped to the bracket."""
    W, L, lam0 = k.W, k.L, k.lam0
    Dq = (k.Rf / L) * (th - k.thf)
    lT = 1.0 - x
    A = np.sqrt(lT * lT + k.Dwf ** 2)
    B = np.sqrt(x * x + Dq * Dq)
    dlam = lam0 * (A + B) - lam0
    s = np.clip(np.sqrt(np.maximum(k.g0 + W * W * dlam, 0.0) / (lam0 + dlam)), k.sf, hi)
    d = _state(k, th, x, s)[-1]
    return np.clip(np.sqrt(np.maximum(k.g0 + W * W * d, 0.0) / (lam0 + d)), k.sf, hi)


def _energy(k, th2, st):
    """E_tot (J) from a state; th2 = theta^2."""
    R, thc, Dq, Dw, lT, A, B, d = st
    lam = k.lam0 + d
    E = k.kt * th2 / lam if k.kt else 0.0
    if k.stretch:
        b = k.b
        a = b + d
        apb = a + b
        E = E + k.muV * d * (3.0 * apb + apb * apb + 2.0 * a * b + a * b * apb) \
            / (lam * k.lam0)
    if k.shape:
        D2 = Dq * Dq
        Phi = D2 * D2 / _nz(B * B * B)
        if k.has_bend:
            E = E + k.kb * Phi
        if k.has_contact:
            a = k.b + d
            sig = a * (3.0 + a * (3.0 + a)) / lam
            E = E + k.kc * sig * sig * Phi / lam
    return E


def _slope(k, th, th2, x, s, st, *, noise=False):
    """dE/dl_B along the fixed point (J), and ds/dl_B (None when frozen).

    With ``noise`` also a bound of its rounding error: eps times the sum of the
    magnitudes of the terms it adds (where |dE/dl_B| is below it, the slope is zero
    to rounding and no iteration can place l_B better).
    """
    R, thc, Dq, Dw, lT, A, B, d = st
    L, lam0 = k.L, k.lam0
    lam = lam0 + d
    a = k.b + d
    lam2 = lam * lam
    # dE/dlambda, term by term (lambda^3 - 1 and lambda^6 - 1 as a times a sum)
    El = []
    if k.kt:
        El.append(-k.kt * th2 / lam2)
    if k.stretch:
        El.append(2.0 * k.muV * a * (lam2 + lam + 1.0) / lam2)
    Bm = _nz(B)
    if k.shape:
        D2 = Dq * Dq
        Phi = D2 * D2 / _nz(B * B * B)
        EP = k.kb
        if k.has_contact:
            sig = a * (3.0 + a * (3.0 + a)) / lam
            EP = EP + k.kc * sig * sig / lam
            El.append(k.kc * Phi * 3.0 * a * (1.0 + lam * (1.0 + lam * (
                1.0 + lam * (1.0 + lam * (1.0 + lam))))) / (lam2 * lam2))
        Px = -3.0 * Phi * x / (Bm * Bm)               # dPhi/dl_B at fixed s
    Elam = El[0] if len(El) == 1 else sum(El)
    # d lambda/d l_B at fixed s: lambda0 (l_B/B - l_T/A), free of cancellation
    if k.frozen and not k.per_angle and k.Dwf == 0.0:
        lx = -lam0 * Dq * Dq / (Bm * (B + x))          # A = l_T: d|l_T|/dl_B = -1
    else:
        xDw, lDq = x * Dw, lT * Dq
        lx = lam0 * (xDw - lDq) * (xDw + lDq) / _nz(A * B * (x * A + lT * B))
        if k.frozen and np.any(k.Dwf == 0.0):
            lx = np.where(k.Dwf == 0.0, -lam0 * Dq * Dq / (Bm * (B + x)), lx)
    sx = None
    if not k.frozen:
        Dqs = -(s * (th - thc) / (4.0 * R) + 1.0) / L
        lrs = lam0 * (s / (L * L * A) + Dq * Dqs / Bm)     # d lambda/ds at fixed l_B
        Gs = -2.0 * k.c * s + lrs / lam2
        sx = -(lx / lam2) / Gs
        lx_s = lrs * sx
        lx = lx + lx_s
        if k.shape:
            Px_s = Dq * D2 * Dqs * (4.0 * x * x + D2) / _nz(B ** 5) * sx
            Px = Px + Px_s
    g = Elam * lx
    if k.shape:
        g = g + EP * Px
    if not noise:
        return g, sx
    mag = sum(np.abs(e) for e in El) * (np.abs(lx) + (0.0 if sx is None else 2 * np.abs(lx_s)))
    if k.shape:
        mag = mag + np.abs(EP) * (np.abs(Px) + (0.0 if sx is None else 2 * np.abs(Px_s)))
    return g, sx, 32 * _EPS * mag


def _boundary_estimates(k, th):
    """Closed-form l_B = Dq/(Dq + Dw) (eq. LB) with the radius of l_B = 0, and
    l_T = Dw/(Dq + Dw) with the radius of l_B = 1 (solve._boundary_layer_estimate)."""
    out = []
    for x0, pick in ((0.0, 0), (1.0, 1)):
        x = np.full(th.shape, x0)
        if k.frozen:
            st = _state(k, th, x, None)
        else:
            hi = k.s_hi(th)
            st = _fixed_point(k, th, x, _guess(k, th, x, hi), hi)[1]
        Dq, Dw = st[2], st[3]
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (Dq if pick == 0 else Dw) / (Dq + Dw)
        r = np.broadcast_to(r, th.shape)
        out.append(np.where(np.isfinite(r), r, 0.5))
    return out


class _Block:
    """In-place evaluation of the state and E on one block of grid values.

    The same arithmetic as :func:`_state` and :func:`_energy`, written into buffers
    allocated once per block: with a fresh temporary for every operation numpy
    spends three quarters of its time on the allocator here.
    """

    def __init__(self, k, t, x):
        self.k = k
        self.t = t                                   # (rows, 1)
        self.x = x                                   # (rows, N)
        sh = x.shape
        self.lT = 1.0 - x
        self.x2 = x * x
        self.lT2 = self.lT * self.lT
        self.zero = None if np.all(x) else (x == 0)
        self.R, self.thc, self.Dq, self.Dw, self.A, self.B, self.d = (
            np.empty(sh) for _ in range(7))
        self.Dq2, self.Dw2, self.t1, self.t2, self.t3 = (np.empty(sh) for _ in range(5))

    def state(self, s):
        """Fill R, thc, Dq, Dw, A, B, d (and Dq^2, Dw^2) at s (None: frozen)."""
        k, t, x, lT = self.k, self.t, self.x, self.lT
        R, thc, Dq, Dw, A, B, d = self.R, self.thc, self.Dq, self.Dw, self.A, self.B, self.d
        Dq2, Dw2, t1 = self.Dq2, self.Dw2, self.t1
        if s is None:
            Dq[...] = (k.Rf / k.L) * (t - k.thf)
            Dw[...] = k.Dwf
        else:
            np.subtract(k.W, s, out=R)
            np.add(k.W, s, out=t1)
            R *= t1
            np.sqrt(R, out=R)
            R *= 0.5
            np.divide(s, R, out=thc)
            thc *= 0.5
            np.arctan(thc, out=thc)
            thc *= 2.0
            np.subtract(t, thc, out=Dq)
            Dq *= R
            Dq *= 1.0 / k.L
            np.multiply(s, 1.0 / k.L, out=Dw)
        np.multiply(Dw, Dw, out=Dw2)
        np.multiply(Dq, Dq, out=Dq2)
        np.add(self.lT2, Dw2, out=A)
        np.sqrt(A, out=A)
        np.add(self.x2, Dq2, out=B)
        np.sqrt(B, out=B)
        if self.zero is not None:
            # at l_B = 0, B = Dq (kinematics._helix_terms: the analytic branch)
            B[self.zero] = np.broadcast_to(Dq, B.shape)[self.zero]
        np.add(A, lT, out=t1)
        np.maximum(t1, _TINY, out=t1)
        np.divide(Dw2, t1, out=d)
        np.add(B, x, out=t1)
        t1[t1 == 0] = _TINY
        np.divide(Dq2, t1, out=t1)
        d += t1
        d *= k.lam0

    def newton(self, s, hi):
        """One Newton step of the fixed point from the state at s (filled), in place;
        returns |step| (a buffer)."""
        k, t = self.k, self.t
        R, thc, Dq, A, B, d = self.R, self.thc, self.Dq, self.A, self.B, self.d
        t1, t2, t3 = self.t1, self.t2, self.t3
        lam = t3
        np.add(d, k.lam0, out=lam)
        np.multiply(s, s, out=t1)                      # G
        np.subtract(k.g0l, t1, out=t1)
        t1 *= k.c
        np.divide(d, lam, out=t2)
        t2 *= 1.0 / k.lam0
        t1 += t2
        np.subtract(t, thc, out=t2)                    # -L dDq/ds
        t2 *= s
        t2 /= R
        t2 *= 0.25
        t2 += 1.0
        t2 *= Dq
        R[...] = B                                     # (R is recomputed from s)
        R[R == 0] = _TINY
        t2 /= R                                        # -L dB/ds
        np.maximum(A, _TINY, out=R)
        np.divide(s, R, out=R)
        R *= 1.0 / k.L                                 # L dA/ds
        R -= t2
        R *= k.lam0 / k.L
        R /= lam
        R /= lam
        np.multiply(s, -2.0 * k.c, out=t2)
        R += t2                                        # dG/ds
        np.divide(t1, R, out=t1)                       # the step G / G_s
        s -= t1
        _clip(s, k.sf, hi)
        np.abs(t1, out=t1)
        return t1

    def energy(self):
        """E_tot (J) from the state (a new array)."""
        k, d, t1, t2, t3 = self.k, self.d, self.t1, self.t2, self.t3
        lam = t3
        np.add(d, k.lam0, out=lam)
        E = np.zeros(d.shape)
        if k.kt:
            np.divide(k.kt * self.t * self.t, lam, out=E)
        if k.stretch:
            b = k.b
            # P = 3(a + b) + (a + b)^2 + 2ab + ab(a + b), a = b + d (energy.py)
            np.add(d, 2.0 * b, out=t1)                 # a + b
            np.add(t1, 3.0, out=t2)
            t2 *= t1                                   # 3(a+b) + (a+b)^2
            t1 += 2.0
            t1 *= b                                    # b (2 + a + b)
            np.add(d, b, out=self.R)                   # a  (R is free here)
            t1 *= self.R
            t1 += t2                                   # P
            t1 *= d
            t1 /= lam
            t1 *= k.muV / k.lam0
            E += t1
        if k.shape:
            Phi = self.t2
            np.multiply(self.B, self.B, out=Phi)
            Phi *= self.B
            Phi[Phi == 0] = _TINY
            np.divide(self.Dq2, Phi, out=Phi)
            Phi *= self.Dq2
            if k.has_bend:
                np.multiply(Phi, k.kb, out=t1)
                E += t1
            if k.has_contact:
                a = self.R
                np.add(d, k.b, out=a)
                np.add(a, 3.0, out=t1)                 # sig = a (3 + a (3 + a)) / lam
                t1 *= a
                t1 += 3.0
                t1 *= a
                t1 /= lam
                t1 *= t1
                t1 *= Phi
                t1 /= lam
                t1 *= k.kc
                E += t1
        return E


def _block_energy(k, t, x):
    """E and the fixed-point roots (None when frozen) on a block of grid values."""
    blk = _Block(k, t, x)
    if k.frozen:
        blk.state(None)
        return blk.energy(), None
    hi = k.s_hi(t)
    # start: the frozen stretch, then one explicit pass of the fixed point
    # (kinematics._solve_s), then two Newton steps
    s = _clip(_s_of_stretch(k, k.lam0 * ((np.sqrt(blk.lT2 + k.Dwf ** 2) - 1.0) + np.sqrt(
        blk.x2 + ((k.Rf / k.L) * (t - k.thf)) ** 2))), k.sf, hi)
    blk.state(s)
    s = _clip(_s_of_stretch(k, blk.d), k.sf, hi)
    for _ in range(2):
        blk.state(s)
        step = blk.newton(s, hi)
    # where the second step was not below 1e-9 relative (quadratic convergence: the
    # error is then at rounding), the general iteration
    # (a NaN, from a start on a degenerate bound, fails the test too: bisection)
    slow = np.flatnonzero(~(step <= 1e-9 * s))
    if slow.size:
        T = np.broadcast_to(t, x.shape).ravel()[slow]
        X = x.ravel()[slow]
        H = np.broadcast_to(hi, x.shape).ravel()[slow]
        ks = k.take(lambda a: np.broadcast_to(a, x.shape).ravel()[slow])
        s0 = s.ravel()[slow]
        s0 = np.where(np.isfinite(s0), s0, 0.5 * (ks.sf + H))
        s.ravel()[slow] = _fixed_point(ks, T, X, s0, H)[0]
    blk.state(s)
    return blk.energy(), s


def _s_of_stretch(k, dlam):
    """s = L Dw = sqrt(W^2 - 4 R^2) at lambda = lambda0 + dlam (R = R0/sqrt(lambda))."""
    return np.sqrt(np.maximum(k.g0 + k.W * k.W * dlam, 0.0) / (k.lam0 + dlam))


def _clip(s, lo, hi):
    """s clipped to [lo, hi] in place (np.clip's checks cost more than the work)."""
    np.maximum(s, lo, out=s)
    np.minimum(s, hi, out=s)
    return s


def _nodes(k, th):
    """The grid's nodes: GRID uniform values plus three around the closed-form
    minimiser l_B = Dq/(Dq + Dw) where it falls inside the first cell and three around
    l_T = Dw/(Dq + Dw) where it falls inside the last.

    Returns (rows, LG) pairs: the angles (indices) that need no extra point with the
    uniform nodes (m, GRID), and the others with their (m, GRID + 6) nodes, whose
    extra points refine the first or last cell where the estimate lies outside it.
    """
    h = 1.0 / (GRID - 1)
    fill = h * np.array([0.25, 0.5, 0.75])
    est0, est1 = _boundary_estimates(k, th)
    lo_pts = est0[:, None] * np.array([0.25, 1.0, 4.0])
    lo_in = (lo_pts > 0) & (lo_pts < h)
    hi_pts = est1[:, None] * np.array([4.0, 1.0, 0.25])
    hi_in = (hi_pts > 0) & (hi_pts < h)
    extra = lo_in.any(axis=1) | hi_in.any(axis=1)
    plain = np.flatnonzero(~extra)
    out = [(plain, np.broadcast_to(np.linspace(0.0, 1.0, GRID), (plain.size, GRID)))]
    ie = np.flatnonzero(extra)
    if ie.size:
        lo = np.sort(np.where(lo_in[ie], lo_pts[ie], fill), axis=1)
        hi = 1.0 - np.sort(np.where(hi_in[ie], hi_pts[ie], fill[::-1]), axis=1)[:, ::-1]
        LG = np.empty((ie.size, GRID + 6))
        LG[:, 0] = 0.0
        LG[:, 1:4] = lo
        LG[:, 4:GRID + 2] = np.linspace(0.0, 1.0, GRID)[1:-1]
        LG[:, GRID + 2:GRID + 5] = hi
        LG[:, -1] = 1.0
        out.append((ie, LG))
    return out


def _grid_all(k, th):
    """:func:`_grid` over every angle, each with its nodes: per angle l_B at the best
    node and its two neighbours (n, 3), whether the best node is the first or the last,
    E at both bounds (n, 2), E at the three nodes (n, 3), s at both bounds and the
    three nodes (n, 5; None when frozen)."""
    n = th.size
    x_nb = np.empty((n, 3))
    first = np.empty(n, dtype=bool)
    last = np.empty(n, dtype=bool)
    E_ends = np.empty((n, 2))
    E_nb = np.empty((n, 3))
    s_at = None if k.frozen else np.empty((n, 5))
    for idx, LG in _nodes(k, th):
        if not idx.size:
            continue
        N = LG.shape[1]
        kb, Ee, En, sa = _grid(k.take(lambda a: a[idx]), th[idx], LG)
        r = np.arange(idx.size)
        x_nb[idx] = np.stack([LG[r, np.maximum(kb - 1, 0)], LG[r, kb],
                              LG[r, np.minimum(kb + 1, N - 1)]], axis=1)
        first[idx] = kb == 0
        last[idx] = kb == N - 1
        E_ends[idx], E_nb[idx] = Ee, En
        if sa is not None:
            s_at[idx] = sa
    return x_nb, first, last, E_ends, E_nb, s_at


def _grid(k, th, LG):
    """E on the grid, block by block; per angle the best node (ranked by E, or where
    E is flat to rounding by the sign of the slope), E and s at both bounds and s at
    the best node and its neighbours."""
    n, N = LG.shape
    best = np.empty(n, dtype=np.intp)
    E_ends = np.empty((n, 2))
    E_nb = np.empty((n, 3))                           # nodes k-1, k, k+1
    s_at = None if k.frozen else np.empty((n, 5))     # nodes 0, k-1, k, k+1, N-1
    rows = max(1, _BLOCK // N)
    for i in range(0, n, rows):
        t = th[i:i + rows, None]
        x = LG[i:i + rows]
        kk = k.take(lambda a: a[i:i + rows, None])
        Eg, sb = _block_energy(kk, t, x)
        kb = np.argmin(Eg, axis=1)
        r = np.arange(kb.size)
        # At tiny twist E(l_B) can be flat to rounding over the grid (its
        # l_B-dependence scales with theta^2 relative to E): energies no longer rank
        # the nodes, but the slope keeps full relative precision, so such rows take
        # the node where dE/dl_B first turns from - to +.
        Emin = Eg[r, kb]
        tie = np.abs(Eg - Emin[:, None]) <= 64 * _EPS * np.abs(Emin[:, None])
        flat = np.flatnonzero(tie.sum(axis=1) > 3)
        if flat.size:
            T = np.repeat(t[flat], N, axis=1)
            X = x[flat]
            S = None if sb is None else sb[flat]
            kf = kk.take(lambda a: a[flat])
            gg = _slope(kf, T, T * T, X, S, _state(kf, T, X, S))[0]
            turn = (gg[:, :-1] < 0) & (gg[:, 1:] >= 0)
            kb[flat] = np.where(turn.any(axis=1), np.argmax(turn, axis=1) + 1,
                                np.where(gg[:, 0] >= 0, 0, N - 1))
        best[i:i + rows] = kb
        E_ends[i:i + rows, 0] = Eg[:, 0]
        E_ends[i:i + rows, 1] = Eg[:, -1]
        E_nb[i:i + rows] = np.stack([Eg[r, np.maximum(kb - 1, 0)], Eg[r, kb],
                                     Eg[r, np.minimum(kb + 1, N - 1)]], axis=1)
        if sb is not None:
            s_at[i:i + rows] = np.stack([sb[:, 0], sb[r, np.maximum(kb - 1, 0)], sb[r, kb],
                                         sb[r, np.minimum(kb + 1, N - 1)], sb[:, -1]],
                                        axis=1)
    return best, E_ends, E_nb, s_at


def _near_nodes(near, h=None):
    """Five nodes per angle for a search that starts from a known minimiser ``near``
    (0 < near < 1): both bounds and near - h, near, near + h; h defaults to
    1e-2 min(near, 1 - near) and is kept within [1e-12, 0.5] times that distance."""
    d = np.minimum(near, 1.0 - near)
    h = 1e-2 * d if h is None else np.clip(h, 1e-12 * d, 0.5 * d)
    return np.stack([np.zeros_like(near), near - h, near, near + h, np.ones_like(near)],
                    axis=1)


def _narrow(k, th, th2, hint, ok, p, q, gp, gq, Ep, Eq, s_cur, xs, hi_row):
    """The grid's brackets [p, q] (g(p) < 0 < g(q)) narrowed around a hint of the
    minimiser: the slope (and E) at hint -+ 1e-11 times its distance to the nearer
    bound, each end replacing the bracket's where its sign allows. Angles whose hint
    is not inside their bracket keep it. Returns the new p, q, gp, gq, Ep, Eq, the
    fixed-point roots to start from and where they were solved."""
    w = _HINT_WIDTH * np.minimum(hint, 1.0 - hint)
    sel = np.flatnonzero(ok & (hint - w > p) & (hint + w < q))
    if not sel.size:
        return p, q, gp, gq, Ep, Eq, s_cur, xs
    p, q, gp, gq, Ep, Eq = (np.array(v, dtype=float) for v in (p, q, gp, gq, Ep, Eq))
    xs = np.array(xs, dtype=float)
    ks = k.take(lambda a: a[sel])
    t, t2 = th[sel], th2[sel]
    for x, lower in ((hint[sel] - w[sel], True), (hint[sel] + w[sel], False)):
        if k.frozen:
            s = None
            st = _state(ks, t, x, None)
        else:
            hi = hi_row[sel]
            s, st = _fixed_point(ks, t, x, np.clip(s_cur[sel], ks.sf, hi), hi)
        g = _slope(ks, t, t2, x, s, st)[0]
        E = _energy(ks, t2, st)
        use = (g < 0) if lower else (g > 0)
        i = sel[use]
        if lower:
            p[i], gp[i], Ep[i] = x[use], g[use], E[use]
        else:
            q[i], gq[i], Eq[i] = x[use], g[use], E[use]
        if s is not None:
            s_cur[i] = s[use]
            xs[i] = x[use]
    return p, q, gp, gq, Ep, Eq, s_cur, xs


def minimise_bundle(pair, th, radius, terms, nb, tol=1e-14, *, dense=None, near=None,
                    weights=None, hint=None):
    """Global minimiser l_B in [0, 1] of E(th, l_B) for a 1-D array th after contact.

    Parameters
    ----------
    pair : FilamentPair
    th : (n,) ndarray, rad, angles after contact (theta > theta_c, theta > 0)
    radius, terms, nb : as for :func:`model.solve` (validated)
    tol : float or (n,) ndarray, relative tolerance of l_B (relative to its distance
        from the nearer bound)
    dense : callable, the fallback search dense(th, lo, hi, idx) -> l_B of a grid
        cell holding a second extremum (idx: the angles' indices in th)
    near : (n,) ndarray or a tuple of two, optional
        A minimiser at nearby parameters (the previous clamp distance of the
        prescribed-load iteration), or (centre, half-width) of the expected one:
        the grid is then the bounds and three nodes around it (:func:`_near_nodes`)
        instead of GRID uniform ones, so the search
        follows that basin and does not look for others. Angles where near is on
        a bound, or where the local bracket fails, take the full search.

    Returns
    -------
    l_B : (n,) ndarray
    s : (n,) ndarray or None, m, the fixed-point root L Dw at (th, l_B) (None when
        frozen)

    ``weights`` (w_twist, w_bend_contact), optional: factors on the twist and on the
    bend and contact coefficients (the ring bundle's energy on its equivalent pair:
    model.bundle).

    ``hint`` : (n,) ndarray, optional (NaN: none), with the full search only
        An estimate of the minimiser (the prescribed-load iteration's interpolation
        from neighbouring angles). The grid still chooses the basin; where the hint
        lies inside the bracket the grid found, the slope at hint -+ 1e-11 times its
        distance to the nearer bound narrows that bracket before the secant, which
        then needs a step or two instead of six to ten.
    """
    k = _Const(pair, radius, terms, nb)
    if weights is not None:
        k.kt *= weights[0]
        k.kb = k.kb * weights[1]
        k.kc = k.kc * weights[1]
    near_h = None
    if isinstance(near, tuple):
        near, near_h = (np.asarray(v, dtype=float) for v in near)
    if near is not None:
        near = np.asarray(near, dtype=float)
        local = (near > 1e-6) & (near < 1.0 - 1e-6)
        if not local.all():
            lb = np.empty(th.size)
            s = None if k.frozen else np.empty(th.size)
            for sel, nr in ((local, near), (~local, None)):
                idx = np.flatnonzero(sel)
                if idx.size:
                    l_, s_ = minimise_bundle(_take_pair(pair, idx), th[idx], radius,
                                             terms, nb, tol[idx] if np.ndim(tol) else tol,
                                             dense=dense, near=None if
                                             nr is None else (nr[idx] if near_h is None
                                                              else (nr[idx], near_h[idx])),
                                             weights=weights)
                    lb[idx] = l_
                    if s is not None:
                        s[idx] = s_
            return lb, s
        LG = _near_nodes(near, near_h)
        kb, E_ends, E_nb3, s_at5 = _grid(k, th, LG)
        r = np.arange(th.size)
        N = LG.shape[1]
        x_nb = np.stack([LG[r, np.maximum(kb - 1, 0)], LG[r, kb],
                         LG[r, np.minimum(kb + 1, N - 1)]], axis=1)
        first, last, E_nb, s_at = kb == 0, kb == N - 1, E_nb3, s_at5
    else:
        x_nb, first, last, E_ends, E_nb, s_at = _grid_all(k, th)
    th2 = th * th

    def g_at(col):
        x = x_nb[:, col]
        s = None if s_at is None else s_at[:, 1 + col]
        return _slope(k, th, th2, x, s, _state(k, th, x, s))[0]

    gk = g_at(1)
    # Bracket a sign change of dE/dl_B, - then +, between the best grid point and the
    # neighbour its slope points to (one more derivative).
    up = gk < 0
    if s_at is not None:
        s_at[:, 1] = np.where(up, s_at[:, 3], s_at[:, 1])
    x_nb_next = np.where(up, x_nb[:, 2], x_nb[:, 0])
    x_save = x_nb[:, 0].copy()
    x_nb[:, 0] = x_nb_next
    g_next = g_at(0)
    x_nb[:, 0] = x_save
    lk, lkp, lkm = x_nb[:, 1], x_nb[:, 2], x_nb[:, 0]
    p = np.where(up, lk, lkm)
    q = np.where(up, lkp, lk)
    gp = np.where(up, gk, g_next)
    gq = np.where(up, g_next, gk)
    Ep = np.where(up, E_nb[:, 1], E_nb[:, 0])
    Eq = np.where(up, E_nb[:, 2], E_nb[:, 1])
    at0 = first & (gk >= 0)                     # minimum on the lower bound
    at1 = last & (gk <= 0)                      # minimum on the upper bound
    exact = (gk == 0) & ~at0 & ~at1
    ok = (gp < 0) & (gq > 0) & ~at0 & ~at1 & ~exact & (q > p)
    odd = ~ok & ~at0 & ~at1 & ~exact
    lb = np.where(at0, 0.0, np.where(at1, 1.0, np.where(exact, lk, 0.5 * (p + q))))
    s_cur = None if s_at is None else s_at[:, 2].copy()
    sx_cur = None
    hi_row = None if k.frozen else k.s_hi(th)
    xs_start = lk                                       # where s_cur was solved
    if hint is not None and near is None:
        p, q, gp, gq, Ep, Eq, s_cur, xs_start = _narrow(
            k, th, th2, np.asarray(hint, dtype=float), ok, p, q, gp, gq, Ep, Eq, s_cur,
            lk, hi_row)
    # Secant on dE/dl_B through the two latest iterates (superlinear), safeguarded by
    # the bracket [p, q] (g(p) < 0 < g(q)): a step outside it falls back to regula
    # falsi on the bracket, and every third step after the eighth to bisection, which
    # is geometric (sqrt(p q), or q/1024 from p = 0) so that a minimiser in the
    # boundary layer l_B ~ Dq/Dw << 1 just after contact is reached in a few steps.
    # A value stops once the bracket or the step is below tol (relative to the
    # distance from the nearer bound) or its slope is zero to rounding.
    act = np.flatnonzero(ok)
    x0, g0, x1, g1 = p[act], gp[act], q[act], gq[act]
    xs_prev = xs_start[act]                             # where s_cur was solved
    for it in range(200):
        if not act.size:
            break
        pa, qa, gpa, gqa = p[act], q[act], gp[act], gq[act]
        with np.errstate(invalid="ignore", divide="ignore"):
            if it == 0:
                # first step: the minimiser of the cubic through E and dE/dl_B at both
                # ends of the bracket (error ~ h^4 against ~ h^2 for regula falsi)
                d1 = gpa + gqa - 3.0 * (Ep[act] - Eq[act]) / (pa - qa)
                d2 = np.sqrt(d1 * d1 - gpa * gqa)
                x = qa - (qa - pa) * (gqa + d2 - d1) / (gqa - gpa + 2.0 * d2)
            else:
                x = x1 - g1 * (x1 - x0) / (g1 - g0)
            inside = (x > pa) & (x < qa)                # NaN is outside
            forced = it >= 8 and it % 3 == 2   # slow case: force a bisection now and then
            if forced or not inside.all():
                xf = qa - gqa * (qa - pa) / (gqa - gpa)
                x = np.where(inside, x, xf)
                inside = (x > pa) & (x < qa)
                # geometric in l_B near 0, in l_T = 1 - l_B near 1
                bis0 = np.where(pa > 0, np.where(qa > 4 * pa, np.sqrt(pa * qa),
                                                 0.5 * (pa + qa)), qa / 1024.0)
                up_, uq_ = 1.0 - qa, 1.0 - pa
                bis1 = 1.0 - np.where(up_ > 0, np.where(uq_ > 4 * up_, np.sqrt(up_ * uq_),
                                                        0.5 * (up_ + uq_)), uq_ / 1024.0)
                bis = np.where(pa + qa < 1.0, bis0, bis1)
                if near is not None and not forced:
                    # A local search often starts with the minimiser within rounding
                    # of a bracket end: the secant and regula falsi then land on or
                    # beyond that end, and bisection alone took up to 35 halvings
                    # of the bracket (a prescribed-load step near its root). Step
                    # half the tolerance inside from that end instead: its slope
                    # either closes the bracket to the tolerance or moves the end.
                    tb = 0.5 * (tol[act] if np.ndim(tol) else tol)
                    dp = tb * np.minimum(pa, 1.0 - pa)
                    dq = tb * np.minimum(qa, 1.0 - qa)
                    at_p = (xf <= pa) & (pa + dp < qa)
                    at_q = (xf >= qa) & (qa - dq > pa) & ~at_p
                    bis = np.where(at_p, pa + dp, np.where(at_q, qa - dq, bis))
                x = bis if forced else np.where(inside, x, bis)
        t = th[act]
        ka = k.take(lambda a: a[act])
        if k.frozen:
            s = None
        else:
            s0 = s_cur[act]
            if sx_cur is not None:       # first-order predictor along the fixed point
                s0 = s0 + sx_cur * (x - xs_prev)
            hi = hi_row[act]
            s, st = _fixed_point(ka, t, x, np.clip(s0, ka.sf, hi), hi)
            s_cur[act] = s
        if k.frozen:
            st = _state(ka, t, x, None)
        gx, sx, noise = _slope(ka, t, th2[act], x, s, st, noise=True)
        neg = gx < 0
        pos = gx > 0
        p[act] = np.where(neg, x, pa)
        gp[act] = np.where(neg, gx, gpa)
        q[act] = np.where(pos, x, qa)
        gq[act] = np.where(pos, gx, gqa)
        step = np.abs(x - x1)
        lb[act] = x
        tol_x = (tol[act] if np.ndim(tol) else tol) * np.minimum(x, 1.0 - x)
        done = ((np.abs(gx) <= noise) | (q[act] - p[act] <= tol_x)
                | ((step <= tol_x) & (it > 0)))
        keep = ~done
        act = act[keep]
        x0, g0, x1, g1 = x1[keep], g1[keep], x[keep], gx[keep]
        if sx is not None:
            sx_cur, xs_prev = sx[keep], x[keep]
    if np.any(odd) and near is not None:
        # the local bracket failed: the full search for those angles
        io = np.flatnonzero(odd)
        l_, s_ = minimise_bundle(_take_pair(pair, io), th[io], radius, terms, nb,
                                 tol[io] if np.ndim(tol) else tol,
                                 dense=dense, weights=weights)
        lb[io] = l_
        if s_cur is not None:
            s_cur[io] = s_
        odd = np.zeros_like(odd)
    if np.any(odd):
        # A second local extremum inside one grid cell: search that cell densely.
        lb[odd] = dense(th[odd], lkm[odd], lkp[odd], np.flatnonzero(odd))
    # Compare with the bounds (already on the grid): keep the global minimum.
    if k.frozen:
        s = None
        st = _state(k, th, lb, None)
    else:
        s, st = _fixed_point(k, th, lb, np.clip(s_cur, k.sf, hi_row), hi_row)
    E = _energy(k, th2, st)
    # (a bound wins only by more than rounding: on a flat E the slope decided)
    margin = 64 * _EPS * np.abs(E)
    low = E_ends[:, 0] < E - margin
    lb = np.where(low, 0.0, lb)
    E = np.where(low, E_ends[:, 0], E)
    high = E_ends[:, 1] < E - margin
    lb = np.where(high, 1.0, lb)
    if s is not None:
        s = np.where(low, s_at[:, 0], np.where(high, s_at[:, 4], s))
    return lb, s
