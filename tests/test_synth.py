"""The synthetic renderer: geometry of the silhouettes against independent computations.

Every expectation comes from the truth the renderer returns and from geometry
written here independently (2-D unions of disks, skew-line distances, a pinhole
projection), never from numbers typed into the test.
"""

import functools
import math

import numpy as np
import pytest

from geomtrack import synth
from geomtrack.scene import scene_from_dict
from geomtrack.tone import decode

from conftest import build_raw, small_raw

SS = 8  # supersampling of the clean renders: edges are exact to 1/(2 SS) px


#: conftest's small pair of 1 mm filaments, here 8 mm apart, L0 = 50 mm, L = 55 mm.
PAIR = build_raw(small_raw(W=8.0), filament__relaxed_length_mm=50.0,
                 filament__shear_modulus_MPa=1.43, clamps__distance_mm=55.0)


def _scene(**render):
    """:data:`PAIR` in five frames 90 degrees apart at 10 px/mm, render items replaced
    (a plain function, not a fixture: hypothesis tests call it too)."""
    return scene_from_dict(build_raw(PAIR, twist__step_deg=90.0, twist__count=5,
                                     render__px_per_mm=10.0, render__seed=7,
                                     **{f"render__{k}": v for k, v in render.items()}))


def _clean(**render):
    """No blur, no noise, 16 bit, fine anti-aliasing: intensities are coverage."""
    opts = dict(blur_px=0.0, photons=0.0, read_noise=0.0, bit_depth=16, supersample=SS)
    opts.update(render)
    return _scene(**opts)


def _coverage(img):
    """Fraction of each pixel covered by dark objects, from the two levels present."""
    img = img.astype(float)
    bg = img[img.shape[0] // 2, 0]  # left margin, mid-height: backdrop
    ob = img.min()
    return (bg - img) / (bg - ob)


def _union_length(lo, hi):
    """Total length of a union of intervals [lo_i, hi_i]."""
    if lo.size == 0:
        return 0.0
    order = np.argsort(lo)
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    prev = np.concatenate([[-np.inf], reach[:-1]])
    return float(np.sum(np.maximum(0.0, hi - np.maximum(lo, prev))))


def _independent_centerline(truth, W, L, n=8001):
    """Filament 1 from the truth alone, as the kinematics describe it (mm).

    ``n`` points on the helix (a quarter as many on each straight part): the union
    of disks about them, the silhouettes' reference, is then within 1e-4 px of
    the one about 40001 (on both silhouette tests' frames), three orders below
    their 2.5/SS px bound and 0.5/SS px mean, in a fifth of the time.
    """
    th = math.radians(truth["theta_deg"])
    R = truth["R_mm"]
    if not truth["contact"]:
        s = np.linspace(0, 1, n)[:, None]
        a = np.array([W / 2, 0, 0])
        b = np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L])
        return a + s * (b - a)
    zt, zb = truth["z_top_mm"], truth["z_bottom_mm"]
    ph = math.radians(truth["phase_deg"])
    z = np.linspace(zt, zb, n)
    phi = ph + (th - 2 * ph) * (z - zt) / (zb - zt)
    helix = np.column_stack([R * np.cos(phi), R * np.sin(phi), z])
    s = np.linspace(0, 1, n // 4)[:, None]
    top = np.array([W / 2, 0, 0]) + s * (helix[0] - [W / 2, 0, 0])
    bot = helix[-1] + s * (np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L]) - helix[-1])
    return np.vstack([top, helix, bot])


def _filament_span(xf, zf, R, zz):
    """Per sub-row at axial positions zz (S,), the ends (lo, hi) of the union of the
    disks of radius R about one filament's projected points (xf, zf), zf rising.

    The filament is one continuous curve, and each disk's chord contains its
    centre, which moves continuously with the disk: the chords of one row form a
    single interval, from the least left end to the greatest right end. Empty rows
    give (inf, -inf).
    """
    i0, i1 = np.searchsorted(zf, zz - R), np.searchsorted(zf, zz + R)
    a, b = int(i0.min()), int(i1.max())
    j = np.arange(a, b)
    dz = zf[a:b][None, :] - zz[:, None]
    h = np.sqrt(np.maximum(R * R - dz ** 2, 0.0))
    use = (j[None, :] >= i0[:, None]) & (j[None, :] < i1[:, None])
    x = xf[a:b][None, :]
    return (np.where(use, x - h, np.inf).min(axis=1, initial=np.inf),
            np.where(use, x + h, -np.inf).max(axis=1, initial=-np.inf))


def _expected_row_widths(line1, R, z_rows, ppm, *, check_rows=8):
    """Orthographic silhouette width (px) of both tubes in rows at axial positions z_rows.

    The projection of a tube of radius R about a curve is the union of disks of
    radius R about the projected curve; each row is averaged over SS^2 sub-rows
    (the area a pixel row covers, as finely as the renderer resolves it). Each
    filament's disks cover one interval per sub-row (:func:`_filament_span`); on
    ``check_rows`` rows the union is also taken disk by disk
    (:func:`_union_length`), and must agree.
    """
    x1, z1 = line1[:, 0], line1[:, 2]
    offs = ((np.arange(SS * SS) + 0.5) / (SS * SS) - 0.5) / ppm
    out = []
    for z0 in z_rows:
        zz = z0 + offs
        lo1, hi1 = _filament_span(x1, z1, R, zz)
        lo2, hi2 = _filament_span(-x1, z1, R, zz)   # filament 2: the mirror image
        both = (np.maximum(hi1 - lo1, 0.0) + np.maximum(hi2 - lo2, 0.0)
                - np.maximum(np.minimum(hi1, hi2) - np.maximum(lo1, lo2), 0.0))
        out.append(both.mean() * ppm)
    out = np.array(out)
    # the disk-by-disk union on a few rows: the one-interval shortcut holds
    x = np.concatenate([x1, -x1])
    z = np.concatenate([z1, z1])
    order = np.argsort(z)
    x, z = x[order], z[order]
    for k in np.linspace(0, len(z_rows) - 1, min(check_rows, len(z_rows))).astype(int):
        acc = 0.0
        for dz in offs:
            zz = z_rows[k] + dz
            i0, i1 = np.searchsorted(z, [zz - R, zz + R])
            h = np.sqrt(np.maximum(R * R - (z[i0:i1] - zz) ** 2, 0.0))
            acc += _union_length(x[i0:i1] - h, x[i0:i1] + h)
        assert acc / offs.size * ppm == pytest.approx(out[k], abs=1e-9), k
    return out


