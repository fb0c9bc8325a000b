"""The prescribed-load mode of model.solve: the clamp distance free, a force on it.

Checked against the fixed-distance solver at the load mode's own clamp distance
(axial force = load, same torque and geometry), against finite differences of the
load mode's energy (the torque at fixed load), against the potential E_el - load L
rebuilt from fixed-distance solves, against the tension of eq. (sig_N) at zero twist,
against the twisted-string kinematics L = sqrt(L0^2 - (theta R0)^2) in the
inextensible limit, and against a brute-force scan for the hysteresis loop.
"""

import math
import sys

import numpy as np
import pytest

import geomtrack.model as model

from conftest import jump_down_bracket, scan_loop_area

MU = 1.43e6
PAPER = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=MU)
HYST = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.01, L=0.172, W=16 * 2.54e-3, mu=MU)
ANGLES = np.radians([10.0, 90.0, 170.0, 173.0, 175.0, 200.0, 400.0, 1000.0, 1800.0])


def tension(pair, L):
    """2 pi R0^2 mu (lambda - lambda^-2) at lambda = L/L0: two straight filaments."""
    lam = L / pair.L0
    return 2 * math.pi * pair.R0 ** 2 * pair.mu * (lam - lam ** -2)


def at(pair, L):
    return model.FilamentPair(R0=pair.R0, L0=pair.L0, L=float(L), W=pair.W, mu=pair.mu)


def E_el(sol, pair, L):
    """Elastic energy from the relaxed filaments of a fixed-distance solution, J."""
    lam = L / pair.L0
    return sol.energy + pair.muV * (lam * lam + 2 / lam - 3)


@pytest.fixture(scope="module", params=["consistent", "frozen"])
def paper_load(request):
    load = tension(PAPER, PAPER.L)                    # the pre-stretch tension
    return request.param, load, model.solve(PAPER, ANGLES, load=load,
                                            radius=request.param)


def test_fixed_distance_at_the_load_modes_distance_gives_the_load_and_the_same_torque(
        paper_load):
    radius, load, sol = paper_load
    assert not sol.held.any()
    for i, t in enumerate(ANGLES):
        assert sol.L[i] >= PAPER.L0                   # a valid FilamentPair
        ref = model.solve(at(PAPER, sol.L[i]), [t], radius=radius)
        assert abs(ref.axial_force[0] - load) <= 1e-9 * load
        assert abs(ref.torque[0] - sol.torque[i]) <= 1e-9 * abs(ref.torque[0])
        assert abs(ref.l_B[0] - sol.l_B[i]) <= 1e-9
        assert abs(ref.stretch[0] - sol.stretch[i]) <= 1e-12
        assert ref.contact[0] == sol.contact[i]
    np.testing.assert_allclose(sol.axial_force, load, rtol=1e-12)
    np.testing.assert_allclose(sol.L_B, sol.l_B * sol.L, rtol=1e-15)


def test_energy_is_the_potential_at_fixed_load_counted_from_zero_twist(paper_load):
    # Pi = E_el - load L, rebuilt from fixed-distance solves at the same distances
    radius, load, sol = paper_load
    L_u = model.load.untwisted_length(PAPER, load)
    assert math.isclose(tension(PAPER, L_u), load, rel_tol=1e-14)
    Pi0 = PAPER.muV * ((L_u / PAPER.L0) ** 2 + 2 * PAPER.L0 / L_u - 3) - load * L_u
    for i, t in enumerate(ANGLES):
        ref = model.solve(at(PAPER, sol.L[i]), [t], radius=radius)
        Pi = E_el(ref, at(PAPER, sol.L[i]), sol.L[i])[0] - load * sol.L[i]
        assert abs(sol.energy[i] - (Pi - Pi0)) <= 1e-9 * abs(Pi - Pi0)
    np.testing.assert_allclose(sol.contraction, L_u - sol.L, rtol=0, atol=1e-18)
    np.testing.assert_allclose(sol.E_load, load * sol.contraction, rtol=1e-15)
    np.testing.assert_allclose(sol.energy, sol.E_twist + sol.E_stretch + sol.E_bend
                               + sol.E_contact + sol.E_load, rtol=1e-14)
    # the clamps come closer as the pair twists
    assert np.all(np.diff(sol.L) < 0) and np.all(sol.contraction > 0)


