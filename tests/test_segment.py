"""Segmentation on images built here with known edges (blurred bands on a lit background)."""

import math
import numpy as np
import pytest
from scipy.special import erf

from geomtrack.segment import (MeasureError, as_gray, detect_polarity, estimate_background,
                               flatten, otsu_level, row_runs)


def band_image(edges, *, H=60, W=400, sigma=1.2, contrast=0.6, polarity="dark",
               gradient=0.0, noise=0.0, seed=0, dtype=np.uint8):
    """Rows of bands [a, b) (px, pixel centres at integers), pixel-integrated Gaussian blur."""
    rng = np.random.default_rng(seed)
    x = np.arange(W, dtype=float)
    prof = np.zeros(W)
    s = np.sqrt(2) * sigma
    for a, b in edges:
        # exact pixel integral of a blurred box: integrate the erf step over [x-1/2, x+1/2]
        def step(u):
            return u * erf(u / s) + s / np.sqrt(np.pi) * np.exp(-(u / s) ** 2)
        F = lambda e: (step(x + 0.5 - e) - step(x - 0.5 - e)) / 2 + 0.5
        prof += F(a) - F(b)
    bg = 0.7 * (1 + gradient * (x[None, :] / W - 0.5)
                + gradient * np.linspace(-0.5, 0.5, H)[:, None])
    img = bg * (1 - contrast * prof[None, :]) if polarity == "dark" else \
        bg * 0.4 * (1 + contrast * 1.5 * prof[None, :])
    img = img + noise * rng.standard_normal(img.shape)
    if dtype == np.uint8:
        return np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    if dtype == np.uint16:
        return np.clip(np.round(img * 65535), 0, 65535).astype(np.uint16)
    return img.astype(dtype)


def measure_edges(img, feature_px=45):
    n, pol, _ = flatten(as_gray(img), feature_px=feature_px)
    return pol, row_runs(n, min_width_px=3)


@pytest.mark.parametrize("sigma", [0.7, 1.5, 3.0])
@pytest.mark.parametrize("polarity", ["dark", "bright"])
def test_half_level_crossing_is_the_edge_of_a_blurred_band(sigma, polarity):
    edges = [(100.3, 136.85), (250.61, 287.2)]
    pol, runs = measure_edges(band_image(edges, sigma=sigma, polarity=polarity,
                                         dtype=np.float32))
    assert pol == polarity
    rows, left, right = runs.on_rows_with(2)
    assert rows.size == 60
    # the half level of a pixel-integrated blurred step lies at the step
    # (pixel centres at integers, pixel c covering [c - 1/2, c + 1/2])
    truth_l = np.array([e[0] for e in edges])
    truth_r = np.array([e[1] for e in edges])
    np.testing.assert_allclose(left.mean(0), truth_l, atol=0.03)
    np.testing.assert_allclose(right.mean(0), truth_r, atol=0.03)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_edges_are_unbiased_under_noise_gradient_and_8bit(seed):
    rng = np.random.default_rng(seed)
    a = 30 + 10 * rng.random()
    edges = [(a + 60, a + 95.3), (a + 220.2, a + 255.0)]
    img = band_image(edges, H=200, gradient=0.3, noise=0.02, seed=seed, sigma=1.0)
    _, runs = measure_edges(img)
    rows, left, right = runs.on_rows_with(2)
    assert rows.size > 190
    centre = 0.5 * (left + right)
    width = right - left
    np.testing.assert_allclose(np.median(centre, 0),
                               [np.mean(e) for e in edges], atol=0.05)
    np.testing.assert_allclose(np.median(width, 0), [e[1] - e[0] for e in edges], atol=0.08)


def test_sixteen_bit_and_colour_frames_give_the_same_edges():
    edges = [(50.2, 90.7)]
    e8 = measure_edges(band_image(edges, dtype=np.float32))[1]
    g16 = band_image(edges, dtype=np.uint16)
    e16 = measure_edges(g16)[1]
    col = np.repeat(band_image(edges, dtype=np.uint16)[:, :, None], 3, axis=2)
    ec = measure_edges(col)[1]
    for r in (e16, ec):
        np.testing.assert_allclose(r.left, e8.left, atol=0.01)
        np.testing.assert_allclose(r.right, e8.right, atol=0.01)