# --------------------------------------------------------------------------
def test_untwisted_pair_is_two_bands_W_apart_and_2R_wide():
    sc = _clean()
    img, truth = synth.render_frame(sc, 0.0)
    cov = _coverage(img)
    ppm, R, W = truth["px_per_mm"], truth["R_mm"], sc.clamps.separation_mm
    row = int(round(truth["z0_row_px"] + 0.5 * (truth["zL_row_px"] - truth["z0_row_px"])))
    c = cov[row]
    cols = np.arange(c.size)
    axis = truth["axis_x_px"]
    left, right = cols < axis, cols > axis
    for side in (left, right):
        # Two edges, each exact to 1/(2 SS) px.
        assert c[side].sum() == pytest.approx(2 * R * ppm, abs=1.0 / SS)
    cl = np.sum(c[left] * cols[left]) / c[left].sum()
    cr = np.sum(c[right] * cols[right]) / c[right].sum()
    assert cr - cl == pytest.approx(W * ppm, abs=0.5 / SS)
    assert 0.5 * (cl + cr) == pytest.approx(axis, abs=0.5 / SS)
    # World +x is the image's left: filament 1 (x = +W/2) is the left band.
    labels, _ = synth.label_frame(sc, 0.0)
    assert labels[row, int(round(cl))] == 1 and labels[row, int(round(cr))] == 2


def test_helix_silhouette_matches_union_of_disks_oscillating_between_2R_and_4R():
    sc = _clean()
    theta = 1080.0
    img, truth = synth.render_frame(sc, theta)
    assert truth["contact"] == 1
    cov = _coverage(img)
    ppm, R = truth["px_per_mm"], truth["R_mm"]
    L, W = sc.clamps.distance_mm, sc.clamps.separation_mm
    rows = np.arange(img.shape[0])
    z_rows = (rows - truth["z0_row_px"]) / ppm
    line1 = _independent_centerline(truth, W, L)
    # Every row between the clamps, straight parts, helix ends and all.
    inside = (z_rows > 2 * R) & (z_rows < L - 2 * R)
    got = cov[inside].sum(axis=1)
    want = _expected_row_widths(line1, R, z_rows[inside], ppm)
    err = got - want
    assert np.max(np.abs(err)) < 2.5 / SS
    assert np.mean(np.abs(err)) < 0.5 / SS
    # In the helix: between 2R/cos(beta) at crossings and 4R side by side.
    helix = (z_rows > truth["z_top_mm"] + 2 * R) & (z_rows < truth["z_bottom_mm"] - 2 * R)
    width = cov[helix].sum(axis=1) / ppm
    dtheta = math.radians(theta - 2 * truth["phase_deg"])
    tan_beta = R * dtheta / truth["L_B_mm"]
    assert width.max() == pytest.approx(4 * R, abs=2.0 / SS / ppm)
    assert 2 * R < width.min() < 2 * R * math.sqrt(1 + tan_beta ** 2) + 2.0 / SS / ppm
    # Pitch: crossings (width minima) every pi L_B / (theta - theta_c) along z.
    w = cov[helix].sum(axis=1)
    zh = z_rows[helix]
    low = w < 3 * R * ppm  # each crossing is one run of narrow rows
    edges = np.flatnonzero(np.diff(low.astype(int)))
    runs = [r for r in np.split(np.arange(w.size), edges + 1) if low[r[0]]]
    runs = [r for r in runs if r[0] > 0 and r[-1] < w.size - 1]  # whole crossings only
    centres = np.array([np.sum(zh[r] * (3 * R * ppm - w[r])) / np.sum(3 * R * ppm - w[r])
                        for r in runs])
    gaps = np.diff(centres)
    assert gaps.size >= 3
    assert np.mean(gaps) == pytest.approx(math.pi * truth["L_B_mm"] / dtheta, rel=0.01)


def test_silhouette_before_contact_matches_straight_tubes():
    sc = _clean()
    img, truth = synth.render_frame(sc, 120.0)
    assert truth["contact"] == 0
    cov = _coverage(img)
    ppm, R = truth["px_per_mm"], truth["R_mm"]
    L, W = sc.clamps.distance_mm, sc.clamps.separation_mm
    z_rows = (np.arange(img.shape[0]) - truth["z0_row_px"]) / ppm
    inside = (z_rows > 2 * R) & (z_rows < L - 2 * R)
    want = _expected_row_widths(_independent_centerline(truth, W, L), R, z_rows[inside], ppm)
    assert np.max(np.abs(cov[inside].sum(axis=1) - want)) < 2.5 / SS


@pytest.mark.parametrize("tilt", [0.0, 3.0, -7.0])
def test_clamp_faces_are_where_the_truth_says(tilt):
    sc = _scene(axis_tilt_deg=tilt)
    v = synth.Camera.from_scene(sc)
    labels, _ = synth.label_frame(sc, 0.0)
    t = v.truth()
    ppm = t["px_per_mm"]
    L = sc.clamps.distance_mm
    for z_face, row_face, inward in ((0.0, t["z0_row_px"], +1), (L, t["zL_row_px"], -1)):
        for r in range(int(row_face) - 6, int(row_face) + 7):
            if abs(r - row_face) < 0.15:
                continue
            z = z_face + (r - row_face) / (ppm * math.cos(math.radians(tilt)))
            col = int(round(v.col_of(z)))
            in_clamp = (r - row_face) * inward < 0
            assert labels[r, col] == (3 if in_clamp else 0), (z_face, r)


def test_clamps_hidden_when_not_visible():
    sc = _scene(clamps_visible=False)
    labels, _ = synth.label_frame(sc, 400.0)
    assert not np.any(labels == 3)
    # The filaments run on into the picture's edges instead.
    assert np.any(labels[0] == 1) and np.any(labels[-1] == 2)


