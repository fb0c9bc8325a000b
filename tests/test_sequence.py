"""theta_c and R_360 from a sequence, on the model's own L_B(theta) (synth truth) with noise."""

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from geomtrack import synth
from geomtrack.scene import load_scene, scene_from_dict
from geomtrack.segment import MeasureError
from geomtrack.sequence import estimate_theta_c, radius_at

from conftest import short_pair_raw


def paper(step, start=0.0, W=40.0, geometry="model"):
    sc = load_scene(__import__("geomtrack").__path__[0] + "/data/paper.toml")
    n = int((1800 - start) // step)
    return sc.replace(twist_step_deg=step, twist_start_deg=start, twist_count=n,
                      clamps_separation_mm=W, render_geometry=geometry)


def noisy_truth(sc, noise, seed):
    tr = synth.sequence_truth(sc)
    rng = np.random.default_rng(seed)
    c = tr["contact"].astype(bool)
    lb = np.where(c, tr["L_B_mm"] + rng.normal(0, noise, c.size), 0.0)
    return tr, c, lb


@settings(max_examples=6, deadline=None)
@given(start=st.floats(0.0, 0.99), seed=st.integers(0, 1000))
def test_theta_c_to_a_fraction_of_a_one_degree_step(start, seed):
    sc = paper(1.0, start)
    tr, c, lb = noisy_truth(sc, 0.02, seed)
    tc, err, method = estimate_theta_c(tr["theta_deg"], c, lb,
                                       L_B_err_mm=np.full(c.size, 0.02), scene=sc)
    assert abs(tc - tr["theta_c_deg"]) <= 0.5 * 0.5     # target 0.5 deg; well within
    assert abs(tc - tr["theta_c_deg"]) <= 4 * err + 0.05
    assert "eq. LB" in method


@settings(max_examples=6, deadline=None)
@given(start=st.floats(0.0, 29.9), seed=st.integers(0, 1000))
def test_theta_c_with_thirty_degree_steps(start, seed):
    # closed-form geometry: model.solve currently returns a constant L_B = 5.375 mm
    # over theta = 230..251 deg for this set-up (reported), which the 30-degree onset
    # window reaches
    sc = paper(30.0, start, geometry="closed_form")
    tr, c, lb = noisy_truth(sc, 0.05, seed)
    tc, err, _ = estimate_theta_c(tr["theta_deg"], c, lb, L_B_err_mm=np.full(c.size, 0.05),
                                  scene=sc)
    assert abs(tc - tr["theta_c_deg"]) <= 3.0           # the accuracy target at 30-degree steps
    assert abs(tc - tr["theta_c_deg"]) <= 4 * err


@pytest.mark.parametrize("W", [4.0, 10.0])
def test_theta_c_for_other_separations_and_without_a_scene(W):
    sc = paper(2.0, 0.3, W=W)
    tr, c, lb = noisy_truth(sc, 0.02, 1)
    tc, err, method = estimate_theta_c(tr["theta_deg"], c, lb)
    assert abs(tc - tr["theta_c_deg"]) <= 0.5
    assert "quadratic" in method


def test_a_single_contact_frame_gives_the_bracket():
    th = np.array([0.0, 30.0, 60.0, 90.0])
    tc, err, method = estimate_theta_c(th, [0, 0, 0, 1], [0, 0, 0, 0.4])
    assert tc == 75.0 and err == pytest.approx(30 / math.sqrt(12))
    assert "bracket" in method


def test_no_contact_and_contact_from_the_start():
    tc, err, method = estimate_theta_c([0, 10, 20], [0, 0, 0], [0, 0, 0])
    assert math.isnan(tc) and "no contact" in method
    sc = scene_from_dict(short_pair_raw(W=2.45))
    # In contact from the first frame: the frames do not show where contact began,
    # so nothing is reported as measured (the model's value would agree by construction).
    tc, err, method = estimate_theta_c([0, 10, 20], [1, 1, 1], [70, 71, 72], scene=sc)
    assert math.isnan(tc) and math.isnan(err)
    assert "first frame" in method and "not measured" in method


def test_failed_frames_are_ignored():
    sc = paper(1.0)
    tr, c, lb = noisy_truth(sc, 0.02, 3)
    lb = lb.copy()
    lb[::7] = np.nan
    tc, _, _ = estimate_theta_c(tr["theta_deg"], c, lb, scene=sc)
    assert abs(tc - tr["theta_c_deg"]) <= 0.25


def test_radius_at_one_turn():
    sc = paper(5.0)
    tr = synth.sequence_truth(sc)
    c = tr["contact"].astype(bool)
    rng = np.random.default_rng(0)
    R = np.where(c, tr["R_mm"] * (1 + rng.normal(0, 0.003, c.size)), np.nan)
    i = np.argmin(np.abs(tr["theta_deg"] - 360.0))
    assert radius_at(tr["theta_deg"], R) == pytest.approx(tr["R_mm"][i], rel=0.002)
    assert math.isnan(radius_at(tr["theta_deg"], np.full(c.size, np.nan)))
    assert math.isnan(radius_at([0.0, 10.0], [1.0, 1.0], at_deg=720.0))


def test_mismatched_lengths_raise():
    with pytest.raises(MeasureError, match="contact"):
        estimate_theta_c([0, 1, 2], [0, 1], [0, 1, 2])
    with pytest.raises(MeasureError, match="R_mm"):
        radius_at([0, 1, 2], [1.0])


@pytest.mark.parametrize("step,start", [(120.0, 0.0), (45.0, 11.0)])
def test_coarse_steps_use_the_contact_condition_with_the_measured_radius(step, start):
    sc = paper(step, start)
    tr = synth.sequence_truth(sc)
    c = tr["contact"].astype(bool)
    rng = np.random.default_rng(4)
    R = np.where(c, tr["R_mm"] * (1 + rng.normal(0, 0.001, c.size)), np.nan)
    lb = np.where(c, tr["L_B_mm"], 0.0)
    tc, err, method = estimate_theta_c(tr["theta_deg"], c, lb, scene=sc, R_mm=R)
    assert "contact condition" in method
    # independent: eq. (thetac) with the true radius at onset
    assert abs(tc - tr["theta_c_deg"]) <= 0.1
    assert abs(tc - tr["theta_c_deg"]) <= 4 * err + 0.02


def test_an_estimate_clipped_to_a_wrong_bracket_says_how_unsure_it_is():
    # 30-degree steps on the paper's pair: the first frame in contact (210 deg,
    # L_B 3.5 mm) measured as out of contact moves the contact flags' bracket to
    # [210, 240] deg, past the truth (173.3). The contact condition still puts
    # theta_c near the truth, and clipping it to the bracket is then 37 deg
    # off: its error must say so (it was the contact condition's 0.3 deg).
    sc = paper(30.0, 0.0)
    tr = synth.sequence_truth(sc)
    c = tr["contact"].astype(bool)
    R = np.where(c, tr["R_mm"], np.nan)
    lb = np.where(c, tr["L_B_mm"], 0.0)
    first = int(np.argmax(c))
    c[first], lb[first], R[first] = False, 0.0, np.nan
    tc, err, method = estimate_theta_c(tr["theta_deg"], c, lb, scene=sc, R_mm=R)
    assert "clipped" in method
    assert tc == pytest.approx(tr["theta_deg"][first])
    assert abs(tc - tr["theta_c_deg"]) <= err


@pytest.mark.parametrize("step,copies", [(10.0, 7), (2.0, 2), (30.0, 7)])
def test_replicate_frames_at_one_angle_give_the_theta_c_of_one_frame_per_angle(step, copies):
    # Several frames at one angle are replicates (each with its own noise): the
    # estimate must agree with the one-frame-per-angle run within its sigma, not
    # fit a slope to the copies of a single angle.
    sc = paper(step)
    tr = synth.sequence_truth(sc)
    rng = np.random.default_rng(7)
    c0 = tr["contact"].astype(bool)
    noise_L, noise_R = 0.02, 0.002

    def run(k):
        th = np.repeat(tr["theta_deg"], k)
        c = np.repeat(c0, k)
        lb = np.where(c, np.repeat(tr["L_B_mm"], k) + rng.normal(0, noise_L, c.size), 0.0)
        R = np.where(c, np.repeat(tr["R_mm"], k) + rng.normal(0, noise_R, c.size), np.nan)
        return estimate_theta_c(th, c, lb, L_B_err_mm=np.full(c.size, noise_L), scene=sc,
                                R_mm=R)

    tc1, err1, m1 = run(1)
    tck, errk, mk = run(copies)
    same = lambda m: re.sub(r"[0-9.]+", "#", m)                 # noqa: E731
    assert same(m1) == same(mk)                                  # the same method
    assert abs(tck - tc1) <= 2 * math.hypot(err1, errk) + 1e-9
    truth = tr["theta_c_deg"]
    target = 0.5 if step <= 2 else max(1.0, step / 4)
    assert abs(tc1 - truth) <= target and abs(tck - truth) <= target


def test_theta_c_frames_are_the_ok_ones_or_those_doubted_by_the_view_alone():
    from geomtrack.sequence import theta_c_frames
    doubt = "suspect: the filaments look 7 % wider than their stretched diameter"
    status = np.array([doubt, doubt + "; the helix ends disagree by 2 mm", "failed: x", doubt])
    use, note = theta_c_frames(status, view_doubt=doubt)
    assert list(use) == [True, False, False, True] and doubt in note
    # one frame ok: the ok frames only, whatever the view
    use, note = theta_c_frames(np.array(["ok", doubt]), view_doubt=doubt)
    assert list(use) == [True, False] and note == ""
    # no doubt of the view: the ok frames (here none)
    use, note = theta_c_frames(status, view_doubt=None)
    assert not use.any() and note == ""


def test_a_lone_contact_flag_contradicted_by_the_next_frame_changes_nothing():
    # contact persists as the twist grows: a frame flagged in contact (a speck,
    # clutter) before a frame out of contact is outvoted by the flags after it,
    # and theta_c is what it is without that frame
    th = np.arange(130.0, 172.0, 2.0)
    a = 0.01
    x = np.clip(a * (th - 147.0), 0, None)
    lb = 172.0 * x / (1 + x) + 0.02 * np.sin(th)          # a little noise
    lb[th < 147.0] = 0.0
    c = lb > 0
    clean = estimate_theta_c(th, c, lb)
    c_bad, lb_bad = c.copy(), lb.copy()
    c_bad[th == 144.0], lb_bad[th == 144.0] = True, 0.4
    assert estimate_theta_c(th, c_bad, lb_bad) == clean
    assert abs(clean[0] - 147.0) < 1.0


@pytest.mark.parametrize("bias", [-0.1, 0.1])
def test_a_common_bias_of_L_B_is_outweighed_by_the_radius(bias):
    # A helix end located a fraction of a pixel off on every frame (shaded
    # filaments) shifts L_B by a constant, which the onset fit cannot see and
    # turns into theta_c off by bias / (dL_B/dtheta): about 1.1 deg for 0.1 mm on
    # the paper's pair. The measured R (eq. thetac) is far better conditioned
    # there, and the estimate must be within the 2-degree-step target and honest.
    sc = paper(2.0, 0.7)
    tr = synth.sequence_truth(sc)
    c = tr["contact"].astype(bool)
    rng = np.random.default_rng(11)
    lb = np.where(c, tr["L_B_mm"] + bias + rng.normal(0, 0.02, c.size), 0.0)
    R = np.where(c, tr["R_mm"] * (1 + rng.normal(0, 0.002, c.size)), np.nan)
    err_R = np.full(c.size, 0.002 * 1.2)
    onset = estimate_theta_c(tr["theta_deg"], c, lb, L_B_err_mm=np.full(c.size, 0.03), scene=sc)
    assert abs(onset[0] - tr["theta_c_deg"]) > 0.5            # what the onset alone gives
    tc, err, method = estimate_theta_c(tr["theta_deg"], c, lb, L_B_err_mm=np.full(c.size, 0.03),
                                       scene=sc, R_mm=R, R_err_mm=err_R)
    assert "weighted mean" in method and "eq. LB" in method and "eq. thetac" in method
    assert abs(tc - tr["theta_c_deg"]) <= 0.5
    assert abs(tc - tr["theta_c_deg"]) <= 2 * err


def test_a_nearly_touching_pair_keeps_the_onset_fit_where_the_radius_says_little():
    # W within 10 % of the stretched diameter: eq. (thetac) turns a 1 % error of R
    # into degrees, and the weights must leave theta_c to the onset fit.
    sc = scene_from_dict(short_pair_raw(W=2.6, step_deg=0.25, count=400, px_per_mm=15.0))
    tr = synth.sequence_truth(sc)
    c = tr["contact"].astype(bool)
    assert 0 < np.argmax(c) < c.size - 10
    rng = np.random.default_rng(5)
    lb = np.where(c, tr["L_B_mm"] + rng.normal(0, 0.02, c.size), 0.0)
    R = np.where(c, tr["R_mm"] * 1.01, np.nan)                  # 1 % too large
    kw = dict(L_B_err_mm=np.full(c.size, 0.02), scene=sc)
    alone = estimate_theta_c(tr["theta_deg"], c, lb, **kw)
    tc, err, _ = estimate_theta_c(tr["theta_deg"], c, lb, R_mm=R,
                                  R_err_mm=np.full(c.size, 0.012), **kw)
    assert abs(tc - tr["theta_c_deg"]) <= 0.5
    assert abs(tc - alone[0]) <= max(alone[1], 0.1)


@pytest.mark.parametrize("step,frame_errors", [(2.0, False), (10.0, False), (60.0, True),
                                               (180.0, True)])
def test_the_contact_conditions_error_is_the_scatter_it_has(step, frame_errors):
    # eq. (thetac) with the measured R carried to the onset: over noisy copies of
    # the model's R(theta), its error bar must be the standard deviation its
    # error has (a pull RMS near 1), at fine steps from the frames' scatter and
    # at coarse ones, where three frames cannot show their noise, with the
    # frames' own errors (which the pipeline always gives)
    from geomtrack.sequence import _geometric
    pulls = []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        sc = paper(step, start=float(rng.uniform(0, min(step, 30))))
        tr = synth.sequence_truth(sc)
        c = tr["contact"].astype(bool)
        R = np.where(c, tr["R_mm"] + rng.normal(0, 0.002, c.size), np.nan)
        th = tr["theta_deg"]
        k = int(np.argmax(c))
        tc, err, _ = _geometric(th, c, R, sc, 0.5 * (th[k - 1] + th[k]),
                                R_err=np.full(c.size, 0.002) if frame_errors else None)
        pulls.append((tc - tr["theta_c_deg"]) / err)
    rms = float(np.sqrt(np.mean(np.square(pulls))))
    assert 0.7 <= rms <= 1.4, rms            # 0.87, 1.11, 0.95, 0.93 here
