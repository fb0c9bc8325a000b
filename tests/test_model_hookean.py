"""The closed forms of model.hookean as limits (or identities) of model.solve.

Each limit test shrinks the small parameter by factors of 2 and checks that the
relative deviation of the full neo-Hookean model from the closed form falls at the
order the expansion predicts (the fitted log-log slope), not merely that it is small.
"""

import math

import numpy as np
import pytest

import geomtrack.model as model

TS = ("twist", "stretch")


def slope(x, y):
    return np.polyfit(np.log(x), np.log(np.abs(y)), 1)[0]


def test_general_before_contact_torque_is_the_exact_derivative(paper_pair):
    theta = np.linspace(0.05, 0.95 * model.theta_c(paper_pair), 9)
    M = model.solve(paper_pair, theta).torque
    np.testing.assert_allclose(model.hookean.torque_before_contact(paper_pair, theta), M,
                               rtol=1e-12)


def test_printed_before_contact_torque_carries_the_erratum(paper_pair):
    # The printed factor (1 + (R0/L0)^2/4) differs from (1 + q0^2/4) unless theta = 1.
    theta = np.array([0.3, 2.5])
    M = model.solve(paper_pair, theta).torque
    lam = model.stretch_before_contact(paper_pair, theta)[0]
    dlam2 = 0.5 * paper_pair.lambda0 ** 2 * (paper_pair.W / paper_pair.L) ** 2 * np.sin(theta)
    predicted_gap = -paper_pair.muV * 0.25 * (paper_pair.R0 / paper_pair.L0) ** 2 \
        * (theta ** 2 - 1) * dlam2 / lam ** 3
    np.testing.assert_allclose(M - model.hookean.torque_before_contact_printed(paper_pair, theta),
                               predicted_gap, rtol=1e-6)
    assert np.all(np.abs(predicted_gap) > 1e-6 * np.abs(M))


def _touching(eps, R0=1e-3, L0=0.15):
    L = L0 * (1 + eps)
    return model.FilamentPair(R0=R0, L0=L0, L=L, W=2 * R0 / math.sqrt(L / L0), mu=1e6)


def test_torque_in_contact_from_the_start_is_the_leading_order_limit():
    # eq. (M2R): exact at leading order; the model's O(eps) term is 5 eps, not 6 eps,
    # so the relative deviation is -eps + O(eps^2): first order, coefficient -1.
    eps = 1e-3 * 0.5 ** np.arange(5)
    # twist-induced stretch (R0 theta/L0)^2 << eps; theta >> the theta_c ~ 1e-8 that
    # rounding W = 2 R0/sqrt(lambda0) to a float leaves
    theta = np.array([0.02])
    dev = []
    for e in eps:
        p = _touching(e)
        dev.append(model.solve(p, theta, radius="frozen").torque[0]
                   / model.hookean.torque_in_contact(p, theta)[0] - 1)
    dev = np.array(dev)
    assert abs(slope(eps, dev) - 1) < 0.05
    np.testing.assert_allclose(dev / eps, -1, atol=0.015)


def test_in_contact_torque_and_its_inversion_round_trip():
    p = _touching(0.01)
    theta = np.array([0.1, 1.0, 3.0])
    np.testing.assert_allclose(
        model.hookean.angle_in_contact(p, model.hookean.torque_in_contact(p, theta)), theta,
        rtol=1e-14)


def test_hookean_torque_before_contact_is_first_order_in_the_prestrain():
    # eq. (MHookbeforecontact) needs eps << 1 and (W/L)^2 << eps: take W/L0 = eps, and
    # R0 ~ W sqrt(eps) so that the twist/stretch ratio stays fixed along the sequence.
    eps = 0.02 * 0.5 ** np.arange(5)
    theta = np.array([0.4, 1.0])
    dev = []
    for e in eps:
        L0 = 0.15
        W = e * L0
        p = model.FilamentPair(R0=0.1 * W * math.sqrt(e / 0.02), L0=L0, L=L0 * (1 + e),
                               W=W, mu=1e6)
        assert model.theta_c(p) > theta.max()
        M = model.solve(p, theta).torque
        dev.append(np.max(np.abs(M / model.hookean.torque_before_contact_hookean(p, theta) - 1)))
    assert abs(slope(eps, dev) - 1) < 0.1


def test_stretch_twist_ratio_is_the_ratio_of_the_two_hookean_terms_at_small_angle(paper_pair):
    theta = 1e-4
    stretch = 1.5 * (paper_pair.W / paper_pair.L0) ** 2 * paper_pair.strain0 * math.sin(theta)
    twist = (paper_pair.R0 / paper_pair.L0) ** 2 * theta
    assert math.isclose(model.hookean.stretch_twist_ratio(paper_pair), stretch / twist,
                        rel_tol=1e-8)