def test_untwisted_pair_under_load_sits_at_the_tension_of_the_load():
    for load in (0.1, 5.0, 40.0):
        L_u = model.load.untwisted_length(PAPER, load)
        sol = model.solve(PAPER, [0.0], load=load)
        assert math.isclose(sol.L[0], L_u, rel_tol=1e-13)
        assert math.isclose(tension(PAPER, L_u), load, rel_tol=1e-13)
        assert abs(sol.energy[0]) <= 1e-12 * PAPER.muV
        assert abs(sol.contraction[0]) <= 4 * np.finfo(float).eps * L_u   # rounding
        assert sol.torque[0] == 0


def test_torque_is_the_derivative_of_the_energy_at_fixed_load():
    load = 8.0
    theta = np.radians([30.0, 120.0, 250.0, 700.0, 1500.0])
    sol = model.solve(PAPER, theta, load=load)
    h = 1e-4

    def E(t):
        return model.solve(PAPER, t, load=load).energy

    D1 = (E(theta + h) - E(theta - h)) / (2 * h)
    D2 = (E(theta + h / 2) - E(theta - h / 2)) / h
    rich = (4 * D2 - D1) / 3
    np.testing.assert_allclose(sol.torque, rich, rtol=1e-7)
    # and the load mode's torque differs from the fixed-distance one at the same
    # initial distance (the clamp gives way): the check is not vacuous
    fixed = model.solve(at(PAPER, model.load.untwisted_length(PAPER, load)), theta).torque
    assert np.all(np.abs(fixed - sol.torque) > 1e-3 * np.abs(sol.torque))


def test_twisted_string_limit_of_inextensible_filaments_touching_from_the_start():
    # W = 2 R0: touching when relaxed. With the stretch energy alone, mu -> infinity
    # at fixed load makes the filaments inextensible (strain ~ load/mu): L must
    # tend to sqrt(L0^2 - (theta R0)^2), the error falling as 1/mu.
    R0, L0, load = 1.27e-3, 0.15, 5.0
    theta = np.linspace(0.0, 40.0, 11)            # up to 6.4 turns, 6 % contraction
    L_ts = np.sqrt(L0 ** 2 - (theta * R0) ** 2)
    L, err = {}, {}
    for fac in (1e3, 1e4):
        pair = model.FilamentPair(R0=R0, L0=L0, L=L0 * 1.001, W=2 * R0, mu=MU * fac)
        sol = model.solve(pair, theta, load=load, terms=("stretch",))
        np.testing.assert_allclose(sol.axial_force, load, rtol=1e-9)
        L[fac] = sol.L
        err[fac] = np.abs(sol.L - L_ts).max() / L0
    assert 9.5 < err[1e3] / err[1e4] < 10.5            # first order in 1/mu
    assert err[1e4] < 2e-5
    # Richardson extrapolation to mu -> infinity
    limit = L[1e4] + (L[1e4] - L[1e3]) / 9
    assert np.abs(limit - L_ts).max() <= 1e-6 * L0


def test_an_unconverged_clamp_distance_is_reported():
    # 1e6 times the paper's mu: the axial force changes by the whole load over a
    # rounding-level change of L, and the outer iteration does not converge. Off by
    # more than 1e-3 of the load (here up to 3e3 times it) it is refused; a smaller
    # miss is a warning
    R0, L0 = 1.27e-3, 0.15
    pair = model.FilamentPair(R0=R0, L0=L0, L=L0 * 1.001, W=2 * R0, mu=MU * 1e6)
    # (three angles: the first that fails raises; 11 took twice as long)
    with pytest.raises(model.ModelError, match="no clamp distance was found"):
        model.solve(pair, np.linspace(0.0, 40.0, 3), load=5.0, terms=("stretch",))
    with pytest.warns(model.ModelWarning, match="not converged"):
        sol = model.solve(pair, [0.0, 4.0], load=5.0, terms=("stretch",))
    assert np.all(np.abs(sol.axial_force / 5.0 - 1) < 1e-3)


