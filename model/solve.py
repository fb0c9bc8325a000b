"""Minimise the total energy over the bundle length at every twist angle.

:func:`solve` is the model: for an array of twist angles it returns the equilibrium
geometry (bundle length, stretch, radius, helix angle, curvature), the energy
components and the exact torque, as one :class:`Solution` of arrays.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .energy import (TERMS, bend_energy, check_terms, contact_energy, stretch_energy,
                     twist_energy)
from .kinematics import (_solve_s, check_radius, helix_state, stretch_before_contact,
                         theta_c as _theta_c)
from .minimise import minimise_bundle
from .bundle import FilamentBundle
from .params import (FilamentPair, ModelError, ModelWarning, _check_attrs, _check_numbers,
                     _wrong_type)

#: The output field of each energy term, in the order of :data:`TERMS`.
_TERM_FIELDS = tuple(f"E_{t}" for t in TERMS)

__all__ = ["Solution", "solve", "energy_fractions", "energy_at", "DEGREES_SUSPECT_RAD"]

#: Largest |theta| (rad) that :func:`solve` takes without a :class:`ModelWarning`:
#: 200 rad is 32 turns, beyond any twisting experiment of the paper's kind, while
#: angles in degrees given as rad (five turns: 1800) exceed it.
DEGREES_SUSPECT_RAD = 200.0

# Complex-step size: far below any angle or fraction of interest, far above underflow.
_H = 1e-30


@dataclass(frozen=True)
class Solution:
    """The model's equilibrium at each twist angle (SI units); arrays of theta's shape.

    Attributes
    ----------
    theta : ndarray, rad
    energy : ndarray, J, minimised E_tot = E_twist + E_stretch + E_bend + E_contact
        (eq. Etot)
    torque : ndarray, N m, dE_tot/dtheta (exact, envelope theorem)
    E_twist, E_stretch, E_bend, E_contact : ndarrays, J (0 for a term left out)
    l_B : ndarray, L_B / L in [0, 1] (0 before contact)
    L_B : ndarray, m, axial length of the double helix
    stretch : ndarray, lambda = arc length / L0 (eqs. lambda1, lambdahelix)
    R : ndarray, m, filament radius, also the helix radius in contact (eq. R); in frozen
        mode R0/sqrt(lambda0) throughout
    helix_angle : ndarray, rad, beta with tan(beta) = Dq / l_B (0 before contact)
    curvature : ndarray, 1/m, kappa = sin^2(beta)/R (eq. kappa; 0 before contact)
    contact : ndarray of bool, theta > theta_c (or theta_c = 0: in contact from the start;
        at theta = 0 the geometry is then the limit theta -> 0+)
    L : ndarray, m, clamp distance at each angle (the pair's L throughout at fixed
        distance; the equilibrium distance under a load)
    axial_force : ndarray, N, the reaction on the sliding clamp, d/dL of the elastic
        energy at fixed theta (exact, envelope theorem: partial at the minimising l_B,
        complex step in L through the fixed point). It counts the pre-stretch: at
        theta = 0 it is the tension of the two straight filaments,
        2 pi R0^2 mu (lambda0 - lambda0^-2) (eq. sig_N); E_tot itself is relative to
        that state. Positive: the filaments pull the clamps together. Under a load
        it equals the load (to ~1e-13 relative, computed the same way at L; the
        load itself where the clamp is held at contact).
    theta_c : float, rad (under a load: where the filaments first touch under it)
    radius, terms, bending_filaments : how the solution was obtained
    pair : FilamentPair
    load : float or None, N, the prescribed load (None: fixed clamp distance)
    contraction : ndarray or None, m, under a load: L at zero twist under the same
        load minus L (None at fixed distance)
    E_load : ndarray, J, the load's potential energy counted from zero twist,
        load * contraction (0 at fixed distance); ``energy`` includes it
    held : ndarray of bool or None, under a load: the clamp held at the contact
        distance, the filaments touching at one point (None at fixed distance)
    helix_radius : ndarray or None, m, a ring bundle of n >= 3 filaments: the radius
        r = R/sin(pi/n) of the helices (0 before contact); R is then the filaments'
        radius and ``pair`` the FilamentBundle (None for a pair, whose helix radius
        is R)

    Under a load, ``energy`` is the potential Pi = E_el - load L counted from the
    untwisted pair under the same load, so that ``torque`` = d energy/d theta as at
    fixed distance; E_stretch is counted from that pair's stretch too, E_twist,
    E_bend and E_contact are as at fixed distance.
    """

    theta: np.ndarray
    energy: np.ndarray
    torque: np.ndarray
    E_twist: np.ndarray
    E_stretch: np.ndarray
    E_bend: np.ndarray
    E_contact: np.ndarray
    l_B: np.ndarray
    L_B: np.ndarray
    stretch: np.ndarray
    R: np.ndarray
    helix_angle: np.ndarray
    curvature: np.ndarray
    contact: np.ndarray
    L: np.ndarray
    axial_force: np.ndarray
    theta_c: float
    radius: str = "consistent"
    terms: tuple = TERMS
    bending_filaments: int = 2
    pair: FilamentPair | None = field(default=None, repr=False)
    load: float | None = None
    contraction: np.ndarray | None = None
    E_load: np.ndarray | None = None
    held: np.ndarray | None = None
    helix_radius: np.ndarray | None = None

    def provenance(self):
        """How the solution was obtained, as a dict of strings (for file headers)."""
        out = {"radius": self.radius, "terms": ",".join(self.terms),
               "bending_filaments": str(self.bending_filaments),
               "torque": "exact: envelope theorem, complex-step dE/dtheta at the "
                         "minimising l_B",
               "axial_force": "exact: envelope theorem, complex-step dE/dL at the "
                              "minimising l_B, pre-stretch tension included"}
        if self.load is not None:
            # (only under a load: fixed-distance headers stay as they were)
            out["clamp"] = f"prescribed load {self.load!r} N (distance free)"
        return out


class _ComplexL:
    """A pair's parameters with the clamp distance L + i h: a complex step in L through
    the model's functions (which read only these attributes)."""

    def __init__(self, pair, h):
        self.R0, self.L0, self.W, self.mu = pair.R0, pair.L0, pair.W, pair.mu
        self.V, self.muV, self.D0 = pair.V, pair.muV, pair.D0
        self.L = pair.L + 1j * h
        self.lambda0 = self.L / pair.L0
        self.strain0 = pair.strain0 + 1j * h / pair.L0
        # gap0 = (W - 2 R0)(W + 2 R0) + W^2 (L - L0)/L0: d/dL = W^2 / L0
        self.gap0 = pair.gap0 + 1j * h * pair.W ** 2 / pair.L0


