"""geomtrack.synth in load mode (the sliding clamp moves frame by frame, its face at
the model's L(theta)) and for rings of n = 3 to 6 filaments (bands on a ring),
checked against the geometry and an independent model.solve."""

import math

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack import synth
from geomtrack.scene import scene_from_dict

from conftest import build_raw, small_raw

LOAD = 2.0      # N
PPM = 10.0


def _load_scene(**over):
    items = dict(filament__relaxed_length_mm=50.0, filament__shear_modulus_MPa=1.43,
                 clamps__distance_mm=None, clamps__load_N=LOAD, twist__step_deg=300.0,
                 twist__count=4, render__px_per_mm=PPM, render__blur_px=0.0,
                 render__photons=0.0, render__read_noise=0.0)
    return scene_from_dict(build_raw(small_raw(W=8.0), **(items | over)))


def _ring_scene(n, W=8.0, **over):
    items = dict(filament__relaxed_length_mm=50.0, filament__shear_modulus_MPa=1.43,
                 clamps__distance_mm=55.0, filament__count=n, twist__step_deg=90.0,
                 twist__count=3, render__px_per_mm=PPM)
    return scene_from_dict(build_raw(small_raw(W=W), **(items | over)))


def test_load_truth_is_the_model_under_the_load():
    sc = _load_scene()
    t = synth.sequence_truth(sc)
    sol = model.solve(sc.pair(), np.radians(sc.angles_deg()), load=LOAD)
    np.testing.assert_allclose(t["L_mm"], sol.L * 1e3, rtol=1e-12)
    np.testing.assert_allclose(t["contraction_mm"], sol.contraction * 1e3, rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(t["L_B_mm"], np.where(sol.contact, sol.L_B * 1e3, 0.0),
                               rtol=1e-12)
    # the helix sits in the middle of this frame's clamp distance
    c = t["contact"] > 0
    np.testing.assert_allclose((t["z_top_mm"] + t["z_bottom_mm"])[c], t["L_mm"][c],
                               rtol=1e-12)
    assert abs(t["contraction_mm"][0]) < 1e-9 and t["contraction_mm"][-1] > 1.0
    assert set(synth.LOAD_TRUTH_KEYS) <= set(t)


def test_the_sliding_clamp_face_is_at_the_models_L():
    sc = _load_scene()
    v = synth.Camera.from_scene(sc)
    t = synth.sequence_truth(sc)
    col = int(round(v.axis_x_px))
    rows = []
    for k, theta in enumerate(sc.angles_deg()):
        labels, _ = synth.label_frame(sc, theta)
        clamp = np.flatnonzero(labels[:, col] == 3)
        lower = clamp[clamp > v.center_row_px]
        rows.append(lower.min())            # the first row of the turned clamp's block
    rows = np.array(rows, dtype=float)
    # the block's face is the plane z = L(theta): its first pixel centre below it
    want = np.array([v.row_of(L) for L in t["L_mm"]])
    assert np.all(rows >= want - 1e-9) and np.all(rows - want < 1.0 + 1e-9)
    # and it moves up with the contraction (by more than 10 px over the run)
    assert rows[0] - rows[-1] > 10 and np.all(np.diff(rows) <= 0)


def test_a_load_stack_stores_L_and_contraction(tmp_path):
    sc = _load_scene(twist__count=2)
    out = synth.write_stack(sc, tmp_path / "s.h5", fmt="h5", progress=False)
    tr = synth.read_truth(out)
    now = synth.sequence_truth(sc)
    np.testing.assert_array_equal(tr["L_mm"], now["L_mm"])
    np.testing.assert_array_equal(tr["contraction_mm"], now["contraction_mm"])
    png = synth.write_stack(sc, tmp_path / "png", fmt="png", progress=False)
    tp = synth.read_truth(png)
    np.testing.assert_allclose(tp["contraction_mm"], now["contraction_mm"], rtol=1e-15)


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_ring_bands_before_contact_match_the_geometry(n):
    # untwisted: n straight filaments at x = (W/2) cos(2 pi k/n); the camera looks
    # along +y and sees a band 2 R px wide for each distinct x (coincident ones hide
    # each other), R = R0/sqrt(L/L0); W = 16 mm keeps the projected bands apart
    sc = _ring_scene(n, W=16.0)
    labels, _ = synth.label_frame(sc, 0.0)
    v = synth.Camera.from_scene(sc)
    row = labels[int(round(v.center_row_px))]
    fil = (row >= 1) & (row <= n)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], fil.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    R = 1.0 / math.sqrt(55.0 / 50.0)
    xs = np.unique(np.round(8.0 * np.cos(2 * np.pi * np.arange(n) / n), 9))
    assert len(starts) == len(xs)
    widths = ends - starts                          # pixel centres inside each band
    assert np.all(np.abs(widths - 2 * R * PPM) <= 1.0)
    # band centres at the projected x (world +x is the image's left)
    centres = (starts + ends - 1) / 2
    np.testing.assert_allclose(np.sort(centres), np.sort(v.axis_x_px - xs * PPM), atol=0.6)
    # the clamps are label n + 1; a filament seen anywhere has a label 1..n
    assert n + 1 in labels and labels.max() == n + 1
    # the view at 90 degrees of twist shows more of the ring: the bands cross
    twisted, _ = synth.label_frame(sc, 90.0)
    assert len(set(np.unique(twisted)) & set(range(1, n + 1))) >= len(xs)