def test_occlusion_at_crossings_puts_the_nearer_filament_in_front():
    sc = _scene(width_px=131)  # odd: the axis falls on a pixel column
    theta = 1080.0
    labels, depth = synth.label_frame(sc, theta)
    truth = synth.render_frame(sc, theta)[1]
    ppm = truth["px_per_mm"]
    col = int(truth["axis_x_px"])
    assert col == truth["axis_x_px"]
    rows = np.arange(labels.shape[0])
    z = (rows - truth["z0_row_px"]) / ppm
    zt, zb = truth["z_top_mm"], truth["z_bottom_mm"]
    ph = math.radians(truth["phase_deg"])
    sel = (z > zt + truth["R_mm"]) & (z < zb - truth["R_mm"])
    phi = ph + (math.radians(theta) - 2 * ph) * (z[sel] - zt) / (zb - zt)
    # Both tubes are |R cos phi| off the axis column; the one at smaller y is nearer.
    sure = np.abs(np.sin(phi)) > 0.2
    want = np.where(np.sin(phi) < 0, 1, 2)
    got = labels[sel, col]
    assert sure.sum() > 50
    assert np.array_equal(got[sure], want[sure])


def _skew_distance(o, d, a, b):
    """Distance from rays o + t d (arrays (..., 3)) to the infinite line through a, b."""
    u = (b - a) / np.linalg.norm(b - a)
    n = np.cross(d, u)
    return np.abs(np.sum((o - a) * n, axis=-1)) / np.linalg.norm(n, axis=-1)


def test_perspective_magnifies_the_near_filament_by_d_over_d_plus_y():
    d = 150.0
    sc = _clean(camera="perspective", distance_mm=d)
    theta = 60.0
    img, truth = synth.render_frame(sc, theta)
    assert truth["contact"] == 0 and truth["camera"] == "perspective"
    cov = _coverage(img)
    ppm, R = truth["px_per_mm"], truth["R_mm"]
    L, W = sc.clamps.distance_mm, sc.clamps.separation_mm
    th = math.radians(theta)
    a1, b1 = np.array([W / 2, 0, 0]), np.array([W / 2 * math.cos(th), W / 2 * math.sin(th), L])
    cx, cy = truth["axis_x_px"], 0.5 * (truth["z0_row_px"] + truth["zL_row_px"])
    rows = np.arange(int(cy - 0.3 * L * ppm), int(cy + 0.3 * L * ppm), 5)
    cols = np.arange(img.shape[1])
    offs = (np.arange(SS) + 0.5) / SS - 0.5
    # Independent pinhole: the pixel (c, r) looks at (-(c - cx)/ppm, 0, (r - cy)/ppm + L/2).
    uu = (cols[None, :, None, None] + offs[None, None, :, None])
    vv = (rows[:, None, None, None] + offs[None, None, None, :])
    px = -(uu - cx) / ppm + 0 * vv
    pz = (vv - cy) / ppm + L / 2 + 0 * uu
    P = np.array([0.0, -d, L / 2])
    dirs = np.stack([px, np.full_like(px, d), pz - L / 2], axis=-1)
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    hit1 = _skew_distance(P, dirs, a1, b1) < R
    hit2 = _skew_distance(P, dirs, a1 * [-1, -1, 1], b1 * [-1, -1, 1]) < R
    want = (hit1 | hit2).mean(axis=(2, 3))
    got = cov[rows]
    assert np.max(np.abs(got.sum(axis=1) - want.sum(axis=1))) < 2.5 / SS
    # Filament 2 (y < 0 below the top clamp) is nearer: its band is wider by the
    # ratio of the distances, (d + y1)/(d + y2) at the same height.
    left = cols < cx
    w1 = got[:, left].sum(axis=1)    # filament 1 is on the left
    w2 = got[:, ~left].sum(axis=1)
    z = (rows - cy) / ppm + L / 2
    y1 = a1[1] + (b1[1] - a1[1]) * z / L
    ratio = (d + y1) / (d - y1)
    assert np.all(ratio[z > 0.5 * L] > 1.01)
    # Each width is exact to 1/(2 SS) px per edge: per row to ~1 %, on average better.
    np.testing.assert_allclose(w2 / w1, ratio, rtol=0.015)
    assert np.mean(w2 / w1 / ratio) == pytest.approx(1.0, abs=0.002)


def test_lambda_is_the_arc_length_of_the_centerlines():
    sc = _scene()
    L0 = sc.filament.relaxed_length_mm
    for theta in (0.0, 100.0, 400.0, 1500.0):
        lines, g = synth.centerlines(sc, theta, n=200001)
        arc = np.sum(np.linalg.norm(np.diff(lines[0], axis=0), axis=1))
        assert arc / L0 == pytest.approx(g.lam, rel=1e-7)
        np.testing.assert_allclose(lines[1], lines[0] * [-1, -1, 1])
        assert lines[0, 0] == pytest.approx([4.0, 0, 0])
        th = math.radians(theta)
        assert lines[0, -1] == pytest.approx([4 * math.cos(th), 4 * math.sin(th), 55.0])


def test_straight_segments_are_tangent_to_the_helix_circle_in_projection():
    sc = _scene()
    lines, g = synth.centerlines(sc, 700.0, n=2001)
    assert g.contact
    z = lines[0, :, 2]
    i_top = int(np.argmin(np.abs(z - g.z_top_mm)))
    i_bot = int(np.argmin(np.abs(z - g.z_bottom_mm)))
    assert z[i_top] == pytest.approx(g.z_top_mm) and z[i_bot] == pytest.approx(g.z_bottom_mm)
    top, ht = lines[0, 0, :2], lines[0, i_top, :2]
    bot, hb = lines[0, -1, :2], lines[0, i_bot, :2]
    for a, b in ((top, ht), (bot, hb)):
        # Distance from the axis to the line a-b in the xy plane, and at its foot.
        dvec = b - a
        dist = abs(a[0] * dvec[1] - a[1] * dvec[0]) / np.linalg.norm(dvec)
        assert dist == pytest.approx(g.R_mm, rel=1e-9)
        assert np.linalg.norm(b) == pytest.approx(g.R_mm, rel=1e-12)
    assert math.degrees(math.atan2(ht[1], ht[0])) == pytest.approx(g.phase_deg)
    assert g.z_bottom_mm - g.z_top_mm == pytest.approx(g.L_B_mm)