def _prestretch_energy(pair):
    """mu V f(lambda0), f(x) = x^2 + 2/x - 3 = (x - 1)^2 (x + 2)/x: the stretch energy of
    the untwisted pair, which E_tot leaves out (J; complex with a complex L)."""
    a = pair.strain0
    return pair.muV * a * a * (pair.lambda0 + 2.0) / pair.lambda0


def _straight_energy(pair, theta, opts):
    """Elastic energy of the straight (before-contact) filaments counted from the
    relaxed ones, E_tot + mu V f(L/L0), J; complex-capable in theta and L
    (``opts["scale"]``: a ring bundle's weights on its equivalent pair)."""
    terms, scale = opts["terms"], opts.get("scale")
    lam, dlam = stretch_before_contact(pair, theta)
    c = _components(pair, theta, lam, dlam, None, None, terms, opts["bending_filaments"])
    E = sum(c) if scale is None else _scaled(c, scale)
    E0 = _prestretch_energy(pair) if "stretch" in terms else 0.0
    return E + (E0 if scale is None else scale[1] * E0)


def _scaled(comps, scale):
    """sum of the components (E_t, E_s, E_b, E_c) weighted by scale = (a_twist,
    a_stretch, a_bend_contact): a ring bundle's energy from its equivalent pair."""
    return (scale[0] * comps[0] + scale[1] * comps[1]
            + scale[2] * (comps[2] + comps[3]))