def test_bundle_length_and_stretch_closed_forms_are_exact_without_bend_and_contact(paper_pair):
    # frozen radius, E_t + E_s: E is increasing in lambda, so l_B minimises lambda,
    # which eqs. (LB) and (lambdaa) solve exactly.
    theta = np.linspace(3.2, 31.4, 7)
    sol = model.solve(paper_pair, theta, radius="frozen", terms=TS)
    L_B, R = model.hookean.bundle_after_contact(paper_pair, theta)
    np.testing.assert_allclose(L_B, sol.L_B, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(model.hookean.stretch_after_contact(paper_pair, theta), sol.stretch,
                               rtol=1e-14)
    np.testing.assert_allclose(R, paper_pair.R0 / np.sqrt(sol.stretch), rtol=1e-14)


def test_closed_form_bundle_is_zero_before_contact(paper_pair):
    theta = np.array([0.0, 1.0, 3.0])
    L_B, R = model.hookean.bundle_after_contact(paper_pair, theta)
    assert np.all(L_B == 0)
    np.testing.assert_allclose(R, paper_pair.R0 / np.sqrt(model.stretch_before_contact(
        paper_pair, theta)[0]), rtol=1e-14)


def _after_contact_family(eps):
    # small eps, W/L0 = eps (Dw ~ eps) and small Dq: both Hookean after-contact forms
    L0 = 0.15
    W = 2 * eps * L0
    return model.FilamentPair(R0=0.25 * W, L0=L0, L=L0 * (1 + eps), W=W, mu=1e6)


def test_hookean_torque_after_contact_with_dq_kept_is_first_order():
    eps = 0.02 * 0.5 ** np.arange(5)
    dev = []
    for e in eps:
        p = _after_contact_family(e)
        thc = model.theta_c(p, radius="frozen")
        theta = thc + np.array([0.5, 2.0]) * e * p.L / p.R0   # Dq ~ eps
        M = model.solve(p, theta, radius="frozen", terms=TS).torque
        dev.append(np.max(np.abs(M / model.hookean.torque_after_contact_hookean(
            p, theta, keep_dq=True) - 1)))
    assert abs(slope(eps, dev) - 1) < 0.1


def test_printed_after_contact_torque_misses_the_dq_term():
    # At fixed geometry the printed form deviates by 6 eps Dq (R0/L0) mu V, which the
    # kept form restores; the gap is what the paper drops.
    p = _after_contact_family(0.01)
    thc = model.theta_c(p, radius="frozen")
    theta = thc + np.array([1.0, 3.0]) * 0.01 * p.L / p.R0
    gap = model.hookean.torque_after_contact_hookean(p, theta, keep_dq=True) - \
        model.hookean.torque_after_contact_hookean(p, theta)
    Dq = p.R0 / math.sqrt(p.lambda0) * (theta - thc) / p.L
    np.testing.assert_allclose(gap, p.muV * (p.R0 / p.L0) * 6 * p.strain0 * Dq, rtol=1e-12)
    M = model.solve(p, theta, radius="frozen", terms=TS).torque
    err_printed = np.abs(M - model.hookean.torque_after_contact_hookean(p, theta))
    err_kept = np.abs(M - model.hookean.torque_after_contact_hookean(p, theta, keep_dq=True))
    assert np.all(err_kept < err_printed)


def test_angle_after_contact_inverts_the_printed_torque_with_dw_approximated(paper_pair):
    # eq. (angle_analin_aftercontact) = eq. (torque_analin_aftercontact) inverted with
    # Dw -> W/L0; check that exact relation rather than a number.
    theta = np.array([5.0, 10.0, 20.0])
    M = model.hookean.torque_after_contact_hookean(paper_pair, theta)
    p = paper_pair
    Dw = math.sqrt(p.W ** 2 - 4 * p.R0 ** 2 / p.lambda0) / p.L     # frozen radius, eq. (R)
    shift = (6 * paper_pair.strain0 * (paper_pair.W / paper_pair.L0 - Dw)
             * paper_pair.L0 / paper_pair.R0)
    np.testing.assert_allclose(model.hookean.angle_after_contact(paper_pair, M), theta - shift,
                               rtol=1e-12)


def test_angle_before_contact_inverts_the_stretch_dominated_torque(paper_pair):
    theta = np.array([0.2, 0.8, 1.3])
    M = (paper_pair.muV * 1.5 * (paper_pair.W / paper_pair.L0) ** 2 * paper_pair.strain0
         * np.sin(theta))
    np.testing.assert_allclose(model.hookean.angle_before_contact(paper_pair, M), theta,
                               rtol=1e-12)
    assert np.isnan(model.hookean.angle_before_contact(paper_pair, 10 * M.max()))
    with pytest.raises(model.ModelError, match="pre-stretch"):
        model.hookean.angle_before_contact(_touching(0.0), 1e-3)
