"""Properties of model.solve: global minimum, continuity at contact, the torque jump,
the torque as the derivative of the energy, stiff geometries, options and errors."""

import math

import numpy as np
import pytest

import geomtrack.model as model

MU = 1.43e6
PAPER = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=MU)
STIFF = {
    "paper": (PAPER, 31.4),
    "W=D0, dL/L0=1%": (model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.1515, W=2.54e-3,
                                          mu=MU), 31.4),
    "W=D0, no pre-stretch": (model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.15, W=2.54e-3,
                                                mu=MU), 31.4),
    "W=D0(1+1e-12)": (model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.15,
                                         W=2.54e-3 * (1 + 1e-12), mu=MU), 31.4),
    "L/L0=1.4": (model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.21, W=0.040, mu=MU), 31.4),
    "R0/L0=1e-4": (model.FilamentPair(R0=1.5e-5, L0=0.15, L=0.171, W=4.8e-4, mu=MU), 31.4),
    "R0/L0=0.08": (model.FilamentPair(R0=0.012, L0=0.15, L=0.171, W=0.05, mu=MU), 31.4),
    "W/L~0.8": (model.FilamentPair(R0=1.27e-3, L0=0.05 / 1.14, L=0.05, W=0.040, mu=MU), 31.4),
    "20 turns": (PAPER, 40 * math.pi),
}


def brute_force_minimum(pair, theta, n=20001, radius="consistent", **kw):
    """Dense l_B grid, then golden-section search in the best cell pair."""
    lb = np.linspace(0.0, 1.0, n)
    E = model.energy_at(pair, theta[:, None] + 0 * lb, lb[None, :] + 0 * theta[:, None],
                        radius=radius, **kw)
    k = np.argmin(E, axis=1)
    a = lb[np.maximum(k - 1, 0)]
    b = lb[np.minimum(k + 1, n - 1)]
    g = (math.sqrt(5) - 1) / 2
    f = lambda x: model.energy_at(pair, theta, x, radius=radius, **kw)
    for _ in range(60):
        c, d = b - g * (b - a), a + g * (b - a)
        left = f(c) < f(d)
        b = np.where(left, d, b)
        a = np.where(left, a, c)
    x = 0.5 * (a + b)
    Ex = f(x)
    best = np.minimum(np.minimum(Ex, E[:, 0]), E[:, -1])
    return best


@pytest.mark.parametrize("name", list(STIFF))
def test_solution_is_the_global_minimum_over_the_bundle_length(name):
    pair, top = STIFF[name]
    thc = model.theta_c(pair)
    theta = np.linspace(thc, top, 16)[1:]
    sol = model.solve(pair, theta)
    E_bf = brute_force_minimum(pair, theta)
    scale = np.abs(sol.energy).max()
    # never above the brute force beyond rounding (1e-12 of E at 20 turns, where
    # E ~ 1 J and the fixed point has ~1e-14 relative jitter), and equal to 1e-9
    assert np.all(sol.energy <= E_bf + 1e-12 * scale)
    np.testing.assert_allclose(sol.energy, E_bf, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("pair, monotonic", [
    (PAPER, True),
    (model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.01, L=0.172, W=0.04064, mu=MU), True),
    (STIFF["W=D0, dL/L0=1%"][0], True),
    (STIFF["W=D0, no pre-stretch"][0], False)],
    ids=["paper", "hysteresis figure", "W=D0", "W=D0, no pre-stretch"])
def test_global_minimum_on_a_dense_sweep_of_angles(pair, monotonic):
    # every regime of the grid: minimiser in the first cell, on a grid node, far out
    thc = model.theta_c(pair)
    theta = thc + np.geomspace(1e-6, 30.0, 150)
    sol = model.solve(pair, theta)
    E_bf = brute_force_minimum(pair, theta, n=2001)
    scale = np.abs(sol.energy).max()
    assert np.all(sol.energy <= E_bf + 1e-12 * scale)
    np.testing.assert_allclose(sol.energy, E_bf, rtol=0, atol=1e-9 * scale)
    # and the minimiser moves smoothly: no l_B stuck on a grid node
    if monotonic:
        assert np.all(np.diff(sol.l_B) > 0)
    else:   # in contact from the start l_B stays near 0.993: check no node sticks
        grid = np.linspace(0, 1, 33)
        assert not np.any(np.isin(sol.l_B, grid))


@pytest.mark.parametrize("name", ["paper", "L/L0=1.4", "R0/L0=0.08", "20 turns"])
@pytest.mark.parametrize("terms", [("twist", "stretch"), ("twist", "stretch", "bend")])
def test_global_minimum_holds_for_other_term_sets_and_frozen_radius(name, terms):
    pair, top = STIFF[name]
    thc = model.theta_c(pair, radius="frozen")
    theta = np.linspace(thc, top, 8)[1:]
    sol = model.solve(pair, theta, radius="frozen", terms=terms, bending_filaments=1)
    E_bf = brute_force_minimum(pair, theta, radius="frozen", terms=terms,
                               bending_filaments=1)
    scale = np.abs(sol.energy).max()
    np.testing.assert_allclose(sol.energy, E_bf, rtol=0, atol=1e-9 * scale)
    assert np.all(sol.energy <= E_bf + 1e-12 * scale)


