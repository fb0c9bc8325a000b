"""The run loop of measure_sequence: order, workers, failures, checks before work, provenance.

The per-frame measurement is replaced by a small stand-in (:data:`FAKE`) whose
answer is a known function of the frame's pixels, so each test can tell
whether the right frame reached the right row. The real measurement is
exercised by tests/test_measure.py and, end to end, by the slow test at the end.
"""

import dataclasses
import math
import tracemalloc

import cv2
import h5py
import numpy as np
import pytest

from geomtrack.frames import FrameError
from geomtrack.run import Pipeline, failed_row, measure_sequence
from geomtrack.scene import SceneError, scene_from_dict

from conftest import build_raw


# --- the stand-in measurement (module level: picklable for worker processes) --------
@dataclasses.dataclass(frozen=True)
class FakeView:
    px_per_mm: float
    calibration: dict
    level0: float


def fake_find_view(image, scene, *, px_per_mm=None, options=None):
    FIND_VIEW_CALLS.append(image.shape)
    if px_per_mm is None:
        cal = {"method": "fake self-calibration", "px_per_mm_from_W": 10.1,
               "px_per_mm_from_D": 9.9}
        px_per_mm = 10.0
    else:
        cal = {"method": "camera.px_per_mm"}
    return FakeView(px_per_mm=px_per_mm, calibration=cal, level0=float(image.mean()))


FIND_VIEW_CALLS = []


def fake_measure_frame(image, view, scene, theta_deg, *, options=None):
    """Reads the frame's mean grey level as L_B_mm; fails on chosen levels."""
    assert image.ndim == 2, "frames must reach the measurement as grey"
    level = float(image.mean())
    if level == 13:
        raise RuntimeError("a bug on this frame")
    if level == 66 and image.shape == (13, 17):  # only test_a_dying_worker's frames
        import os
        os._exit(3)  # a worker dying as in a crash of a C library
    if level == 17:
        return {"contact": False, "L_B_mm": math.nan, "R_mm": math.nan,
                "status": "no filament found", "stages": ("straight_fit",)}
    contact = theta_deg >= 30.0
    return {"contact": contact, "L_B_mm": level if contact else 0.0, "L_B_err_mm": 0.1,
            "R_mm": 1.0 + theta_deg / 1000 if contact else math.nan, "R_err_mm": 0.01,
            "pitch_mm": math.nan, "z_top_mm": level, "z_bottom_mm": 2.0, "status": "ok",
            "stages": ("helix_search",) if contact else ("straight_fit",)}


def fake_theta_c(theta_deg, contact, L_B_mm, *, L_B_err_mm=None, scene=None):
    THETA_C_INPUT.append((np.array(theta_deg), np.array(contact)))
    first = np.flatnonzero(contact)
    if not first.size:
        return math.nan, math.nan, "fake: no contact"
    return float(theta_deg[first[0]]), 0.5, "fake: first contact frame"


THETA_C_INPUT = []


def fake_radius_at(theta_deg, R_mm, at_deg=360.0):
    return float(np.interp(at_deg, theta_deg, R_mm))


FAKE = Pipeline(find_view=fake_find_view, measure_frame=fake_measure_frame,
                estimate_theta_c=fake_theta_c, radius_at=fake_radius_at,
                stages=("straight_fit", "helix_search", "pitch"))


def make_scene(*, count=None, px_per_mm=10.0, step=10.0):
    # the paper's set-up (conftest.PAPER_RAW) at this step, count and scale
    return scene_from_dict(build_raw(twist__step_deg=step, twist__count=count,
                                     camera__px_per_mm=px_per_mm))


def levels_stack(levels, shape=(24, 32)):
    return np.stack([np.full(shape, v, dtype=np.uint8) for v in levels])


@pytest.fixture(autouse=True)
def _reset():
    FIND_VIEW_CALLS.clear()
    THETA_C_INPUT.clear()


# --- rows and order -----------------------------------------------------------------
def test_rows_follow_frames_in_order_in_process():
    levels = [5, 50, 7, 90, 3, 60, 40, 20]
    res = measure_sequence(make_scene(), levels_stack(levels), pipeline=FAKE, progress=False)
    theta = 10.0 * np.arange(len(levels))
    np.testing.assert_array_equal(res.frame, np.arange(len(levels)))
    np.testing.assert_allclose(res.theta_deg, theta)
    np.testing.assert_array_equal(res.contact, theta >= 30)
    np.testing.assert_allclose(res.L_B_mm, np.where(theta >= 30, levels, 0.0))
    np.testing.assert_allclose(res.z_top_mm, levels)  # every frame, frame 0 included
    assert list(res.status) == ["ok"] * len(levels)
    assert res.theta_c_deg == 30.0 and res.theta_c_method == "fake: first contact frame"
    assert res.R_360_mm == pytest.approx(fake_radius_at(theta[3:], 1 + theta[3:] / 1000))