def test_closed_form_geometry_follows_eq_LB():
    sc = _scene(geometry="closed_form")
    L0, L, W, R0 = 50.0, 55.0, 8.0, 1.0
    R = R0 / math.sqrt(L / L0)
    tc = 2 * math.acos(2 * R / W)
    truth = synth.sequence_truth(sc.replace(twist_step_deg=300.0))
    th = np.radians(truth["theta_deg"])
    Dq = R * (th - tc) / L
    Dw = math.sqrt(W * W - 4 * R * R) / L
    after = th >= tc
    np.testing.assert_allclose(truth["L_B_mm"][after], (L * Dq / (Dw + Dq))[after], rtol=1e-12)
    np.testing.assert_allclose(truth["lambda"][after],
                               (L / L0 * np.sqrt(1 + (Dw + Dq) ** 2))[after], rtol=1e-12)
    assert truth["theta_c_deg"] == pytest.approx(math.degrees(tc), rel=1e-12)
    assert np.all(truth["L_B_mm"][~after] == 0)


def test_model_geometry_agrees_with_model_solve():
    import geomtrack.model as model

    sc = _scene()
    truth = synth.sequence_truth(sc.replace(twist_step_deg=200.0, twist_count=8))
    sol = model.solve(sc.pair(), np.radians(truth["theta_deg"]))
    c = np.asarray(sol.contact, dtype=bool)
    np.testing.assert_array_equal(truth["contact"].astype(bool), c)
    np.testing.assert_allclose(truth["L_B_mm"][c], np.asarray(sol.L_B)[c] * 1e3, rtol=1e-12)
    np.testing.assert_allclose(truth["R_mm"], 1.0 / np.sqrt(np.asarray(sol.stretch)), rtol=1e-12)
    assert truth["theta_c_deg"] == pytest.approx(math.degrees(float(sol.theta_c)))
    assert np.all(np.isnan(truth["z_top_mm"][~c]))
    np.testing.assert_allclose(truth["z_top_mm"][c], (55.0 - truth["L_B_mm"][c]) / 2)


# --------------------------------------------------------------------------
def _noisy():
    return _scene(photons=500.0, read_noise=0.01)


@functools.cache
def _noisy_sequence():
    """The serial render_sequence of :func:`_noisy`, rendered once for the two tests
    that compare with it (the frames read-only)."""
    seq = tuple(synth.render_sequence(_noisy()))
    for img, _ in seq:
        img.setflags(write=False)
    return seq


def test_rendering_is_deterministic_per_seed_and_frame():
    sc = _noisy()
    a, _ = synth.render_frame(sc, 300.0, index=2)
    b, _ = synth.render_frame(sc, 300.0, index=2)
    c, _ = synth.render_frame(sc, 300.0, index=3)
    d, _ = synth.render_frame(sc.replace(render_seed=8), 300.0, index=2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c) and not np.array_equal(a, d)
    # Frame k of the sequence is frame k rendered alone.
    seq = _noisy_sequence()
    for k in (0, 3):
        img, truth = synth.render_frame(sc, sc.angles_deg()[k], index=k)
        assert np.array_equal(seq[k][0], img)
        assert seq[k][1] == truth


def test_parallel_rendering_gives_the_same_frames_in_order():
    sc = _noisy()
    serial = _noisy_sequence()
    parallel = list(synth.render_sequence(sc, workers=2))
    assert len(parallel) == len(serial) == sc.twist.count
    for (a, ta), (b, tb) in zip(serial, parallel):
        assert np.array_equal(a, b)
        assert ta == tb
    with pytest.raises(synth.RenderError, match="workers = 0"):
        next(synth.render_sequence(sc, workers=0))


def test_noise_level_follows_photons_and_read_noise():
    photons, read = 2000.0, 0.004
    sc = _scene(photons=photons, read_noise=read, bit_depth=16, blur_px=0.0)
    img, _ = synth.render_frame(sc, 0.0, index=1)
    ref, _ = synth.render_frame(sc.replace(render_photons=0.0, render_read_noise=0.0), 0.0)
    labels, _ = synth.label_frame(sc, 0.0)
    bg = labels == 0
    level = ref[bg].astype(float).mean() / 65535
    resid = (img[bg].astype(float) - ref[bg]) / 65535
    assert np.std(resid) == pytest.approx(math.sqrt(level / photons + read ** 2), rel=0.05)
    assert abs(np.mean(resid)) < 3 * np.std(resid) / math.sqrt(resid.size)


def test_polarity_lighting_channels_depth_and_jpeg():
    base = dict(photons=0.0, read_noise=0.0)
    labels, _ = synth.label_frame(_scene(), 500.0)
    fil = (labels == 1) | (labels == 2)
    bg = labels == 0
    dark, _ = synth.render_frame(_scene(**base), 500.0)
    bright, _ = synth.render_frame(_scene(polarity="bright", **base), 500.0)
    assert np.median(dark[fil]) < np.median(dark[bg])
    assert np.median(bright[fil]) > np.median(bright[bg])
    front, _ = synth.render_frame(_scene(lighting="front", blur_px=0.0, **base), 500.0)
    # Front lit: shading varies across the tubes, with a highlight above the diffuse part.
    assert np.ptp(front[fil]) > 0.3 * np.ptp(dark)
    deep, _ = synth.render_frame(_scene(bit_depth=16, **base), 500.0)
    assert deep.dtype == np.uint16 and dark.dtype == np.uint8
    # the same light at both depths, each written as its camera writes it
    # (camera.tone left out: 8-bit sRGB-encoded, 16-bit linear); within half an
    # 8-bit level at the sRGB curve's steepest slope in light (2.3) plus half a 16-bit one
    assert np.abs(deep / 65535.0 - decode(dark, "srgb")).max() <= (0.5 * 2.3 + 0.5 / 257) / 255
    rgb, _ = synth.render_frame(_scene(channels=3, **base), 500.0)
    assert rgb.shape == dark.shape + (3,)
    assert np.abs(rgb[..., 0].astype(int) - dark).max() <= 1
    jpg, _ = synth.render_frame(_scene(jpeg_quality=60, **base), 500.0)
    diff = np.abs(jpg.astype(int) - dark)
    assert jpg.dtype == np.uint8 and diff.max() > 0 and diff.mean() < 3