@pytest.mark.parametrize("name", ["paper", "W=D0, dL/L0=1%", "L/L0=1.4", "W/L~0.8"])
def test_energy_and_stretch_are_continuous_at_contact(name):
    pair, _ = STIFF[name]
    thc = model.theta_c(pair)
    d = 1e-9
    sol = model.solve(pair, np.array([thc - d, thc, thc + d]))
    assert not sol.contact[0] and sol.contact[2]
    E_scale = abs(sol.energy[1])
    assert abs(sol.energy[2] - sol.energy[0]) < 1e-7 * E_scale
    assert abs(sol.stretch[2] - sol.stretch[0]) < 1e-8
    # the helix is born with zero length
    assert sol.l_B[2] < 1e-6 and sol.l_B[0] == 0


def _jump(pair, terms, d=1e-8):
    thc = model.theta_c(pair)
    sol = model.solve(pair, np.array([thc - d, thc + d]), terms=terms)
    return (sol.torque[1] - sol.torque[0]) / abs(sol.torque[0])


@pytest.mark.parametrize("name", ["paper", "L/L0=1.4", "W/L~0.8"])
def test_torque_jumps_up_at_contact_from_bend_and_contact(name):
    pair, _ = STIFF[name]
    assert _jump(pair, model.TERMS) > 1e-3
    assert _jump(pair, ("twist", "stretch", "bend")) > 1e-3


@pytest.mark.parametrize("name", ["paper", "L/L0=1.4", "W/L~0.8", "W=D0, dL/L0=1%"])
def test_torque_is_continuous_without_bend_and_contact(name):
    pair, _ = STIFF[name]
    assert abs(_jump(pair, ("twist", "stretch"), d=1e-9)) < 1e-5


@pytest.mark.parametrize("name", list(STIFF))
@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_torque_is_the_derivative_of_the_energy(name, radius):
    # Richardson extrapolation of central differences, away from theta_c
    pair, top = STIFF[name]
    thc = model.theta_c(pair, radius=radius)
    theta = np.concatenate([np.linspace(0.05, 0.9, 3) * thc, thc + np.array([0.3, 1, 5]),
                            [top]])
    theta = theta[theta > 0]
    E = lambda t: model.solve(pair, t, radius=radius).energy
    h = 1e-3 * np.minimum(1.0, np.abs(theta - thc))
    D1 = (E(theta + h) - E(theta - h)) / (2 * h)
    D2 = (E(theta + h / 2) - E(theta - h / 2)) / h
    rich = (4 * D2 - D1) / 3
    M = model.solve(pair, theta, radius=radius).torque
    np.testing.assert_allclose(M, rich, rtol=2e-6, atol=1e-8 * np.abs(M).max())


def test_components_add_up_and_shapes_are_kept():
    theta = np.radians(np.arange(0, 1801, 5.0)).reshape(19, 19)
    sol = model.solve(PAPER, theta)
    for name in ("energy", "torque", "E_twist", "l_B", "L_B", "stretch", "R",
                 "helix_angle", "curvature", "contact"):
        assert getattr(sol, name).shape == theta.shape
    np.testing.assert_array_equal(sol.energy, sol.E_twist + sol.E_stretch + sol.E_bend
                                  + sol.E_contact)
    fr = model.energy_fractions(sol)
    total = sum(fr.values())
    np.testing.assert_allclose(total[theta > 0], 1.0, rtol=1e-14)
    assert np.isnan(total[0, 0])


def test_geometry_is_consistent_with_its_definitions():
    theta = np.linspace(3.1, 31.4, 6)
    sol = model.solve(PAPER, theta)
    np.testing.assert_allclose(sol.R, PAPER.R0 / np.sqrt(sol.stretch), rtol=1e-12)
    np.testing.assert_allclose(sol.L_B, sol.l_B * PAPER.L, rtol=1e-15)
    np.testing.assert_allclose(sol.curvature * sol.R, np.sin(sol.helix_angle) ** 2,
                               rtol=1e-12)
    fro = model.solve(PAPER, theta, radius="frozen")
    np.testing.assert_allclose(fro.R, PAPER.R0 / math.sqrt(PAPER.lambda0), rtol=1e-13)


def test_left_out_terms_are_zero_and_change_the_solution():
    theta = np.array([5.0, 20.0])
    full = model.solve(PAPER, theta)
    ts = model.solve(PAPER, theta, terms=("twist", "stretch"))
    assert np.all(ts.E_bend == 0) and np.all(ts.E_contact == 0)
    assert np.all(full.E_bend > 0) and np.all(full.E_contact > 0)
    assert np.all(ts.energy < full.energy)
    one = model.solve(PAPER, theta, bending_filaments=1)
    assert np.all(one.E_bend < full.E_bend) and one.bending_filaments == 1
    assert ts.terms == ("twist", "stretch") and full.radius == "consistent"
    assert model.solve(PAPER, theta, terms="twist,stretch").terms == ("twist", "stretch")


