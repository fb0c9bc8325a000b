"""Torque control, hysteresis, energy from a torque record, and the modulus fit."""

import math

import numpy as np
import pytest

import geomtrack.model as model

from conftest import jump_down_bracket, scan_loop_area

# the paper's hysteresis figure: dL/L0 = 1 %, W/D0 = 16
HYST = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.01, L=0.172, W=16 * 2.54e-3, mu=1.43e6)
TOUCH = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.01, L=0.172, W=2.54e-3, mu=1.43e6)


@pytest.fixture(scope="module")
def loop():
    return model.hysteresis(HYST)


@pytest.fixture(scope="module")
def scan():
    theta = np.radians(np.arange(0.0, 1300.0, 0.04))
    return theta, model.solve(HYST, theta)


def test_hysteresis_figures_match_a_brute_force_scan(loop, scan):
    theta, sol = scan
    M = sol.torque
    assert loop.loop
    before = theta < sol.theta_c
    i = np.argmax(np.where(before, M, -np.inf))
    assert math.isclose(loop.M_peak, M[i], rel_tol=1e-7)
    assert abs(loop.theta_peak - theta[i]) < math.radians(0.04)
    after = ~before
    j = np.argmax(after)
    M_min_scan = M[after].min()
    # the after-contact branch rises from theta_c: its lowest value is at its start
    assert loop.M_min <= M_min_scan + 1e-12 and math.isclose(loop.M_min, M[j], rel_tol=1e-4)
    # jump down: the lower stable branch (rising, before the peak) at M_min
    t0, t1 = jump_down_bracket(loop, theta, M)
    assert t0 <= loop.theta_jump_down <= t1
    # jump up: the first after-contact angle with M >= M_peak
    m = np.flatnonzero(after & (M >= loop.M_peak))[0]
    assert theta[m - 1] <= loop.theta_jump_up <= theta[m]
    # area: shoelace over the loop polygon drawn from the scan (independent of E)
    shoelace = scan_loop_area(loop, theta, M)
    assert math.isclose(loop.area, shoelace, rel_tol=1e-5)
    assert loop.area > 0


def test_no_loop_when_the_filaments_touch_at_the_clamps():
    h = model.hysteresis(TOUCH)
    assert not h.loop and h.area == 0 and math.isnan(h.M_peak)
    # and the scan agrees: the torque never falls
    sol = model.solve(TOUCH, np.radians(np.arange(0.0, 720.0, 0.5)))
    assert np.all(np.diff(sol.torque) > 0)


@pytest.mark.parametrize("frac", [0.2, 0.5, 0.9, 1.5])
def test_torque_at_the_inverted_angles_is_the_prescribed_torque(loop, frac):
    M = loop.M_min + frac * (loop.M_peak - loop.M_min)
    roots = model.invert_torque(HYST, M)
    expected = 3 if frac < 1 else 1
    assert roots.theta.size == expected
    got = model.solve(HYST, roots.theta).torque
    np.testing.assert_allclose(got, M, rtol=1e-10)
    # stable where dM/dtheta > 0, by a central difference of the exact torque
    h = 1e-5
    slope = (model.solve(HYST, roots.theta + h).torque
             - model.solve(HYST, roots.theta - h).torque) / (2 * h)
    np.testing.assert_array_equal(roots.stable, slope > 0)
    if expected == 3:
        np.testing.assert_array_equal(roots.stable, [True, False, True])


def test_a_torque_inside_the_contact_jump_is_held_at_theta_c(loop):
    M = 0.5 * (loop.M_before_contact + loop.M_min)
    roots = model.invert_torque(HYST, M)
    assert np.any(roots.at_contact)
    assert roots.theta[roots.at_contact][0] == loop.theta_c


def test_negative_torque_mirrors_the_angles():
    r = model.invert_torque(TOUCH, 1e-3)
    m = model.invert_torque(TOUCH, -1e-3)
    np.testing.assert_allclose(m.theta, -r.theta[::-1])


def test_energy_from_torque_converges_to_the_model_energy_at_second_order():
    errs, hs = [], []
    for n in (200, 400, 800):
        theta = np.linspace(0.0, 2.0, n + 1)   # before contact: a smooth profile
        sol = model.solve(HYST, theta)
        E = model.energy_from_torque(theta, sol.torque)
        errs.append(np.max(np.abs(E - sol.energy)))
        hs.append(theta[1])
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(order - 2) < 0.05


def test_energy_from_torque_rejects_mismatched_records():
    with pytest.raises(model.ModelError, match="same length"):
        model.energy_from_torque([0, 1, 2], [0, 1])
    with pytest.raises(model.ModelError, match="nan"):
        model.energy_from_torque([0, 1], [0, float("nan")])


def test_fit_shear_modulus_recovers_mu_and_an_honest_error():
    rng = np.random.default_rng(0)
    mu, noise = 1.43e6, 2e4
    lam = np.linspace(1.0, 1.6, 25)
    est, ses = [], []
    for _ in range(400):
        sig = model.nominal_stress(lam, mu) + rng.normal(0, noise, lam.size)
        m, se = model.fit_shear_modulus(lam, sig)
        est.append(m), ses.append(se)
    est, ses = np.array(est), np.array(ses)
    # unbiased, and the standard error matches the scatter of the estimates
    assert abs(est.mean() - mu) < 4 * est.std() / math.sqrt(est.size)
    assert math.isclose(ses.mean(), est.std(), rel_tol=0.15)
    x = lam - lam ** -2
    assert math.isclose(ses.mean(), noise / math.sqrt(np.dot(x, x)), rel_tol=0.1)


def test_fit_shear_modulus_is_exact_on_noise_free_data():
    lam = np.array([1.0, 1.1, 1.3, 2.0])
    m, se = model.fit_shear_modulus(lam, 2.5e6 * (lam - lam ** -2))
    assert math.isclose(m, 2.5e6, rel_tol=1e-14) and se < 1e-8 * m


@pytest.mark.parametrize("lam, sig, match", [([1.1], [1.0], "at least 2"),
                                             ([1.1, 1.2], [1.0], "one stress"),
                                             ([1.0, 1.0], [0.0, 0.0], "no information"),
                                             ([1.1, -1.0], [1.0, 1.0], "positive")])
def test_fit_shear_modulus_rejects_bad_data(lam, sig, match):
    with pytest.raises(model.ModelError, match=match):
        model.fit_shear_modulus(lam, sig)