def _components(pair, theta, lam, dlam, Dq, B, terms, nb):
    z = 0.0 * theta
    E_t = twist_energy(pair, theta, lam) if "twist" in terms else z
    E_s = stretch_energy(pair, lam, dlam) if "stretch" in terms else z
    if Dq is None:
        E_b = E_c = z
    else:
        E_b = bend_energy(pair, lam, Dq, B, bending_filaments=nb) if "bend" in terms else z
        E_c = contact_energy(pair, lam, dlam, Dq, B) if "contact" in terms else z
    return E_t, E_s, E_b, E_c


def energy_at(pair, theta, l_B, *, radius="consistent", bending_filaments=2,
              terms=TERMS, s=None):
    """Total energy after contact at a GIVEN bundle fraction (not minimised), J.

    Parameters
    ----------
    pair : FilamentPair
    theta : ndarray of float or complex, rad (theta >= theta_c)
    l_B : ndarray of float or complex, in [0, 1], broadcastable with theta
    radius, bending_filaments, terms : as for :func:`solve`
    s : ndarray, optional, the fixed-point root at (theta, l_B) if known

    Returns
    -------
    E : ndarray, J, E_t + E_s + E_b + E_c (eq. Etot) on the helix branch
    """
    terms = check_terms(terms)
    st = helix_state(pair, theta, l_B, radius=radius, s=s)
    return sum(_components(pair, np.asarray(theta), st.lam, st.dlam, st.Dq, st.B, terms,
                           bending_filaments))


def _take(pair, idx):
    """The pair for a subset of the angles: itself, or the per-angle clamp distances
    of a :class:`~model.params.PairAt` taken at ``idx``."""
    return pair if isinstance(pair, FilamentPair) else pair.take(idx)


def _s_at(pair, th, lb, radius, s0=None):
    if radius == "frozen":
        return None
    return _solve_s(pair, th, lb, s0=s0)


def _minimise(pair, th, radius, terms, nb, tol=1e-14, near=None, scale=None, hint=None):
    """Global minimiser l_B in [0, 1] of E(th, l_B) for a 1-D array th (after contact),
    and the fixed-point root there (None when frozen): see :mod:`model.minimise`."""
    weights = None if scale is None else (scale[0] / scale[1], scale[2] / scale[1])
    return minimise_bundle(pair, th, radius, terms, nb, tol, dense=lambda t, lo, hi, idx:
                           _dense_minimise(_take(pair, idx), t, lo, hi, radius, terms,
                                           nb, scale=scale), near=near, weights=weights,
                           hint=hint)


def _dense_minimise(pair, th, lo, hi, radius, terms, nb, *, levels=6, m=65, scale=None):
    """Nested dense grids (m points, ``levels`` times) on [lo, hi]: a fallback."""
    if not isinstance(pair, FilamentPair):
        pair = pair.column()                 # one L per angle: broadcast along rows
    for _ in range(levels):
        t = np.linspace(0.0, 1.0, m)
        LG = lo[:, None] + (hi - lo)[:, None] * t[None, :]
        TH = np.repeat(th[:, None], m, axis=1)
        s = _s_at(pair, TH, LG, radius)
        if scale is None:
            E = energy_at(pair, TH, LG, radius=radius, terms=terms, bending_filaments=nb,
                          s=s)
        else:
            st = helix_state(pair, TH, LG, radius=radius, s=s)
            E = _scaled(_components(pair, TH, st.lam, st.dlam, st.Dq, st.B, terms, nb),
                        scale)
        j = np.argmin(E, axis=1)
        r = np.arange(th.size)
        new_lo = LG[r, np.maximum(j - 1, 0)]
        new_hi = LG[r, np.minimum(j + 1, m - 1)]
        best = LG[r, j]
        lo, hi = new_lo, new_hi
    return best


