"""model.minimise's hand-written arithmetic against model.energy and model.kinematics.

The minimiser evaluates E, the consistent-radius fixed point and the slope dE/dl_B in
its own real, in-place code; the reference here is the package's complex-capable
path (energy_at, helix_state, kinematics._solve_s), whose slope is a complex-step
derivative: separate code, the same equations.
"""

import numpy as np
import pytest

import geomtrack.model as model

MU = 1.43e6
PAIRS = {
    "paper": model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=MU),
    "W=D0, dL/L0=1%": model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.1515, W=2.54e-3, mu=MU),
    "W=D0, no pre-stretch": model.FilamentPair(R0=1.27e-3, L0=0.15, L=0.15, W=2.54e-3,
                                               mu=MU),
    "R0/L0=0.08": model.FilamentPair(R0=0.012, L0=0.15, L=0.171, W=0.05, mu=MU),
    "W/L~0.8": model.FilamentPair(R0=1.27e-3, L0=0.05 / 1.14, L=0.05, W=0.040, mu=MU),
}
TERMSETS = [model.TERMS, ("twist", "stretch"), ("twist", "stretch", "bend")]


def angles(pair, radius):
    thc = model.theta_c(pair, radius=radius)
    return thc + np.array([1e-6, 1e-2, 0.5, 3.0, 30.0])


@pytest.mark.parametrize("name", list(PAIRS))
@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_grid_energy_and_fixed_point_match_the_reference_path(name, radius):
    pair = PAIRS[name]
    k = model.minimise._Const(pair, radius, model.TERMS, 2)
    t = angles(pair, radius)[:, None]
    x = np.broadcast_to(np.linspace(0.0, 1.0, 41), (t.size, 41)).copy()
    E, s = model.minimise._block_energy(k, t, x)
    T = np.broadcast_to(t, x.shape)
    s_ref = None if radius == "frozen" else model.kinematics._solve_s(pair, T, x)
    if s_ref is not None:
        np.testing.assert_allclose(s, s_ref, rtol=1e-14)
    # the energy at the same root; the reference takes R from W - s, which carries
    # a relative rounding error ~eps (W/2R)^2 (kinematics._solve_s; the frozen path
    # here uses R0/sqrt(lambda0) itself)
    E_ref = model.energy_at(pair, T, x, radius=radius, s=s)
    cond = max(1.0, (pair.W / (2 * pair.R0)) ** 2 * pair.lambda0)
    np.testing.assert_allclose(E, E_ref, rtol=0, atol=4 * np.finfo(float).eps * cond
                               * np.abs(E_ref).max())


@pytest.mark.parametrize("name", list(PAIRS))
@pytest.mark.parametrize("radius", ["consistent", "frozen"])
@pytest.mark.parametrize("terms", TERMSETS, ids=["all", "twist+stretch", "no contact"])
def test_slope_matches_a_complex_step_through_the_reference_path(name, radius, terms):
    pair = PAIRS[name]
    k = model.minimise._Const(pair, radius, terms, 1)
    t = angles(pair, radius)[:, None]
    x = np.broadcast_to(np.linspace(0.0, 1.0, 21)[1:-1], (t.size, 19)).copy()
    T = np.broadcast_to(t, x.shape).copy()
    s = None if radius == "frozen" else model.kinematics._solve_s(pair, T, x)
    g, _, noise = model.minimise._slope(k, T, T * T, x, s, model.minimise._state(k, T, x, s),
                                        noise=True)
    h = 1e-30
    g_ref = np.imag(model.energy_at(pair, T, x + 1j * h, radius=radius, terms=terms,
                                    bending_filaments=1, s=s)) / h
    scale = np.abs(g_ref).max(axis=1, keepdims=True)
    err = np.abs(g - g_ref) / scale
    if s is not None:
        # only where s is a root: just after contact a long bundle has none, s is
        # pinned at the bracket's end theta = theta_c(s), and the reference's Newton
        # step from it moves the point it differentiates at
        G, Gs, _ = model.minimise._residual(k, T, x, s)
        root = np.abs(G) <= 1e-12 * np.abs(Gs * s)
        err = np.where(root, err, 0.0)
    assert err.max() <= 1e-11, f"slope off by {err.max():.2e} of its row's scale"
    # the rounding bound is a bound, not a tolerance that hides real slopes
    assert np.all(noise < 1e-10 * scale)