@pytest.mark.parametrize("background", ["gradient", "vignetting", "texture"])
def test_backgrounds_modulate_the_backdrop_the_same_in_every_frame(background):
    base = dict(photons=0.0, read_noise=0.0, bit_depth=16)
    flat, _ = synth.render_frame(_scene(**base), 0.0)
    sc = _scene(background=background, **base)
    a, _ = synth.render_frame(sc, 0.0, index=0)
    b, _ = synth.render_frame(sc, 0.0, index=5)
    labels, _ = synth.label_frame(sc, 0.0)
    bg = labels == 0
    assert np.array_equal(a, b)
    rel = a[bg] / flat[bg].astype(float)
    assert 0.005 < np.std(rel) < 0.2
    if background == "vignetting":
        h = a.shape[0]
        assert a[2, 2] < a[h // 2, 2]  # corner darker than the middle of the margin


def test_bad_input_raises_render_error_naming_it():
    sc = _scene()
    with pytest.raises(synth.RenderError, match="R_mm = 5.0"):
        synth.render_frame(sc, 300.0, L_B_mm=10.0, R_mm=5.0)
    with pytest.raises(synth.RenderError, match="L_B_mm = 99.0"):
        synth.render_frame(sc, 300.0, L_B_mm=99.0, R_mm=0.9)
    with pytest.raises(synth.RenderError, match="n = 3"):
        synth.centerlines(sc, 0.0, n=3)
    with pytest.raises(synth.RenderError, match="geometry = 'magic'"):
        synth.sequence_geometry(sc, [0.0], geometry="magic")
    with pytest.raises(synth.RenderError, match="theta_deg"):
        synth.render_frame(sc, float("nan"))
    no_render = scene_from_dict(PAIR)
    with pytest.raises(synth.RenderError, match="px_per_mm"):
        synth.render_frame(no_render, 0.0)
    with pytest.raises(synth.RenderError, match="count"):
        list(synth.render_sequence(_scene().replace(twist_count=None)))


def test_explicit_geometry_renders_what_it_is_given():
    sc = _scene()
    lines, g = synth.centerlines(sc, 900.0, L_B=20.0, R=0.9)
    assert g.contact and g.L_B_mm == 20.0 and g.R_mm == 0.9
    assert g.z_top_mm == pytest.approx(17.5)
    _, truth = synth.render_frame(sc, 900.0, L_B_mm=20.0, R_mm=0.9)
    assert truth["L_B_mm"] == 20.0 and truth["geometry"] == "explicit"


# --------------------------------------------------------------------------
def test_torque_record_is_model_torque_plus_noise_and_drift(tmp_path):
    sc = _scene().replace(twist_step_deg=10.0, twist_count=400)
    th, clean = synth.torque_record(sc, noise_Nmm=0.0, drift_Nmm=0.0)
    np.testing.assert_array_equal(th, sc.angles_deg())
    import geomtrack.model as model

    M = np.asarray(model.solve(sc.pair(), np.radians(th)).torque) * 1e3
    np.testing.assert_allclose(clean, M, rtol=1e-12)
    _, noisy = synth.torque_record(sc, noise_Nmm=0.05, drift_Nmm=0.0, seed=1)
    assert np.std(noisy - clean) == pytest.approx(0.05, rel=0.15)
    _, drift = synth.torque_record(sc, noise_Nmm=0.0, drift_Nmm=0.2, seed=1)
    off = drift - clean
    assert off[0] == pytest.approx(0.0, abs=1e-12)
    assert np.max(np.abs(off)) == pytest.approx(0.2)
    assert np.max(np.abs(np.diff(off))) < 0.02  # slow: no jumps
    path = tmp_path / "torque.csv"
    synth.write_torque_csv(path, th, noisy)
    lines = path.read_text().splitlines()
    assert lines[0] == "theta_deg,torque_Nmm"
    back = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back[:, 0], th)
    np.testing.assert_array_equal(back[:, 1], noisy)


def test_negative_twist_is_the_mirror_image():
    sc = _scene()
    for theta in (100.0, 800.0):
        a, ga = synth.centerlines(sc, theta, n=301)
        b, gb = synth.centerlines(sc, -theta, n=301)
        np.testing.assert_allclose(b, a * [1, -1, 1], atol=1e-12)
        assert gb.contact == ga.contact and gb.L_B_mm == pytest.approx(ga.L_B_mm)
        if ga.contact:
            assert gb.phase_deg == pytest.approx(-ga.phase_deg)


def test_front_lighting_shades_with_the_true_cylinder_normal():
    contrast = 0.5
    sc = _clean(lighting="front", contrast=contrast)
    img, truth = synth.render_frame(sc, 0.0)
    ppm, R, W = truth["px_per_mm"], truth["R_mm"], sc.clamps.separation_mm
    row = int(round(0.5 * (truth["z0_row_px"] + truth["zL_row_px"])))
    cols = np.arange(img.shape[1])
    x = -(cols - truth["axis_x_px"]) / ppm  # world +x is the image's left
    lamp = np.asarray(synth.FRONT_LIGHT)
    half = lamp + [0.0, -1.0, 0.0]  # towards the lamp plus towards the camera
    half /= np.linalg.norm(half)
    level = 0.8 * (1 - contrast)  # the documented object level, polarity dark
    checked = 0
    for x0 in (W / 2, -W / 2):
        q = (x - x0) / R
        sel = np.abs(q) < 0.75  # 2 px inside the silhouette: no anti-aliasing there
        n = np.stack([q[sel], -np.sqrt(1 - q[sel] ** 2), np.zeros(sel.sum())], axis=1)
        want = level * (synth.AMBIENT + (1 - synth.AMBIENT) * np.maximum(n @ lamp, 0)) \
            + synth.SPECULAR * np.maximum(n @ half, 0) ** synth.SHININESS
        got = img[row, sel] / 65535.0
        np.testing.assert_allclose(got, want, atol=0.6 / 65535)
        checked += sel.sum()
    assert checked > 20


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(R0=st.floats(0.2, 3.0), stretch=st.floats(1.001, 1.5), w_over_d=st.floats(1.0, 30.0),
       L=st.floats(20.0, 400.0), theta=st.floats(0.0, 5000.0))