def solve(system, theta, *, load=None, radius="consistent", bending_filaments=2,
          terms=TERMS, tol=1e-14):
    """Equilibrium of the twisted pair (or ring bundle) at each twist angle.

    Parameters
    ----------
    system : FilamentPair or FilamentBundle
        The filaments and clamps. A bundle of n = 2 is solved as its pair (the same
        Solution); n = 3 to 6 as its equivalent pair of radius R0/sin(pi/n), the
        helices' plane-section contact condition (docs/ring_bundles.md).
    theta : array_like of float, rad, any shape
        Twist angles; negative angles give the mirror image (same energy, opposite
        torque).
    load : float, optional
        N, a prescribed axial force on the sliding clamp (positive: pulling the clamps
        apart). None (default): the clamp distance is the pair's L. With a load the
        distance is free: at each angle L and l_B minimise E_el - load L, E_el the
        elastic energy from the relaxed filaments, and the pair's own L is not used
        (docs/model_load.md). Needs the stretch term.
    radius : {"consistent", "frozen"}
        ``"consistent"`` (default): R = R0/sqrt(lambda) everywhere after contact,
        including inside theta_c, Dq and Dw (a fixed point solved exactly);
        ``"frozen"``: R = R0/sqrt(lambda0), the paper's closed-form convention.
    bending_filaments : {1, 2}
        Count the bending energy (eq. Eb) of both filaments (2, default) or of one, as
        the paper prints it (1).
    terms : sequence of {"twist", "stretch", "bend", "contact"}
        Energy terms included in E_tot (eq. Etot); a term left out is 0.
    tol : float
        Relative tolerance of the minimising l_B (relative to its distance from the
        nearer bound), in [1e-15, 1e-2]; default 1e-14. A looser one saves secant
        steps: the energy's error is second order in it, the torque's first order
        (docs/error_vs_runtime.md).

    Returns
    -------
    Solution
        Arrays of theta's shape (see :class:`Solution`) and the scalar ``theta_c``.

    Raises
    ------
    ModelError
        Non-finite angles, unknown options; a load that is not positive and finite
        (at zero or negative load the filaments would buckle), under which the
        untwisted filaments would overlap, or without the stretch term; a load that
        no clamp distance found balances to 1e-3 at some angle (docs/model_load.md).
    TypeError
        ``pair`` is neither a FilamentPair nor a FilamentBundle, ``theta`` is
        not an array of numbers (None, a string), or ``tol`` is not a number.

    Warns
    -----
    ModelWarning
        The largest |theta| exceeds :data:`DEGREES_SUSPECT_RAD` (200 rad, 32 turns):
        degrees given as radians? The solution is computed all the same. Under a
        load, an angle whose axial force ends 1e-9 to 1e-3 off the load.

    Notes
    -----
    Before contact (theta < theta_c) the filaments are straight: lambda from eq.
    (lambda1), E = E_t + E_s. After contact, E(l_B) is minimised over l_B in [0, 1]:

    1. E is evaluated on a grid of 33 values of l_B including both bounds, plus three
       points around the closed-form minimiser l_B = Dq/(Dq + Dw) (eq. LB) in the
       first cell and three around l_T = Dw/(Dq + Dw) in the last (boundary layers);
       where E is flat to rounding over the grid (vanishing twist) the nodes are
       ranked by the sign of the exact slope instead of by E;
    2. next to the best grid point, dE/dl_B (written out, through the fixed point by
       implicit differentiation: exact to rounding) brackets a sign change - then +,
       which a safeguarded secant, started at the minimiser of the cubic through E
       and dE/dl_B at the bracket's ends, refines to ~1e-14 relative or until the
       slope is zero to rounding; a best grid point on a bound where dE/dl_B points
       outwards is a bound minimum;
    3. the refined value is compared with E at both bounds.

    What guarantees the global minimum: for ``terms`` without bend and contact, in
    frozen mode, and lambda above (1 + q0^2/4)^(1/3) (any pre-stretch at lab twists),
    E is an increasing convex function of lambda and lambda(l_B) is convex (a sum of
    Euclidean norms of affine maps), so E(l_B) is unimodal and the minimum found is
    global. In general (bend and contact, consistent radius, tens of turns where more
    twist can lower E by stretching) there is no such proof, and E need not be
    unimodal: just after contact, for nearly touching filaments, the bend term makes
    l_B = 0 a local minimum beside the true one at l_B ~ Dq/Dw ~ 1e-8, which is why
    step 1 adds points there. Any other minimum whose basin is wider than 1/32 in l_B
    is resolved by the grid; a narrower competing basin elsewhere could be missed.
    The tests compare with a brute-force 20001-point grid plus golden-section
    refinement on a set of stiff geometries (W close to D0, no and large
    pre-stretch, extreme R0/L0, twenty turns), and with an mpmath reference.

    The torque is exact by the envelope theorem: at the minimising l_B (interior
    with dE/dl_B = 0, or a bound that does not move with theta),
    M = dE/dtheta = (partial E / partial theta) at fixed l_B, evaluated by complex step
    through the fixed point (no finite difference). M jumps up at theta_c, where the
    helix is born with a finite curvature, when bend or contact are included. The
    axial force is exact the same way: dE/dL at fixed theta, partial at the minimising
    l_B, by complex step in L (with the pre-stretch energy, which E_tot leaves out).
    """
    return _solve(system, theta, load=load, radius=radius,
                  bending_filaments=bending_filaments, terms=terms, tol=tol,
                  check_degrees=True)