def test_narrow_gaps_merge_and_specks_drop():
    n = np.zeros((3, 50), np.float32)
    n[:, 5:15] = 1
    n[:, 16:30] = 1       # one-pixel gap at 15
    n[1, 40] = 1          # a speck
    runs = row_runs(n, min_width_px=2.0, min_gap_px=2.0)
    assert list(runs.count) == [1, 1, 1]
    np.testing.assert_allclose(runs.left, 4.5)
    np.testing.assert_allclose(runs.right, 29.5)
    runs = row_runs(n, min_width_px=2.0)
    assert list(runs.count) == [2, 2, 2]


def test_runs_touching_the_border_are_closed_there():
    n = np.zeros((2, 20), np.float32)
    n[:, :4] = 1
    n[:, 17:] = 1
    runs = row_runs(n, min_width_px=1)
    rows, left, right = runs.on_rows_with(2)
    np.testing.assert_allclose(left[0], [-0.5, 16.5])
    np.testing.assert_allclose(right[0], [3.5, 19.5])


def test_otsu_splits_two_populations():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 0.05, 5000), rng.normal(1, 0.05, 1000)
    t = otsu_level(np.concatenate([a, b]))
    # Otsu leans towards the bigger class but must still separate the two
    assert np.mean(a > t) < 0.01 and np.mean(b < t) < 0.01


def test_bad_images_raise_measure_error():
    with pytest.raises(MeasureError, match="shape"):
        as_gray(np.zeros((4, 4, 4, 4)))
    with pytest.raises(MeasureError, match="contrast"):
        detect_polarity(np.full((50, 50), 0.5, np.float32), feature_px=10)
    with pytest.raises(MeasureError, match="NaN"):
        as_gray(np.full((10, 10), np.nan))
    with pytest.raises(MeasureError, match="polarity"):
        estimate_background(np.zeros((10, 10), np.float32), feature_px=5, polarity="grey")


def shaded_band(a, b, *, W=200, H=20, sigma=1.2):
    """A band [a, b) whose interior level falls from 1.4 at its edges to 1 in its middle
    (a front-lit tube), blurred: the true edges are a and b."""
    from scipy.ndimage import gaussian_filter1d
    x = np.arange(W * 10) / 10.0 - 0.45        # 10x oversampled, pixel centres at integers
    inside = (x >= a) & (x < b)
    u = (x - 0.5 * (a + b)) / (0.5 * (b - a))
    prof = np.where(inside, 1.0 + 0.4 * u ** 2, 0.0)
    prof = gaussian_filter1d(prof, sigma * 10)
    prof = prof.reshape(W, 10).mean(axis=1)
    return np.repeat(prof[None, :].astype(np.float32), H, axis=0)


def test_local_levels_put_the_edges_of_a_shaded_band_back():
    a, b = 60.3, 101.8
    n = shaded_band(a, b)
    glob = row_runs(n, min_width_px=3)
    loc = row_runs(n, min_width_px=3, local_inset_px=3.0)
    # the global half level (between 0 and the median interior) sits outside the
    # brighter-edged band's true edges; the local levels put them back to within the
    # interior's own slope near the edge (0.04 per px here), several times closer
    e_glob = max(abs(glob.left[0] - a), abs(glob.right[0] - b))
    e_loc = max(abs(loc.left[0] - a), abs(loc.right[0] - b))
    assert e_glob > 0.3
    assert e_loc < 0.1 and e_loc < e_glob / 4