def test_closed_form_centerlines_have_the_arc_length_of_eq_lambdaa(R0, stretch, w_over_d, L,
                                                                   theta):
    # The helix and straight parts drawn with the closed form's L_B and frozen R
    # are exactly as long as eq. (lambdaa) says: L_Bs + L_Ts = lambda L0.
    # the stretched diameter as the scene computes it, so that W = d passes its
    # overlap check (2 R0/sqrt(stretch) can be an ulp above it)
    L0 = L / stretch
    d = 2 * R0 / math.sqrt(L / L0)
    W = max(w_over_d * d, d)
    sc = scene_from_dict(build_raw(small_raw(W=W, R0=R0), clamps__distance_mm=L,
                                   filament__relaxed_length_mm=L0,
                                   render__px_per_mm=5.0))
    lines, g = synth.centerlines(sc, theta, geometry="closed_form", n=4001)
    seg = np.diff(lines[0], axis=0)
    z = lines[0, :, 2]
    # Exact length of the straight parts plus the helix's closed-form arc length.
    if g.contact:
        ih = (z[:-1] >= g.z_top_mm - 1e-12) & (z[1:] <= g.z_bottom_mm + 1e-12)
        straight = np.sum(np.linalg.norm(seg[~ih], axis=1))
        helix = math.hypot(g.L_B_mm, g.R_mm * math.radians(theta - g.theta_c_deg))
        arc = straight + helix
    else:
        arc = np.sum(np.linalg.norm(seg, axis=1))
    assert arc / sc.filament.relaxed_length_mm == pytest.approx(g.lam, rel=1e-9)


# --------------------------------------------------------------------------
# Appearances: lamp direction, polarity, colour, texture, objects, crop window
# --------------------------------------------------------------------------
def _lamp(az_deg, el_deg):
    """The documented lamp vector, written out here: azimuth from -z towards -x."""
    a, e = math.radians(az_deg), math.radians(el_deg)
    return np.array([-math.cos(e) * math.sin(a), -math.sin(e), -math.cos(e) * math.cos(a)])


def test_default_lamp_and_shading_are_the_first_renderers():
    r = _scene().render
    assert synth.light_direction(r.light_azimuth_deg, r.light_elevation_deg) == synth.FRONT_LIGHT
    np.testing.assert_allclose(_lamp(r.light_azimuth_deg, r.light_elevation_deg),
                               np.array([0.35, -1.0, -0.45]) / np.linalg.norm([0.35, -1.0, -0.45]),
                               atol=1e-15)
    assert (r.ambient, r.specular, r.specular_exponent) == (synth.AMBIENT, synth.SPECULAR,
                                                            synth.SHININESS)
    assert r.texture_rms == 0.015 and r.objects == () and r.crop_z_mm is None
    # Stating the defaults changes nothing, bit for bit.
    a, _ = synth.render_frame(_scene(lighting="front"), 700.0)
    b, _ = synth.render_frame(_scene(lighting="front", light_azimuth_deg=r.light_azimuth_deg,
                                     light_elevation_deg=r.light_elevation_deg, ambient=0.25,
                                     specular=0.18, specular_exponent=40.0, texture_rms=0.015),
                              700.0)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("az, el, amb, spec, expo", [(90.0, 30.0, 0.1, 0.3, 12.0),
                                                     (-150.0, 75.0, 0.4, 0.0, 40.0)])
def test_front_lit_cylinder_profile_follows_lambert_for_the_lamp_direction(az, el, amb, spec,
                                                                           expo):
    contrast = 0.5
    sc = _clean(lighting="front", contrast=contrast, light_azimuth_deg=az,
                light_elevation_deg=el, ambient=amb, specular=spec, specular_exponent=expo)
    img, truth = synth.render_frame(sc, 0.0)
    ppm, R, W = truth["px_per_mm"], truth["R_mm"], sc.clamps.separation_mm
    row = int(round(0.5 * (truth["z0_row_px"] + truth["zL_row_px"])))
    x = -(np.arange(img.shape[1]) - truth["axis_x_px"]) / ppm
    lamp = _lamp(az, el)
    half = (lamp + [0.0, -1.0, 0.0]) / np.linalg.norm(lamp + [0.0, -1.0, 0.0])
    level = 0.8 * (1 - contrast)
    for x0 in (W / 2, -W / 2):
        q = (x - x0) / R
        sel = np.abs(q) < 0.75
        n = np.stack([q[sel], -np.sqrt(1 - q[sel] ** 2), np.zeros(sel.sum())], axis=1)
        want = level * (amb + (1 - amb) * np.maximum(n @ lamp, 0)) \
            + spec * np.maximum(n @ half, 0) ** expo
        np.testing.assert_allclose(img[row, sel] / 65535.0, want, atol=0.6 / 65535)
    # A lamp towards the image's right (azimuth 90) lights the right side of a tube.
    if az == 90.0:
        band = np.abs((x - W / 2) / R) < 0.75
        prof = img[row, band].astype(float)
        assert prof[-1] > prof[0]


def test_bright_filaments_front_lit_on_a_dark_backdrop():
    sc = _scene(lighting="front", polarity="bright", contrast=0.8, photons=0.0, read_noise=0.0)
    img, _ = synth.render_frame(sc, 900.0)
    labels, _ = synth.label_frame(sc, 900.0)
    fil = (labels == 1) | (labels == 2)
    light = decode(img, "srgb")     # 8-bit, tone left out: written through the sRGB curve
    assert np.median(light[fil]) > 2 * np.median(light[labels == 0])


def test_colour_albedo_sets_each_channel():
    fil_rgb, bg_rgb = (0.5, 0.1, 0.05), (0.9, 0.85, 0.7)
    sc = _clean(lighting="front", channels=3, specular=0.0, filament_rgb=list(fil_rgb),
                background_rgb=list(bg_rgb))
    img, _ = synth.render_frame(sc, 900.0)
    assert img.shape[-1] == 3 and img.dtype == np.uint16
    labels, _ = synth.label_frame(sc, 900.0)
    gain = np.array([1.0, 0.97, 0.91])  # the lamp's documented channel gains
    bg = labels == 0
    # The median: edge pixels whose centre sees the backdrop are partly covered.
    np.testing.assert_allclose(np.median(img[bg], axis=0) / 65535, 0.8 * np.array(bg_rgb) * gain,
                               atol=1 / 65535)
    # Matte: every filament pixel is albedo x the same shading in all three channels.
    inner = (labels == 1) & (np.roll(labels, 1, 1) == 1) & (np.roll(labels, -1, 1) == 1)
    px = img[inner].astype(float)
    bright = px[:, 0] > 2000
    ratio = px[bright] / px[bright, :1]
    want = np.array(fil_rgb) * gain / (fil_rgb[0] * gain[0])
    np.testing.assert_allclose(ratio, np.broadcast_to(want, ratio.shape), rtol=0.01, atol=2e-3)