# Every frame to the workers (geomtrack.run._PARENT_MEASURES off): with this process
# measuring too, it measured all 33 fake frames before its worker was up, and the
# rows compared were its own. hdf5 (each worker reads its frames) is slow: its rows
# in frame order, each from its own frame, with every frame a worker's, are
# test_workers.py's test_workers_read_their_own_frames_the_parent_sends_indices;
# memory is the case of frames sent to the workers.
@pytest.mark.parametrize("kind", [pytest.param("hdf5", marks=pytest.mark.slow), "memory"])
def test_workers_give_the_same_rows_in_frame_order(tmp_path, kind, monkeypatch):
    import geomtrack.run

    # Varied levels, so a row landing in the wrong place would show.
    rng = np.random.default_rng(1)
    levels = rng.permutation(np.r_[1:12, 18:40])
    stack = levels_stack(levels)
    frames = stack
    if kind == "hdf5":
        with h5py.File(tmp_path / "s.h5", "w") as f:
            f["frames"] = stack
        frames = f"{tmp_path / 's.h5'}:/frames"
    scene = make_scene(step=3.0)
    serial = measure_sequence(scene, frames, pipeline=FAKE, progress=False)
    monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", False)
    par = measure_sequence(scene, frames, pipeline=FAKE, progress=False, workers=2)
    assert par.provenance["frames_measured_by_workers"] == len(levels)
    for name in ("theta_deg", "L_B_mm", "R_mm", "z_top_mm", "contact", "status"):
        np.testing.assert_array_equal(getattr(par, name), getattr(serial, name), err_msg=name)
    np.testing.assert_allclose(par.L_B_mm[par.contact], levels[par.contact])
    np.testing.assert_allclose(par.z_top_mm, levels)
    assert par.provenance["workers"] == 2


def test_a_video_measured_by_workers_matches_the_serial_run(tmp_path, monkeypatch):
    import geomtrack.run

    # the parent reads a video in order and sends the frames (no seeking in workers);
    # every frame to the worker, as above
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (32, 24))
    for v in [5, 50, 7, 90, 3, 60, 40, 20, 70]:
        w.write(np.full((24, 32, 3), v, np.uint8))
    w.release()
    serial = measure_sequence(make_scene(), path, pipeline=FAKE, progress=False)
    monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", False)
    par = measure_sequence(make_scene(), path, pipeline=FAKE, progress=False, workers=2)
    assert par.provenance["frames_measured_by_workers"] == 9
    np.testing.assert_array_equal(par.L_B_mm, serial.L_B_mm)
    np.testing.assert_allclose(serial.L_B_mm[3:], [90, 3, 60, 40, 20, 70], atol=3)


def test_colour_frames_are_measured_as_bt601_grey():
    rgb = np.zeros((4, 16, 16, 3), dtype=np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 50
    res = measure_sequence(make_scene(step=20.0), rgb, pipeline=FAKE, progress=False)
    expected = round(0.299 * 200 + 0.587 * 100 + 0.114 * 50)
    np.testing.assert_allclose(res.L_B_mm[res.contact], expected)


# --- per-frame failures -------------------------------------------------------------
def test_a_failing_frame_gets_its_reason_and_nans_and_the_run_goes_on():
    levels = [5, 50, 13, 90, 17, 60]
    res = measure_sequence(make_scene(), levels_stack(levels), pipeline=FAKE, progress=False)
    assert res.status[2].startswith("failed: RuntimeError: a bug on this frame")
    assert res.status[4] == "no filament found"
    for i in (2, 4):
        assert all(math.isnan(getattr(res, c)[i]) for c in ("L_B_mm", "R_mm", "L_B_err_mm"))
    assert list(res.ok) == [True, True, False, True, False, True]
    np.testing.assert_allclose(res.L_B_mm[[3, 5]], [90, 60])
    # theta_c is estimated from the frames measured ok only
    theta_in, _ = THETA_C_INPUT[-1]
    np.testing.assert_allclose(theta_in, [0, 10, 30, 50])


DOUBT = ("suspect: the filaments look 7 % wider than their stretched diameter (edges "
         "may not be the silhouette)")


def doubted_find_view(image, scene, *, px_per_mm=None, options=None):
    view = fake_find_view(image, scene, px_per_mm=px_per_mm, options=options)
    return dataclasses.replace(view, calibration={**view.calibration, "suspect": DOUBT})


def doubted_measure_frame(image, view, scene, theta_deg, *, options=None):
    # as measure_frame does: the view's doubt on every frame, a frame's own after it
    out = fake_measure_frame(image, view, scene, theta_deg, options=options)
    if out["status"] == "ok":
        own = "; the helix ends disagree by 2.00 mm (9 sigma)" if image.mean() == 60 else ""
        out["status"] = DOUBT + own
    return out


def test_a_view_doubted_as_a_whole_gives_theta_c_from_the_frames_doubted_by_it_alone():
    # the first frame's check doubts every frame alike (no frame is ok), which
    # says nothing of where contact begins: theta_c comes from the frames with
    # no doubt of their own, and its method says what they were marked
    pipe = dataclasses.replace(FAKE, find_view=doubted_find_view,
                               measure_frame=doubted_measure_frame)
    levels = [5, 50, 7, 60, 3, 90]
    res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe, progress=False)
    assert not res.ok.any()
    theta_in, _ = THETA_C_INPUT[-1]
    np.testing.assert_allclose(theta_in, [0, 10, 20, 40, 50])   # not 30: its own doubt
    assert res.theta_c_deg == 40.0
    assert res.theta_c_method.startswith("fake: first contact frame") and DOUBT in res.theta_c_method
    # a view without doubt: theta_c from the frames measured ok, as before
    res = measure_sequence(make_scene(), levels_stack(levels), pipeline=FAKE, progress=False)
    assert res.theta_c_deg == 30.0 and res.theta_c_method == "fake: first contact frame"