def _solve(pair, theta, *, load=None, radius="consistent", bending_filaments=2,
           terms=TERMS, tol=1e-14, check_degrees=False):
    """:func:`solve`, with the degrees check optional: the model's own scans
    (:mod:`model.control` brackets roots up to 1000 turns) are not a user's angles."""
    bundle = None
    if isinstance(pair, FilamentBundle):
        if pair.n == 2:
            pair = pair.pair                 # the same numbers: the pair's solution
        else:
            bundle, pair = pair, pair.equivalent_pair
    if not isinstance(pair, FilamentPair):
        raise _wrong_type("pair", pair, "a model.FilamentPair or model.FilamentBundle")
    check_radius(radius)
    terms = check_terms(terms)
    if bending_filaments not in (1, 2) or isinstance(bending_filaments, bool):
        raise ModelError(f"bending_filaments = {bending_filaments!r}: expected 1 or 2")
    _check_numbers("tol", tol, "a relative tolerance (a number)")
    if isinstance(tol, bool) or not isinstance(tol, (int, float, np.floating)) \
            or not 1e-15 <= tol <= 1e-2:
        raise ModelError(f"tol = {tol!r}: expected a relative tolerance from 1e-15 to 1e-2")
    # a wrong type (None, a string, a list holding one) is a TypeError, as
    # elsewhere in the package; a number out of range is a ModelError
    if theta is None or isinstance(theta, (str, bytes)):
        raise TypeError(f"theta = {theta!r} ({type(theta).__name__}): expected an array "
                        "of angles in rad")
    try:
        theta_in = np.asarray(theta)
        if theta_in.dtype == object:
            raise TypeError       # None among numbers would become NaN
        theta_in = theta_in.astype(float, copy=False)
    except (TypeError, ValueError):
        raise TypeError(f"theta = {theta!r} ({type(theta).__name__}): expected an array "
                        "of angles in rad") from None
    if not np.all(np.isfinite(theta_in)):
        bad = theta_in[~np.isfinite(theta_in)].flat[0]
        raise ModelError(f"theta contains {bad!r}: expected finite angles in rad")
    top = float(np.max(np.abs(theta_in))) if theta_in.size else 0.0
    if top > DEGREES_SUSPECT_RAD and check_degrees:
        warnings.warn(f"theta reaches {top:.6g} rad ({top / (2 * np.pi):.3g} turns), more "
                      f"than {DEGREES_SUSPECT_RAD:g} rad: degrees given as radians? "
                      f"(np.radians({top:.6g}) = {np.radians(top):.6g} rad)",
                      ModelWarning, stacklevel=3)
    shape = theta_in.shape
    sign = np.where(theta_in < 0, -1.0, 1.0).ravel()
    th = np.abs(theta_in).ravel()
    nb = bending_filaments
    extra = {}
    if load is not None:
        from .load import check_load, equilibrium_under_load
        scale = None if bundle is None else bundle.scale()
        load = check_load(pair, load, scale)
        if "stretch" not in terms:
            raise ModelError(f"terms = {terms!r} with load = {load!r} N: expected the "
                             "'stretch' term (without it nothing resists the load)")
        opts = {"radius": radius, "terms": terms, "bending_filaments": nb, "tol": tol,
                "scale": scale}
        if th.size:
            out, contact, thc = equilibrium_under_load(pair, th, load, opts)
        else:
            # no angle: the fields of a fixed-distance call, empty, and theta_c
            from .load import theta_c_under_load
            thc = theta_c_under_load(pair, load, **opts)
            contact = np.zeros(0, bool)
            out = _equilibrium(pair, th, contact, radius, terms, nb, tol, scale=scale)
            out.update({k: np.zeros(0) for k in ("L", "contraction", "E_load")},
                       held=np.zeros(0, bool))
        L = out.pop("L")
        extra = {"load": load, "contraction": out.pop("contraction").reshape(shape),
                 "E_load": out.pop("E_load").reshape(shape),
                 "held": out.pop("held").reshape(shape)}
    else:
        thc = _theta_c(pair, radius=radius)
        contact = (th > thc) | (thc == 0.0)
        out = _equilibrium(pair, th, contact, radius, terms, nb, tol,
                           scale=None if bundle is None else bundle.scale())
        L = np.full(th.size, pair.L)
        extra = {"E_load": np.zeros(shape)}
    if bundle is not None:
        # the equivalent pair's radius is the helices' r = R/sin(pi/n)
        r = out["R"]
        out["R"] = r * bundle.sigma
        extra["helix_radius"] = np.where(contact, r, 0.0).reshape(shape)
        pair = bundle
    out["torque"] = out["torque"] * sign
    arrays = {k: v.reshape(shape) for k, v in out.items()}
    return Solution(theta=theta_in, L_B=arrays["l_B"] * L.reshape(shape),
                    L=L.reshape(shape),
                    contact=contact.reshape(shape), theta_c=thc, radius=radius,
                    terms=terms, bending_filaments=nb, pair=pair, **arrays, **extra)