def test_local_levels_leave_a_flat_band_alone_and_flatness_tells_them_apart():
    n = band_image([(60.3, 101.8)], dtype=np.float32, W=200)
    n, _, _ = flatten(as_gray(n), feature_px=50)
    flat = row_runs(n, min_width_px=3)
    loc = row_runs(n, min_width_px=3, local_inset_px=3.0)
    np.testing.assert_allclose(loc.left, flat.left, atol=0.01)
    np.testing.assert_allclose(loc.right, flat.right, atol=0.01)
    from geomtrack.segment import interior_flatness
    assert interior_flatness(n, flat) < 0.05
    shaded = shaded_band(60.3, 101.8)
    assert interior_flatness(shaded, row_runs(shaded, min_width_px=3)) > 0.15


def _shadowed_profiles(shadow_depth, *, highlight=0.0, sigma=1.0, pen=4.0, width=300):
    """Rows of a dark filament (flat, contrast 0.8, edges at 100 and 116, blurred by
    sigma) beside its soft cast shadow on the left (a multiplicative darkening of the
    backdrop over [84, 112], penumbra pen), optionally with a bright highlight inside;
    returned normalised (backdrop 0, filament 1) as n = 1 - image / backdrop, / 0.8."""
    from scipy.special import erf

    x = np.arange(width, dtype=float)
    step = lambda a, s: 0.5 * (1 + erf((x - a) / (math.sqrt(2) * s)))  # noqa: E731
    shadow = shadow_depth * (step(84.0, pen) - step(112.0, pen))
    fil = step(100.0, sigma) - step(116.0, sigma)
    img = (1 - shadow) * (1 - fil) + 0.2 * fil
    if highlight:
        img = img + highlight * np.exp(-0.5 * ((x - 109.0) / 1.2) ** 2) * fil
    n = (1 - img) / 0.8
    return np.tile(n.astype(np.float32), (4, 1))


@pytest.mark.parametrize("depth", [0.45, 0.6])
def test_a_cast_shadow_joined_to_a_filament_is_cut_at_its_sharp_step(depth):
    from geomtrack.segment import sharp_edges

    n = _shadowed_profiles(depth)
    runs = row_runs(n, min_width_px=3.0)
    assert np.all(runs.left < 92)          # the shadow joined the run: a soft edge far out
    left, right = sharp_edges(n, runs.row, runs.left, runs.right, sigma_px=1.0)
    # cut at the filament's own step (where the shadow meets it the step is between
    # two levels whose half-way point is the step), the far edge untouched
    np.testing.assert_allclose(left, 100.0, atol=0.15)
    np.testing.assert_array_equal(right, runs.right)


@pytest.mark.parametrize("depth, highlight", [(0.0, 0.0), (0.0, 0.5), (0.2, 0.0)])
def test_sharp_edges_leave_a_silhouette_a_highlight_and_a_shallow_shadow_alone(depth,
                                                                                highlight):
    from geomtrack.segment import sharp_edges

    n = _shadowed_profiles(depth, highlight=highlight)
    runs = row_runs(n, min_width_px=3.0)
    left, right = sharp_edges(n, runs.row, runs.left, runs.right, sigma_px=1.0)
    np.testing.assert_array_equal(left, runs.left)
    np.testing.assert_array_equal(right, runs.right)


def test_a_band_split_by_a_highlight_is_merged_but_two_filaments_side_by_side_are_not():
    from scipy.ndimage import gaussian_filter1d

    x = np.arange(200, dtype=float)
    n = np.zeros(200)
    n[(x >= 40) & (x < 56)] = 1.0                  # a glossy filament, 16 px wide,
    n[(x >= 47) & (x < 50)] = -0.6                 # its highlight brighter than the backdrop
    n[(x >= 100) & (x < 116)] = 1.0                # two filaments 2 px apart
    n[(x >= 118) & (x < 134)] = 1.0
    n = np.tile(gaussian_filter1d(n, 1.0).astype(np.float32), (3, 1))
    plain = row_runs(n, min_width_px=3.0)
    assert plain.count[0] == 4                     # the highlight splits the first band
    runs = row_runs(n, min_width_px=3.0, split_width_px=16.0)
    assert runs.count[0] == 3
    # the merged band has the filament's own edges; the two filaments stay two
    np.testing.assert_allclose([runs.left[0], runs.right[0]], [39.5, 55.5], atol=0.05)
    np.testing.assert_allclose([runs.left[1], runs.right[2]], [99.5, 133.5], atol=0.05)


