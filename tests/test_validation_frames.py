"""The independent validation frames' geometry (geomtrack.validation_frames).

These check the generator, not the measurement: its centre lines against
geomtrack.synth's (derived independently), the tangency its derivation rests
on, the drawn width of a cord against 2 R px_per_mm, the truth it records, and
its determinism.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

import geomtrack.model as model
from geomtrack import synth
from geomtrack import validation_frames as vf
from geomtrack.scene import load_scene, scene_from_dict


def _scene(case):
    return scene_from_dict(vf.scene_dict(case) | {"twist": {"step_deg": 1.0, "count": 1}})


def _polyline_distance(points, line):
    """Largest distance (mm) of ``points`` (N, 3) from the polyline ``line`` (M, 3)."""
    tree = cKDTree(line)
    _, i = tree.query(points)
    best = np.full(len(points), np.inf)
    for j in (i - 2, i - 1, i, i + 1):
        j = np.clip(j, 0, len(line) - 2)
        a, b = line[j], line[j + 1]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", points - a, ab)
                    / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - a - t[:, None] * ab, axis=1))
    return float(best.max())


@pytest.mark.parametrize("name", ["softbox_paper", "cluttered_bench", "coarse_steps"])
@pytest.mark.parametrize("offset", [-8.0, 0.5, 90.0, 700.0])
def test_centre_lines_match_synth_centerlines(name, offset):
    case = vf.CASES[name]
    theta = case.theta_c_deg() + offset
    mine = vf.centre_lines(vf.shapes(case, [theta])[0], ds_mm=0.02)
    theirs, g = synth.centerlines(_scene(case), theta, n=40001)
    assert g.contact == (offset > 0)
    for k in range(2):
        # both ways: every point of each line lies on the other
        assert _polyline_distance(mine[k], theirs[k]) < 2e-4
        assert _polyline_distance(theirs[k], mine[k]) < 2e-4


@pytest.mark.parametrize("offset", [1.0, 200.0, 1200.0])
def test_straight_segments_are_tangent_to_the_helix(offset):
    case = vf.CASES["softbox_paper"]
    shape = vf.shapes(case, [case.theta_c_deg() + offset])[0]
    f1 = vf.centre_lines(shape, ds_mm=0.05)[0]
    th = math.radians(shape.theta_deg)
    W, R = case.W_mm, shape.R_mm
    for z_end, clamp in ((shape.z_top_mm, np.array([W / 2, 0.0])),
                         (shape.z_bottom_mm, W / 2 * np.array([math.cos(th), math.sin(th)]))):
        P = f1[np.argmin(np.abs(f1[:, 2] - z_end)), :2]
        assert math.isclose(np.hypot(*P), R, rel_tol=1e-9)
        # the xy projection of the straight segment is perpendicular to the radius
        assert abs(np.dot(clamp - P, P)) < 1e-9 * W * R


def test_centre_lines_are_continuous_and_sampled_finely():
    case = vf.CASES["cluttered_bench"]
    shape = vf.shapes(case, [case.theta_c_deg() + 400.0])[0]
    for line in vf.centre_lines(shape, ds_mm=0.1, into_mm=5.0):
        steps = np.linalg.norm(np.diff(line, axis=0), axis=1)
        assert steps.max() <= 0.1 + 1e-12
        assert line[0, 2] == -5.0 and line[-1, 2] == case.L_mm + 5.0
        assert np.all(np.diff(line[:, 2]) > 0)


@pytest.mark.parametrize("name", ["softbox_paper", "tilted_ruler", "coloured_lamps"])
def test_drawn_cord_width_is_the_stretched_diameter(name):
    case = vf.CASES[name]
    lk = vf._look(case)
    cam = vf._camera(case, lk)
    backdrop = np.zeros((cam.height, cam.width, 3), np.float32)
    shape = vf.shapes(case, [0.0])[0]
    _, alpha = vf._render_linear(case, lk, cam, shape, backdrop, [], vf._lamp_dirs(lk),
                                 False)
    rows = np.arange(int(cam.cy) - 60, int(cam.cy) + 60)
    # coverage summed along a row of a band tilted by tau is its width / cos(tau)
    width = alpha[rows].sum(axis=1) * math.cos(math.radians(lk["tilt_deg"])) / 2
    assert np.allclose(width, 2 * shape.R_mm * case.px_per_mm, rtol=2e-4)


def test_truth_records_the_model_and_the_view():
    case = vf.CASES["crop_middle"]
    fr, seq = vf.sequence_truth(case)
    assert seq["theta_c_deg"] == pytest.approx(math.degrees(model.theta_c(case.pair())),
                                               abs=1e-12)
    sol = model.solve(case.pair(), np.radians(fr["theta_deg"]))
    assert np.array_equal(fr["contact"], sol.contact)
    assert np.allclose(fr["L_B_mm"], np.where(sol.contact, sol.L_B * 1e3, 0.0))
    assert np.any(fr["theta_deg"] < seq["theta_c_deg"])
    assert np.any(fr["theta_deg"] > seq["theta_c_deg"])
    # the crop shows z in [L/3, 2L/3]: an end is in view iff it lies there (1.5 mm margin)
    lo, hi = case.crop[0] * case.L_mm + 1.5, case.crop[1] * case.L_mm - 1.5
    z_top, z_bot = fr["z_top_mm"], fr["z_bottom_mm"]
    assert np.array_equal(fr["top_in_view"], fr["contact"] & (z_top >= lo - 0.2))
    assert np.array_equal(fr["bottom_in_view"], fr["contact"] & (z_bot <= hi + 0.2))
    assert fr["top_in_view"].any() and not fr["top_in_view"][fr["contact"]].all()
    for c in vf.CASES.values():
        assert abs(vf._look(c)["distortion"]) <= 0.003


def test_scene_file_round_trips(tmp_path):
    case = vf.CASES["velvet_bright_cords"]
    scene = load_scene(vf.write_scene(case, tmp_path, quick=True))
    assert np.allclose(scene.angles_deg(), vf.case_angles(case, quick=True))
    assert scene.camera.px_per_mm is None  # this case leaves the scale to the pipeline
    assert scene.clamps.separation_mm == case.W_mm


def test_a_frame_rendered_alone_is_the_frame_of_the_sequence():
    case = replace(vf.CASES["thin_coarse"], before=1, after=1, extra_deg=())
    frames, (fr, _) = vf.render_case(case)
    alone, _ = vf.render_case(case, only=[2])
    assert frames.shape[0] == len(fr["theta_deg"]) == 3
    assert np.array_equal(alone[0], frames[2])
    assert not np.array_equal(frames[1], frames[2])