def _equilibrium(pair, th, contact, radius, terms, nb, tol, near=None, scale=None,
                 hint=None, lean=False, given=None):
    """The equilibrium at each angle, as a dict of (n,) arrays (the fields of
    :class:`Solution` but theta, L_B, L, contact): straight filaments where
    ``contact`` is False, the minimised helix where it is True.

    ``pair`` is a :class:`FilamentPair` or a :class:`~model.params.PairAt` with one
    clamp distance per angle of the 1-D array ``th`` (>= 0); options validated.
    ``near`` (per angle, optional): minimisers at nearby clamp distances, from which
    the helix's minimisation starts (see :func:`model.minimise.minimise_bundle`);
    ``tol`` may be per angle too. ``scale`` (a_twist, a_stretch, a_bend_contact):
    the components are those of ``pair`` times these factors (model.bundle: a ring
    bundle on its equivalent pair); None: the pair itself. ``hint`` (per angle,
    optional, with ``near`` None): estimates of the minimisers that speed up the
    full search's refinement without changing its choice of basin
    (:func:`model.minimise.minimise_bundle`).

    ``lean``: only what the prescribed-load iteration needs at a trial distance,
    ``l_B``, ``stretch`` (NaN after contact in frozen mode, where it needs none),
    ``axial_force`` and ``s`` (the fixed-point root, NaN where there is none),
    computed as in the full dict. ``given`` = (l_B, s) per angle (s
    None when frozen): the full dict at those minimisers, without minimising again
    (the same numbers as the evaluation that found them).
    """
    if scale is None:
        comb, sc = sum, (1.0, 1.0, 1.0, 1.0)
    else:
        def comb(c):
            return _scaled(c, scale)
        sc = (scale[0], scale[1], scale[2], scale[2])
    n = th.size
    keys = (("l_B", "stretch", "axial_force", "s") if lean else
            ("energy", "torque", *_TERM_FIELDS, "l_B", "stretch", "R", "helix_angle",
             "curvature", "axial_force"))
    out = {k: np.zeros(n) for k in keys}
    if lean:
        out["s"][:] = np.nan
    # The axial force is a complex step in L (cp); the pre-stretch energy E0c, left
    # out of E_tot, is added back: it carries the tension of the untwisted pair.

    # --- before contact: straight filaments -----------------------------------
    ib = np.flatnonzero(~contact)
    if ib.size:
        t = th[ib]
        pair_ = pair
        pair = _take(pair_, ib)
        cp = _ComplexL(pair, _H)
        E0c = _prestretch_energy(cp) * sc[1] if "stretch" in terms else 0.0
        lam, dlam = stretch_before_contact(pair, t)
        if not lean:
            comps = _components(pair, t, lam, dlam, None, None, terms, nb)
            tc = t + 1j * _H
            lamc, dlamc = stretch_before_contact(pair, tc)
            Mc = comb(_components(pair, tc, lamc, dlamc, None, None, terms, nb))
            out["torque"][ib] = np.imag(Mc) / _H
        lamc, dlamc = stretch_before_contact(cp, t + 0j)
        Fc = comb(_components(cp, t + 0j, lamc, dlamc, None, None, terms, nb)) + E0c
        out["axial_force"][ib] = np.imag(Fc) / _H
        if not lean:
            for name, E, a in zip(_TERM_FIELDS, comps, sc):
                out[name][ib] = E if scale is None else a * E
            out["R"][ib] = pair.R0 / np.sqrt(lam if radius == "consistent"
                                             else pair.lambda0)
        out["stretch"][ib] = lam
        pair = pair_

    # --- after contact: minimise over l_B --------------------------------------
    zero = contact & (th == 0.0)            # theta_c = 0 and no twist
    if zero.any():
        # E(l_B) is flat at theta = 0: report the limit theta -> 0+ of the minimiser
        # (1 in frozen mode; slightly below 1 with the consistent radius, where the
        # thinning filaments open a sliver of straight part at the clamps)
        iz = np.flatnonzero(zero)
        pz = _take(pair, iz)
        tiny = np.full(iz.size, 1e-9)
        if given is not None:
            out["l_B"][iz] = given[0][iz]
        else:
            out["l_B"][iz] = 1.0 if radius == "frozen" else _minimise(pz, tiny, radius,
                                                                      terms, nb,
                                                                      scale=scale)[0]
        out["stretch"][iz] = pz.lambda0
        if not lean:
            out["R"][iz] = pz.R0 / np.sqrt(pz.lambda0)
        cp = _ComplexL(pz, _H)
        out["axial_force"][iz] = np.imag(_prestretch_energy(cp)) * sc[1] / _H if \
            "stretch" in terms else 0.0
    ia = np.flatnonzero(contact & ~zero)
    if ia.size:
        t = th[ia]
        pair = _take(pair, ia)
        cp = _ComplexL(pair, _H)
        E0c = _prestretch_energy(cp) * sc[1] if "stretch" in terms else 0.0
        if given is not None:
            lb = given[0][ia]
            s = None if given[1] is None else given[1][ia]
        else:
            lb, s = _minimise(pair, t, radius, terms, nb,
                              tol[ia] if np.ndim(tol) else tol,
                              near=None if near is None else (
                                  tuple(v[ia] for v in near) if isinstance(near, tuple)
                                  else near[ia]), scale=scale,
                              hint=None if hint is None else hint[ia])
        # (a lean evaluation in frozen mode needs no stretch: NaN, as for s)
        st = None if lean and radius == "frozen" else helix_state(pair, t, lb,
                                                                  radius=radius, s=s)
        if scale is None:
            if not lean:
                Ec = energy_at(pair, t + 1j * _H, lb, radius=radius, terms=terms,
                               bending_filaments=nb, s=s)
            Fc = energy_at(cp, t + 0j, lb, radius=radius, terms=terms,
                           bending_filaments=nb, s=s) + E0c
        else:
            if not lean:
                tc = t + 1j * _H
                sc_ = helix_state(pair, tc, lb, radius=radius, s=s)
                Ec = comb(_components(pair, tc, sc_.lam, sc_.dlam, sc_.Dq, sc_.B, terms,
                                      nb))
            sc_ = helix_state(cp, t + 0j, lb, radius=radius, s=s)
            Fc = comb(_components(cp, t + 0j, sc_.lam, sc_.dlam, sc_.Dq, sc_.B, terms,
                                  nb)) + E0c
        out["axial_force"][ia] = np.imag(Fc) / _H
        out["l_B"][ia] = lb
        out["stretch"][ia] = np.nan if st is None else st.lam
        if lean:
            if s is not None:
                out["s"][ia] = s
        else:
            comps = _components(pair, t, st.lam, st.dlam, st.Dq, st.B, terms, nb)
            out["torque"][ia] = np.imag(Ec) / _H
            for name, E, a in zip(_TERM_FIELDS, comps, sc):
                out[name][ia] = E if scale is None else a * E
            out["R"][ia] = st.R
            out["helix_angle"][ia] = np.arctan2(st.Dq, lb)
            B2 = st.B * st.B
            with np.errstate(invalid="ignore", divide="ignore"):
                out["curvature"][ia] = np.where(B2 > 0, st.Dq * st.Dq / np.where(
                    B2 > 0, B2, 1.0), 0.0) / st.R

    if not lean:
        out["energy"] = sum(out[name] for name in _TERM_FIELDS)
    return out


def energy_fractions(solution):
    """Share of each energy term in the total, versus theta (the paper's Fig. 4, 5).

    Parameters
    ----------
    solution : Solution

    Returns
    -------
    fractions : dict of str to ndarray
        ``"twist"``, ``"stretch"``, ``"bend"``, ``"contact"``: E_i / E_tot, arrays of
        theta's shape; NaN where E_tot = 0 (theta = 0). Under a prescribed load also
        ``"load"``, E_load / E_tot (the five then sum to 1).
    """
    _check_attrs("solution", solution, ("energy", *_TERM_FIELDS, "load"),
                 "a model.Solution")
    E = solution.energy
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = np.where(E != 0, 1.0 / np.where(E != 0, E, 1.0), np.nan)
    out = {"twist": solution.E_twist * inv, "stretch": solution.E_stretch * inv,
           "bend": solution.E_bend * inv, "contact": solution.E_contact * inv}
    if solution.load is not None:
        out["load"] = solution.E_load * inv
    return out