OFF_CENTRE = "suspect: the helix ends disagree by 4.46 mm (41 sigma); is the frame's angle right?"


def off_centre_measure_frame(image, view, scene, theta_deg, *, options=None):
    # frames in contact measure both helix ends and find the helix off L/2 where
    # their level says so (level 60 after a doubt of its own, as a view's doubt
    # comes first); level 90's bottom end is the top end's mirror about L/2, so
    # it cannot tell
    out = fake_measure_frame(image, view, scene, theta_deg, options=options)
    if out["contact"]:
        level = float(image.mean())
        out["bottom_mirrored"] = level == 90
        if level in (50, 70):
            out["status"] = OFF_CENTRE
        elif level == 60:
            out["status"] = DOUBT + "; " + OFF_CENTRE[len("suspect: "):]
    return out


def test_a_mirrored_end_is_suspect_where_most_frames_with_both_ends_find_the_helix_off_centre():
    # a clamp face found at its cast shadow shifts every z: the frames that
    # measure both ends see the helix off L/2 and are suspect, and the one frame
    # whose bottom end is the mirror of its top end about L/2 carries the same
    # shift unseen, so it must not stay ok
    pipe = dataclasses.replace(FAKE, measure_frame=off_centre_measure_frame)
    res = measure_sequence(make_scene(), levels_stack([5, 9, 11, 50, 60, 70, 90, 80]),
                           pipeline=pipe, progress=False)
    assert list(res.status[:3]) == ["ok"] * 3              # before contact: nothing to mirror
    assert res.status[3] == res.status[5] == OFF_CENTRE
    assert res.status[6].startswith("suspect: the bottom end is the top end's mirror about L/2")
    assert "3 of 4 frames with both ends measured" in res.status[6]
    assert res.status[7] == "ok"                           # both ends measured, centred
    assert res.calibration["suspect_mirrored_ends"] == res.status[6]
    # one frame of four off centre is that frame's doubt, not the clamps', and
    # so is one frame of one: the mirrored frame stays ok
    for levels in ([5, 9, 11, 50, 80, 80, 90, 80], [5, 9, 11, 50, 90]):
        res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe,
                               progress=False)
        assert res.status[levels.index(90)] == "ok"
        assert "suspect_mirrored_ends" not in res.calibration

@dataclasses.dataclass(frozen=True)
class ClampedFakeView(FakeView):
    clamps_visible: bool = True
    diameter_px: float = 20.0         # 1 mm radius at the fake's 10 px/mm


def clamped_find_view(image, scene, *, px_per_mm=None, options=None):
    v = fake_find_view(image, scene, px_per_mm=px_per_mm, options=options)
    cal = dict(v.calibration, **CENTRE_OFFSET.get("view_calibration", {}))
    return ClampedFakeView(px_per_mm=v.px_per_mm, calibration=cal, level0=v.level0)


#: Where the fake frames' helix middle lies from the clamps' middle (mm): as when a
#: clamp face is found at its cast shadow (every z moves by half its error).
CENTRE_OFFSET = {"mm": 0.0, "R_band_mm": 1.0, "per_level": {}}