def test_limb_blur_leaves_out_a_side_that_no_limb_explains(monkeypatch):
    # One side's fits prefer a blur of 1.3 px; the other side's residual keeps
    # falling to the grid's end (a shadow joined to it, fitted as ever wider
    # limbs) and falls by more: jointly it would choose 4 px; the rule keeps the
    # side that a limb explains. With both sides at 1.3 the joint estimate stays.
    from geomtrack import segment as seg

    def fake(shadow):
        def limb_edges(n, row, left, right, *, sigma_px, **kw):
            k = len(row)
            good = np.full(k, 1e-4 * (1 + np.log(sigma_px / 1.3) ** 2))
            bad = np.full(k, 1e-2 / sigma_px ** 4) if shadow else good
            return left, right, good, bad
        return limb_edges

    rows = np.arange(20)
    edges = np.zeros(20), np.full(20, 10.0)
    monkeypatch.setattr(seg, "limb_edges", fake(True))
    assert seg.limb_blur(None, rows, *edges) == pytest.approx(1.3, rel=0.02)
    monkeypatch.setattr(seg, "limb_edges", fake(False))
    assert seg.limb_blur(None, rows, *edges) == pytest.approx(1.3, rel=0.02)


def test_limb_fit_residuals_are_mean_squares_at_every_blur_of_the_search():
    # limb_blur weighs each edge by its own residual and leaves out an edge whose
    # residual is not positive at some sigma of its grid. The residual at the
    # refined limb once came from the fine search's parabola at its vertex, which
    # a nearly flat parabola puts far beyond its three points: a negative "sum
    # of squares", and on the front_lit fixture 1339 of its 1352 edges left out.
    from geomtrack.segment import limb_edges

    rng = np.random.default_rng(0)
    for a in np.linspace(40.0, 41.0, 6):
        n = shaded_band(a, a + 16.3, H=60, sigma=1.2)
        n = n + rng.normal(0.0, 0.01, n.shape).astype(np.float32)
        runs = row_runs(n, min_width_px=3)
        for sigma in np.geomspace(0.5, 4.0, 19):
            *_, res_l, res_r = limb_edges(n, runs.row, runs.left, runs.right,
                                          sigma_px=float(sigma), return_residual=True,
                                          window_sigma_px=2.5)
            # the noise alone leaves about 1e-4 per sample
            assert np.all(res_l > 0) and np.all(res_r > 0), sigma


def _lambert_rows(D, sigma, *, noise, rows=80, seed=1, shadow=None):
    """Rows of a dark round filament (diameter D px, edges at 60.3 -+ D/2) lit by
    a Lambert lamp 20 degrees aside and 40 up, ambient 0.2, albedo 0.2, on a
    backdrop facing the camera, blurred by sigma and the pixel box (``shadow``:
    the filament's shadow on the backdrop, (offset px, penumbra sigma px,
    depth), its outline shifted across and softened); normalised
    (backdrop 0, filament's middle about 1), with Gaussian noise."""
    from scipy.ndimage import gaussian_filter1d

    ss, W, c = 20, 120, 60.3
    x = (np.arange(W * ss) + 0.5) / ss - 0.5
    u = (x - c) / (D / 2)
    inside = np.abs(u) < 1
    nz = np.sqrt(np.clip(1 - u * u, 0, 1))
    az, el = np.radians(20.0), np.radians(40.0)
    lx, lz = np.sin(az) * np.cos(el), np.cos(az) * np.cos(el)
    shade = 0.2 * (0.2 + 0.8 * np.clip(u * lx + nz * lz, 0, None))
    bg = 0.2 + 0.8 * lz
    back = np.full_like(x, bg)
    if shadow is not None:
        off, soft, depth = shadow
        back = bg * (1 - depth * gaussian_filter1d(
            (np.abs((x - c - off) / (D / 2)) < 1).astype(float), soft * ss))
    img = gaussian_filter1d(np.where(inside, shade, back), sigma * ss).reshape(W, ss).mean(axis=1)
    n = 1 - img / bg
    n = n / np.median(n[int(c - D / 4):int(c + D / 4)])
    rng = np.random.default_rng(seed)
    return (np.tile(n, (rows, 1)) + rng.normal(0.0, noise, (rows, W))).astype(np.float32)


