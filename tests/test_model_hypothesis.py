"""model.solve over random lab geometries (hypothesis): global minimum, exact torque."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import geomtrack.model as model

geometry = st.fixed_dictionaries({
    "slender": st.floats(1e-4, 0.1),              # R0 / L0
    "gap": st.one_of(st.just(1.0), st.floats(1.0, 60.0)),  # W / D0
    "strain": st.one_of(st.just(0.0), st.floats(1e-9, 1.0)),  # dL / L0
    "turns": st.floats(0.01, 30.0),
    "radius": st.sampled_from(["consistent", "frozen"]),
})


def make(g):
    L0 = 0.15
    R0 = g["slender"] * L0
    L = L0 * (1 + g["strain"])
    # lab-like: clamps no wider apart than they are long (W <= L)
    W = max(min(g["gap"] * 2 * R0, L), 2 * R0 / math.sqrt(L / L0))
    return model.FilamentPair(R0=R0, L0=L0, L=L, W=W, mu=1e6)


#: Random geometries drawn in the fast suite; FULL_EXAMPLES with -m slow.
FAST_EXAMPLES, FULL_EXAMPLES = 10, 25


@settings(max_examples=FAST_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(geometry)
def test_random_geometries_minimum_and_torque(g):
    check_minimum_and_torque(g)


@pytest.mark.slow
@settings(max_examples=FULL_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(geometry)
def test_random_geometries_minimum_and_torque_full(g):
    check_minimum_and_torque(g)


def check_minimum_and_torque(g):
    pair = make(g)
    radius = g["radius"]
    theta = np.linspace(0.0, 2 * math.pi * g["turns"], 7)[1:]
    sol = model.solve(pair, theta, radius=radius)
    assert np.all(np.isfinite(sol.energy)) and np.all(np.isfinite(sol.torque))
    assert np.all((sol.l_B >= 0) & (sol.l_B <= 1))
    # no lower energy on a dense l_B grid (after contact)
    c = sol.contact
    if c.any():
        lb = np.linspace(0, 1, 4001)
        E = model.energy_at(pair, theta[c][:, None] + 0 * lb, lb + 0 * theta[c][:, None],
                            radius=radius)
        assert np.all(sol.energy[c] <= E.min(axis=1) + 1e-12 * np.abs(sol.energy).max())
    # torque = dE/dtheta (Richardson), away from theta_c
    thc = sol.theta_c
    far = np.abs(theta - thc) > 1e-2
    t = theta[far]
    if t.size:
        # h large enough that rounding in E (relative ~ eps (W/2R)^2, see
        # kinematics._solve_s) stays below the tolerance, small enough for h^4
        h = 1e-3 * np.minimum(1.0, np.abs(t - thc))
        E = lambda x: model.solve(pair, x, radius=radius).energy
        D1 = (E(t + h) - E(t - h)) / (2 * h)
        D2 = (E(t + h / 2) - E(t - h / 2)) / h
        rich = (4 * D2 - D1) / 3
        np.testing.assert_allclose(sol.torque[far], rich, rtol=1e-5,
                                   atol=1e-7 * np.abs(sol.torque).max())