def offset_ends_measure_frame(image, view, scene, theta_deg, *, options=None):
    # the frame's level is its true L_B; both end fits carry the offset, a
    # little scatter of their own and errors of 0.05 mm; level 90's bottom end
    # is not fitted (the bottom bands overlap), as a frame at 270 degrees
    out = fake_measure_frame(image, view, scene, theta_deg, options=options)
    out["R_band_mm"] = CENTRE_OFFSET["R_band_mm"]
    if out["contact"]:
        _offset_ends(out, scene, float(image.mean()))
    # the view's doubt first, as measure_frame puts it
    doubt = view.calibration.get("suspect")
    if doubt:
        out["status"] = doubt if out["status"] == "ok" else f"{doubt}; {out['status'][9:]}"
    return out


def _offset_ends(out, scene, level):
    L = scene.clamps.distance_mm
    c = CENTRE_OFFSET["mm"] + CENTRE_OFFSET["per_level"].get(int(level), 0.0)
    noise = 0.02 if int(level) % 2 else -0.02
    z_t = L / 2 - level / 2 + c + noise
    z_b = math.nan if level == 90 else L / 2 + level / 2 + c + noise / 2
    gap = abs((L / 2 - z_t) - (z_b - L / 2))
    disagree = gap / math.sqrt(2 * 0.05 ** 2) > 5
    # as measure_frame combines them: ends that disagree leave the more precise
    # (here the top) end's mirror
    LB = 2 * (L / 2 - z_t) if (math.isnan(z_b) or disagree) else z_b - z_t
    out.update(L_B_mm=LB, L_B_err_mm=0.1 if math.isnan(z_b) else max(0.07, gap / 2) * 2,
               z_top_mm=z_t, z_bottom_mm=L - z_t if math.isnan(z_b) else z_b,
               bottom_mirrored=math.isnan(z_b), ends=(z_t, 0.05, z_b, math.inf if math.isnan(z_b) else 0.05),
               status=(f"suspect: the helix ends disagree by {gap:.2f} mm (57 sigma); is the "
                       "frame's angle right?" if disagree else "ok"))


@pytest.mark.parametrize("offset", [2.0, -0.8])
def test_frames_that_put_the_helix_off_the_clamps_middle_are_measured_about_its_own(offset):
    # A clamp face found at its cast shadow moves the clamps' middle: every frame
    # that measures both ends finds the helix off it by as much, and the frame
    # whose bottom end is the top end's mirror carries the error twice, unseen.
    # The helix is centred between the clamps, so its middle measured on the
    # frames is where the clamps' middle is: about it the ends agree, L_B is
    # the two ends' distance, and the mirrored end is mirrored about it.
    pipe = dataclasses.replace(FAKE, find_view=clamped_find_view,
                               measure_frame=offset_ends_measure_frame)
    levels = [5, 9, 11, 40, 51, 60, 73, 90, 100]
    CENTRE_OFFSET["mm"] = offset
    try:
        with pytest.warns(UserWarning, match="frames with both helix ends measured put the helix's "
                                             "middle [-+][.0-9]+ \\+- [.0-9]+ mm from the clamps' middle"):
            res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe,
                                   progress=False)
    finally:
        CENTRE_OFFSET["mm"] = 0.0
    assert list(res.status) == ["ok"] * len(levels)
    contact = res.contact
    true = np.array(levels, float)[contact]
    # two ends apart: exact up to their own scatter; the mirrored one within its error
    np.testing.assert_allclose(res.L_B_mm[contact], true, atol=0.05)
    i90 = levels.index(90)
    assert abs(res.L_B_mm[i90] - 90) <= 2 * res.L_B_err_mm[i90]
    centre = res.calibration["helix_ends"]
    assert abs(centre["offset_mm"] - offset) <= 0.03
    assert centre["moved"] and centre["frames_with_both_ends"] == 5
    # the z of each end from the fixed clamp, the clamps' middle being the helix's
    L = make_scene().clamps.distance_mm
    np.testing.assert_allclose(res.z_top_mm[contact], L / 2 - true / 2, atol=0.05)
    # centred frames: nothing to do, the ends as they were
    res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe, progress=False)
    assert list(res.status) == ["ok"] * len(levels) and "helix_ends" not in res.calibration
    np.testing.assert_allclose(res.L_B_mm[contact], true, atol=0.05)
    # a doubt of the whole run (the first frame's bands 20 % wider than the view's
    # fit of them) stays every frame's, those whose ends agree about the helix's
    # middle too
    CENTRE_OFFSET.update(mm=offset, R_band_mm=1.2)
    try:
        with pytest.warns(UserWarning, match="helix's middle"):
            res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe,
                                   progress=False)
    finally:
        CENTRE_OFFSET.update(mm=0.0, R_band_mm=1.0)
    assert all(s.startswith("suspect: the first frame's straight bands are 20 % wider")
               for s in res.status)
    np.testing.assert_allclose(res.L_B_mm[contact], true, atol=0.05)