def test_contact_under_load_the_clamp_is_held_while_the_torque_rises():
    load = tension(PAPER, PAPER.L)
    thc = model.solve(PAPER, [0.0], load=load).theta_c
    # the straight filaments' distance at theta_c is the contact distance, and a
    # fixed-distance pair there touches at theta_c (independent root: kinematics)
    L_at = model.solve(PAPER, [thc * (1 - 1e-12)], load=load).L[0]
    assert math.isclose(L_at, float(model.load.contact_length(PAPER, np.array([thc]))[0]),
                        rel_tol=1e-10)
    assert math.isclose(model.theta_c(at(PAPER, L_at)), thc, rel_tol=1e-10)
    # fine scan across contact: straight, held at L_c(theta), helix
    theta = thc + np.linspace(-2e-8, 1e-7, 61)
    sol = model.solve(PAPER, theta, load=load)
    held = sol.held
    assert held.any() and not held[0] and not held[-1]
    assert np.all(sol.contact == (theta > thc))
    Lc = model.load.contact_length(PAPER, theta)
    np.testing.assert_allclose(sol.L[held], Lc[held], rtol=1e-15)
    assert np.all(sol.l_B[held] == 0)
    free = ~held
    np.testing.assert_allclose(sol.axial_force[free], load, rtol=1e-9)
    # the torque rises continuously over the held stretch, from the straight
    # filaments' value to the helix's (no jump at fixed load)
    M = sol.torque
    step = np.abs(np.diff(M))
    # (a jump would put the whole rise into one step; the held stretch spreads it
    # over its sample points)
    assert held.sum() >= 10
    assert step.max() <= 2.0 * (M[-1] - M[0]) / held.sum()
    assert M[-1] - M[0] > 0.03 * M[0]               # the fixed-distance jump's size
    assert np.all(np.diff(M[held]) > 0)


@pytest.fixture(scope="module")
def loaded_loop():
    load = tension(HYST, HYST.L)
    theta = np.radians(np.arange(0.0, 900.0, 0.1))
    return load, model.hysteresis(HYST, load=load), theta, model.solve(HYST, theta,
                                                                       load=load)


def test_hysteresis_under_load_matches_a_brute_force_scan(loaded_loop):
    load, loop, theta, sol = loaded_loop
    M = sol.torque
    assert loop.loop
    before = theta < sol.theta_c
    i = np.argmax(np.where(before, M, -np.inf))
    assert math.isclose(loop.M_peak, M[i], rel_tol=1e-6)
    assert abs(loop.theta_peak - theta[i]) < math.radians(0.1)
    assert math.isclose(loop.theta_c, sol.theta_c, rel_tol=1e-12)
    m = np.flatnonzero(~before & (M >= loop.M_peak))[0]
    assert theta[m - 1] <= loop.theta_jump_up <= theta[m]
    t0, t1 = jump_down_bracket(loop, theta, M)
    assert t0 <= loop.theta_jump_down <= t1
    shoelace = scan_loop_area(loop, theta, M)
    assert math.isclose(loop.area, shoelace, rel_tol=1e-4)
    # the clamp giving way lowers the peak against the fixed-distance pair's
    assert loop.M_peak < model.hysteresis(HYST).M_peak


def test_energy_from_the_torque_record_under_load(loaded_loop):
    load, loop, theta, sol = loaded_loop
    before = theta < sol.theta_c
    E = model.energy_from_torque(theta[before], sol.torque[before])
    np.testing.assert_allclose(E[1:], sol.energy[before][1:], rtol=1e-5)


@pytest.mark.parametrize("load", [0.0, -1.0, float("nan"), float("inf"), "5", True,
                                  None])
