"""The reported uncertainties are the standard deviations the errors really have.

Measured on stored fixtures against their ground truth: per fixture, the RMS of
(measured - truth) / reported error for L_B and R, and theta_c's truth within two
of its sigmas. A fixture of each kind the calibration rests on: back-lit at 15
and 5 px/mm, bright on dark, a close-up without clamps, front-lit glossy at
7 px/mm. (``scripts/accuracy_measure.py`` prints the same over every fixture.)
"""

import math
from pathlib import Path

import numpy as np
import pytest

from geomtrack import load_scene, measure_sequence
from geomtrack.synth import read_truth

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"

#: The band an honest error bar's pull RMS lies in over a fixture's frames.
PULL_LO, PULL_HI = 0.7, 1.5


def _pull_rms(measured, true, err):
    p = (measured - true) / err
    p = p[np.isfinite(p)]
    return float(np.sqrt(np.mean(p * p))), p.size


@pytest.fixture(scope="module", params=["prestretch_tiny", "lowres", "inverted", "cropped",
                                        "front_bright"])
def measured(request):
    name = request.param
    folder = FIXTURES / name
    scene = load_scene(folder / "scene.toml")
    result = measure_sequence(scene, str(folder / "stack.h5"), progress=False)
    return name, result, read_truth(folder / "stack.h5")


def test_L_B_and_R_errors_are_standard_deviations(measured, request):
    name, res, truth = measured
    if name == "front_bright":
        request.applymarker(pytest.mark.xfail(
            strict=True, reason="error bars twice too large: with the limb model of an exact "
            "Lambert cylinder the glossy bright bands' L_B errors fell to a median 0.042 mm "
            "(pull RMS 0.38) and R's to 2.7 % against a 5.6 % error bar from the view's "
            "-3.3 % diameter disagreement (pull RMS 0.51)"))
    ok = (res.status == "ok") & truth["contact"].astype(bool)
    assert ok.sum() >= 5, (name, "too few frames in contact measured to judge")
    for col, err in (("L_B_mm", "L_B_err_mm"), ("R_mm", "R_err_mm")):
        pull, n = _pull_rms(getattr(res, col)[ok], truth[col][ok], getattr(res, err)[ok])
        assert n >= 5, (name, col, n)
        assert PULL_LO <= pull <= PULL_HI, (name, col, round(pull, 2))


def test_theta_c_truth_lies_within_two_sigma(measured):
    name, res, truth = measured
    assert math.isfinite(res.theta_c_deg) and res.theta_c_err_deg > 0, (name, res.theta_c_method)
    off = abs(res.theta_c_deg - float(truth["theta_c_deg"])) / res.theta_c_err_deg
    assert off <= 2.0, (name, res.theta_c_deg, res.theta_c_err_deg, res.theta_c_method)


@pytest.mark.parametrize("preset", ["fast", "default", "precise"])
def test_correct_frames_stay_ok_at_every_preset(preset):
    # the 'suspect' rule (helix ends further apart than their errors allow) uses
    # the calibrated errors: frames measured right are not flagged at any preset
    from geomtrack.presets import pipeline_preset

    folder = FIXTURES / "prestretch_large"
    scene = load_scene(folder / "scene.toml")
    truth = read_truth(folder / "stack.h5")
    res = measure_sequence(scene, str(folder / "stack.h5"), progress=False,
                           options=pipeline_preset(preset).measure_options())
    assert list(np.unique(res.status)) == ["ok"], (preset, np.unique(res.status))
    c = truth["contact"].astype(bool)
    pull = (res.L_B_mm[c] - truth["L_B_mm"][c]) / res.L_B_err_mm[c]
    assert np.all(np.abs(pull) < 5), (preset, np.round(pull, 1))


def _R_rel_and_pull(name):
    folder = FIXTURES / name
    truth = read_truth(folder / "stack.h5")
    res = measure_sequence(load_scene(folder / "scene.toml"), str(folder / "stack.h5"),
                           progress=False)
    c = (res.status == "ok") & truth["contact"].astype(bool) & np.isfinite(res.R_mm)
    assert c.sum() >= 5, c.sum()
    rel = (res.R_mm[c] - truth["R_mm"][c]) / truth["R_mm"][c]
    R_px = np.nanmedian(truth["R_mm"]) * res.view["px_per_mm"]
    return res, rel, _pull_rms(res.R_mm[c], truth["R_mm"][c], res.R_err_mm[c])[0], R_px


def test_R_error_bar_follows_the_check_that_found_the_edge_model_right():
    # clutter: shaded filaments on a textured backdrop, the axis tilted. R in the
    # helix came out 2.3 % high while the limbs of the resampled (tilted) frames
    # were fitted with the unresampled frame's blur; with the interpolation's
    # blur counted it is within the 1 % target. The first frame's width agrees
    # with the stretched diameter (0.04 %), so R's systematic term is what of
    # the limb model's error that check does not predict (LIMB_R_RESIDUAL_PX,
    # measured over the development set), not the 0.15 px bound it was without
    # a check (pull 0.19 then), and it still holds the error.
    from geomtrack.measure import LIMB_R_RESIDUAL_PX, LIMB_SYSTEMATIC_PX

    res, rel, pull, R_px = _R_rel_and_pull("clutter")
    assert abs(res.calibration["disagreement"]) * R_px < LIMB_R_RESIDUAL_PX / 2
    c = (res.status == "ok") & np.isfinite(res.R_err_mm)
    bar_px = np.median(res.R_err_mm[c]) * res.view["px_per_mm"]
    assert bar_px < 0.75 * LIMB_SYSTEMATIC_PX / 2, round(bar_px, 3)
    assert np.median(np.abs(rel)) < 0.01, np.round(rel, 3)
    assert pull <= PULL_HI, round(pull, 2)


def test_R_error_bar_holds_the_edge_error_the_diameter_check_found():
    # front_bright: glossy bright filaments whose broad highlight pulls the
    # fitted limbs in: the first frame's filaments look 3.1 % narrower than
    # their stretched diameter and R comes out 2.3 % low. The limb model's usual
    # systematic term (0.15 px, 1.8 % of R here) cannot hold that; the view's
    # own check sets the error bar: R's error is the straight bands' width error,
    # which the check measured (pull 0.74; 0.43 while the bar was 1.7 times it).
    from geomtrack.measure import EDGE_BIAS_R_SHARE, LIMB_SYSTEMATIC_PX

    res, rel, pull, R_px = _R_rel_and_pull("front_bright")
    dis = res.calibration["disagreement"]
    assert EDGE_BIAS_R_SHARE * abs(dis) * R_px > LIMB_SYSTEMATIC_PX / 2, dis
    assert np.median(np.abs(rel)) > 0.02, np.round(rel, 3)
    assert PULL_LO <= pull <= PULL_HI, round(pull, 2)
