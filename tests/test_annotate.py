"""geomtrack.annotate and ``geomtrack annotate``: what is drawn lies where the truth is.

A small tilted, off-centre sequence is rendered and measured once; the drawn lines
are checked against the renderer's own camera (axis) and truth (helix ends), both
as geometry and as coloured pixels of the PNG.
"""

import math

import cv2
import h5py
import numpy as np
import pytest

from geomtrack import synth
from geomtrack.annotate import (COLOURS, AnnotateError, annotate, annotate_frames,
                                default_frames, frame_file_name, overlay, parse_frame_list,
                                result_row, scene_from_result, sheet_frames,
                                view_from_result)
from geomtrack.cli import main
from geomtrack.results import read_result, write_result
from geomtrack.run import measure_sequence
from geomtrack.scene import scene_from_dict
from geomtrack.view import find_view

from conftest import short_pair_raw, toml_text

STEP = 40.0
COUNT = 14


def _raw():
    return short_pair_raw(step_deg=STEP, count=COUNT, px_per_mm=10.0,
                          render={"px_per_mm": 10.0, "blur_px": 0.8, "seed": 3,
                                  "axis_tilt_deg": 2.5, "axis_offset_px": 5.5, "supersample": 2})


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The rendered stack, its truth, the measured result and their files."""
    root = tmp_path_factory.mktemp("annotate")
    scene = scene_from_dict(_raw())
    (root / "scene.toml").write_text(toml_text(_raw()))
    frames, truth = zip(*(synth.render_frame(scene, th, index=k)
                          for k, th in enumerate(scene.angles_deg())))
    stack = root / "stack.h5"
    with h5py.File(stack, "w") as f:
        f["frames"] = np.stack(frames)
    spec = f"{stack}:/frames"
    result = measure_sequence(scene, spec, progress=False)
    write_result(result, root / "r.h5")
    return {"root": root, "scene": scene, "frames": frames, "truth": truth, "spec": spec,
            "result": result, "path": root / "r.h5"}


def _true_col(t, row):
    """Column of the true axis at an image row (the renderer's camera)."""
    tilt = math.radians(t["axis_tilt_deg"])
    mid = 0.5 * (t["z0_row_px"] + t["zL_row_px"])
    return t["axis_x_px"] + (row - mid) * math.tan(tilt)


def _true_row(t, z_mm, scene):
    L, ppm = scene.clamps.distance_mm, t["px_per_mm"]
    mid = 0.5 * (t["z0_row_px"] + t["zL_row_px"])
    return mid + (z_mm - L / 2) * ppm * math.cos(math.radians(t["axis_tilt_deg"]))


def _line_centre(score_row):
    """Column of a drawn line's centre on one row: the centroid of its coloured pixels
    around the most coloured one (a line 2 px thick has no single brightest pixel)."""
    k = int(np.argmax(score_row))
    lo, hi = max(k - 3, 0), min(k + 4, score_row.size)
    w = np.clip(score_row[lo:hi].astype(float), 0, None)
    return float(np.sum(w * np.arange(lo, hi)) / np.sum(w))


def test_the_result_file_keeps_the_view_it_was_measured_with(case, tmp_path):
    scene, frames, res = case["scene"], case["frames"], case["result"]
    direct = find_view(frames[0], scene)
    for path in (case["path"], tmp_path / "r.csv"):
        if path.suffix == ".csv":
            write_result(res, path)
        v = view_from_result(read_result(path))
        assert v.axis_x_px == direct.axis_x_px and v.axis_tilt_deg == direct.axis_tilt_deg
        assert (v.z0_row_px, v.zL_row_px) == (direct.z0_row_px, direct.zL_row_px)
        assert tuple(v.image_shape) == frames[0].shape[:2]
        assert v.clamps_visible is True and v.px_per_mm == 10.0
    assert scene_from_result(res).clamps == scene.clamps


def test_drawn_axis_passes_within_a_pixel_of_the_true_axis(case):
    res, scene = case["result"], case["scene"]
    view = view_from_result(res)
    k = COUNT - 1
    t = case["truth"][k]
    ov = overlay(result_row(res, k), view, scene)
    # the geometry: both ends of the drawn axis on the true one
    for col, row in ov.axis:
        assert abs(col - _true_col(t, row)) < 1.0
    assert ov.axis[0, 1] == pytest.approx(t["z0_row_px"], abs=1.0)
    assert ov.axis[1, 1] == pytest.approx(t["zL_row_px"], abs=1.0)
    # the pixels: on every row between the clamps away from the corner box and the
    # helix ends, the most axis-coloured pixel (blue, no red) is within 1 px of it
    rgb = annotate(case["frames"][k], result_row(res, k), view, scene)
    assert rgb.shape == case["frames"][k].shape[:2] + (3,) and rgb.dtype == np.uint8
    score = rgb[:, :, 2].astype(int) - rgb[:, :, 0].astype(int)
    ends = [e["row"] for e in ov.ends]
    rows = [r for r in range(int(t["z0_row_px"]) + 150, int(t["zL_row_px"]) - 5)
            if min(abs(r - e) for e in ends) > 6]
    assert len(rows) > 400
    off = [abs(_line_centre(score[r]) - _true_col(t, r)) for r in rows]
    assert max(off) <= 1.0, max(off)


def test_drawn_helix_ends_lie_at_the_truth_rows_within_the_error(case):
    res, scene = case["result"], case["scene"]
    view = view_from_result(res)
    ppm = scene.camera.px_per_mm
    checked = 0
    for k in range(COUNT):
        t = case["truth"][k]
        if not (t["contact"] and res.status[k] == "ok" and res.contact[k]):
            continue
        row = result_row(res, k)
        ov = overlay(row, view, scene)
        rgb = annotate(case["frames"][k], row, view, scene)
        magenta = ((rgb[:, :, 0] > 150) & (rgb[:, :, 2] > 150) & (rgb[:, :, 1] < 110))
        for e, z_true in zip(ov.ends, (t["z_top_mm"], t["z_bottom_mm"])):
            bound = e["err_mm"] * ppm + 1.0
            r_true = _true_row(t, z_true, scene)
            assert abs(e["row"] - r_true) <= bound, (k, e["name"], e["row"], r_true)
            # and a magenta bar crosses the axis column on such a row
            c = int(round(_true_col(t, r_true)))
            lo, hi = int(math.floor(r_true - bound)), int(math.ceil(r_true + bound))
            assert magenta[lo:hi + 1, c - 2:c + 3].any(), (k, e["name"])
            checked += 1
    assert checked >= 10


def test_a_frame_not_ok_shows_its_status_and_no_numbers(case):
    res, scene = case["result"], case["scene"]
    view = view_from_result(res)
    row = dict(result_row(res, COUNT - 1), status="failed: MeasureError: no bands")
    ov = overlay(row, view, scene)
    assert not ov.ok and not ov.ends and not ov.envelope and not ov.band_edges
    text = " ".join(ov.lines)
    assert "failed: MeasureError: no bands" in text
    assert "L_B" not in text and "R =" not in text and "+-" not in text
    good = overlay(result_row(res, COUNT - 1), view, scene)
    assert good.ok and len(good.ends) == 2 and len(good.envelope) == 2
    assert any(f"{res.L_B_mm[-1]:.3f}" in line for line in good.lines)


def test_a_large_frame_is_reduced_and_drawn_at_the_same_place(case):
    res, scene = case["result"], case["scene"]
    from dataclasses import replace

    k = COUNT - 1
    t = case["truth"][k]
    view = view_from_result(res)
    big = cv2.resize(case["frames"][k], None, fx=3, fy=3, interpolation=cv2.INTER_LINEAR)
    # the same view three times larger: pixel centres map as (x + 0.5) * 3 - 0.5
    s = lambda x: (x + 0.5) * 3 - 0.5  # noqa: E731
    v3 = replace(view, axis_x_px=s(view.axis_x_px), z0_row_px=s(view.z0_row_px),
                 zL_row_px=s(view.zL_row_px), px_per_mm=3 * view.px_per_mm,
                 image_shape=big.shape[:2])
    rgb = annotate(big, result_row(res, k), v3, scene, max_side=2000)
    assert max(rgb.shape[:2]) <= 2000 and max(big.shape) > 2000
    f = rgb.shape[1] / big.shape[1]
    score = rgb[:, :, 2].astype(int) - rgb[:, :, 0].astype(int)
    r0 = s(t["z0_row_px"])
    for r_big in np.linspace(r0 + 450, s(t["z0_row_px"]) + 1200, 6):
        r = int(round((r_big + 0.5) * f - 0.5))
        true = (s(_true_col(t, (r + 0.5) / f / 3 - 0.5)) + 0.5) * f - 0.5
        assert abs(_line_centre(score[r]) - true) <= 1.0


def test_sheet_frames_pick_the_named_frames():
    theta = np.arange(0.0, 400.0, 20.0)
    contact = theta >= 170
    ok = np.ones(theta.size, bool)
    res = np.where(contact, 0.01, np.nan)
    res[15] = -0.5
    picks = dict(sheet_frames(theta, contact, ok, 173.0, res))
    assert len(picks) == 6
    assert picks[8] == "before contact"          # 160 deg, the last before 173
    assert picks[9] == "near theta_c"            # 180 deg
    assert picks[19] == "last frame"
    assert picks[15] == "worst L_B residual"
    ok[15] = False                               # a frame not ok is not the worst
    assert dict(sheet_frames(theta, contact, ok, 173.0, res)).get(15) != "worst L_B residual"


def test_default_frames_hold_first_last_and_theta_c(case):
    res = case["result"]
    idx = default_frames(res)
    assert len(idx) == 8 and idx == tuple(sorted(set(idx)))
    first_in = int(np.flatnonzero(res.theta_deg >= res.theta_c_deg)[0])
    assert {0, COUNT - 1, first_in, first_in - 1} <= set(idx)


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("which, expected", [
    (["--frames", "0,4,13"], [0, 4, 13]),
    (["--frames", "13,4,4"], [4, 13]),
    (["--every", "5"], [0, 5, 10]),
    ([], None),
])
def test_cli_writes_one_png_per_chosen_frame(case, tmp_path, capsys, which, expected):
    out = tmp_path / "ann"
    code, stdout, stderr = _run(["annotate", case["path"], case["spec"], "--out", out, *which],
                                capsys)
    assert code == 0, stderr
    if expected is None:
        expected = list(default_frames(case["result"]))
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert names == [frame_file_name(i, COUNT) for i in expected]
    assert names[0].startswith("frame_000")
    for name in names:
        img = cv2.imread(str(out / name))
        assert img.shape == case["frames"][0].shape[:2] + (3,)
    assert f"annotated {len(expected)} frames" in stdout
    # again: refused without --force, replaced with it
    code, _, err = _run(["annotate", case["path"], case["spec"], "--out", out, *which], capsys)
    assert code == 2 and "exists" in err
    code, _, err = _run(["annotate", case["path"], case["spec"], "--out", out, "--force",
                         *which], capsys)
    assert code == 0, err


def _bad_inputs(case, tmp_path):
    small = tmp_path / "small.h5"
    with h5py.File(small, "w") as f:
        f["frames"] = np.stack([f_[::2, ::2] for f_ in case["frames"]])
    fewer = tmp_path / "fewer.h5"
    with h5py.File(fewer, "w") as f:
        f["frames"] = np.stack(case["frames"][:5])
    text = tmp_path / "notes.csv"
    text.write_text("a,b\n1,2\n")
    return [
        ([case["path"], case["spec"], "--frames", "0,14"], "out of range"),
        ([case["path"], case["spec"], "--frames", "0,-1"], "out of range"),
        ([case["path"], case["spec"], "--frames", "zero"], "--frames"),
        ([case["root"] / "stack.h5", case["spec"]], "not a geomtrack measurement result"),
        ([text, case["spec"]], "not a geomtrack measurement result"),
        ([case["path"], f"{small}:/frames"], "px"),
        ([case["path"], f"{fewer}:/frames"], "5 frames"),
    ]


def test_cli_bad_input_is_one_line_exit_2_and_nothing_written(case, tmp_path, capsys):
    for argv, words in _bad_inputs(case, tmp_path):
        out = tmp_path / "new" / "ann"
        code, stdout, stderr = _run(["annotate", *argv, "--out", out], capsys)
        assert code == 2, (argv, stderr)
        lines = stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("geomtrack annotate: error:"), stderr
        assert words in lines[0], (words, lines[0])
        assert not (tmp_path / "new").exists(), argv


def test_cli_force_replaces_only_geomtrack_folders(case, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    code, _, err = _run(["annotate", case["path"], case["spec"], "--out", out, "--force"],
                        capsys)
    assert code == 2 and "not written by geomtrack" in err
    assert (out / "notes.txt").read_text() == "keep me"


def test_library_refuses_bad_indices_before_writing(case, tmp_path):
    with pytest.raises(AnnotateError, match="out of range"):
        annotate_frames(case["result"], case["spec"], tmp_path / "a", indices=[99])
    with pytest.raises(AnnotateError, match="not both"):
        annotate_frames(case["result"], case["spec"], tmp_path / "a", indices=[1], every=2)
    assert not (tmp_path / "a").exists()
    with pytest.raises(AnnotateError):
        parse_frame_list("1,,x")


def test_measure_annotate_writes_the_default_frames(case, tmp_path, capsys):
    out, ann = tmp_path / "r.h5", tmp_path / "ann"
    code, stdout, stderr = _run(["measure", case["root"] / "scene.toml", case["spec"],
                                 "--out", out, "--annotate", ann, "--no-progress"], capsys)
    assert code == 0, stderr
    res = read_result(out)
    names = sorted(p.name for p in ann.iterdir() if not p.name.startswith("."))
    assert names == [frame_file_name(i, COUNT) for i in default_frames(res)]
    assert "annotated 8 frames" in stdout


def test_report_with_frames_has_a_contact_sheet_of_six(case, tmp_path, unrendered_reports):
    from geomtrack.comparison import compare
    from geomtrack.report import SHEET_FIGURE, write_report

    cmp = compare(case["result"], case["scene"])
    md = write_report(cmp, tmp_path / "rep", frames=case["spec"]).read_text()
    sheet = cv2.imread(str(tmp_path / "rep" / SHEET_FIGURE))
    assert sheet is not None and f"]({SHEET_FIGURE})" in md
    for role in ("before contact", "near theta_c", "last frame", "worst L_B residual"):
        assert role in md
    # six tiles side by side: the frames are tall
    h, w = case["frames"][0].shape[:2]
    assert sheet.shape[1] >= 6 * 720 * w / h
    # frames of another size: an error, nothing written
    small = tmp_path / "small.h5"
    with h5py.File(small, "w") as f:
        f["frames"] = np.stack([f_[::2, ::2] for f_ in case["frames"]])
    with pytest.raises(AnnotateError, match="px"):
        write_report(cmp, tmp_path / "rep3", frames=f"{small}:/frames")
    assert not (tmp_path / "rep3").exists()


@pytest.mark.slow
def test_report_without_frames_has_no_contact_sheet(case, tmp_path):
    # (slow: a second full report; test_report.py checks the same on its report)
    from geomtrack.comparison import compare
    from geomtrack.report import SHEET_FIGURE, write_report

    cmp = compare(case["result"], case["scene"])
    # without the frames: no sheet, and the report says why
    md = write_report(cmp, tmp_path / "rep2").read_text()
    assert "No contact sheet of annotated frames: the frames were not given" in md
    assert not (tmp_path / "rep2" / SHEET_FIGURE).exists()


def test_cli_compare_with_frames(case, tmp_path, capsys, unrendered_reports):
    out = tmp_path / "rep"
    code, _, err = _run(["compare", case["path"], case["root"] / "scene.toml",
                         "--frames", case["spec"], "--out", out], capsys)
    assert code == 0, err
    assert (out / "annotated_frames.png").is_file()


def test_colours_tell_the_axis_and_the_ends_apart():
    # what the pixel tests above rely on
    blue_no_red = [k for k, (r, g, b) in COLOURS.items() if b > 150 and r < 60]
    assert blue_no_red == ["axis"]
    magenta = [k for k, (r, g, b) in COLOURS.items() if r > 150 and b > 150 and g < 110]
    assert magenta == ["end"]


def test_cli_out_onto_an_input_is_refused_even_with_force(case, capsys):
    stack = case["root"] / "stack.h5"
    before = stack.stat().st_size, stack.stat().st_mtime_ns
    for out in (stack, case["path"]):
        code, _, err = _run(["annotate", case["path"], case["spec"], "--out", out, "--force"],
                            capsys)
        assert code == 2 and "input" in err, err
    assert (stack.stat().st_size, stack.stat().st_mtime_ns) == before
    assert read_result(case["path"]).frame.size == COUNT


def test_a_view_read_back_keeps_nan_fields_as_nan():
    # NaN is written as null in the result files; read back as None it made
    # measure_frame raise a TypeError on math.isfinite
    import math
    from types import SimpleNamespace
    from geomtrack.annotate import view_from_result
    raw = dict(axis_x_px=10.0, axis_tilt_deg=0.0, z0_row_px=5.0, zL_row_px=95.0,
               px_per_mm=2.0, image_shape=[100, 20], fixed_face_ref_px=None)
    v = view_from_result(SimpleNamespace(view=raw, calibration={}))
    assert math.isnan(v.fixed_face_ref_px)


def test_a_camera_that_sinks_is_stored_and_drawn_where_it_was(case, tmp_path):
    # The camera sinks by up to 8 px over the run: each frame is measured at the
    # clamp rows its fixed clamp's face shows, and that move is now a column of the
    # result (it was not stored, and annotations were drawn at the first frame's
    # rows: 8 px off on the last frame).
    scene, frames, truth = case["scene"], case["frames"], case["truth"]
    drop = [int(round(8 * k / (COUNT - 1))) for k in range(COUNT)]
    moved = []
    for a, dy in zip(frames, drop):
        h, w = a.shape[:2]
        moved.append(cv2.warpAffine(a, np.float32([[1, 0, 0], [0, 1, dy]]), (w, h),
                                    flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE))
    stack = tmp_path / "sinking.h5"
    with h5py.File(stack, "w") as f:
        f["frames"] = np.stack(moved)
    res = measure_sequence(scene, f"{stack}:/frames", progress=False)
    assert np.all(res.status == "ok")
    np.testing.assert_allclose(res.camera_shift_px, drop, atol=0.1)
    for name in ("r.h5", "r.csv"):
        write_result(res, tmp_path / name)
        back = read_result(tmp_path / name)
        np.testing.assert_array_equal(back.camera_shift_px, res.camera_shift_px)
    view = view_from_result(back)
    for k in (0, COUNT // 2, COUNT - 1):
        ov = overlay(result_row(back, k), view, scene)
        for bar, face in zip(ov.clamps, ("z0_row_px", "zL_row_px")):
            # the bar's middle is on the axis (the axis is tilted by 2.5 degrees)
            assert abs(bar[:, 1].mean() - (truth[k][face] + drop[k])) <= 1.0
        assert (f"camera: moved {drop[k]:+.1f} px" in " ".join(ov.lines)) == (drop[k] > 0)


def test_a_still_camera_has_a_zero_shift(case):
    res = case["result"]
    assert res.camera_shift_px is not None
    assert np.all(np.abs(res.camera_shift_px) <= 0.05)
    ov = overlay(result_row(res, COUNT - 1), view_from_result(res), case["scene"])
    assert not any(line.startswith("camera:") for line in ov.lines)


def test_load_mode_draws_the_sliding_clamp_where_it_was_found():
    # Under a load the sliding clamp moves up as the pair twists (load_short: by
    # 6.4 mm, 64 px over the run); the annotation drew it, and the pair's
    # geometry, at the first frame's distance.
    from pathlib import Path

    from geomtrack.scene import load_scene
    from geomtrack.synth import read_truth

    folder = Path(__file__).resolve().parent.parent / "fixtures" / "load_short"
    scene = load_scene(folder / "scene.toml")
    res = measure_sequence(scene, f"{folder / 'stack.h5'}:/frames", progress=False)
    truth = read_truth(folder / "stack.h5")
    view = view_from_result(res)
    ppm = truth["px_per_mm"]
    moved = 0.0
    for k in range(len(res)):
        if res.status[k] != "ok":
            continue
        ov = overlay(result_row(res, k), view, scene_from_result(res))
        face = truth["z0_row_px"] + truth["L_mm"][k] * ppm      # the axis is upright
        assert abs(ov.clamps[1][:, 1].mean() - face) <= 1.0
        assert abs(ov.axis[1, 1] - face) <= 1.0
        moved = max(moved, abs(face - view.zL_row_px))
    assert moved > 5.0


def test_a_load_mode_frame_at_a_distance_no_pair_can_have_is_still_drawn():
    # A sliding face found nearer than the relaxed length (the frame's status
    # says so) made overlay raise SceneError, and annotate and the report's
    # contact sheet wrote nothing.
    from geomtrack.view import View

    scene = scene_from_dict(_raw())
    L0 = scene.filament.relaxed_length_mm
    view = View(axis_x_px=100.0, axis_tilt_deg=0.0, z0_row_px=20.0, zL_row_px=20.0 + 10 * 60.0,
                px_per_mm=10.0, image_shape=(700, 200), polarity="dark", levels=(1.0, 0.0),
                diameter_px=20.0, half_width_px=80.0, in_contact_at_start=False,
                clamps_visible=True)
    row = dict(frame=3, theta_deg=400.0, contact=True, L_B_mm=np.nan, status="failed: the "
               "tracked clamp distance", L_mm=L0 - 1.0, camera_shift_px=np.nan)
    ov = overlay(row, view, scene)
    assert ov.clamps[1][:, 1].mean() == pytest.approx(20.0 + 10 * (L0 - 1.0), abs=1e-6)


def test_a_tilted_load_mode_run_with_a_sinking_camera_is_drawn_where_it_was():
    # Both moves at once on a tilted axis: the camera sinks 6 px over the run (its
    # move along the rows, found whole) and the sliding clamp moves up the axis (its
    # tracked L_mm); each frame's clamp bars are drawn where the frame shows them.
    import math
    from pathlib import Path

    from geomtrack.scene import load_scene

    folder = Path(__file__).resolve().parent.parent / "fixtures" / "load_short"
    sc = load_scene(folder / "scene.toml").replace(render_axis_tilt_deg=15.0, twist_count=7)
    frames, truth = zip(*synth.render_sequence(sc))
    n = len(frames)
    drop = [6.0 * k / (n - 1) for k in range(n)]
    moved = [cv2.warpAffine(a, np.float32([[1, 0, 0], [0, 1, dy]]), a.shape[1::-1],
                            flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
             for a, dy in zip(frames, drop)]
    res = measure_sequence(sc, np.stack(moved), progress=False)
    np.testing.assert_allclose(res.camera_shift_px, drop, atol=0.2)
    view, scene = view_from_result(res), scene_from_result(res)
    t = math.radians(truth[0]["axis_tilt_deg"])
    drawn = 0
    for k in range(n):
        if res.status[k] != "ok":
            continue
        ov = overlay(result_row(res, k), view, scene)
        z0 = truth[k]["z0_row_px"]
        faces = (z0, z0 + truth[k]["L_mm"] * truth[k]["px_per_mm"] * math.cos(t))
        for bar, face in zip(ov.clamps, faces):
            assert abs(bar[:, 1].mean() - (face + drop[k])) <= 1.0
        drawn += 1
    assert drawn >= n - 1
