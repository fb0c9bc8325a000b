"""The sliding clamp's face in load mode (geomtrack.clamp_track through
run.measure_sequence): L_mm and contraction_mm against the rendered truth of the
load_short fixture, the 0.1 mm median target; fixed-distance results unchanged."""

from pathlib import Path

import numpy as np
import pytest

from geomtrack.results import LOAD_COLUMNS, read_result, write_result
from geomtrack.run import measure_sequence
from geomtrack.scene import load_scene
from geomtrack.synth import read_truth

ROOT = Path(__file__).resolve().parent.parent / "fixtures"
TARGET_MM = 0.1


@pytest.fixture(scope="module")
def load_run():
    folder = ROOT / "load_short"
    sc = load_scene(folder / "scene.toml")
    res = measure_sequence(sc, f"{folder / 'stack.h5'}:/frames", workers=1, progress=False)
    return sc, res, read_truth(folder / "stack.h5")


def test_sliding_clamp_distance_median_within_target(load_run):
    sc, res, truth = load_run
    assert np.all(np.isfinite(res.L_mm))
    err_L = np.abs(res.L_mm - truth["L_mm"])
    err_c = np.abs(res.contraction_mm - truth["contraction_mm"])
    assert np.median(err_L) <= TARGET_MM and np.median(err_c) <= TARGET_MM
    # the clamp really moves, by far more than the target over the run
    assert truth["contraction_mm"][-1] > 30 * TARGET_MM
    # and a fixed clamp (the first frame's face every frame) would miss it
    assert np.median(np.abs(truth["L_mm"][0] - truth["L_mm"])) > 10 * TARGET_MM
    prov = res.provenance["sliding_clamp"]
    assert prov["tracked"] and "zero twist" in prov["reference"]


def test_load_columns_round_trip(load_run, tmp_path):
    _, res, _ = load_run
    for name in ("r.h5", "r.csv"):
        write_result(res, tmp_path / name)
        back = read_result(tmp_path / name)
        for c in LOAD_COLUMNS:
            np.testing.assert_array_equal(getattr(back, c), getattr(res, c))
    assert list(back.columns())[-2:] == list(LOAD_COLUMNS)


def test_a_fixed_distance_result_has_no_load_columns():
    folder = ROOT / "sixteen_bit"
    res = measure_sequence(load_scene(folder / "scene.toml"),
                           f"{folder / 'stack.h5'}:/frames", workers=1, progress=False)
    assert res.L_mm is None and res.contraction_mm is None
    assert "sliding_clamp" not in res.provenance
    assert not set(LOAD_COLUMNS) & set(res.columns())


def test_compare_uses_the_tracked_contraction(load_run):
    from geomtrack.comparison import REF_MODEL, REF_TRUTH, compare

    sc, res, truth = load_run
    cmp = compare(res, sc, truth=truth)
    r = cmp.residual("contraction", REF_TRUTH)
    assert r.n == len(res) and r.max_abs < 0.05
    # the renderer drew the model: against the model the same
    assert cmp.residual("contraction", REF_MODEL).max_abs < 0.05


def test_each_frame_is_measured_at_its_tracked_clamp_distance(load_run):
    # the helix between a clamp that slides: L_B and R within the targets on
    # every frame measured ok, and (almost) every frame in contact measured
    sc, res, truth = load_run
    ok = (res.status == "ok") & truth["contact"].astype(bool)
    assert ok.sum() >= truth["contact"].sum() - 1
    assert np.max(np.abs(res.L_B_mm[ok] - truth["L_B_mm"][ok])) <= 0.3
    assert np.max(np.abs(res.R_mm[ok] / truth["R_mm"][ok] - 1)) <= 0.01
    assert "its tracked clamp distance" in res.provenance["sliding_clamp"]["how"]