@pytest.mark.parametrize("D, sigma, noise", [(14, 1.8, 0.02), (20, 1.6, 0.05), (10, 1.0, 0.05)])
def test_limbs_shaded_alike_are_fitted_without_the_noise_bias_of_each_rows_fit(D, sigma, noise):
    from geomtrack.segment import limb_edges

    # Each row's own fit trades its limb against the shading terms; with noise
    # the limbs spread by a pixel or more and their median lies off the truth
    # (4.5 % of the width at D = 14 px, blur 1.8 px, noise 0.02; 14 % at D = 10
    # px, noise 0.05). Rows shaded alike fitted with one shape: within 0.5 %
    # and 0.25 px of scatter.
    n = _lambert_rows(D, sigma, noise=noise)
    runs = row_runs(n, min_width_px=3)
    assert np.all(runs.count == 1)
    kw = dict(sigma_px=math.hypot(sigma, 1 / math.sqrt(12)), diameter_px=D)
    own_l, own_r = limb_edges(n, runs.row, runs.left, runs.right, **kw)
    l, r = limb_edges(n, runs.row, runs.left, runs.right, group=np.zeros(runs.row.size, int),
                      **kw)
    own_bias, bias = np.median(own_r - own_l) / D - 1, np.median(r - l) / D - 1
    assert abs(bias) < 0.005, bias
    assert np.std(r - l) < 0.25
    assert np.std(own_r - own_l) > 0.4 and np.std(r - l) < 0.5 * np.std(own_r - own_l)


def test_a_group_of_the_wrong_length_is_named():
    from geomtrack.segment import limb_edges

    n = _lambert_rows(14, 1.2, noise=0.0, rows=10)
    runs = row_runs(n, min_width_px=3)
    with pytest.raises(MeasureError, match=r"group has shape \(3,\).*shape \(10,\)"):
        limb_edges(n, runs.row, runs.left, runs.right, sigma_px=1.3, group=np.zeros(3, int))


# The shadow's penumbra makes a second basin of the sum of squares 1.5 px outside
# the limb, as deep as the true one: over eight sub-pixel phases of the filament,
# 2 (12, 4, 0.4) and 3 (-6, 4, 0.4) land in it (widths +11 to +13 %), with the
# search on a grid of 1 px as on one of 0.25 px; the first grid passed this case
# at this phase by straddling the false basin.
@pytest.mark.parametrize("offset, soft, depth", [
    (8.0, 6.0, 0.3), (3.0, 3.0, 0.5),
    pytest.param(12.0, 4.0, 0.4, marks=pytest.mark.xfail(
        strict=True, reason="a shadow's second basin of the limb fit, at this phase")),
    (-6.0, 4.0, 0.4)])
def test_dark_limb_beside_a_soft_cast_shadow(offset, soft, depth):
    from geomtrack.segment import limb_edges

    # A lamp's shadow on a backdrop close behind the filament hugs one side: a
    # penumbra far softer than the optics, at a fair share of the filament's
    # level, so the half-level crossing lies outside the limb. That side's edge
    # was kept at the crossing: 12 px wide at blur 1.2 px, the width was 6 to 14 %
    # too wide on these four; the limb model with the backdrop's level and
    # slope: within 0.7 to 3 % (the tightest penumbra, 3 px from the limb with
    # a sigma of 3 px, is the worst: no line over the window).
    D, sigma = 12, 1.2
    n = _lambert_rows(D, sigma, noise=0.0, rows=4, shadow=(offset, soft, depth))
    runs = row_runs(n, min_width_px=3)
    assert np.all(runs.count == 1)
    l, r = limb_edges(n, runs.row, runs.left, runs.right,
                      sigma_px=math.hypot(sigma, 1 / math.sqrt(12)), diameter_px=D)
    cross_off = max(runs.right[0] - (60.3 + D / 2), (60.3 - D / 2) - runs.left[0])
    assert cross_off > 0.5                       # the crossing is well outside
    assert np.all(np.abs(l - (60.3 - D / 2)) < 0.3), l
    assert np.all(np.abs(r - (60.3 + D / 2)) < 0.3), r
    assert np.all(np.abs((r - l) / D - 1) < 0.035), (r - l) / D - 1


