"""The axial force of a fixed-distance solve: d/dL of the elastic energy at fixed twist.

Checked against the pre-stretch tension of eq. (sig_N) at zero twist, against the
independent high-precision reference of test_model_solve (mpmath, d/dL at the
reference's own minimising l_B) and against central differences of solve's own
energy over L.
"""

import copy
import math

import mpmath as mp
import numpy as np
import pytest

import geomtrack.model as model
from test_model_solve import Ref, pair_of

PAPER = pair_of(1.27e-3, 0.172 / 1.14, 0.172, 0.040)
CASES = {
    "paper": (PAPER, [0.0, 1.5, 3.1, 10.0, 31.4]),
    "W=D0, dL/L0=1%": (pair_of(1.27e-3, 0.15, 0.1515, 2.54e-3), [0.0, 0.3, 3.0, 31.4]),
    "R0/L0=0.08": (pair_of(0.012, 0.15, 0.171, 0.05), [1.0, 3.0, 12.0]),
}


def tension(pair):
    """2 pi R0^2 mu (lambda0 - lambda0^-2): two straight neo-Hookean filaments."""
    lam = pair.lambda0
    return 2 * math.pi * pair.R0 ** 2 * pair.mu * (lam - lam ** -2)


def ref_axial_force(pair, t, radius):
    """d/dL of E_tot + mu V f(lambda0) at the reference's minimising l_B (mpmath)."""
    ref = Ref(pair, radius)
    _, _, lb = ref.point(t)
    thc = ref.theta_c()
    before = t < thc or (t == 0 and thc > 0)            # as Ref.point decides

    def E_abs(Lm):
        r = copy.copy(ref)
        r.L, r.lam0 = Lm, Lm / ref.L0
        E = r.energy(t) if before else r.energy(t, lb)
        return E + r.muV * (r.lam0 ** 2 + 2 / r.lam0 - 3)

    return float(mp.diff(E_abs, ref.L))


def test_untwisted_pair_pulls_with_the_pre_stretch_tension():
    for pair in (PAPER, CASES["W=D0, dL/L0=1%"][0], pair_of(1e-3, 0.15, 0.21, 0.03)):
        for radius in ("consistent", "frozen"):
            F = model.solve(pair, [0.0], radius=radius).axial_force[0]
            assert abs(F - tension(pair)) <= 1e-13 * tension(pair)
    # no pre-stretch, touching from the start: no force at zero twist
    slack = pair_of(1.27e-3, 0.15, 0.15, 2.54e-3)
    # (the complex step leaves an O(h^2) remainder, h = 1e-30: far below any scale)
    assert abs(model.solve(slack, [0.0]).axial_force[0]) <= 1e-15 * slack.muV / slack.L0


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("radius", ["consistent", "frozen"])
def test_axial_force_matches_high_precision_reference(name, radius):
    pair, angles = CASES[name]
    sol = model.solve(pair, np.array(angles), radius=radius)
    F_ref = np.array([ref_axial_force(pair, t, radius) for t in angles])
    np.testing.assert_allclose(sol.axial_force, F_ref, rtol=1e-9)
    np.testing.assert_array_equal(sol.L, pair.L)


@pytest.mark.parametrize("name", list(CASES))
def test_axial_force_is_the_derivative_of_the_energy_over_the_clamp_distance(name):
    # Richardson extrapolation of central differences of solve's own minimum
    pair, angles = CASES[name]
    theta = np.array([t for t in angles if t > 0])
    thc = model.theta_c(pair)
    theta = theta[np.abs(theta - thc) > 0.05]        # the contact angle moves with L

    def E_abs(L):
        p = model.FilamentPair(R0=pair.R0, L0=pair.L0, L=L, W=pair.W, mu=pair.mu)
        lam = p.lambda0
        return model.solve(p, theta).energy + p.muV * (lam * lam + 2 / lam - 3)

    h = 1e-5 * pair.L
    D1 = (E_abs(pair.L + h) - E_abs(pair.L - h)) / (2 * h)
    D2 = (E_abs(pair.L + h / 2) - E_abs(pair.L - h / 2)) / h
    rich = (4 * D2 - D1) / 3
    np.testing.assert_allclose(model.solve(pair, theta).axial_force, rich, rtol=1e-7)
