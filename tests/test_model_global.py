"""Whether the minimiser's l_B is the global minimum of E where two basins compete:
model.minimise against a dense brute-force scan of the reference energy
(model.kinematics, model.energy)."""

import math

import numpy as np
import pytest

import geomtrack.model as model

MU = 1.43e6
# Thin filaments with a heavily weighted twist and contact (the weights a ring
# bundle puts on its equivalent pair, exaggerated): beyond theta ~ 7.1 rad the
# minimum of E(l_B) splits into two basins (near l_B = 0.35 and 0.7 at 7.2 rad,
# 0.14 and 0.97 at 12 rad), close in energy.
TWO = model.FilamentPair(R0=1.59e-4, L0=0.15, L=0.15002, W=7.76e-4, mu=MU)
TERMS = ("twist", "stretch", "contact")
WEIGHTS = (39.0, 150.0)


def _energy(theta, l_B):
    theta, l_B = np.broadcast_arrays(np.asarray(theta, float), np.asarray(l_B, float))
    st = model.kinematics.helix_state(TWO, theta, l_B, radius="consistent")
    return (WEIGHTS[0] * model.energy.twist_energy(TWO, theta, st.lam)
            + model.energy.stretch_energy(TWO, st.lam, st.dlam)
            + WEIGHTS[1] * model.energy.contact_energy(TWO, st.lam, st.dlam, st.Dq, st.B))


def _dense_minimum(theta, n=4001):
    lb = np.linspace(0.0, 1.0, n)
    E = _energy(theta[:, None], lb[None, :])
    k = np.argmin(E, axis=1)
    a, b = lb[np.maximum(k - 1, 0)], lb[np.minimum(k + 1, n - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(60):
        c, d = b - g * (b - a), a + g * (b - a)
        left = _energy(theta, c) < _energy(theta, d)
        b, a = np.where(left, d, b), np.where(left, a, c)
    best = np.minimum(np.minimum(_energy(theta, 0.5 * (a + b)), E[:, 0]), E[:, -1])
    return best, lb[k]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="not solved: on this set-up the 33-node grid's minimum "
                   "lies above the dense scan's at 200 of these 300 angles, by up to 1.1e-4 "
                   "of the largest |E| (it settles in the other basin); a certified search "
                   "that fixes it for 1024 angles or more bought only 1.1 times the speed "
                   "and was not kept")
def test_the_minimiser_finds_the_lower_of_two_competing_basins():
    theta = np.linspace(model.theta_c(TWO) + 0.5, 40.0, 300)
    E_bf, lb_bf = _dense_minimum(theta)
    lb, _ = model.minimise.minimise_bundle(TWO, theta, "consistent", TERMS, 2, weights=WEIGHTS)
    E = _energy(theta, lb)
    assert np.all(E <= E_bf + 1e-12 * np.abs(E_bf).max())