def test_a_load_that_is_not_a_positive_force_is_refused(load):
    if load is None:
        model.solve(PAPER, [1.0], load=load)          # fixed distance: fine
        return
    with pytest.raises(model.ModelError, match="load"):
        model.solve(PAPER, [1.0], load=load)
    with pytest.raises(model.ModelError, match="load"):
        model.hysteresis(PAPER, load=load)


def test_a_load_under_which_the_untwisted_filaments_overlap_is_refused():
    # W just above the stretched diameter at L: a smaller load stretches less
    d = 2 * PAPER.R0 / math.sqrt(1.05)
    pair = model.FilamentPair(R0=PAPER.R0, L0=0.15, L=0.15 * 1.05, W=d * (1 + 1e-6),
                              mu=MU)
    model.solve(pair, [1.0], load=tension(pair, pair.L) * 1.01)
    with pytest.raises(model.ModelError, match="W = .*overlap"):
        model.solve(pair, [1.0], load=tension(pair, pair.L) * 0.5)


def test_the_load_needs_the_stretch_term():
    with pytest.raises(model.ModelError, match="stretch"):
        model.solve(PAPER, [1.0], load=5.0, terms=("twist", "bend"))


def test_fixed_distance_solution_has_no_load_fields():
    sol = model.solve(PAPER, ANGLES)
    assert sol.load is None and sol.contraction is None and sol.held is None
    assert np.all(sol.E_load == 0)
    np.testing.assert_array_equal(sol.L, PAPER.L)


def test_energy_fractions_under_load_include_the_load_and_sum_to_one(paper_load):
    radius, load, sol = paper_load
    fr = model.energy_fractions(sol)
    assert set(fr) == {"twist", "stretch", "bend", "contact", "load"}
    np.testing.assert_allclose(sum(fr.values()), 1.0, rtol=1e-12)
    assert set(model.energy_fractions(model.solve(PAPER, ANGLES))) == {
        "twist", "stretch", "bend", "contact"}
    # the provenance says which clamp
    assert "prescribed load" in sol.provenance()["clamp"]