def test_negative_angles_mirror():
    theta = np.array([-20.0, -1.0, 1.0, 20.0])
    sol = model.solve(PAPER, theta)
    np.testing.assert_array_equal(sol.energy[:2], sol.energy[2:][::-1])
    np.testing.assert_array_equal(sol.torque[:2], -sol.torque[2:][::-1])


def test_in_contact_from_the_start():
    # no pre-stretch and W = D0: theta_c = 0, everything in contact
    pair = STIFF["W=D0, no pre-stretch"][0]
    assert model.theta_c(pair) == 0.0 == model.theta_c(pair, radius="frozen")
    theta = np.array([0.0, 0.5, 10.0])
    fro = model.solve(pair, theta, radius="frozen")
    assert np.all(fro.contact) and np.all(fro.l_B == 1.0)       # no straight parts
    con = model.solve(pair, theta)
    # consistent radius: the stretched filaments thin, a sliver of straight part opens
    assert np.all(con.contact) and np.all(con.l_B[1:] < 1) and np.all(con.l_B[1:] > 0.98)
    assert fro.energy[0] == con.energy[0] == 0 and fro.torque[0] == 0
    # at theta = 0 the geometry is the limit theta -> 0+
    lim = model.solve(pair, np.array([1e-7]))
    assert abs(con.l_B[0] - lim.l_B[0]) < 1e-6 and con.R[0] == pair.R0


def test_consistent_radius_lowers_the_energy_more_as_the_twist_grows():
    # thinner filaments (R0/sqrt(lambda) < R0/sqrt(lambda0)) wind a shorter helix:
    # for the paper's set-up the gap grows from ~4e-4 just after contact to ~4 %
    theta = np.linspace(3.5, 31.4, 5)
    c = model.solve(PAPER, theta)
    f = model.solve(PAPER, theta, radius="frozen")
    rel = (f.energy - c.energy) / c.energy
    assert np.all(rel > 1e-4) and np.all(rel < 0.1) and np.all(np.diff(rel) > 0)
    assert model.theta_c(PAPER) > model.theta_c(PAPER, radius="frozen")


@pytest.mark.parametrize("kw, match", [
    (dict(R0=-1e-3, L0=0.15, L=0.16, W=0.04, mu=MU), "R0 = -0.001"),
    (dict(R0=1e-3, L0=0.15, L=0.14, W=0.04, mu=MU), "L = 0.14 m is below L0"),
    (dict(R0=1e-3, L0=0.15, L=0.16, W=1e-3, mu=MU), "W = 0.001 m is below the stretched"),
    (dict(R0=1e-3, L0=0.15, L=0.16, W=0.04, mu=0.0), "mu = 0.0"),
    (dict(R0=1e-3, L0=float("nan"), L=0.16, W=0.04, mu=MU), "L0 = nan"),
])
def test_bad_parameters_raise_model_error_naming_the_value(kw, match):
    with pytest.raises(model.ModelError, match=match):
        model.FilamentPair(**kw)


def test_derived_parameters():
    assert math.isclose(PAPER.lambda0, 1.14) and PAPER.D0 == 2 * PAPER.R0
    assert math.isclose(PAPER.V, math.pi * PAPER.R0 ** 2 * PAPER.L0)


@pytest.mark.parametrize("kw, match", [(dict(radius="fixed"), "radius = 'fixed'"),
                                       (dict(terms=("twist", "bending")), "'bending'"),
                                       (dict(terms=()), "at least one"),
                                       (dict(bending_filaments=3), "bending_filaments = 3")])
def test_bad_options_raise_model_error(kw, match):
    with pytest.raises(model.ModelError, match=match):
        model.solve(PAPER, [1.0], **kw)


def test_non_finite_angles_raise_model_error():
    with pytest.raises(model.ModelError, match="inf"):
        model.solve(PAPER, [1.0, np.inf])


def nested_grid_minimum(pair, theta, *, levels=6, m=65, radius="consistent", **kw):
    """Nested grids of m points on [0, 1], each ``levels`` times narrowed to the best
    point's two neighbours: a derivative-free search of min E(theta, l_B) (the kind of
    fallback the solver takes for a grid cell with a second extremum)."""
    lo, hi = np.zeros(theta.size), np.ones(theta.size)
    r = np.arange(theta.size)
    for _ in range(levels):
        LG = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, m)[None, :]
        E = model.energy_at(pair, np.repeat(theta[:, None], m, axis=1), LG, radius=radius,
                            **kw)
        j = np.argmin(E, axis=1)
        best = LG[r, j]
        lo, hi = LG[r, np.maximum(j - 1, 0)], LG[r, np.minimum(j + 1, m - 1)]
    return best


@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_a_derivative_free_nested_grid_finds_the_same_minimiser(radius):
    # independent of the solver's bracket and secant on dE/dl_B: energies only
    theta = np.array([4.0, 10.0, 30.0])
    sol = model.solve(PAPER, theta, radius=radius)
    lb = nested_grid_minimum(PAPER, theta, radius=radius)
    np.testing.assert_allclose(lb, sol.l_B, atol=1e-9)