def test_texture_rms_grain_and_where_the_texture_lies():
    base = dict(photons=0.0, read_noise=0.0, bit_depth=16, blur_px=0.0, lighting="front")
    flat, _ = synth.render_frame(_scene(**base), 900.0)
    labels, _ = synth.label_frame(_scene(**base), 900.0)
    bg, fil = labels == 0, (labels == 1) | (labels == 2)
    for rms in (0.05, 0.2):
        img, _ = synth.render_frame(_scene(background="texture", texture_rms=rms, **base), 900.0)
        rel = img[bg] / flat[bg].astype(float)
        assert np.std(rel) == pytest.approx(rms, rel=0.25)
    smooth, _ = synth.render_frame(_scene(background="texture", texture_rms=0.1, **base), 900.0)
    grainy, _ = synth.render_frame(_scene(background="texture", texture_rms=0.1,
                                          texture_grain=0.05, **base), 900.0)

    def fine(a):  # rms of the pixel-to-pixel differences on the backdrop
        d = np.diff(a.astype(float) / flat, axis=1)
        return np.std(d[bg[:, 1:] & bg[:, :-1]])
    assert fine(grainy) > 3 * fine(smooth)
    # On the whole image the filaments are mottled too; on the backdrop they are not.
    whole, _ = synth.render_frame(_scene(background="texture", texture_rms=0.2, **base), 900.0)
    back, _ = synth.render_frame(_scene(background="texture", texture_rms=0.2,
                                        texture_on="backdrop", **base), 900.0)
    deep = fil & (np.roll(labels, 1, 0) == labels) & (np.roll(labels, -1, 0) == labels) \
        & (np.roll(labels, 1, 1) == labels) & (np.roll(labels, -1, 1) == labels)
    assert np.array_equal(back[deep], flat[deep])
    assert np.mean(whole[deep] != flat[deep]) > 0.9
    assert np.std(back[bg] / flat[bg].astype(float)) == pytest.approx(0.2, rel=0.25)


@pytest.mark.parametrize("extra", [dict(), dict(camera="perspective", distance_mm=60.0,
                                                axis_tilt_deg=6.0, lighting="front",
                                                polarity="bright")])