def _random_pairs(seed, n):
    """Random stretched pairs and loads (lab-like to fat, far apart to nearly touching)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        R0 = 10 ** rng.uniform(-3.5, -2.7)
        L0 = 10 ** rng.uniform(-1.2, -0.5)
        lam0 = 1 + 10 ** rng.uniform(-2.5, -0.7)
        W = 2 * R0 * 10 ** rng.uniform(0.05, 1.3)
        mu = 10 ** rng.uniform(5.5, 7)
        pair = model.FilamentPair(R0=R0, L0=L0, L=L0 * lam0, W=W, mu=mu)
        load = 2 * math.pi * R0 ** 2 * mu * 10 ** rng.uniform(-2.5, -0.5)
        out.append((pair, load))
    return out


@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_theta_c_under_load_is_the_root_of_the_contact_condition(radius):
    # Independent of the load mode's machinery: a fixed-distance pair at the contact
    # distance L_c(theta) (public solve) has straight filaments that just touch at
    # theta; theta_c under the load is where their axial force equals the load.
    # Brent's root of that, on random set-ups, against the load mode's theta_c, and
    # the contact mask on either side of it.
    from scipy.optimize import brentq

    checked = 0
    for pair, load in _random_pairs(7, 12):
        thc = model.solve(pair, [0.0], load=load, radius=radius).theta_c
        if not 0 < thc < math.pi:
            continue

        def g(t):
            Lc = float(model.load.contact_length(pair, np.array([t]), radius=radius)[0])
            q = at(pair, Lc)
            return model.solve(q, [t * (1 - 1e-13)], radius=radius).axial_force[0] - load

        # (a fixed-distance pair needs L >= L0: only where the contact distance allows)
        lo, hi = thc * (1 - 1e-6), min(thc * (1 + 1e-6), math.pi * (1 - 1e-9))
        if float(model.load.contact_length(pair, np.array([hi]), radius=radius)[0]) < pair.L0 or \
                float(model.load.contact_length(pair, np.array([lo]), radius=radius)[0]) < pair.L0:
            continue
        assert g(lo) < 0 < g(hi)
        ref = brentq(g, lo, hi, xtol=1e-15, rtol=1e-15)
        assert abs(thc - ref) <= 1e-10 * ref
        sol = model.solve(pair, [thc * (1 - 1e-9), thc, thc * (1 + 1e-9)], load=load,
                          radius=radius)
        assert list(sol.contact) == [False, False, True]
        checked += 1
    assert checked >= 9


@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_many_angles_fixed_distance_at_the_load_modes_distance_gives_the_load(radius):
    # More than 64 angles after contact: the subsample, the spline of L(theta) and
    # l_B(theta) that starts the others and hints their minimisation, the straight
    # and subsample roots in shared calls, and the outputs computed once at the end.
    load = tension(PAPER, PAPER.L)
    theta = np.radians(np.linspace(0.0, 1800.0, 301))
    sol = model.solve(PAPER, theta, load=load, radius=radius)
    np.testing.assert_allclose(sol.axial_force, load, rtol=1e-12)
    # every seventh angle (subsample members and others), and those next to contact
    idx = np.unique(np.concatenate([np.arange(1, theta.size, 7),
                                    np.flatnonzero(sol.contact)[:3]]))
    for i in idx:
        ref = model.solve(at(PAPER, sol.L[i]), [theta[i]], radius=radius)
        assert abs(ref.axial_force[0] - load) <= 1e-9 * load
        assert abs(ref.torque[0] - sol.torque[i]) <= 1e-9 * abs(ref.torque[0])
        assert abs(ref.l_B[0] - sol.l_B[i]) <= 1e-9
        for f in ("E_twist", "E_bend", "E_contact"):     # as at fixed distance
            a, b = getattr(ref, f)[0], getattr(sol, f)[i]
            assert abs(a - b) <= 1e-9 * abs(ref.energy[0])
        assert ref.contact[0] == sol.contact[i]
    # the same angles alone (no subsample: every angle from the closed-form predictor)
    few = model.solve(PAPER, theta[idx], load=load, radius=radius)
    np.testing.assert_allclose(few.L, sol.L[idx], rtol=1e-12)
    np.testing.assert_allclose(few.torque, sol.torque[idx], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_the_minimiser_hint_and_a_local_start_at_the_minimiser_change_nothing(radius):
    # The full search with a hint (right, off by a little, or in the wrong place)
    # and the local search started exactly at the minimiser (its secant then lands
    # on a bracket end) find the full search's minimiser.
    # model/solve.py: the package's attribute "solve" is the solver function, which
    # hides the module of that name, so it is reached through the function
    solve_module = sys.modules[model.solve.__module__]

    rng = np.random.default_rng(3)
    th = np.radians(rng.uniform(200.0, 3000.0, 40))
    L = PAPER.L * rng.uniform(0.9, 1.0, th.size)
    pair = model.params.PairAt(PAPER, L)
    ref, _ = solve_module._minimise(pair, th, radius, model.TERMS, 2)
    d = np.minimum(ref, 1 - ref)
    assert np.all(d > 1e-3)
    for hint in (ref, ref + 1e-10 * d, ref - 3e-7 * d, rng.uniform(0, 1, th.size),
                 np.full(th.size, np.nan)):
        got, _ = solve_module._minimise(pair, th, radius, model.TERMS, 2, hint=hint)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
    for width in (1e-3 * d, 1e-12 * d):
        got, _ = solve_module._minimise(pair, th, radius, model.TERMS, 2, near=(ref, width))
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)


def test_no_angle_under_load_gives_the_empty_fields_of_a_fixed_distance_call(paper_load):
    # once a KeyError ('axial_force'): an empty list of angles is a valid sweep
    radius, load, sol = paper_load
    empty = model.solve(PAPER, [], load=load, radius=radius)
    fixed = model.solve(PAPER, [], radius=radius)
    for name in ("L", "L_B", "l_B", "torque", "axial_force", "contraction", "E_load", "held",
                 "contact", "energy"):
        assert np.shape(getattr(empty, name)) == (0,), name
    assert empty.theta_c == sol.theta_c
    assert np.shape(fixed.L) == (0,)