def test_the_sliding_face_of_a_tilted_axis_is_tracked():
    # load_short with its axis tilted by 15 degrees: the columns beside the axis
    # were judged clear of the filaments on rows taken square to the image, not to
    # the face, which crosses them 16 px lower 60 px from the axis; the face was
    # lost from the third frame (4 of 13 frames ok, L 3.4 mm off). Rows are now
    # read along the face.
    import math

    from geomtrack import synth
    from geomtrack.clamp_track import track_sliding_clamp
    from geomtrack.view import find_view

    sc = load_scene(ROOT / "load_short" / "scene.toml").replace(
        render_axis_tilt_deg=15.0, twist_count=7)
    frames, truth = [], []
    for img, t in synth.render_sequence(sc):
        frames.append(img)
        truth.append(t["L_mm"])
    view = find_view(frames[0], sc)
    tr = track_sliding_clamp(np.stack(frames), view, sc, sc.angles_deg(len(frames)))
    assert np.all(np.isfinite(tr.L_mm))
    assert np.max(np.abs(tr.L_mm - np.array(truth))) <= TARGET_MM



@pytest.mark.parametrize("tilt", [0.0, 15.0])
def test_the_sliding_face_read_from_its_region_is_the_whole_frames(tilt):
    # A load-mode frame is read only about the sliding face (a region converted
    # to grey, not the whole frame); the face must be the one the whole frame
    # gives, strips, borders and the rounding of half pixels included.
    import math

    from geomtrack import synth
    from geomtrack.clamp_track import _GAP_PX, _strips, face_row_in
    from geomtrack.view import (FACE_WINDOW_DIAMETERS, FACE_WINDOW_PX, _face_row,
                                _frame_grey, find_view)

    import dataclasses

    sc = load_scene(ROOT / "load_short" / "scene.toml").replace(
        render_axis_tilt_deg=tilt, twist_count=4)
    frames = [img for img, _ in synth.render_sequence(sc)]
    view = find_view(frames[0], sc)
    # and in a frame much wider and taller than the region, so that it is cut
    # on every side (the fixture's frame is narrower than the region at 0 degrees)
    pad = ((301, 257), (233, 411))
    frames = [np.pad(a, pad, mode="edge") for a in frames]
    view = dataclasses.replace(view, axis_x_px=view.axis_x_px + pad[1][0],
                               z0_row_px=view.z0_row_px + pad[0][0],
                               zL_row_px=view.zL_row_px + pad[0][0],
                               image_shape=frames[0].shape[:2])
    b = math.tan(math.radians(view.axis_tilt_deg))
    x0, z0 = view.axis_origin
    window = max(FACE_WINDOW_DIAMETERS * view.diameter_px, FACE_WINDOW_PX)
    for img in frames[1:]:
        for guess in (view.zL_row_px - 3.0, view.zL_row_px + 0.5):
            gray = np.asarray(_frame_grey(img, view), dtype=np.float64)
            row = guess
            for gap in (_GAP_PX + window / 3, _GAP_PX):
                col = x0 + (row - z0) * b
                strips = _strips(gray, view, sc, col, row, window, gap)
                row = _face_row(gray, col, row, strips, window, view.polarity,
                                psf_sigma_px=view.psf_sigma_px, slope=b, along_axis=True)
            assert face_row_in(img, view, sc, guess) == pytest.approx(row, abs=1e-8)


def test_the_sliding_face_is_found_where_the_turned_block_is_edge_on():
    # load_short tilted by 15 degrees, twisted to 1350 degrees (the turned block
    # edge on): the strips beside the axis, read down image columns, crossed the
    # thin block's slanted side, and the ramp put the half level 16 px below the
    # face; that frame was lost. Read down along the axis they see a step.
    import math

    from geomtrack import synth
    from geomtrack.clamp_track import face_row_in
    from geomtrack.view import find_view

    sc = load_scene(ROOT / "load_short" / "scene.toml").replace(render_axis_tilt_deg=15.0)
    img0, _ = synth.render_frame(sc, 0.0)
    view = find_view(img0, sc)
    rows = {}
    for theta in (1200.0, 1350.0):
        img, t = synth.render_frame(sc, theta)
        rows[theta] = (img, t["z0_row_px"] + t["L_mm"] * t["px_per_mm"]
                       * math.cos(math.radians(t["axis_tilt_deg"])))
    img, true_row = rows[1350.0]
    found = face_row_in(img, view, sc, rows[1200.0][1])
    assert found == pytest.approx(true_row, abs=0.3)