def test_ends_that_disagree_no_more_than_the_other_frames_do_are_not_doubted_for_it():
    # Each frame's two ends moved alike by a few tenths of a mm, differently from
    # frame to frame, about a middle that is the clamps' (as where a shading is
    # found a little differently per frame): every frame's ends disagree by 8
    # sigma of their own errors, but by no more than the frames' middles
    # scatter, which the sequence measures. One frame whose ends are 6 mm apart
    # about the middle stays doubted. The L_B that rests on the middle (the more
    # precise end of two that disagree, a mirrored end) carries the scatter.
    pipe = dataclasses.replace(FAKE, find_view=clamped_find_view,
                               measure_frame=offset_ends_measure_frame)
    levels = [5, 9, 11, 40, 51, 60, 73, 90, 100, 110, 121, 130]
    moves = {40: 0.3, 51: -0.3, 60: 0.25, 73: -0.25, 100: 0.28, 110: -0.28, 121: 0.0,
             130: 3.0}
    CENTRE_OFFSET["per_level"] = moves
    try:
        res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe,
                               progress=False)
    finally:
        CENTRE_OFFSET["per_level"] = {}
    st = dict(zip(levels, res.status))
    assert st[130].startswith("suspect: the helix ends disagree by 5.97 mm")
    assert all(st[v] == "ok" for v in levels if v != 130)
    ends = res.calibration["helix_ends"]
    assert not ends["moved"] and 0.15 <= ends["middle_scatter_mm"] <= 0.5
    for v in (40, 51, 60, 73, 90, 100, 110, 121):
        i = levels.index(v)
        assert abs(res.L_B_mm[i] - v) <= 2 * res.L_B_err_mm[i]
    # the mirrored frame's error, 0.1 mm of its own, now holds the middle's scatter
    assert res.L_B_err_mm[levels.index(90)] >= 2 * ends["middle_scatter_mm"]
    # the frame whose ends agree about the middle: their distance, its own error
    assert abs(res.L_B_mm[levels.index(121)] - 121) <= 0.05


def test_a_view_doubted_as_a_whole_keeps_its_doubt_and_gets_the_frames_own_about_the_helix():
    # every frame carries the view's doubt first; about the helix's own middle
    # (1.5 mm off the clamps') the frames whose ends agree keep that doubt alone,
    # and the one whose ends were centred on the clamps' middle, 3 mm apart about
    # the helix's, gets its own after it
    pipe = dataclasses.replace(FAKE, find_view=clamped_find_view,
                               measure_frame=offset_ends_measure_frame)
    levels = [5, 9, 11, 40, 51, 60, 73, 90, 100, 130]
    CENTRE_OFFSET.update(mm=1.5, per_level={130: -1.5}, view_calibration={"suspect": DOUBT})
    try:
        with pytest.warns(UserWarning, match="helix's middle"):
            res = measure_sequence(make_scene(), levels_stack(levels), pipeline=pipe,
                                   progress=False)
    finally:
        CENTRE_OFFSET.update(mm=0.0, per_level={}, view_calibration={})
    st = dict(zip(levels, res.status))
    assert st[130].startswith(DOUBT + "; the helix ends disagree by 3.0")
    assert all(st[v] == DOUBT for v in levels if v != 130)
    assert abs(res.calibration["helix_ends"]["offset_mm"] - 1.5) <= 0.03


def test_an_end_mirrored_beyond_the_helix_middle_is_doubted_not_given_a_negative_length():
    # about the helix's middle (1 mm below the clamps' one, from four frames with
    # both ends) a mirrored frame whose top end lies 0.2 mm below that middle has
    # no helix: it keeps its numbers and is doubted for it
    from geomtrack.run import _about_helix_centre

    L = 172.0
    ends = np.array([[L / 2 - h / 2 + 1.0, 0.05, L / 2 + h / 2 + 1.0, 0.05] for h in (10, 20, 30, 40)]
                    + [[L / 2 + 1.2, 0.05, math.nan, math.inf]])
    contact = np.ones(5, bool)
    status = np.array(["suspect: the helix ends disagree by 2.00 mm (28 sigma); is the "
                       "frame's angle right?"] * 4 + ["ok"], dtype=object)
    cols = {k: np.array([8.0, 18.0, 28.0, 38.0, 2 * (L / 2 - ends[4, 0])]) for k in ("L_B_mm",)}
    cols.update(L_B_err_mm=np.full(5, 0.1), z_top_mm=ends[:, 0].copy(),
                z_bottom_mm=np.where(np.isfinite(ends[:, 2]), ends[:, 2], L - ends[:, 0]))
    st, out, rec = _about_helix_centre(status, contact, ends, cols, np.arange(5) * 30.0 + 200,
                                       L=L, scale=0.0)
    assert rec["moved"] and abs(rec["offset_mm"] - 1.0) < 1e-9
    assert list(st[:4]) == ["ok"] * 4
    np.testing.assert_allclose(out["L_B_mm"][:4], [10, 20, 30, 40])
    assert st[4].startswith("suspect: about the helix's middle its ends leave no helix")
    assert out["L_B_mm"][4] == cols["L_B_mm"][4]


