"""The pipeline on hard frames: a clear status or a clear error, never a silent wrong number.

Frames are rendered with :mod:`geomtrack.synth` (or rendered and then perturbed), so
every expectation comes from the renderer's truth. The rule each test checks: the run
either stops with a :class:`MeasureError` naming the problem, or every frame it reports
``"ok"`` carries L_B within 0.3 mm and R within 1 % of the truth (the pipeline's accuracy targets),
and the frames it cannot measure say why in ``status``.
"""

import math
import warnings

import numpy as np
import pytest

from geomtrack import synth
from geomtrack.measure import MeasureError, measure_frame
from geomtrack.run import measure_sequence
from geomtrack.scene import scene_from_dict
from geomtrack.view import find_view

from conftest import short_pair_raw

LB_TOL_MM = 0.3
R_TOL = 0.01
THETAS = (0.0, 300.0, 700.0)


def small_scene(W=12.0, n=200, step=10.0, **render):
    r = dict(px_per_mm=10.0, blur_px=0.8, seed=3)
    r.update(render)
    return scene_from_dict(short_pair_raw(W=W, step_deg=step, count=n, px_per_mm=10.0,
                                          render=r))


def measure_or_error(sc, *, perturb=None, thetas=THETAS):
    """Find the view on frame 0 and measure ``thetas``; None when find_view refuses.

    Returns the list of (result, truth) or the MeasureError raised by find_view.
    """
    img0, _ = synth.render_frame(sc, 0.0)
    if perturb is not None:
        img0 = perturb(img0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            view = find_view(img0, sc)
    except MeasureError as exc:
        return exc
    out = []
    for i, th in enumerate(thetas):
        img, truth = synth.render_frame(sc, th, index=i + 1)
        if perturb is not None:
            img = perturb(img)
        out.append((measure_frame(img, view, sc, th), truth))
    return out


def assert_no_silent_wrong_number(res):
    """Either a clear error, or every ok frame right and every other one explained."""
    if isinstance(res, MeasureError):
        assert str(res).strip(), "a MeasureError must say what is wrong"
        return
    for r, t in res:
        if r["status"] != "ok":
            # a reason ('suspect: ...' keeps its numbers, flagged; others are NaN)
            assert isinstance(r["status"], str) and len(r["status"]) > 3
            assert r["status"].startswith("suspect") or math.isnan(r["L_B_mm"])
            continue
        assert bool(r["contact"]) == bool(t["contact"])
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= LB_TOL_MM, (r["L_B_mm"], t["L_B_mm"])
        if t["contact"] and math.isfinite(r["R_mm"]):
            assert abs(r["R_mm"] / t["R_mm"] - 1) <= R_TOL, (r["R_mm"], t["R_mm"])


def _saturate(gain):
    def f(a):
        top = np.iinfo(a.dtype).max
        return np.clip(a.astype(float) * gain, 0, top).astype(a.dtype)
    return f


def test_filaments_touching_the_image_border():
    # 130 px wide at 10 px/mm: the filaments' outer edges, 12 mm apart plus a
    # diameter, run into the left and right borders
    sc = small_scene(width_px=130)
    res = measure_or_error(sc)
    assert_no_silent_wrong_number(res)


def test_filament_half_outside_the_image():
    sc = small_scene(axis_offset_px=50, width_px=200)
    assert_no_silent_wrong_number(measure_or_error(sc))


def test_one_filament_out_of_view_is_a_clear_error():
    sc = small_scene(axis_offset_px=85, width_px=200)
    res = measure_or_error(sc)
    assert isinstance(res, MeasureError)
    assert "one band" in str(res) or "filament" in str(res)


def test_one_filament_painted_out_of_later_frames_gives_a_status():
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    for th in (100.0, 700.0):
        img, truth = synth.render_frame(sc, th, index=1)
        img = img.copy()
        img[:, : img.shape[1] // 2] = np.median(img)
        r = measure_frame(img, view, sc, th)
        assert_no_silent_wrong_number([(r, truth)])
        assert r["status"] != "ok"


@pytest.mark.parametrize("contrast", [0.03, 0.01])
def test_very_low_contrast_first_frame_is_a_clear_error_or_right(contrast):
    assert_no_silent_wrong_number(measure_or_error(small_scene(contrast=contrast)))


@pytest.mark.parametrize("contrast", [0.1, 0.03, 0.01])
def test_contrast_collapsing_in_later_frames(contrast):
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    img, truth = synth.render_frame(sc.replace(render_contrast=contrast), 700.0, index=1)
    assert_no_silent_wrong_number([(measure_frame(img, view, sc, 700.0), truth)])


@pytest.mark.parametrize("gain", [1.2, 1.5, 2.5])
def test_saturated_frames_are_flagged_or_right(gain):
    # gain 1.2 clips 0.7 % of the pixels (measured right), 1.5 and 2.5 about 75 %
    # (R 1.5 % and 5 % low before measure flagged them)
    res = measure_or_error(small_scene(), perturb=_saturate(gain))
    assert_no_silent_wrong_number(res)
    if gain > 1.4 and not isinstance(res, MeasureError):
        assert all(r["status"].startswith("saturated") for r, _ in res)


@pytest.mark.parametrize("tilt", [20.0, 45.0])
def test_large_tilt_is_measured_right_or_refused(tilt):
    assert_no_silent_wrong_number(measure_or_error(small_scene(axis_tilt_deg=tilt)))


def test_axis_across_the_image_is_a_clear_error():
    # a tilt of 90 degrees: the camera turned on its side, beyond what find_view models
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    with pytest.raises(MeasureError):
        find_view(np.ascontiguousarray(np.rot90(img0)), sc)


def test_frame_of_another_size_gets_a_status():
    sc = small_scene()
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    img, _ = synth.render_frame(sc, 300.0, index=1)
    r = measure_frame(img[:-7], view, sc, 300.0)
    assert r["status"] != "ok" and math.isnan(r["L_B_mm"])


@pytest.fixture(scope="module")
def short_sequence():
    sc = small_scene(n=8, step=100.0)
    frames = np.stack([synth.render_frame(sc, t, index=i)[0]
                       for i, t in enumerate(sc.angles_deg(8))])
    return sc, frames, synth.sequence_truth(sc)


def test_frames_in_order_match_the_truth(short_sequence):
    sc, frames, truth = short_sequence
    res = measure_sequence(sc, frames, progress=False)
    ok = res.status == "ok"
    assert ok.all()
    assert np.max(np.abs(res.L_B_mm - truth["L_B_mm"])) <= LB_TOL_MM


def test_frames_out_of_order_are_flagged(short_sequence):
    # frames shown at the wrong angle are measured with the wrong geometry: the run
    # cannot know the true angle, but it must say that something is off
    sc, frames, truth = short_sequence
    for order in (np.array([0, 1, 2, 5, 4, 3, 6, 7]), np.r_[0, np.arange(7, 0, -1)]):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = measure_sequence(sc, frames[order], progress=False)
        wrong = ~(np.abs(res.L_B_mm - truth["L_B_mm"]) <= LB_TOL_MM)
        assert wrong.any()          # the case is a real one
        # either every wrong frame says so in its status (the helix ends disagree),
        # or the run warns that the frames are out of order, in the provenance too
        flagged = all(st != "ok" for st in res.status[wrong])
        said = [str(w.message) for w in caught if "out of order" in str(w.message)]
        recorded = any("out of order" in t for t in res.provenance["warnings"])
        assert flagged or (said and recorded), (list(res.status), said)


def test_frames_in_order_raise_no_order_warning(short_sequence):
    sc, frames, _ = short_sequence
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        measure_sequence(sc, frames, progress=False)
    assert not [w for w in caught if "out of order" in str(w.message)]


def test_a_wrong_scale_is_blamed_and_not_the_frames_order(paper_scene):
    # camera.px_per_mm 10 % off (the paper's pair at 6 px/mm, said to be 6.6):
    # every frame is suspect for the scale (the view says so); their L_B, all
    # wrong (about 120 mm at 0 to 120 degrees, then 2.6), fell from frame to
    # frame, and the run also warned that the frames were out of order or their
    # angles wrong, which sent a new user to look at the frames
    sc = paper_scene.replace(render_px_per_mm=6.0, camera_px_per_mm=6.0,
                             twist_step_deg=40.0, twist_count=5)
    frames = np.stack([img for img, _ in synth.render_sequence(sc)])
    wrong = sc.replace(camera_px_per_mm=6.6)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = measure_sequence(wrong, frames, progress=False)
    said = [str(w.message) for w in caught]
    assert any("disagrees with the image" in t for t in said), said
    assert all("given, but the clamp separation in the image says" in st
               for st in res.status), list(res.status)
    assert not [t for t in said + list(res.provenance["warnings"]) if "out of order" in t]


def assert_measured(res, *, thetas=THETAS, R_tol=R_TOL):
    """A measurable frame set: the view is found and every frame is 'ok', with the
    contact flag, L_B (0.3 mm) and R (1 %) of the truth. A refusal fails."""
    assert not isinstance(res, MeasureError), f"refused a measurable frame: {res}"
    assert len(res) == len(thetas)
    for r, t in res:
        assert r["status"] == "ok", r["status"]
        assert bool(r["contact"]) == bool(t["contact"])
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= LB_TOL_MM, (r["L_B_mm"], t["L_B_mm"])
        if t["contact"]:
            assert abs(r["R_mm"] / t["R_mm"] - 1) <= R_tol, (r["R_mm"], t["R_mm"])


@pytest.mark.parametrize("render, R_tol", [
    # 5 % contrast with the default sensor noise at 10 px/mm: about 10 times the
    # noise per edge, R to twice the 1 % target (measured 1.1 %)
    (dict(contrast=0.05), 0.02),
    (dict(axis_offset_px=50), R_TOL),       # the axis 50 px off the image centre
    (dict(axis_tilt_deg=20.0), R_TOL),      # a tilted camera
    # front lit and tilted, at 10 px/mm: the limb model's third of a pixel per
    # edge is 1.5 % of R here (the 1 % target is for >= 15 px/mm)
    (dict(axis_tilt_deg=-8.0, lighting="front"), 0.02),
    # the whole pair in view but no clamp block drawn (clamps of the backdrop's
    # colour): the bands start at clamps the view does not see
    (dict(clamps_visible=False), R_TOL),
], ids=["contrast5", "offset50", "tilt20", "tilt-8-front-lit", "no-clamp-blocks"])
def test_measurable_hard_frames_are_measured_right(render, R_tol):
    assert_measured(measure_or_error(small_scene(**render)), R_tol=R_tol)


def test_thin_filaments_of_a_few_pixels_are_measured():
    # 2.5 px/mm: a 5.6 px diameter keeps no interior under the usual 3 px erosion
    # of the level estimate; the erosion follows the filaments' size
    raw = short_pair_raw(count=200, px_per_mm=2.5,
                         render={"px_per_mm": 2.5, "blur_px": 0.8, "seed": 3})
    assert_measured(measure_or_error(scene_from_dict(raw)))


def test_a_refusal_of_every_frame_fails_the_suite():
    # the check itself: a pipeline that refused every frame would not pass
    fake = [({"status": "no pair of straight bands", "contact": False,
              "L_B_mm": math.nan, "R_mm": math.nan}, {"contact": True})]
    with pytest.raises(AssertionError):
        assert_measured(fake, thetas=(0.0,))


def test_a_cropped_view_measures_what_it_shows_and_says_when_an_end_is_outside():
    # a close-up of the middle, clamps out of the frame: frames with both helix
    # ends in view are measured; a frame with an end outside says exactly so,
    # with L_B NaN, never a number from clamp planes it cannot see
    sc = small_scene(crop_z_mm=[10.0, 70.0], px_per_mm=20.0)
    sc = sc.replace(camera_px_per_mm=20.0)
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    assert not view.clamps_visible
    seen = set()
    for i, th in enumerate((300.0, 500.0, 1500.0)):
        img, t = synth.render_frame(sc, th, index=i + 1)
        r = measure_frame(img, view, sc, th)
        both = bool(t["top_in_view"]) and bool(t["bottom_in_view"])
        seen.add(both)
        if both:
            assert r["status"] == "ok", r["status"]
            assert abs(r["L_B_mm"] - t["L_B_mm"]) <= LB_TOL_MM
            assert abs(r["R_mm"] / t["R_mm"] - 1) <= R_TOL
        else:
            assert r["status"] == "helix end out of view"
            assert r["contact"] and math.isnan(r["L_B_mm"])
    assert seen == {True, False}        # both cases were exercised


def test_a_cropped_view_mirrors_a_bottom_end_whose_bands_overlap():
    # Near theta = 270 and 450 degrees the turned clamp's pair plane is near the
    # line of sight: the bottom straight segments overlap in projection and no
    # bottom bands can be fitted. The ends are in view, and the top bands place
    # the fixed clamp plane precisely: the bottom end is the top end's mirror
    # about L/2 (as in a full view), within its stated error, not "out of view".
    sc = small_scene(crop_z_mm=[10.0, 70.0], px_per_mm=20.0).replace(camera_px_per_mm=20.0)
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    for i, th in enumerate((270.0, 450.0)):
        img, t = synth.render_frame(sc, th, index=i + 1)
        assert t["top_in_view"] and t["bottom_in_view"]
        r = measure_frame(img, view, sc, th)
        assert "bottom_fit" not in r["stages"]          # no bottom bands were fitted
        assert r["status"] == "ok", r["status"]
        assert abs(r["L_B_mm"] - t["L_B_mm"]) <= min(LB_TOL_MM, 3 * r["L_B_err_mm"])
        assert abs(r["z_bottom_mm"] - t["z_bottom_mm"]) <= LB_TOL_MM


def test_a_cropped_view_says_when_a_bottom_end_in_view_is_not_measured():
    # The stored close-up (22 mm of the middle at 20 px/mm): at 270-300 deg the
    # top bands show for 2 mm only, too little to place the fixed clamp plane
    # for a mirror, and the bottom bands overlap in projection. The bottom end
    # is in the frame all the same: the frame says it was not measured (not
    # that it is out of view) and keeps its top end; a frame whose bottom end
    # did leave the frame says so.
    from pathlib import Path
    import h5py
    from geomtrack.measure import BOTTOM_NOT_MEASURED, OUT_OF_VIEW
    from geomtrack.scene import load_scene
    d = Path(__file__).resolve().parents[1] / "fixtures" / "cropped"
    sc = load_scene(d / "scene.toml")
    with h5py.File(d / "stack.h5") as f:
        frames = f["frames"][[0, 13, 15, 27]]
        truth = {k: f["truth"][k][[0, 13, 15, 27]] for k in ("theta_deg", "bottom_in_view",
                                                             "z_top_mm")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(frames[0], sc)
    for k in (1, 2):
        r = measure_frame(frames[k], view, sc, float(truth["theta_deg"][k]))
        assert truth["bottom_in_view"][k] and r["status"] == BOTTOM_NOT_MEASURED
        assert r["partial"] and math.isnan(r["L_B_mm"])
        # z from the view's framing (its middle row at L/2, 1 mm off here)
        assert abs(r["z_top_mm"] - truth["z_top_mm"][k]) < 1.5
    r = measure_frame(frames[3], view, sc, float(truth["theta_deg"][3]))
    assert not truth["bottom_in_view"][3] and r["status"] == OUT_OF_VIEW


def test_clutter_in_the_margins_is_never_the_pair():
    # a ruler, a cable and a label beside a textured backdrop: only the pair is
    # measured, and right
    sc = small_scene(objects=["ruler", "cable", "label"], background="texture",
                     texture_on="backdrop", texture_rms=0.08)
    assert_measured(measure_or_error(sc))


def test_a_scale_from_the_filament_width_enters_L_B_error():
    # a close-up without clamps or a given scale, its first frame twisted (the
    # bands' separation is W only at the clamp, out of view): px_per_mm is the
    # straight filaments' diameter over their stretched value, and its edge
    # model's error (both edges alike) scales every length
    import dataclasses
    from geomtrack.measure import flat_R_systematic_px, scale_systematic
    sc = small_scene(crop_z_mm=[10.0, 70.0])
    own = sc.replace(camera_px_per_mm=None, twist_start_deg=60.0)
    img0, _ = synth.render_frame(own, 60.0)
    view = find_view(img0, own)
    assert "diameter" in view.calibration["method"] and not view.shaded
    share = scale_systematic(view)
    assert share == pytest.approx(4 * flat_R_systematic_px(view) / view.diameter_px)
    given = dataclasses.replace(view, calibration={**view.calibration,
                                                   "method": "given (camera.px_per_mm)"})
    assert scale_systematic(given) == 0.0
    img, t = synth.render_frame(own, 300.0, index=1)
    r = measure_frame(img, view, own, 300.0)
    r_given = measure_frame(img, given, own, 300.0)
    assert r["status"] == "ok" and t["top_in_view"] and t["bottom_in_view"]
    assert r["L_B_err_mm"] == pytest.approx(math.hypot(r_given["L_B_err_mm"],
                                                       share * r["L_B_mm"]))
    assert abs(r["L_B_mm"] - t["L_B_mm"]) <= 3 * r["L_B_err_mm"]
    assert abs(view.px_per_mm / 10.0 - 1) <= 3 * share    # the scale is that good