@pytest.mark.parametrize("specular, elevation_deg, blur_px", [
    (0.0, 60.31, 2.0),      # matte, lamp 19 degrees aside: a lit limb beside a false basin
    (0.35, 60.31, 0.8),     # glossy (the front_bright fixture's shading)
    (0.35, 90.0, 0.8),      # glossy, the lamp on the camera's axis: the highlight mid-band
    (0.35, 60.31, 0.3),
])
def test_a_bright_filaments_limbs_are_fitted_at_the_silhouette(paper_scene, specular,
                                                               elevation_deg, blur_px):
    # Bright Lambert filaments with a Blinn-Phong highlight on a dark backdrop, at
    # 7 px/mm (16.7 px across), the limbs fitted with the true blur. Two faults
    # put them off by more than the 3 % allowed here: a coarse search in steps of
    # 1 px straddled the sum of squares' narrow basin at the true limb (matte,
    # blur 2 px: the lit limbs 1.5 px out, widths +10.4 %), and a window measured
    # from the half-level crossing reached the highlight (lamp on the axis: widths
    # -4.3 %); with the window measured from the limb they are -2.6 %, and
    # within 1.4 % in the other cases.
    from geomtrack import synth
    from geomtrack.segment import limb_edges
    from geomtrack.view import stretched_radius_mm

    sc = paper_scene.replace(
        render_px_per_mm=7.0, camera_px_per_mm=7.0, camera_tone="linear",
        render_lighting="front", render_polarity="bright", render_contrast=0.85,
        render_specular=specular, render_specular_exponent=60.0,
        render_light_elevation_deg=elevation_deg, render_blur_px=blur_px,
        render_photons=20000.0, render_read_noise=0.001, render_seed=14)
    img, truth = synth.render_frame(sc, 0.0)
    d = 2 * stretched_radius_mm(sc) * 7.0
    n, _, _ = flatten(img.astype(np.float32), feature_px=4 * d, polarity="bright",
                      smooth_px=1.0)
    runs = row_runs(n, min_width_px=0.3 * d)
    H = n.shape[0]
    sel = (runs.row > H // 3) & (runs.row < 2 * H // 3) & (runs.row % 4 == 0)
    sigma = math.sqrt(blur_px ** 2 + 1 / 12 + 1.0)        # the optics, the pixel, the smoothing
    fl, fr = limb_edges(n, runs.row[sel], runs.left[sel], runs.right[sel], sigma_px=sigma,
                        diameter_px=d, cast_shadows=False)
    for c in (truth["axis_x_px"] - 20 * 7.0, truth["axis_x_px"] + 20 * 7.0):
        band = np.abs(0.5 * (fl + fr) - c) < d
        assert band.sum() > 50
        width = np.median(fr[band] - fl[band])
        assert width == pytest.approx(d, rel=0.03)
        # and each limb on its own, within 0.25 px
        assert np.median(fl[band]) == pytest.approx(c - d / 2, abs=0.25)
        assert np.median(fr[band]) == pytest.approx(c + d / 2, abs=0.25)


def _blurred_bars(width, sigma, *, rows=120, level=0.97, backdrop=0.01, noise=0.01, seed=0):
    """Rows crossing one flat bar ``width`` px wide at a random sub-pixel phase,
    blurred by a Gaussian of ``sigma`` px and averaged over each pixel; the edges."""
    rng = np.random.default_rng(seed)
    x = np.arange(60)[None, :, None] + (np.arange(8)[None, None, :] + 0.5) / 8 - 0.5
    a = 20 + rng.uniform(0, 1, rows)[:, None, None]
    bar = 0.5 * (erf((x - a) / (math.sqrt(2) * sigma)) - erf((x - a - width) / (math.sqrt(2) * sigma)))
    img = backdrop + level * bar.mean(axis=2) + rng.normal(0, noise, (rows, 60))
    return img.astype(np.float32), a[:, 0, 0], a[:, 0, 0] + width


@pytest.mark.parametrize("width, sigma", [(4.5, 1.56), (6.7, 1.56), (4.5, 1.2)])
def test_a_narrow_flat_bars_levels_and_edges_are_fitted(width, sigma):
    # A bar a few sigmas wide never reaches its plateau: the median of its eroded
    # interior (normalise's level) lies below it and the half level outside the
    # edges. The fitted bar gives both levels, and then each row's edges.
    from geomtrack.segment import bar_edges, bar_levels, normalise
    img, a, c = _blurred_bars(width, sigma)
    n0, (b_med, f_med) = normalise(1.0 - img, np.ones_like(img), "dark", edge_px=1)
    runs = row_runs(n0, min_width_px=1.0)
    (b, f), s = bar_levels(n0, runs, sigma_px=sigma)
    contrast = (f - b) * (f_med - b_med)
    assert contrast == pytest.approx(0.97, rel=0.005)
    assert s == pytest.approx(math.sqrt(sigma ** 2 + 1 / 12), rel=0.03)
    n = (n0 - b) / (f - b)
    runs = row_runs(n, min_width_px=1.0)
    assert runs.row.size == img.shape[0]
    left, right = bar_edges(n, runs.row, runs.left, runs.right, sigma_px=s)
    assert np.median(right - left) == pytest.approx(width, rel=0.005)
    assert np.sqrt(np.mean((left - a) ** 2)) < 0.05
    # what the levels from the median give: a wider bar, by more than the fit's error
    half = row_runs(n0, min_width_px=1.0)
    assert np.median(half.width) - width > 0.01 * width


def test_bar_levels_start_far_off_and_refuse_a_bar_too_narrow_for_them():
    # From a blur 2.6 times too small the windows are sized again at the fitted
    # blur; a bar under 2.5 sigmas across trades its contrast for its width
    # (1.9 sigmas: contrast 16 % high), and no levels are given for it.
    from geomtrack.segment import bar_levels
    img, _, _ = _blurred_bars(4.5, 1.56)
    (b, f), s = bar_levels(img, row_runs(img, min_width_px=1.0), sigma_px=0.6)
    assert f - b == pytest.approx(0.97, rel=0.005)
    assert s == pytest.approx(math.sqrt(1.56 ** 2 + 1 / 12), rel=0.03)
    img, _, _ = _blurred_bars(3.0, 1.56)
    levels, s = bar_levels(img, row_runs(img, min_width_px=1.0), sigma_px=1.56)
    assert levels is None and math.isnan(s)


def test_bar_edges_at_the_image_border_and_beside_a_neighbour():
    # Windows cut by the border or by half the gap to the next run still fit.
    from geomtrack.segment import bar_edges, run_gaps
    img, a, c = _blurred_bars(4.5, 1.56)
    runs = row_runs(img, min_width_px=1.0)
    cut = np.ascontiguousarray(img[:, 12:])      # 8 px of backdrop left of the bar
    both = np.concatenate([cut, cut], axis=1)    # a second bar 48 px to the right
    r2 = row_runs(both, min_width_px=1.0)
    gl, gr = run_gaps(r2.row, r2.left, r2.right)
    left, right = bar_edges(both, r2.row, r2.left, r2.right, sigma_px=1.6,
                            gap_left=gl, gap_right=gr)
    assert r2.row.size == 2 * img.shape[0]
    assert np.median(right - left) == pytest.approx(4.5, rel=0.01)
    assert np.sqrt(np.mean((left[::2] - (a - 12)) ** 2)) < 0.06
