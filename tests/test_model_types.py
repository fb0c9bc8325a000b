"""A wrong-type argument to the model's public functions is a TypeError naming it.

A string, None, a dict or an arbitrary object where a pair, a bundle, a solution,
a number or an array of numbers is expected is a programming error, not bad data:
a TypeError (not a ModelError, not a GeomtrackError) whose message starts with the
argument's name and its type. Wrong values of the right type stay ModelErrors
(tests/test_model_properties.py, tests/test_bundle.py, tests/test_load.py).
"""

import re

import numpy as np
import pytest

import geomtrack
import geomtrack.model as model

PAIR = model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)
RING = model.FilamentBundle(n=3, R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040,
                            mu=1.43e6)
TH = np.array([0.5, 1.0])
LAM = np.array([1.2, 1.3])
AFTER = np.array([3.0])              # after the paper pair's contact angle
L_B = np.array([0.5])


# (function, valid keyword arguments, the arguments to replace one at a time)
CASES = [
    (model.untwisted_length, dict(pair=PAIR, load=5.0), ("pair", "load")),
    (model.contact_length, dict(pair=PAIR, theta=TH), ("pair", "theta")),
    (model.stretch_before_contact, dict(pair=PAIR, theta=TH), ("pair", "theta")),
    (model.energy_at, dict(pair=PAIR, theta=AFTER, l_B=L_B), ("pair", "theta", "l_B")),
    (model.helix_state, dict(pair=PAIR, theta=AFTER, l_B=L_B), ("pair", "theta", "l_B")),
    (model.straight_gap, dict(bundle=RING, theta=TH), ("bundle", "theta")),
    (model.straight_contact_angle, dict(bundle=RING), ("bundle",)),
    (model.helix_gap, dict(r=1e-3, k=100.0, n=3), ("r", "k", "n")),
    (model.energy_fractions, {}, ("solution",)),
    (model.contact_angle, dict(W=0.04, R=1e-3), ("W", "R")),
    (model.energy_from_torque, dict(theta=TH, torque=TH), ("theta", "torque")),
    (model.fit_shear_modulus, dict(stretch=LAM, nominal_stress=LAM),
     ("stretch", "nominal_stress")),
    (model.nominal_stress, dict(stretch=LAM, mu=1.43e6), ("stretch", "mu")),
    (model.solve, dict(system=PAIR, theta=TH, tol=1e-14), ("tol",)),
    (model.invert_torque, dict(pair=PAIR, M=1e-4), ("M",)),
    (model.twist_energy, dict(pair=PAIR, theta=TH, lam=LAM), ("pair", "theta", "lam")),
    (model.stretch_energy, dict(pair=PAIR, lam=LAM, dlam=LAM - 1), ("pair", "lam", "dlam")),
    (model.bend_energy, dict(pair=PAIR, lam=LAM, Dq=TH, B=TH), ("pair", "lam", "Dq", "B")),
    (model.contact_energy, dict(pair=PAIR, lam=LAM, dlam=LAM - 1, Dq=TH, B=TH),
     ("pair", "lam", "dlam", "Dq", "B")),
] + [(getattr(model.hookean, name), dict(pair=PAIR, theta=TH), ("theta",))
     for name in ("torque_in_contact", "torque_before_contact",
                  "torque_before_contact_printed", "torque_before_contact_hookean",
                  "bundle_after_contact", "stretch_after_contact",
                  "torque_after_contact_hookean")] \
  + [(getattr(model.hookean, name), dict(pair=PAIR, M=1e-5), ("M",))
     for name in ("angle_in_contact", "angle_before_contact", "angle_after_contact")]

WRONG = ["abc", None]


def _params():
    for f, kw, args in CASES:
        for arg in args:
            for bad in WRONG:
                yield pytest.param(f, kw, arg, bad,
                                   id=f"{f.__name__}-{arg}-{type(bad).__name__}")
    # a few more kinds of wrong object, and options that take None as "default"
    more = [(model.stretch_before_contact, dict(pair=PAIR, theta=TH), "pair", {}),
            (model.contact_length, dict(pair=PAIR, theta=TH), "pair", object()),
            (model.helix_state, dict(pair=PAIR, theta=AFTER, l_B=L_B), "theta", {}),
            (model.contact_angle, dict(W=0.04, R=1e-3), "W", [0.04, None]),
            (model.energy_from_torque, dict(theta=TH, torque=TH), "torque", b"12"),
            (model.solve, dict(system=PAIR, theta=TH), "tol", {}),
            (model.invert_torque, dict(pair=PAIR, M=1e-4), "theta_max", "abc"),
            (model.invert_torque, dict(pair=PAIR, M=1e-4), "step", "abc"),
            (model.hysteresis, dict(pair=PAIR), "step", "abc"),
            (model.helix_state, dict(pair=PAIR, theta=AFTER, l_B=L_B), "s", "abc")]
    for f, kw, arg, bad in more:
        yield pytest.param(f, kw, arg, bad, id=f"{f.__name__}-{arg}-{type(bad).__name__}")


@pytest.mark.parametrize("f, kw, arg, bad", list(_params()))
def test_a_wrong_type_is_a_type_error_naming_the_argument(f, kw, arg, bad):
    kw = {**kw, arg: bad}
    with pytest.raises(TypeError,
                       match=rf"^{re.escape(arg)} is a {type(bad).__name__}: expected ") \
            as info:
        f(**kw)
    assert not isinstance(info.value, geomtrack.GeomtrackError)  # a bug, not bad data


@pytest.mark.parametrize("other", [
    model.TorqueRoots(1.0, np.zeros(0), np.zeros(0, bool), np.zeros(0, bool)),
    {"energy": np.ones(2)},
], ids=["TorqueRoots", "dict"])
def test_energy_fractions_of_something_other_than_a_solution(other):
    with pytest.raises(TypeError, match=rf"^solution is a {type(other).__name__}: "
                                        "expected a model.Solution"):
        model.energy_fractions(other)