def test_objects_stay_in_the_margins_clear_of_the_pair(extra):
    import cv2

    plain = _scene(**extra)
    sc = _scene(objects=["ruler", "cable", "label"], **extra)
    assert synth.Camera.from_scene(sc).width_px > synth.Camera.from_scene(plain).width_px
    guard = 3  # px: the objects' band starts 2 mm + 3 blur sigmas + 3 px beyond reach
    for theta in (0.0, 150.0, 900.0):
        labels, _ = synth.label_frame(sc, theta)
        assert np.any(labels == 4)
        pair = (labels >= 1) & (labels <= 3)
        grown = cv2.dilate(pair.astype(np.uint8), np.ones((2 * guard + 1,) * 2, np.uint8)) > 0
        assert not np.any(grown & (labels == 4)), theta
    # The objects change nothing of the pair: same image where label_frame sees it.
    t = synth.Camera.from_scene(sc).truth()
    wide = _scene(width_px=t["width_px"], blur_px=0.0, photons=0.0, read_noise=0.0, **extra)
    with_obj = _scene(width_px=t["width_px"], blur_px=0.0, photons=0.0, read_noise=0.0,
                      objects=["ruler", "cable", "label"], **extra)
    a, _ = synth.render_frame(wide, 900.0)
    b, _ = synth.render_frame(with_obj, 900.0)
    labels, _ = synth.label_frame(with_obj, 900.0)
    keep = labels != 4
    near_obj = cv2.dilate((labels == 4).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert np.array_equal(a[keep & ~near_obj], b[keep & ~near_obj])
    assert np.mean(a[labels == 4] != b[labels == 4]) > 0.5


def test_objects_have_both_polarities_and_sit_where_documented():
    sc = _scene(objects=["ruler", "cable", "label"], blur_px=0.0, photons=0.0, read_noise=0.0)
    img, truth = synth.render_frame(sc, 0.0)
    labels, _ = synth.label_frame(sc, 0.0)
    obj = labels == 4
    axis = truth["axis_x_px"]
    right, left = obj & (np.arange(img.shape[1]) > axis), obj & (np.arange(img.shape[1]) < axis)
    assert right.any() and left.any()
    bg_level = np.median(img[labels == 0])
    fil_level = np.median(img[labels == 1])
    # The ruler (right) has the filaments' level; on the left the cable and the label
    # are brighter than the (light) backdrop: the other polarity.
    assert abs(np.median(img[right]) - fil_level) <= 2
    assert np.percentile(img[left], 75) > bg_level + 10
    # The ruler is 12 mm wide in every row.
    width = right.sum(axis=1)
    assert np.median(width) == pytest.approx(12.0 * truth["px_per_mm"], abs=1.5)


def test_crop_window_shifts_the_image_by_exactly_the_expected_rows_and_columns():
    base = dict(supersample=1, blur_px=0.0, photons=0.0, read_noise=0.0)
    full_sc = _scene(**base)
    full, ft = synth.render_frame(full_sc, 700.0)
    ppm = ft["px_per_mm"]
    # A window whose top edge is the top edge of row m of the full image.
    m, rows, n0, cols = 120, 200, 30, 90
    z0 = (m - 0.5 - ft["z0_row_px"]) / ppm
    x_left = (ft["axis_x_px"] - (n0 - 0.5)) / ppm  # world x of the left edge of column n0
    sc = _scene(crop_z_mm=[z0, z0 + rows / ppm], crop_x_mm=[x_left - cols / ppm, x_left],
                **base)
    img, tr = synth.render_frame(sc, 700.0)
    assert img.shape == (rows, cols)
    assert tr["z0_row_px"] == pytest.approx(ft["z0_row_px"] - m, abs=1e-9)
    assert tr["axis_x_px"] == pytest.approx(ft["axis_x_px"] - n0, abs=1e-9)
    assert np.array_equal(img, full[m:m + rows, n0:n0 + cols])
    assert tr["crop_z0_mm"] == z0 and np.isnan(ft["crop_z0_mm"])


def test_in_view_flags_follow_the_crop_window_and_clamps_leave_the_frame():
    z0, z1 = 18.0, 37.0
    sc = _scene(crop_z_mm=[z0, z1]).replace(twist_step_deg=45.0, twist_count=30)
    truth = synth.sequence_truth(sc)
    contact = truth["contact"] == 1
    for key, z in (("top_in_view", truth["z_top_mm"]), ("bottom_in_view", truth["z_bottom_mm"])):
        zz = np.where(contact, z, sc.clamps.distance_mm / 2)
        np.testing.assert_array_equal(truth[key], ((zz >= z0) & (zz <= z1)).astype(np.int8))
    # Both kinds of frames are there: ends in view, ends out of view.
    assert truth["top_in_view"][contact].min() == 0 and truth["top_in_view"][contact].max() == 1
    labels, _ = synth.label_frame(sc, 900.0)
    assert not np.any(labels == 3)
    full = synth.sequence_truth(_scene().replace(twist_step_deg=45.0, twist_count=30))
    assert full["top_in_view"].all() and full["bottom_in_view"].all()


@pytest.mark.parametrize("key, value, match", [
    ("light_elevation_deg", 0.0, "light_elevation_deg = 0.0"),
    ("light_azimuth_deg", 400.0, "light_azimuth_deg = 400.0"),
    ("ambient", 1.5, "ambient = 1.5"),
    ("specular_exponent", 0.5, "specular_exponent = 0.5"),
    ("texture_rms", 0.5, "texture_rms = 0.5"),
    ("texture_on", "floor", "texture_on = 'floor'"),
    ("objects", ["chair"], "chair"),
    ("objects", "ruler", "objects = 'ruler'"),
    ("crop_z_mm", [30.0, 10.0], r"crop_z_mm = \[30.0, 10.0\]"),
    ("crop_x_mm", [1.0], r"crop_x_mm = \[1.0\]"),
    ("filament_rgb", [1.2, 0.0, 0.0], r"filament_rgb = \[1.2, 0.0, 0.0\]"),
    ("filament_rgb", [0.2, 0.0, 0.0], "channels = 3"),
    ("shadow_strength", 1.5, "shadow_strength = 1.5"),
    ("shadow_distance_mm", -3.0, "shadow_distance_mm = -3.0"),
])
def test_bad_appearance_keys_are_scene_errors_naming_key_and_value(key, value, match):
    from geomtrack.scene import SceneError

    with pytest.raises(SceneError, match=match):
        _scene(**{key: value})
    with pytest.raises(SceneError, match="height_px"):
        _scene(crop_z_mm=[1.0, 20.0], height_px=100)


def test_cast_shadow_falls_away_from_the_lamp_by_D_cot_elevation():
    # A sharp shadow (no penumbra, no blur) of the upright straight pair at theta = 0:
    # the backdrop beside each filament is darkened by shadow_strength exactly, over a
    # band shifted by D cot(e) away from a lamp on the image's right (azimuth 90).
    D, el, k = 3.0, 45.0, 0.4
    base = dict(lighting="front", light_azimuth_deg=90.0, light_elevation_deg=el,
                supersample=1)
    plain, truth = synth.render_frame(_clean(**base), 0.0)
    shade, _ = synth.render_frame(_clean(shadow_distance_mm=D, shadow_softness_mm=0.0,
                                         shadow_strength=k, **base), 0.0)
    ppm, R = truth["px_per_mm"], truth["R_mm"]
    row = int(round(0.5 * (truth["z0_row_px"] + truth["zL_row_px"])))
    a, b = plain[row].astype(float), shade[row].astype(float)
    bg = a[2]
    cols = np.arange(a.size)
    x = -(cols - truth["axis_x_px"]) / ppm          # world x; the image's left is +x
    reach = D / math.tan(math.radians(el))          # mm, towards +x (the image's left)
    W = 8.0  # PAIR's separation
    for x0 in (-W / 2, W / 2):
        inside = np.abs(x - x0 - reach) < R - 1.5 / ppm      # in the shadow's core
        seen = np.abs(x - x0) > R + 1.5 / ppm                 # not the filament itself
        sel = inside & seen
        assert sel.sum() >= 5
        np.testing.assert_allclose(b[sel], (1 - k) * bg, rtol=2e-4)
        # the filament itself keeps its shading, and the side towards the lamp is lit
        own = np.abs(x - x0) < R - 1.5 / ppm
        assert np.array_equal(a[own], b[own])
        right = (x < x0 - R - 1.5 / ppm) & (x > x0 - R - 1.5 / ppm - 5.0 / ppm)
        np.testing.assert_allclose(b[right], bg, rtol=2e-4)
    # no distance, no shadow: bit for bit the plain frame
    zero, _ = synth.render_frame(_clean(shadow_distance_mm=0.0, shadow_strength=k, **base), 0.0)
    assert np.array_equal(zero, plain)


def test_a_shadow_needs_a_front_lamp():
    from geomtrack.scene import SceneError

    with pytest.raises(SceneError, match="shadow_distance_mm.*lighting"):
        _scene(shadow_distance_mm=5.0)


def test_the_helix_chords_lie_on_the_helix_on_average(paper_scene):
    # The tubes are capsules along chords of the helix. Inscribed, each chord lies
    # inside it by 2/3 of its sagitta on average, and the truth's widest rows were
    # 0.01 px narrower than the helix they stand for (R 0.006 px small on
    # paper_coarse). The interior vertices are moved out: over the helix's chords
    # the mean distance from the axis is R to within a tenth of the sagitta, and
    # the ends stay on the helix, where the straight segments join it.
    from geomtrack.synth.raycast import _solids
    from geomtrack.synth.render import _check_scene, _dims
    sc = paper_scene.replace(render_px_per_mm=15.0, camera_px_per_mm=15.0)
    g = synth.frame_geometry(sc, 1800.0)
    obj = _solids(g, _dims(sc), _check_scene(sc), 15.0)
    a, b = obj.a[obj.fil == 1], obj.b[obj.fil == 1]
    z_lo, z_hi = g.z_top_mm, g.z_top_mm + g.L_B_mm
    hel = (a[:, 2] >= z_lo - 1e-9) & (b[:, 2] <= z_hi + 1e-9)
    t = np.linspace(0.0, 1.0, 101)[:, None, None]
    pts = a[hel][None] + t * (b[hel] - a[hel])[None]
    rho = np.hypot(pts[..., 0], pts[..., 1])
    sag = 0.02 / 15.0                       # the sampling's bound, mm
    assert abs(rho.mean() - g.R_mm) < 0.1 * sag, (rho.mean() - g.R_mm) / sag
    assert np.all(np.abs(rho - g.R_mm) < sag)
    ends = np.hypot(*a[hel][0, :2]), np.hypot(*b[hel][-1, :2])
    assert ends == pytest.approx((g.R_mm, g.R_mm), abs=1e-12)
