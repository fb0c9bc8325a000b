"""Per-frame measurement against the synthetic truth of geomtrack.synth.

Expectations come from the truth the renderer returns, never from typed numbers;
tolerances are the accuracy targets (L_B within 0.3 mm, R within 1 %), applied to
every frame rather than to the median, and the reported errors must cover the
actual ones.
"""

import functools
import math
import warnings
import pickle

import cv2
import numpy as np
import pytest

from geomtrack import synth
from geomtrack.measure import STAGES, MeasureError, MeasureOptions, measure_frame
from geomtrack.scene import scene_from_dict
from geomtrack.view import find_view

from conftest import short_pair_raw


def small_scene(W=12.0, camera_ppm=10.0, **render):
    r = dict(px_per_mm=10.0, blur_px=0.8, seed=3)
    r.update(render)
    return scene_from_dict(short_pair_raw(W=W, count=200, px_per_mm=camera_ppm, render=r))


@functools.lru_cache(maxsize=None)
def _first_frame_view(sc):
    """The view found on a scene's first frame, and the warnings finding it gave.

    Rendering and find_view are deterministic, and find_view takes seconds on
    front-lit or touching pairs: it runs once per scene, and the tests measuring
    other angles of the same scene share it (the warnings are given again to each).
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        img0, _ = synth.render_frame(sc, sc.twist.start_deg)
        view = find_view(img0, sc)
    return view, tuple(caught)


def measure_at(sc, theta, options=MeasureOptions()):
    view, caught = _first_frame_view(sc)
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    img, truth = synth.render_frame(sc, theta, index=1)
    return measure_frame(img, view, sc, theta, options=options), truth, view


# realism varied so that nothing is tuned to one image: seed, blur, noise, tilt,
# polarity, background, helix phase (through theta)
REALISM = [
    (dict(seed=1), 230.0),
    (dict(seed=2, blur_px=1.6, photons=1000.0), 410.0),
    (dict(seed=3, axis_tilt_deg=2.5, axis_offset_px=5.5), 600.0),
    (dict(seed=4, polarity="bright", background="gradient"), 777.0),
    (dict(seed=5, background="vignetting", axis_tilt_deg=-1.5), 1000.0),
    (dict(seed=6, camera="perspective", distance_mm=800.0), 505.0),
]


@pytest.mark.parametrize("render,theta", REALISM)
def test_bundle_length_and_radius_match_the_truth(render, theta):
    r, t, _ = measure_at(small_scene(**render), theta)
    assert r["status"] == "ok"
    assert r["contact"] and t["contact"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3
    assert abs(r["R_mm"] / t["R_mm"] - 1) <= 0.01
    # ends of the helix, from the fixed clamp
    assert abs(r["z_top_mm"] - t["z_top_mm"]) <= 0.3
    assert abs(r["z_bottom_mm"] - t["z_bottom_mm"]) <= 0.3
    # honest uncertainties: the actual error within three reported sigmas
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 3 * r["L_B_err_mm"]
    assert abs(r["R_mm"] - t["R_mm"]) <= 3 * r["R_err_mm"] + 0.002 * t["R_mm"]
    assert set(r["stages"]) >= {"straight_fit", "helix_search"}
    # the check on R: the straight bands' width is 2R too (looser: fewer edges, and
    # the renderer's 1/3-pixel anti-aliasing weighs more on a 2R band than on 4R)
    assert abs(r["R_band_mm"] / t["R_mm"] - 1) <= 0.02


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="vignetting makes L_B 0.04-0.07 mm long at 800-1000 "
                   "degrees (2.4-4.5 of its sigmas over seeds 5, 7, 9 and tilts 0, +-1.5 "
                   "degrees; 0.3-1.3 sigmas without it): a bias not in its error bar, from "
                   "the background estimate's shape (with the rendered field's, L_B within "
                   "0.002 mm here); not R's, nor the clamp faces' (docs/uncertainties.md)")
def test_vignetting_does_not_bias_the_bundle_length():
    r, t, _ = measure_at(small_scene(seed=5, background="vignetting"), 800.0)
    assert r["status"] == "ok"
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 3 * r["L_B_err_mm"]


def test_pitch_is_the_axial_length_of_one_helix_turn():
    sc = small_scene(seed=8)
    r, t, _ = measure_at(sc, 900.0)
    g = synth.frame_geometry(sc, 900.0)
    # polar angle runs from theta_c/2 to theta - theta_c/2 over L_B (synth conventions)
    pitch = 2 * math.pi * t["L_B_mm"] / math.radians(900.0 - g.theta_c_deg)
    assert r["pitch_mm"] == pytest.approx(pitch, rel=0.02)


def test_before_contact_no_helix_is_searched():
    sc = small_scene(seed=9)
    for theta in (60.0, 140.0):
        r, t, _ = measure_at(sc, theta)
        assert not t["contact"]
        assert r["status"] == "ok" and not r["contact"]
        assert r["L_B_mm"] == 0.0
        assert math.isnan(r["R_mm"]) and math.isnan(r["z_top_mm"])
        assert "helix_search" not in r["stages"]


def test_contact_flag_follows_the_truth_near_onset():
    sc = small_scene(seed=10)
    tc = synth.sequence_truth(sc.replace(twist_count=2))["theta_c_deg"]
    for theta in (tc - 3.0, tc + 3.0):
        r, t, _ = measure_at(sc, theta)
        assert bool(r["contact"]) == bool(t["contact"])
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3


def test_in_contact_from_the_start_skips_the_straight_fit():
    sc = small_scene(W=2.45, seed=11)
    r, t, view = measure_at(sc, 720.0)
    assert view.in_contact_at_start
    assert r["status"] == "ok"
    assert "straight_fit" not in r["stages"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 3 * r["L_B_err_mm"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 1.0
    assert abs(r["R_mm"] / t["R_mm"] - 1) <= 0.01


def test_subpixel_edges_beat_the_binary_mask():
    sc = small_scene(seed=12, px_per_mm=6.0, camera_ppm=6.0)
    errs = {}
    for sub in (True, False):
        e = []
        for theta in (400.0, 650.0, 880.0):
            r, t, _ = measure_at(sc, theta, MeasureOptions(subpixel=sub))
            e.append(abs(r["R_mm"] / t["R_mm"] - 1))
        errs[sub] = np.mean(e)
    assert errs[True] < errs[False]


def test_downsampled_measurement_stays_within_the_low_resolution_targets():
    # 10 px/mm downsampled by 2 is 5 px/mm: targets L_B within 1 mm, R within 3 %
    r, t, _ = measure_at(small_scene(seed=13), 700.0, MeasureOptions(downsample=2))
    assert r["status"] == "ok"
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 1.0
    assert abs(r["R_mm"] / t["R_mm"] - 1) <= 0.03


def test_an_unmeasurable_frame_returns_nans_and_a_reason():
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    r = measure_frame(np.full_like(img0, 200), view, sc, 300.0)
    assert r["status"] != "ok" and math.isnan(r["L_B_mm"]) and math.isnan(r["R_mm"])
    r = measure_frame(img0[:-3], view, sc, 300.0)
    assert str(img0.shape[0] - 3) in r["status"] and str(img0.shape[0]) in r["status"]
    assert set(r) >= {"contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
                      "z_top_mm", "z_bottom_mm", "status", "stages"}
    assert set(r["stages"]) <= set(STAGES)


def test_result_and_arguments_are_picklable():
    sc = small_scene()
    img, _ = synth.render_frame(sc, 0.0)
    view = find_view(img, sc)
    opts = MeasureOptions(downsample=2)
    r = measure_frame(img, view, sc, 0.0, options=opts)
    for obj in (r, view, opts, sc):
        pickle.loads(pickle.dumps(obj))


def test_bad_options_name_the_culprit():
    with pytest.raises(MeasureError, match="downsample"):
        MeasureOptions(downsample=0)
    with pytest.raises(MeasureError, match="levels"):
        MeasureOptions(levels="guess")
    with pytest.raises(MeasureError, match="roi"):
        MeasureOptions(roi=-3.0)
    with pytest.raises(MeasureError, match="row_step"):
        MeasureOptions(row_step=0)


@pytest.mark.parametrize("options", [
    MeasureOptions(levels="view"),
    MeasureOptions(symmetric=False),
    MeasureOptions(smooth_px=0.0),
    MeasureOptions(clamp_margin_mm=8.0),
    MeasureOptions(roi=9.0),
    MeasureOptions(row_step=3),
])
def test_every_option_keeps_the_targets(options):
    r, t, _ = measure_at(small_scene(seed=14, axis_tilt_deg=1.0), 640.0, options)
    assert r["status"] == "ok"
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3
    assert abs(r["R_mm"] / t["R_mm"] - 1) <= 0.01
    if not options.symmetric:
        # the two ends measured on their own, without z_top + z_bottom = L
        assert abs(r["z_top_mm"] - t["z_top_mm"]) <= 0.3
        assert abs(r["z_bottom_mm"] - t["z_bottom_mm"]) <= 0.3


@pytest.mark.parametrize("roi", [1.5, 3.0, 4.5])
def test_a_region_narrower_than_the_pair_never_gives_a_wrong_ok(roi):
    # bands cut by the region's border are not bands: the frame either fails with a
    # reason or is measured from what is inside, correctly
    r, t, _ = measure_at(small_scene(seed=15), 640.0, MeasureOptions(roi=roi))
    if r["status"] == "ok":
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3
    else:
        assert math.isnan(r["L_B_mm"])


def test_envelope_model_matches_the_rendered_silhouette():
    # independent of the measurement: the renderer's noise-free silhouette half-width
    # along the axis against envelope_half_width with the truth's L_B and R
    from geomtrack.measure import envelope_half_width
    from geomtrack.segment import as_gray, flatten, row_runs

    sc = small_scene(seed=16, photons=0.0, read_noise=0.0, supersample=6)
    theta = 820.0
    img, t = synth.render_frame(sc, theta)
    n, _, _ = flatten(as_gray(img), feature_px=80)
    runs = row_runs(n, min_width_px=5)
    rows, left, right = runs.on_rows_with(1)
    ppm = t["px_per_mm"]
    z = (rows - t["z0_row_px"]) / ppm
    inside = (z > t["z_top_mm"] + 1) & (z < t["z_bottom_mm"] - 1)
    hw = (right[:, 0] - left[:, 0])[inside] / 2 / ppm
    model = envelope_half_width(z[inside], t["L_B_mm"], theta=math.radians(theta),
                                W=12.0, L=80.0, R=t["R_mm"])
    # exact at the maxima (2R), within the tube-inclination term at the crossings
    assert np.max(np.abs(hw - model)) < 0.01 * 2 * t["R_mm"] + 1.0 / ppm
    assert np.median(np.abs(hw - model)) < 0.3 / ppm


@pytest.mark.parametrize("polarity", ["bright", "dark"])
@pytest.mark.parametrize("theta", [600.0, 1300.0])
def test_front_lit_filaments_are_measured_from_their_fitted_limbs(polarity, theta):
    # The shadow-side rim of a bright, front-lit filament sits near or below the
    # background's level: the half-level crossing lay a quarter diameter inside
    # (R 23 % low, every frame 'suspect'). The limbs come from a fitted model of a
    # round filament's shaded profile: both polarities are measured against the
    # renderer's truth, L_B within the 0.3 mm target and R within 2 % (the 1 %
    # target is for >= 15 px/mm; here at 10 px/mm the limb model's bias of up to
    # a third of a pixel per edge is 1.5 % of R).
    sc = small_scene(lighting="front", polarity=polarity)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r, t, view = measure_at(sc, theta)
    assert view.shaded and "suspect" not in view.calibration
    assert r["status"] == "ok" and r["contact"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3
    assert abs(r["R_mm"] / t["R_mm"] - 1) <= 0.02


@pytest.mark.parametrize("claimed", [350.0, 550.0, 650.0, 700.0])
def test_a_frame_measured_at_the_wrong_angle_is_suspect(claimed):
    # The bottom junction depends on the frame's angle (x = R cos(theta - theta_c/2)):
    # told a wrong angle, the two helix ends disagree and the frame must say so.
    # (Not every wrong angle is caught: where the bottom fit is not possible, or the
    # cosine happens to agree, only the top end speaks.)
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    img, truth = synth.render_frame(sc, 600.0, index=1)
    right = measure_frame(img, view, sc, 600.0, options=MeasureOptions())
    wrong = measure_frame(img, view, sc, claimed, options=MeasureOptions())
    assert right["status"] == "ok"
    assert abs(right["L_B_mm"] - truth["L_B_mm"]) <= 0.3
    assert wrong["status"].startswith("suspect: the helix ends disagree")


def test_frames_upside_down_are_suspect_before_contact_too():
    # With the turned clamp at the top, the frames in contact were already
    # suspect (their ends disagree), but those before contact were "ok", one of
    # them in contact with L_B = 74 mm (its bands crossing in projection at
    # 90 degrees): a confident theta_c 67 degrees off on the paper's set-up.
    # The top bands meet the fixed clamp W apart at every angle; upside down
    # they meet it W |cos theta| apart.
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    flipped = find_view(np.ascontiguousarray(img0[::-1]), sc)
    upright, _ = _first_frame_view(sc)
    for theta in (60.0, 90.0, 120.0):
        img, t = synth.render_frame(sc, theta, index=1)
        assert measure_frame(img, upright, sc, theta)["status"] == "ok"
        r = measure_frame(np.ascontiguousarray(img[::-1]), flipped, sc, theta)
        assert r["status"].startswith("suspect: the top bands meet the fixed clamp")
        assert "is the fixed clamp at the top of the frame?" in r["status"]


@pytest.mark.parametrize("lighting", ["backlit", "front"])
def test_a_camera_that_moves_after_the_first_frame_is_followed(lighting):
    # The view is found on the first frame; a camera that then sinks by 6 px
    # (0.6 mm) moved the helix's centre off the view's L/2, and the two ends
    # disagreed by twice that: every frame in contact suspect. The fixed clamp's
    # face, found again in each frame, moves the rows with the camera.
    sc = small_scene(lighting=lighting)
    view, _ = _first_frame_view(sc)
    # and a move beyond the reach below the face of the window that reads it
    # finely (a third of 2.5 diameters): found first in the first frame's window
    far = int(round(0.45 * 2.5 * view.diameter_px))
    for theta, (dx, dy) in ((300.0, (0, 6)), (500.0, (-3, -5)), (400.0, (0, far))):
        img, t = synth.render_frame(sc, theta, index=1)
        h, w = img.shape[:2]
        moved = cv2.warpAffine(img, np.float32([[1, 0, dx], [0, 1, dy]]), (w, h),
                               flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        r = measure_frame(moved, view, sc, theta)
        assert r["status"] == "ok" and r["contact"]
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.1
        assert abs(r["z_top_mm"] - t["z_top_mm"]) <= 0.1


def test_a_camera_move_along_a_tilted_axis_is_found_whole():
    # The fixed face is read where it meets the first frame's axis; a picture moved
    # down by d rows moves that point by d / (1 + tan^2 t) only: at 15 degrees an
    # 8 px move was found as 7.5 px, and the frame's ends disagreed by 9 sigma.
    sc = small_scene(axis_tilt_deg=15.0)
    view, _ = _first_frame_view(sc)
    img, t = synth.render_frame(sc, 500.0, index=1)
    h, w = img.shape[:2]
    moved = cv2.warpAffine(img, np.float32([[1, 0, 0], [0, 1, 8]]), (w, h),
                           flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    r = measure_frame(moved, view, sc, 500.0)
    assert r["camera_shift_px"] == pytest.approx(8.0, abs=0.1)
    assert r["status"] == "ok" and abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.1


def test_two_strands_of_the_helix_are_not_taken_for_the_bottom_segment():
    # At 630 degrees the bottom segment is edge on (one band); a bright filament's
    # dark rim, lit 15 degrees off the axis over a mottled backdrop, shows two
    # strands of the helix apart over 2 mm just above its end. A line through
    # them put the bottom end 10 mm off and the frame was suspect.
    sc = small_scene(axis_tilt_deg=15.0, lighting="front", polarity="bright",
                     background="texture", texture_rms=0.08)
    r, t, _ = measure_at(sc, 630.0)
    assert r["status"] == "ok" and r["contact"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3
    assert abs(r["z_bottom_mm"] - t["z_bottom_mm"]) <= 0.3


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="bright filaments over a backdrop textured at 8 % rms: "
                   "L_B 0.63 mm short at 700 degrees (0.07-0.63 mm over 600-700 degrees, "
                   "upright or tilted 15 degrees; 0.03 mm or less without the texture)")
def test_a_textured_backdrop_does_not_bias_bright_bands():
    sc = small_scene(lighting="front", polarity="bright", background="texture",
                     texture_rms=0.08)
    r, t, _ = measure_at(sc, 700.0)
    assert r["status"] == "ok"
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3


@pytest.mark.parametrize("lighting", ["backlit", "front"])
def test_a_nearly_touching_pair_is_measured_in_both_lightings(lighting):
    # W = 2.6 mm for a 2.38 mm stretched diameter (within 10 %): in contact from the
    # start, L_B from the silhouette's envelope; front lit, the outline comes from
    # fitted limbs and the envelope fit takes their constant offset out
    sc = small_scene(W=2.6, lighting=lighting)
    for theta in (120.0, 700.0):
        r, t, view = measure_at(sc, theta)
        assert view.in_contact_at_start
        assert r["status"] == "ok" and r["contact"] == t["contact"]
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 0.3, (theta, r["L_B_mm"], t["L_B_mm"])


def test_wrong_types_are_type_errors_not_measure_errors():
    from geomtrack.view import ViewOptions, find_view

    img = np.zeros((40, 30), np.uint8)
    with pytest.raises(TypeError, match="geomtrack.view.View"):
        measure_frame(img, "a view", None, 0.0)
    with pytest.raises(TypeError, match="ViewOptions"):
        MeasureOptions(view="fast")
    with pytest.raises(TypeError, match="ViewOptions"):
        find_view(img, None, options=3)


def test_a_frame_whose_contact_the_bands_cannot_rule_out_is_suspect_not_ok(paper_scene):
    # Bright filaments at 8 px/mm (case 25 of scripts/appearance_sweep.py), 210
    # deg: truly in contact (L_B 3.6 mm), but the top bands' line meets the
    # junction 0.2 mm below mid-height with a sigma of 2.4 mm. That frame was
    # 'ok' with L_B = 0 +- 0, and moved theta_c's bracket 37 deg off the truth.
    sc = paper_scene.replace(
        render_px_per_mm=8.0, camera_px_per_mm=8.0, camera_tone="linear", render_seed=525,
        render_lighting="front",
        render_polarity="bright", render_light_azimuth_deg=15.480899391026469,
        render_light_elevation_deg=19.7286969143554, render_ambient=0.14020499707493306,
        render_specular=0.1, render_specular_exponent=10.0, render_blur_px=1.336530316325788,
        render_contrast=0.7605559849393004, render_background="gradient",
        render_texture_rms=0.01, render_texture_on="backdrop",
        twist_start_deg=0.0, twist_step_deg=30.0, twist_count=14)
    frames = {i: synth.render_frame(sc, 30.0 * i, index=i)[0] for i in (0, 7)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = find_view(frames[0], sc)
        r = measure_frame(frames[7], v, sc, 210.0)
    assert not (r["status"] == "ok" and not r["contact"])
    if not r["contact"]:
        # what it does say leaves room for the truth
        assert r["status"].startswith("suspect: no contact found")
        assert r["L_B_err_mm"] > 3.6 / 2


def test_a_band_whose_lit_part_alone_shows_is_kept_as_the_pairs(paper_scene):
    # Bright filaments lit from 13 degrees above the backdrop's plane (case 29 of
    # scripts/appearance_sweep.py): each band's run is its lit part, a third of
    # it, and the right band's lies at its outer limb, its centre 0.6 mm beyond
    # W/2 from the axis. That run was dropped as out of the pair's reach, and the
    # untwisted frame came out 'helix end out of view'.
    sc = paper_scene.replace(
        render_px_per_mm=8.0, camera_px_per_mm=8.0, camera_tone="linear", render_seed=529,
        render_lighting="front", render_polarity="bright",
        render_light_azimuth_deg=38.752334680101555,
        render_light_elevation_deg=12.95179216998713, render_ambient=0.11440556144887928,
        render_specular=0.6, render_specular_exponent=40.0,
        render_blur_px=1.1374787987516966, render_contrast=0.7148707083512045,
        render_background="flat", render_texture_rms=0.01, render_texture_on="backdrop",
        render_shadow_distance_mm=5.652335995712026,
        render_shadow_softness_mm=0.42213152372784674,
        render_shadow_strength=0.2565111674603621, twist_start_deg=0.0, twist_step_deg=30.0,
        twist_count=14)
    img, truth = synth.render_frame(sc, 0.0, index=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = find_view(img, sc)
        r = measure_frame(img, v, sc, 0.0)
    assert v.shaded
    assert r["status"] == "ok" and not r["contact"] and r["L_B_mm"] == 0.0
    # both bands measured from their fitted limbs (0.35 % off): the targets' 1 %, twice
    assert r["R_band_mm"] == pytest.approx(truth["R_mm"], rel=0.02)


@pytest.mark.parametrize("shaded, polarity, kept", [
    (True, "bright", True), (True, "dark", False), (False, "bright", False)])
def test_only_a_bright_shaded_run_may_lie_beyond_half_the_separation(shaded, polarity, kept):
    # A run 0.3 R wide at a limb of the right filament, its centre 0.55 R beyond
    # W/2: a bright filament's lit part (kept); beside a dark filament it is its
    # cast shadow (dropped), and a flat silhouette's run is the whole filament.
    from types import SimpleNamespace
    from geomtrack.measure import _within_reach
    from geomtrack.segment import RowRuns

    ppm, W, R = 8.0, 40.0, 1.19
    view = SimpleNamespace(px_per_mm=ppm, edge_sigma_px=1.3, shaded=shaded, polarity=polarity)
    u0 = -200.0                                      # the ROI's column 0, px from the axis
    left = np.array([-0.5 * W * ppm - R * ppm, (0.5 * W + 0.4 * R) * ppm]) - u0
    right = np.array([-0.5 * W * ppm + R * ppm, (0.5 * W + 0.7 * R) * ppm]) - u0
    runs = RowRuns.from_rows(np.array([0, 0]), left, right, n_rows=1)
    out = _within_reach(runs, u0, 1, view, W, R)
    assert out.count[0] == (2 if kept else 1)
    assert out.left[0] == pytest.approx(left[0])


@pytest.mark.parametrize("alpha_deg", [0.0, 25.0])
def test_an_inclined_shaded_band_is_fitted_along_its_rows(alpha_deg):
    # A row crosses a band inclined by alpha obliquely: along it the band's shading
    # and its blur are 1/cos(alpha) wider than across it. Two Lambert-shaded bands
    # (eq. of the limb model: a + b n_x + c n_y) inclined by +-alpha, blurred by a
    # known sigma: their limbs, fitted along the rows, give the true width 2r/cos.
    import cv2
    from geomtrack.measure import _limb_bands

    H, W, ss, r, sigma = 160, 160, 8, 7.0, 1.3
    ta, ca = math.tan(math.radians(alpha_deg)), math.cos(math.radians(alpha_deg))
    yy, xx = np.mgrid[0:H * ss, 0:W * ss] / ss + 0.5 / ss - 0.5
    img = np.zeros((H * ss, W * ss))
    centres = []
    for x0, sgn in ((50.3, 1.0), (110.6, -1.0)):
        t = ((xx - x0) - sgn * ta * (yy - H / 2)) * ca / r
        img += np.where(np.abs(t) < 1, 0.55 + 0.35 * t + 0.5 * np.sqrt(np.clip(1 - t * t, 0, 1)),
                        0.0)
        centres.append((x0, sgn))
    n = cv2.GaussianBlur(img.reshape(H, ss, W, ss).mean(axis=(1, 3)).astype(np.float32),
                         (0, 0), sigma)
    rows = np.arange(40, 120)
    xc = np.column_stack([x0 + sgn * ta * (rows - H / 2) for x0, sgn in centres])
    hw = r / ca
    # the half-level crossings of a shaded band lie inside its limbs
    left, right = xc - hw + 0.7, xc + hw - 0.7
    limb = dict(n=n, sigma_px=math.hypot(sigma, math.sqrt(1 / 12)), diameter_px=2 * r,
                cast_shadows=True)
    fl, fr = _limb_bands(limb, rows, left, right, rows.astype(float), 1.0, 1.0)
    width = np.median(fr - fl, axis=0)
    assert np.all(np.abs(width / (2 * hw) - 1) < 0.005), width / (2 * hw) - 1


@pytest.mark.parametrize("tilt_deg", [3.5, 25.0])
def test_a_tilted_front_lit_pair_is_fitted_with_the_resamplings_blur(paper_scene, tilt_deg):
    # With the axis tilted, the frames are resampled (bilinear) onto the axis grid
    # before their limbs are fitted, and the interpolation blurs every edge by
    # another 1/6 px^2 on average; a limb model blurred only as much as the first
    # frame (fitted unresampled) put the straight bands' limbs outwards: R_band
    # 2.8 % high at a 3.5 degree tilt, 0.4 % untilted. And the first frame's blur
    # is read along its rows, 1/cos(tilt) wider than across the tilted bands:
    # taken as it is, R_band came out 7 % low at 25 degrees. The R target, 1 %.
    sc = paper_scene.replace(render_px_per_mm=5.0, camera_px_per_mm=5.0, camera_tone="linear",
                             render_lighting="front", render_ambient=0.2, render_specular=0.2,
                             render_light_azimuth_deg=-30.0, render_light_elevation_deg=45.0,
                             render_blur_px=1.2, render_axis_tilt_deg=tilt_deg, render_seed=7)
    img, _ = synth.render_frame(sc, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = find_view(img, sc)
        assert v.shaded and abs(v.axis_tilt_deg) > 3
        for theta in (180.0, 240.0):
            img, truth = synth.render_frame(sc, theta)
            r = measure_frame(img, v, sc, theta)
            assert r["R_band_mm"] == pytest.approx(truth["R_mm"], rel=0.01), theta


def test_thin_backlit_filaments_keep_R_and_every_contact_frame(paper_scene):
    # Back-lit filaments 6.7 px across, blurred by 1.6 px with the smoothing: each
    # frame's levels were the median of an interior below its plateau, R came out
    # up to 2.5 % wide (median 1.6 %) and 3 of the 8 frames in contact 'suspect'.
    # With every frame's levels and its straight bands' edges from fitted blurred
    # bars, over render seeds 1 to 8: every frame 'ok', median |dR| 0.17 to
    # 0.42 %, max 0.63 to 1.09 %, R pull RMS 0.77 to 1.86.
    import geomtrack
    sc = paper_scene.replace(filament_radius_mm=0.6, camera_px_per_mm=6.0, render_px_per_mm=6.0,
                             render_blur_px=1.2, camera_tone="linear", render_seed=3,
                             twist_start_deg=0.0, twist_step_deg=30.0, twist_count=14)
    imgs, rows = zip(*synth.render_sequence(sc))
    contact = np.array([r["contact"] for r in rows], bool)
    R_true = np.array([r["R_mm"] for r in rows])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = geomtrack.measure_sequence(sc, list(imgs), progress=False)
    assert res.view["bar_levels"]
    assert contact.sum() >= 8
    assert np.all(res.status[contact] == "ok"), res.status[contact]
    dR = (res.R_mm - R_true)[contact]
    assert np.median(np.abs(dR) / R_true[contact]) < 0.006
    assert np.max(np.abs(dR) / R_true[contact]) < 0.015
    assert np.sqrt(np.mean((dR / res.R_err_mm[contact]) ** 2)) < 2.5


def test_a_tilted_thin_pairs_clamp_faces_keep_the_helix_ends_together(paper_scene):
    # The face profile is averaged over columns on both sides of the axis: with
    # the axis tilted by 3 degrees, a face square to it spread over 1.75 px of
    # rows there (RMS), wider than 1.5 blurs, and the two-step fit for a face
    # beside its shadow took it for one (no shadow here): the turned clamp's face
    # 2 px (0.34 mm) low, the helix ends 0.35 mm apart, 6 of 8 frames 'suspect'.
    # Each column is now read along the face.
    import geomtrack
    sc = paper_scene.replace(filament_radius_mm=0.6, camera_px_per_mm=6.0, render_px_per_mm=6.0,
                             render_blur_px=1.2, camera_tone="linear", render_seed=5,
                             twist_start_deg=0.0, twist_step_deg=30.0, twist_count=14,
                             render_axis_tilt_deg=3.0)
    imgs, rows = zip(*synth.render_sequence(sc))
    contact = np.array([r["contact"] for r in rows], bool)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = geomtrack.measure_sequence(sc, list(imgs), progress=False)
    assert np.all(res.status[contact] == "ok"), res.status[contact]
    dL = res.L_B_mm[contact] - np.array([r["L_B_mm"] for r in rows])[contact]
    assert np.max(np.abs(dL)) < 0.1
    dz = res.z_top_mm[contact] - np.array([r["z_top_mm"] for r in rows])[contact]
    assert np.max(np.abs(dz)) < 0.05


def test_helix_ends_that_disagree_keep_their_doubt_when_they_leave_no_length():
    # the top end below L/2 and the bottom end 3.5 mm further down: the ends
    # disagree about the centre far beyond their errors, and the more precise
    # one's mirror would say the helix has no length. The frame keeps the doubt
    # rather than being an `ok` frame out of contact (a sweep render whose fixed
    # face was found 21 px low gave that frame, and theta_c 6.7 degrees off),
    # and its length is the two ends' distance, which a middle found off its
    # place does not move (that frame's truth was 0.66 mm, the ends' distance
    # 0.01 mm from it).
    from geomtrack.measure import ENDS_DISAGREE, _combine, _frame_result

    L = 172.0
    ends = (86.5, 0.01 ** 2, 90.0, 0.05 ** 2)
    combined = _combine(*ends, L, True)
    assert combined[:3] == (86.5, 90.0, 3.5)
    assert combined[3] >= 3.5 ** 2          # the error covers the other end's mirror
    r = _frame_result(("flatten", "straight_fit", "bottom_fit"), crop=False, symmetric=True,
                      shift=0.0, z_vis=(0.0, L), L=L, ends=ends, combined=combined,
                      R=(1.17, 0.01), pitch=math.nan)
    assert r["contact"] and r["L_B_mm"] == 3.5
    assert r["status"].startswith(ENDS_DISAGREE)
    # centred ends of no length: out of contact and ok, as before
    ends = (86.0, 0.01 ** 2, 86.0, 0.05 ** 2)
    r = _frame_result(("flatten", "straight_fit", "bottom_fit"), crop=False, symmetric=True,
                      shift=0.0, z_vis=(0.0, L), L=L, ends=ends,
                      combined=_combine(*ends, L, True), R=(1.17, 0.01), pitch=math.nan)
    assert not r["contact"] and r["status"] == "ok"


def test_a_shadow_run_a_few_px_beside_every_band_leaves_the_bands_measured(paper_scene):
    # Dark cords on a tilted axis, their lamp's shadow on a backdrop 6.4 mm
    # behind: at 30 and 60 degrees each band's shadow is a run of its own 4 px
    # beside it on every row, too near to be dropped with the rows kept clean
    # (it lies in the limb model's outside window), so no row held just two
    # bands: 'no pair of straight bands below the fixed clamp'. Those rows are
    # now read with the shadow runs dropped.
    sc = paper_scene.replace(
        render_px_per_mm=6.0, camera_px_per_mm=6.0, camera_tone="linear", render_seed=562,
        render_lighting="front", render_polarity="dark", render_light_azimuth_deg=-39.08,
        render_light_elevation_deg=55.86, render_ambient=0.174, render_specular=0.1,
        render_specular_exponent=120.0, render_blur_px=0.544, render_contrast=0.897,
        render_background="vignetting", render_shadow_distance_mm=6.38,
        render_shadow_softness_mm=0.43, render_shadow_strength=0.522,
        render_axis_tilt_deg=-9.465, render_axis_offset_px=-33.5)
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    for theta in (30.0, 60.0):
        img, t = synth.render_frame(sc, theta, index=1)
        r = measure_frame(img, view, sc, theta)
        assert r["status"] == "ok" and not r["contact"] and not t["contact"]
        assert abs(r["R_band_mm"] / t["R_mm"] - 1) <= 0.03
    # A close-up of the middle (no clamps in view) of the same pair: with no row
    # of just two bands below the frame's top, the frames were read as a helix
    # reaching out of it ('helix end out of view', in contact, at 30 degrees)
    crop = sc.replace(render_axis_tilt_deg=-3.0, render_crop_z_mm=(40.0, 132.0))
    img0, _ = synth.render_frame(crop, 0.0)
    view = find_view(img0, crop)
    assert not view.clamps_visible
    for theta in (30.0, 60.0):
        img, t = synth.render_frame(crop, theta, index=1)
        r = measure_frame(img, view, crop, theta)
        assert r["status"] == "ok" and not r["contact"] and not t["contact"]
        assert abs(r["R_band_mm"] / t["R_mm"] - 1) <= 0.03


def test_ends_about_a_moved_middle_carry_its_variance_as_far_as_l_b_rests_on_it():
    # L_B's dependence on the middle, d L_B / d c, by finite differences, against
    # the variance ends_about adds for the middle's: a blend of unequal weights,
    # a mirrored end, two ends kept apart, and two ends whose more precise one's
    # mirror leaves no helix (their distance, which no middle moves)
    from geomtrack.measure import ends_about

    L, var_c = 172.0, 0.01
    for ends in [(80.0, 0.02, 92.3, 0.05), (80.0, 0.02, math.nan, math.inf),
                 (80.0, 0.02, 93.0, 0.02), (86.5, 0.01, 90.0, 0.05)]:
        lb = [ends_about(ends, L, centre_mm=c)[2] for c in (-1e-4, 1e-4)]
        slope = (lb[1] - lb[0]) / 2e-4
        base = ends_about(ends, L)[3]
        added = ends_about(ends, L, centre_var=var_c)[3] - base
        assert added == pytest.approx(slope * slope * var_c, rel=1e-6, abs=1e-12)


def test_a_frame_measured_without_the_centred_helix_gives_no_ends_to_centre():
    from geomtrack.measure import _combine, _frame_result

    L = 172.0
    ends = (80.0, 0.02 ** 2, 92.0, 0.05 ** 2)
    for symmetric, crop in ((False, False), (True, True)):
        r = _frame_result(("flatten", "straight_fit", "bottom_fit"), crop=crop,
                          symmetric=symmetric, shift=0.0, z_vis=(0.0, L), L=L, ends=ends,
                          combined=_combine(*ends, L, symmetric), R=(1.17, 0.01),
                          pitch=math.nan)
        assert all(math.isnan(x) for x in r["ends"])
    r = _frame_result(("flatten", "straight_fit", "bottom_fit"), crop=False, symmetric=True,
                      shift=0.0, z_vis=(0.0, L), L=L, ends=ends,
                      combined=_combine(*ends, L, True), R=(1.17, 0.01), pitch=math.nan)
    assert r["ends"] == (80.0, 0.02, 92.0, 0.05)


def test_a_clamp_face_found_off_its_place_leaves_the_frames_measured_about_the_helix(paper_scene):
    # The fixed clamp's face found 12 px (2.4 mm) below its place, as at its cast
    # shadow under a lamp from above: the clamps' middle moves down by half of
    # that, the frames that measure both ends find the helix 1.2 mm above it, and
    # the frame at 270 degrees, whose bottom bands overlap in projection, mirrors
    # its top end about that wrong middle (L_B 2.4 mm short). Measured about the
    # helix's own middle, every frame in contact is ok and right.
    import dataclasses
    from geomtrack.run import default_pipeline, measure_sequence

    sc = paper_scene.replace(render_px_per_mm=5.0, camera_px_per_mm=5.0, twist_start_deg=180.0,
                             twist_step_deg=30.0, twist_count=8)
    frames, truth = zip(*synth.render_sequence(sc))
    pipe = default_pipeline()

    def moved_face(image, scene, **kw):
        view = pipe.find_view(image, scene, **kw)
        return dataclasses.replace(view, z0_row_px=view.z0_row_px + 12.0)

    with pytest.warns(UserWarning, match="the helix's middle"):
        res = measure_sequence(sc, np.stack(frames), progress=False,
                               pipeline=dataclasses.replace(pipe, find_view=moved_face))
    assert abs(res.calibration["helix_ends"]["offset_mm"] + 1.2) <= 0.1
    LB = np.array([t["L_B_mm"] for t in truth])
    zt = np.array([t["z_top_mm"] for t in truth])
    assert list(res.status) == ["ok"] * len(frames)
    assert np.all(np.abs(res.L_B_mm - LB) <= np.maximum(0.1, 2 * res.L_B_err_mm))
    assert np.median(np.abs(res.L_B_mm - LB)) <= 0.05
    assert np.all(np.abs(res.z_top_mm - zt) <= 0.15)


def test_a_band_lit_less_than_its_mirror_is_measured_at_its_own_level(paper_scene):
    # Bright cords under a lamp 20 degrees above the backdrop's plane
    # (appearance_sweep case 25): twisted, the two top bands lean towards and
    # away from it, and one peaks at a third of the other's level, below half
    # the frame's filament level (from the brightest band): no row held two
    # runs ('no pair of straight bands below the fixed clamp' at 240, 270 and 390
    # degrees). The frame's runs are then cut at half of each band's own level,
    # and the limbs fitted as ever. (Its helix sits 0.27 mm off the clamps'
    # middle, which the run finds from the frames' ends: measured as a sequence.)
    from geomtrack import measure_sequence
    sc = paper_scene.replace(
        render_px_per_mm=8.0, camera_px_per_mm=8.0, camera_tone="linear", render_seed=525,
        render_lighting="front", render_polarity="bright", render_light_azimuth_deg=15.48,
        render_light_elevation_deg=19.73, render_ambient=0.1402, render_specular=0.1,
        render_specular_exponent=10.0, render_blur_px=1.3365, render_contrast=0.7606,
        render_background="gradient", render_texture_rms=0.01, render_texture_on="backdrop",
        twist_start_deg=0.0, twist_step_deg=30.0, twist_count=14)
    frames, truth = zip(*synth.render_sequence(sc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = measure_sequence(sc, list(frames), progress=False, workers=1)
    at = {t["theta_deg"]: i for i, t in enumerate(truth)}
    for theta in (240.0, 270.0, 390.0):
        i = at[theta]
        assert res.contact[i]
        assert res.status[i] == "ok" or res.status[i].startswith("suspect: the helix ends")
        assert abs(res.L_B_mm[i] - truth[i]["L_B_mm"]) <= max(0.1, 3 * res.L_B_err_mm[i])
        # (R is 1.2-2 % wide here: this appearance misses the 1 % target, and
        # its error bar says so)
        assert abs(res.R_mm[i] - truth[i]["R_mm"]) <= 2 * res.R_err_mm[i]
    ok = [i for i, t in enumerate(truth) if res.status[i] == "ok" and t["contact"]]
    assert len(ok) >= 6
    assert max(abs(res.L_B_mm[i] - truth[i]["L_B_mm"]) for i in ok) <= 0.1


@pytest.mark.parametrize("row_step", [4, 8])
def test_front_lit_bands_measured_on_every_nth_row_keep_their_width(paper_scene, row_step):
    # The "fast" preset analyses every 4th row of a frame downsampled by 2 (every
    # 8th). The normalised region was smoothed over its rows as over its columns,
    # and with rows row_step px apart an inclined band's edge was blurred along
    # the row by its slope times row_step px, which the limb model's blur does
    # not hold: the paper's pair front-lit at 6 px/mm, bands inclined by 0.24 at
    # 200 degrees, read R 7 % wide at every 4th row and 24 % with the fast
    # preset, every frame 'ok' with a 1.7 % error bar. The smoothing along the
    # rows is now the same blur as across them.
    sc = paper_scene.replace(render_px_per_mm=6.0, camera_px_per_mm=6.0,
                             render_lighting="front", render_seed=2)
    first, _ = synth.render_frame(sc, 0.0)
    img, t = synth.render_frame(sc, 200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(first, sc)
    every = measure_frame(img, view, sc, 200.0)
    sparse = measure_frame(img, view, sc, 200.0, options=MeasureOptions(row_step=row_step))
    for r in (every, sparse):
        assert r["status"] == "ok" and r["contact"], r["status"]
        assert abs(r["R_mm"] / t["R_mm"] - 1) < 0.01, (r["R_mm"], t["R_mm"])
        assert abs(r["R_mm"] - t["R_mm"]) < 2.5 * r["R_err_mm"]


def test_the_fast_preset_keeps_a_shaded_filament_wide_enough_for_its_limb_model(paper_scene):
    # "fast" downsamples by 2. A bright front-lit pair at 8 px/mm (19 px across)
    # was then analysed 9.5 px across, where the limb model's shading, blur and
    # limb trade: R 3.4 to 4.9 % wide on every frame in contact, all 'ok' at 4
    # sigmas, theta_c 3.3 sigmas off. A shaded filament is now downsampled to no
    # fewer than SHADED_MIN_DIAMETER_PX across, and the run says so.
    from geomtrack.measure import SHADED_MIN_DIAMETER_PX
    from geomtrack.presets import pipeline_preset
    from geomtrack.run import measure_sequence

    sc = paper_scene.replace(render_px_per_mm=8.0, camera_px_per_mm=8.0,
                             render_lighting="front", render_polarity="bright",
                             twist_start_deg=0.0, twist_step_deg=240.0, twist_count=3)
    frames, truth = zip(*synth.render_sequence(sc))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = measure_sequence(sc, list(frames), progress=False,
                               options=pipeline_preset("fast").measure_options())
    assert res.view["diameter_px"] / 2 < SHADED_MIN_DIAMETER_PX
    assert res.provenance["downsample_used"] == 1
    assert any("downsample = 2 asked, 1 used" in str(w.message) for w in caught)
    for i in (1, 2):
        assert res.status[i] == "ok" and truth[i]["contact"]
        assert abs(res.R_mm[i] / truth[i]["R_mm"] - 1) < 0.01, (res.R_mm[i], truth[i]["R_mm"])


def test_a_bright_bands_crossings_that_wander_about_its_limb_leave_its_width(paper_scene):
    # A bright front-lit pair at 16 px/mm (38 px across): the shaded side of a
    # band lies near the half level, and with the photon noise its crossing sits
    # at the terminator on some rows and at the limb on others (runs of 19 and
    # 29 px). The band's crossings were moved to its limbs by one shift, so its
    # widths came out bimodal (their median 21 % narrow at 330 degrees): L_B
    # 0.55 mm off, R 1.6 % narrow, 'ok'. Where the sampled shifts scatter by more
    # than the blur, the edge is now put on the line through its fitted limbs.
    sc = paper_scene.replace(render_px_per_mm=16.0, camera_px_per_mm=16.0,
                             render_lighting="front", render_polarity="bright")
    first, _ = synth.render_frame(sc, 0.0)
    img, t = synth.render_frame(sc, 330.0, index=11)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(first, sc)
    r = measure_frame(img, view, sc, 330.0)
    assert r["status"] == "ok" and r["contact"], r["status"]
    assert abs(r["L_B_mm"] - t["L_B_mm"]) < 0.1, (r["L_B_mm"], t["L_B_mm"])
    assert abs(r["R_mm"] / t["R_mm"] - 1) < 0.01, (r["R_mm"], t["R_mm"])


@pytest.mark.xfail(strict=True, raises=AssertionError, reason="filaments touching from the "
                   "start at exactly W = 2R (a new user's run): the straight parts are as wide "
                   "as the helix, no step in the outline marks the helix ends, and L_B rests "
                   "on the envelope's curvature alone: 0.4 to 0.9 mm long at 120 to 210 "
                   "degrees with error bars of 0.05 to 0.08 mm (6 to 12 sigmas), every frame "
                   "'ok'; the touching fixture (W = 1.09 D) is within its errors "
                   "(docs/uncertainties.md)")
def test_a_pair_touching_from_the_start_at_exactly_its_diameter_has_honest_L_B_errors(
        paper_scene):
    sc = paper_scene.replace(clamps_separation_mm=2.378928, render_px_per_mm=10.0,
                             camera_px_per_mm=10.0)
    first, _ = synth.render_frame(sc, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(first, sc)
    for i, theta in ((5, 150.0), (6, 180.0)):
        img, t = synth.render_frame(sc, theta, index=i)
        r = measure_frame(img, view, sc, theta)
        assert r["status"] == "ok" and r["contact"]
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 3 * r["L_B_err_mm"], (
            theta, r["L_B_mm"], t["L_B_mm"], r["L_B_err_mm"])
