"""model.contact_angle: the geometry of eq. (thetac), shared by the model, renderer and measurement."""

import mpmath
import numpy as np
import pytest

import geomtrack.model as model


@pytest.mark.parametrize("rel", [1e-12, 1e-8, 1e-3, 0.5, 15.0])
def test_contact_angle_keeps_full_precision_near_touching(rel):
    R = 1.19
    W = 2 * R * (1 + rel)
    mpmath.mp.dps = 40
    ref = 2 * mpmath.acos(mpmath.mpf(2 * R) / mpmath.mpf(W))
    assert model.contact_angle(W, R) == pytest.approx(float(ref), rel=1e-13, abs=0)


def test_contact_angle_is_zero_when_already_touching_and_vectorised():
    assert model.contact_angle(2.0, 1.0) == 0.0
    assert model.contact_angle(1.5, 1.0) == 0.0  # overlapping: no twist needed
    out = model.contact_angle(np.array([40.0, 3.0]), np.array([1.19, 1.0]))
    np.testing.assert_allclose(np.cos(out / 2) * [40.0, 3.0], [2 * 1.19, 2.0], rtol=1e-14)