@pytest.mark.parametrize("n", [3, 6])
def test_ring_helix_envelope_after_contact(n):
    # after contact the helices have radius r = R/sin(pi/n): at mid-height the
    # bundle's silhouette is at most 2 (r + R) wide and at least 2 (r cos(pi/n) + R)
    sc = _ring_scene(n)
    theta = 900.0
    sol = model.solve(sc.pair(), np.radians([theta]))
    assert sol.contact[0]
    r, R = sol.helix_radius[0] * 1e3, sol.R[0] * 1e3
    np.testing.assert_allclose(r, R / math.sin(math.pi / n), rtol=1e-12)
    labels, _ = synth.label_frame(sc, theta)
    v = synth.Camera.from_scene(sc)
    t = synth.sequence_truth(sc.replace(twist_count=1, twist_start_deg=theta))
    z0, z1 = t["z_top_mm"][0], t["z_bottom_mm"][0]
    assert t["helix_radius_mm"][0] == pytest.approx(r, rel=1e-12)
    widths = []
    for z in np.linspace(z0 + 0.2 * (z1 - z0), z1 - 0.2 * (z1 - z0), 25):
        row = labels[int(round(v.row_of(z)))]
        on = np.flatnonzero((row >= 1) & (row <= n))
        widths.append((on.max() - on.min() + 1) / PPM)
    widths = np.array(widths)
    assert np.all(widths <= 2 * (r + R) + 1.5 / PPM)
    assert np.all(widths >= 2 * (r * math.cos(math.pi / n) + R) - 1.5 / PPM)


def test_ring_centre_lines_are_turned_copies():
    sc = _ring_scene(5)
    lines, g = synth.centerlines(sc, 700.0, n=501)
    assert lines.shape == (5, 501, 3) and g.n == 5
    a = 2 * np.pi / 5
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(lines[1], lines[0] @ rot.T, atol=1e-12)
    # on the helix every filament's centre is r from the axis
    mid = (lines[:, :, 2] > g.z_top_mm + 1) & (lines[:, :, 2] < g.z_bottom_mm - 1)
    rad = np.hypot(lines[..., 0], lines[..., 1])[mid]
    np.testing.assert_allclose(rad, g.helix_radius_mm, rtol=1e-12)


def test_closed_form_and_explicit_ring_geometry_are_refused():
    with pytest.raises(synth.RenderError, match="load mode"):
        synth.sequence_truth(_load_scene(render__geometry="closed_form"))
    with pytest.raises(synth.RenderError, match="4 filaments"):
        synth.render_frame(_ring_scene(4), 10.0, L_B_mm=1.0, R_mm=0.9)


def test_explicit_helix_in_load_mode_is_drawn_at_the_models_L():
    # explicit L_B and R (how the fixture test re-renders a stored frame): the
    # clamp distance is still the model's under the load at that twist
    sc = _load_scene()
    t = synth.sequence_truth(sc)
    k = 3
    img, tr = synth.render_frame(sc, t["theta_deg"][k], index=k, L_B_mm=t["L_B_mm"][k],
                                 R_mm=t["R_mm"][k])
    assert tr["L_mm"] == pytest.approx(t["L_mm"][k], rel=1e-12)
    same, _ = synth.render_frame(sc, t["theta_deg"][k], index=k)
    assert np.abs(img.astype(int) - same.astype(int)).max() <= 1


def test_render_cli_in_load_mode_and_for_a_ring(write_scene, tmp_path, capsys):
    from geomtrack.cli import main

    base = small_raw(W=8.0)
    path = write_scene(base, clamps__distance_mm=None, clamps__load_N=LOAD,
                       filament__relaxed_length_mm=50.0, filament__shear_modulus_MPa=1.43,
                       twist__step_deg=600.0, twist__count=2, render__px_per_mm=4.0)
    assert main(["render", str(path), "--out", str(tmp_path / "s.h5"),
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "load_N = 2: L_mm from" in out and "contraction up to" in out
    tr = synth.read_truth(tmp_path / "s.h5")
    assert tr["L_mm"][1] < tr["L_mm"][0]
    ring = write_scene(base, name="ring.toml", filament__count=4,
                       twist__step_deg=600.0, twist__count=2, render__px_per_mm=4.0)
    assert main(["render", str(ring), "--png-dir", str(tmp_path / "ring"),
                 "--no-progress"]) == 0
    tr = synth.read_truth(tmp_path / "ring")
    assert tr["helix_radius_mm"][1] > tr["R_mm"][1]