def test_frames_repeated_at_a_few_angles_count_once_and_a_micron_moves_no_middle():
    # 400 frames at four angles (a camera holding each angle for 100 frames, as
    # bench_measure's memory run): their middles lie a micron or two off the
    # clamps', a hundredth of each frame's error of it. Counted frame by frame
    # the offset was "significant" (its error shrunk by sqrt(400)), the middle was
    # moved by 1.2 um and the frames at one angle doubted at 5 sigma.
    from geomtrack.run import _about_helix_centre

    L, n = 172.0, 400
    angles = np.repeat([200.0, 400.0, 900.0, 1500.0], n // 4)
    offset = np.repeat([-0.0012, -0.0012, 0.0, -0.0025], n // 4)
    h = np.repeat([1.3, 10.0, 26.2, 39.1], n // 4)
    ends = np.column_stack([L / 2 - h + offset, np.full(n, 0.004), L / 2 + h + offset,
                            np.full(n, 0.004)])
    status = np.array(["ok"] * n, dtype=object)
    cols = {"L_B_mm": 2 * h, "L_B_err_mm": np.full(n, 0.004), "z_top_mm": ends[:, 0].copy(),
            "z_bottom_mm": ends[:, 2].copy()}
    st, out, rec = _about_helix_centre(status, np.ones(n, bool), ends, cols, angles, L=L,
                                       scale=0.0)
    assert rec is None and list(st) == ["ok"] * n
    # the same middles 0.5 mm off: moved, from four angles
    ends[:, [0, 2]] += 0.5
    st, out, rec = _about_helix_centre(status, np.ones(n, bool), ends, cols, angles, L=L,
                                       scale=0.0)
    assert rec["moved"] and rec["angles_with_both_ends"] == 4 and rec["frames_with_both_ends"] == n
    assert abs(rec["offset_mm"] - 0.4994) < 0.001


def test_an_unreadable_file_is_a_status_not_a_crash(tmp_path):
    for i, v in enumerate([5, 50, 60, 70]):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((20, 30), v, np.uint8))
    (tmp_path / "f2.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    for workers in (1, 2):
        res = measure_sequence(make_scene(), tmp_path, pipeline=FAKE, progress=False,
                               workers=workers)
        assert res.status[2].startswith("unreadable:") and "f2.png" in res.status[2]
        assert list(res.ok) == [True, True, False, True]
        assert math.isnan(res.L_B_mm[2]) and res.L_B_mm[3] == 70


def test_a_dying_worker_is_a_clear_error_not_a_hang(monkeypatch):
    import geomtrack.run

    # every frame to a worker: measured here while the workers start, the frame
    # that kills its process would kill the test's
    monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", False)
    with pytest.raises(RuntimeError, match="a worker process died while measuring frame"):
        measure_sequence(make_scene(), levels_stack([5, 50, 7, 66, 3, 60], shape=(13, 17)),
                         pipeline=FAKE, progress=False, workers=2)


def partial_measure_frame(image, view, scene, theta_deg, *, options=None):
    # frames of level 60 are a close-up's partial answer, of level 70 a failure
    # that came back with numbers anyway
    out = fake_measure_frame(image, view, scene, theta_deg, options=options)
    if image.mean() in (60, 70):
        out.update(L_B_mm=math.nan, R_mm=1.2, z_top_mm=80.5, status="helix end out of view",
                   partial=bool(image.mean() == 60))
    return out


def test_a_partial_frame_keeps_what_it_shows_and_a_failed_one_nothing():
    pipe = dataclasses.replace(FAKE, measure_frame=partial_measure_frame)
    res = measure_sequence(make_scene(), levels_stack([5, 50, 60, 70]), pipeline=pipe,
                           progress=False)
    assert res.z_top_mm[2] == 80.5 and res.R_mm[2] == 1.2 and math.isnan(res.L_B_mm[2])
    # the same numbers without the partial mark are not trusted
    assert math.isnan(res.z_top_mm[3]) and math.isnan(res.R_mm[3])
    assert list(res.status[2:]) == ["helix end out of view"] * 2


def test_failed_row_has_every_column_nan():
    row = failed_row("why")
    assert row["status"] == "why" and row["contact"] is False
    assert all(math.isnan(v) for k, v in row.items() if k.endswith("_mm"))


# --- errors before any work ---------------------------------------------------------
def test_count_mismatch_is_an_error_before_any_work():
    with pytest.raises(SceneError, match=r"twist.count = 5 but the sequence has 4 frames"):
        measure_sequence(make_scene(count=5), levels_stack([1, 2, 3, 4]), pipeline=FAKE,
                         progress=False)
    assert FIND_VIEW_CALLS == []


def test_angles_csv_mismatch_is_an_error_before_any_work(tmp_path):
    (tmp_path / "angles.csv").write_text("0\n5\n10\n")
    (tmp_path / "scene.toml").write_text(
        '[filament]\nradius_mm = 1.27\nrelaxed_length_mm = 150.9\nshear_modulus_MPa = 1.43\n'
        '[clamps]\nseparation_mm = 40.0\ndistance_mm = 172.0\n'
        '[twist]\nangles_csv = "angles.csv"\n')
    from geomtrack.scene import load_scene
    with pytest.raises(SceneError, match="lists 3 angles but the sequence has 4 frames"):
        measure_sequence(load_scene(tmp_path / "scene.toml"), levels_stack([1, 2, 3, 4]),
                         pipeline=FAKE, progress=False)
    assert FIND_VIEW_CALLS == []


def test_mixed_frame_sizes_are_an_error_before_any_work(tmp_path):
    for i in range(5):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.zeros((20, 30) if i != 3 else (21, 30),
                                                          np.uint8))
    with pytest.raises(FrameError, match=r"frame 3 \(f3.png\) is 21 x 30 px .* frame 0 "
                                         r"\(f0.png\) is 20 x 30 px"):
        measure_sequence(make_scene(), tmp_path, pipeline=FAKE, progress=False)
    assert FIND_VIEW_CALLS == []


def test_an_empty_folder_is_an_error(tmp_path):
    with pytest.raises(FrameError, match="no frames"):
        measure_sequence(make_scene(), tmp_path, pipeline=FAKE, progress=False)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_bad_worker_count_is_refused(workers):
    with pytest.raises(ValueError, match="workers"):
        measure_sequence(make_scene(), levels_stack([1]), pipeline=FAKE, workers=workers)


# --- provenance and skipped stages ---------------------------------------------------
def test_theta_c_gets_the_measured_radius_when_it_asks_for_it():
    seen = {}

    def theta_c_with_R(theta_deg, contact, L_B_mm, *, L_B_err_mm=None, scene=None,
                       R_mm=None):
        seen["R_mm"] = np.array(R_mm)
        return 1.0, 0.1, "with R"

    pipe = dataclasses.replace(FAKE, estimate_theta_c=theta_c_with_R)
    res = measure_sequence(make_scene(), levels_stack([5, 50, 13, 90, 60]), pipeline=pipe,
                           progress=False)
    assert res.theta_c_method == "with R"
    np.testing.assert_array_equal(seen["R_mm"], res.R_mm[res.ok])  # ok frames only


def test_provenance_records_scene_frames_options_and_calibration():
    scene = make_scene()
    opts = FakeView(px_per_mm=1.0, calibration={}, level0=0.0)  # any frozen dataclass
    res = measure_sequence(scene, levels_stack([5, 50, 60, 70]), pipeline=FAKE,
                           progress=False, options=opts)
    p = res.provenance
    import geomtrack
    assert p["geomtrack_version"] == geomtrack.__version__
    assert p["scene"] == scene.to_dict()
    assert "4 frames in memory" in p["frames"]
    assert p["options"]["type"] == "FakeView" and p["options"]["px_per_mm"] == 1.0
    assert p["calibration"] == {"method": "camera.px_per_mm"} == res.calibration
    assert res.px_per_mm == 10.0
    assert p["n_ok"] == 4 and p["stages_run"] == {"straight_fit": 3, "helix_search": 1}


def test_stages_skipped_lists_calibration_when_the_scale_is_given():
    res = measure_sequence(make_scene(), levels_stack([1, 2]), pipeline=FAKE, progress=False)
    # all frames before contact: no helix search, and no pitch stage ever
    assert res.stages_skipped == ("calibration", "helix_search", "pitch")
    assert list(res.stages) == ["straight_fit", "straight_fit"]


def test_a_calibration_warning_reaches_the_caller_and_the_provenance():
    def warning_view(image, scene, *, px_per_mm=None, options=None):
        import warnings
        warnings.warn("the two scale estimates disagree by 3 %", UserWarning)
        return fake_find_view(image, scene, px_per_mm=px_per_mm, options=options)

    pipe = dataclasses.replace(FAKE, find_view=warning_view)
    with pytest.warns(UserWarning, match="disagree by 3 %"):
        res = measure_sequence(make_scene(px_per_mm=None), levels_stack([1, 2]),
                               pipeline=pipe, progress=False)
    assert res.provenance["warnings"] == ["the two scale estimates disagree by 3 %"]


def test_calibration_runs_without_a_scale():
    res = measure_sequence(make_scene(px_per_mm=None), levels_stack([1, 2, 3, 4, 5]),
                           pipeline=FAKE, progress=False)
    assert "calibration" not in res.stages_skipped
    assert res.calibration["method"] == "fake self-calibration" and res.px_per_mm == 10.0


# --- memory ------------------------------------------------------------------------
def _peak_run_bytes(path, n):
    tracemalloc.start()
    try:
        measure_sequence(make_scene(step=360.0 / n), f"{path}:/frames", pipeline=FAKE,
                         progress=False)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_memory_does_not_grow_with_the_number_of_frames(tmp_path):
    shape = (200, 250)  # 50 kB per frame
    frame_bytes = shape[0] * shape[1]
    peaks = {}
    for n in (20, 400):
        with h5py.File(tmp_path / f"s{n}.h5", "w") as f:
            ds = f.create_dataset("frames", (n, *shape), dtype=np.uint8, chunks=(1, *shape))
            for i in range(n):
                ds[i] = (i * 7) % 251
        peaks[n] = _peak_run_bytes(tmp_path / f"s{n}.h5", n)
    # 380 more frames (19 MB) must add no more than the per-frame columns and a few frames.
    assert peaks[400] - peaks[20] < 5 * frame_bytes, peaks


# --- end to end with the real measurement, on a rendered sequence ----------------------
@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    from importlib.resources import files

    from geomtrack.scene import load_scene
    from geomtrack.synth import render_frame

    scene = load_scene(files("geomtrack") / "data" / "paper.toml")
    # 0 to 225 deg in 45-degree steps: four frames apart, two in contact (theta_c
    # is 173 deg), three for each of two workers
    scene = scene.replace(render_px_per_mm=8.0, camera_px_per_mm=8.0, twist_step_deg=45.0,
                          twist_count=6, render_supersample=2)
    frames, truth = zip(*(render_frame(scene, th, index=k)
                          for k, th in enumerate(scene.angles_deg())))
    path = tmp_path_factory.mktemp("rendered") / "stack.h5"
    with h5py.File(path, "w") as f:
        f["frames"] = np.stack(frames)
    return scene, f"{path}:/frames", frames, truth


def test_real_measurement_rows_equal_direct_calls_in_any_worker_count(rendered, monkeypatch):
    import geomtrack.run
    from geomtrack.measure import measure_frame
    from geomtrack.run import default_pipeline

    scene, spec, frames, truth = rendered
    pipe = default_pipeline()
    opts = pipe.default_options()
    res1 = measure_sequence(scene, spec, progress=False)
    # every frame to the workers: this process alone measured them all before one was up
    monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", False)
    res2 = measure_sequence(scene, spec, progress=False, workers=2)
    assert res2.provenance["frames_measured_by_workers"] == len(frames)
    view = pipe.find_view(frames[0], scene, px_per_mm=scene.camera.px_per_mm, options=opts)
    for i, img in enumerate(frames):
        row = measure_frame(img, view, scene, float(scene.angles_deg()[i]), options=opts)
        for res in (res1, res2):
            assert res.status[i] == row["status"]
            if row["status"] == "ok":
                assert res.contact[i] == bool(row["contact"])
                np.testing.assert_allclose(res.L_B_mm[i], row["L_B_mm"])
                np.testing.assert_allclose(res.R_mm[i], row["R_mm"])
    assert res1.px_per_mm == 8.0 and "calibration" in res1.stages_skipped
    # theta_c must fall between the last frame out of contact and the first in contact
    th = np.array([t["theta_deg"] for t in truth])
    c = np.array([t["contact"] for t in truth], dtype=bool)
    assert th[~c].max() - 45 <= res1.theta_c_deg <= th[c].min() + 45, res1.theta_c_deg
