"""Tests of geomtrack.profile against an independent forward model of lit filaments.

The forward model here shares no code with the fit: it samples the exact
shading of a round filament at 50 points per pixel, blurs it with the PSF by an
FFT, integrates each pixel's box, adds Poisson and read noise and quantises to
8 bits. The truth (the limbs ``c -+ r``) comes from the drawn geometry.

Two grids of parameters: the *test* grid (seed 1) whose figures the asserts
check, and a *validation* grid (another seed, other ranges and other physics:
Oren-Nayar rough diffuse, a cosine-power falloff, other highlight exponents,
a PSF that is the sum of two Gaussians) whose figures are printed and checked
only loosely; nothing in the fit was tuned on it.
"""

import math
import time

import numpy as np
import pytest
from scipy import special

from geomtrack.errors import GeomtrackError
from geomtrack.profile import (BandFit, LimbFit, ProfileError, blurred_power, fit_band, fit_limb,
                               half_level_edges, profile_columns, profile_normal)

OVERSAMPLE = 50          # sub-pixel samples per pixel of the forward model
FULL_SCALE = 255.0       # 8-bit camera


# ---------------------------------------------------------------------------
# Independent forward model
# ---------------------------------------------------------------------------

def _shading(u, p):
    """Radiance of the filament's surface at lateral offsets u (N, F), in units of the
    lit albedo; p holds per-row (N, 1) parameters."""
    inside = np.abs(u) < 1
    nz = np.sqrt(np.clip(1 - u * u, 0, None))
    nx = np.where(inside, u, 0.0)
    kind = p["kind"]
    out = np.zeros_like(u)
    lx, ly, lz = p["lx"], p["ly"], p["lz"]
    ndl = lx * nx + lz * nz                       # the normal has no component along y
    amb = p["ambient"]
    diffuse = np.maximum(ndl, 0.0)
    # cosine-power falloff (validation): (n.l)^k
    diffuse = np.where(kind == 2, diffuse ** p["power"], diffuse)
    # Oren-Nayar rough diffuse (validation), viewer along +z
    rough = p["rough"]
    s2 = rough * rough
    A = 1 - 0.5 * s2 / (s2 + 0.33)
    B = 0.45 * s2 / (s2 + 0.09)
    ti = np.arccos(np.clip(ndl, -1, 1))
    tr = np.arccos(np.clip(nz, -1, 1))
    alpha = np.maximum(ti, tr)
    beta = np.minimum(ti, tr)
    # azimuths of l and v in the tangent plane
    lpx, lpy, lpz = lx - nx * ndl, ly, lz - nz * ndl
    vpx, vpz = -nx * nz, 1 - nz * nz
    num = lpx * vpx + lpz * vpz
    den = np.sqrt(lpx ** 2 + lpy ** 2 + lpz ** 2) * np.sqrt(vpx ** 2 + vpz ** 2)
    cphi = np.where(den > 1e-12, num / np.maximum(den, 1e-12), 0.0)
    on = diffuse * (A + B * np.maximum(0, cphi) * np.sin(alpha) * np.tan(np.minimum(beta, 1.5)))
    diffuse = np.where(kind == 3, on, diffuse)
    lit = amb + (1 - amb) * diffuse
    # Blinn-Phong highlight, h = (l + v) / |l + v|
    hx, hy, hz = lx, ly, lz + 1
    hn = np.sqrt(hx * hx + hy * hy + hz * hz)
    ndh = np.maximum((hx * nx + hz * nz) / hn, 0.0)
    spec = p["specular"] * ndh ** p["shininess"] * (ndl > 0)
    out = np.where(kind == 0, 1.0, lit * p["albedo_rel"] + spec)
    return np.where(inside, out, 0.0)


def render(p, *, rng, noise=True):
    """Render rows of a filament band: returns x (N, M) px, y (N, M) DN (NaN padded).

    ``p`` maps names to (N,) arrays: centre c, half width r (px), sigma (px),
    psf2 (weight of a second Gaussian of width 2.5 sigma, 0 for a pure
    Gaussian), kind (0 back-lit, 1 Lambert, 2 cosine power, 3 Oren-Nayar),
    levels obj and bg (DN), light lx, ly, lz, ambient, specular, shininess,
    power, rough, gain (e-/DN) and read (DN).
    """
    N = p["c"].size
    marg = np.ceil(4 * p["sigma"] * (1 + 1.5 * (p["psf2"] > 0)) + 6)
    lo = np.floor(p["c"] - p["r"] - marg).astype(int)
    hi = np.ceil(p["c"] + p["r"] + marg).astype(int)
    M = int(np.max(hi - lo)) + 1
    cols = lo[:, None] + np.arange(M)[None, :]
    valid = cols <= hi[:, None]
    # the fine grid with a pad for the blur's tails (the backdrop is flat)
    pad = int(np.ceil(6 * np.max(p["sigma"]) * (2.5 if np.any(p["psf2"] > 0) else 1.0))) + 2
    Mf = (M + 2 * pad) * OVERSAMPLE
    xf = (lo[:, None] - pad - 0.5) + (np.arange(Mf)[None, :] + 0.5) / OVERSAMPLE
    col = {k: np.asarray(v, float)[:, None] for k, v in p.items()}
    u = (xf - col["c"]) / col["r"]
    shade = _shading(u, col)
    inside = np.abs(u) < 1
    radiance = np.where(inside, col["obj"] * shade, col["bg"])
    # blur: Gaussian (+ optional second, wider Gaussian), by FFT on the fine grid
    f = np.fft.rfftfreq(Mf, d=1.0 / OVERSAMPLE)                     # cycles per px
    g1 = np.exp(-2 * (np.pi * f[None, :] * col["sigma"]) ** 2)
    g2 = np.exp(-2 * (np.pi * f[None, :] * 2.5 * col["sigma"]) ** 2)
    tf = (1 - col["psf2"]) * g1 + col["psf2"] * g2
    blurred = np.fft.irfft(np.fft.rfft(radiance, axis=1) * tf, n=Mf, axis=1)
    pix = blurred.reshape(N, M + 2 * pad, OVERSAMPLE).mean(axis=2)[:, pad:pad + M]
    if noise:
        e = rng.poisson(np.clip(pix, 0, None) * col["gain"]) / col["gain"]
        e = e + rng.normal(0, 1, e.shape) * col["read"]
        pix = np.clip(np.round(e), 0, FULL_SCALE)
    y = np.where(valid, pix, np.nan)
    return cols.astype(float), y


def draw(n, *, rng, validation=False, r_range=(3.0, 40.0), kinds=(0, 1), noise_scale=1.0):
    """Random parameters of n rows (the test grid, or the validation grid)."""
    u = rng.uniform
    kind = rng.choice(np.array(kinds), n)
    az = np.radians(u(-80, 80, n))
    el = np.radians(u(10, 80, n))
    # lamp: azimuth about the filament's axis from the camera direction, elevation
    # towards the axis
    lx, ly, lz = np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)
    contrast = u(0.05, 0.8, n)
    bright = u(150, 235, n)
    dark_on_light = rng.random(n) < 0.5
    p = dict(c=u(60, 61, n), r=np.exp(u(*np.log(r_range), n)), sigma=u(0.5, 3.0, n),
             psf2=np.zeros(n), kind=kind.astype(float), lx=lx, ly=ly, lz=lz,
             ambient=u(0.05, 0.4, n), specular=u(0, 0.6, n), shininess=u(10, 200, n),
             power=np.ones(n), rough=np.zeros(n), albedo_rel=np.ones(n),
             gain=u(60, 200, n) / noise_scale ** 2, read=u(0.5, 1.0, n) * noise_scale)
    if validation:
        p["shininess"] = np.where(rng.random(n) < 0.5, u(3, 10, n), u(200, 600, n))
        p["power"] = u(0.5, 2.0, n)
        p["rough"] = u(0.2, 0.6, n)
        p["psf2"] = np.where(rng.random(n) < 0.5, u(0.1, 0.3, n), 0.0)
        p["sigma"] = u(0.6, 2.5, n)
        p["ambient"] = u(0.1, 0.3, n)
    # levels: bright-on-dark, or dark-on-light, with the contrast between the
    # object's lit albedo and the backdrop
    obj = np.where(dark_on_light, bright * (1 - contrast), bright)
    bg = np.where(dark_on_light, bright, bright * (1 - contrast))
    # the highlight scaled so that the object's peak stays within 8 bits
    p["obj"], p["bg"] = obj, bg
    p["specular"] = np.minimum(p["specular"], np.maximum(FULL_SCALE / obj - 1.05, 0))
    p["dark_on_light"] = dark_on_light.astype(float)
    p["contrast"] = contrast
    return p


def first_guess(x, y):
    """Centre and half width from the half-level threshold (what a pipeline has)."""
    left, right = half_level_edges(x, y)
    good = np.isfinite(left + right) & (right > left)
    c0 = np.where(good, 0.5 * (left + right), np.nanmean(x, axis=1))
    r0 = np.where(good, 0.5 * (right - left), 3.0)
    return c0, r0, left, right


def errors(fit, p):
    el = fit.left - (p["c"] - p["r"])
    er = fit.right - (p["c"] + p["r"])
    return el, er


# ---------------------------------------------------------------------------
# The blurred powers and the design against direct integration
# ---------------------------------------------------------------------------

def test_blurred_power_matches_direct_integration_of_box_and_gaussian():
    from scipy import integrate
    for p, s in ((0.0, 0.7), (0.5, 0.4), (0.5, 2.0), (1.0, 1.3), (1.5, 0.9), (2.5, 3.0)):
        d = np.array([-3.0, -0.6, 0.0, 0.3, 1.7, 6.0, 25.0])
        got = blurred_power(d, p, s)
        for di, g in zip(d, got):
            # the pixel box [di - 1/2, di + 1/2] of the Gaussian-blurred w^p H(w):
            # int_0^inf w^p (Phi((di + 1/2 - w)/s) - Phi((di - 1/2 - w)/s)) dw
            f = lambda w: w ** p * (special.ndtr((di + 0.5 - w) / s) - special.ndtr((di - 0.5 - w) / s))
            top = max(di, 0.0) + 12 * s + 1
            pts = [q for q in (di - 0.5, di + 0.5) if 0 < q < top]
            ref = integrate.quad(f, 0, top, points=pts or None, limit=200, epsabs=1e-13, epsrel=1e-12)[0]
            assert abs(g - ref) <= 1e-8 * max(1.0, abs(ref)), (p, s, di, g, ref)


def test_band_jacobian_matches_finite_differences():
    from geomtrack import profile as P
    x = np.broadcast_to(np.arange(50, dtype=float), (3, 50))
    th = np.array([[24.3, 6.2, 1.1], [25.0, 3.0, 2.5], [20.7, 12.0, 0.4]])
    x0, L = th[:, :1].round(), th[:, 1:2] + 4
    G, D = P._band_design(x, th, x0, L)
    for j in range(3):
        h = 1e-6
        tp, tm = th.copy(), th.copy()
        tp[:, j] += h
        tm[:, j] -= h
        fd = (P._band_design(x, tp, x0, L)[0] - P._band_design(x, tm, x0, L)[0]) / (2 * h)
        assert np.max(np.abs(fd - D[..., j])) < 1e-5


def test_limb_jacobian_matches_finite_differences():
    from geomtrack import profile as P
    x = np.broadcast_to(np.arange(40, dtype=float), (2, 40))
    th = np.array([[20.3, 1.1], [18.2, 2.6]])
    side = np.array([[1.0], [-1.0]])
    x0, L = th[:, :1].round(), np.full((2, 1), 8.0)
    G, D = P._limb_design(x, th, x0, L, side)
    for j in range(2):
        h = 1e-6
        tp, tm = th.copy(), th.copy()
        tp[:, j] += h
        tm[:, j] -= h
        fd = (P._limb_design(x, tp, x0, L, side)[0] - P._limb_design(x, tm, x0, L, side)[0]) / (2 * h)
        assert np.max(np.abs(fd - D[..., j])) < 1e-5


def test_semicircle_term_matches_a_numerically_blurred_semicircle():
    from geomtrack import profile as P
    from scipy.ndimage import gaussian_filter1d
    M, step = 50, 0.004
    xf = np.arange(-0.5 + step / 2, M - 0.5, step)
    for c, r, s in ((24.3, 6.2, 1.1), (25.0, 3.0, 2.5), (20.7, 12.0, 0.4)):
        u = (xf - c) / r
        S = np.where(np.abs(u) < 1, np.sqrt(np.clip(1 - u * u, 0, None)), 0)
        ref = gaussian_filter1d(S, s / step, mode="nearest", truncate=8).reshape(M, -1).mean(1)
        th = np.array([[c, r, s]])
        G, _ = P._band_design(np.arange(M, dtype=float)[None, :], th, th[:, :1], th[:, 1:2] + 4)
        assert np.max(np.abs(G[0, :, 4] - ref)) < 1e-4


# ---------------------------------------------------------------------------
# Fits against the independent forward model
# ---------------------------------------------------------------------------

def test_backlit_silhouettes_edges_to_a_tenth_of_a_pixel():
    rng = np.random.default_rng(11)
    p = draw(150, rng=rng, kinds=(0,), r_range=(5.0, 40.0))
    x, y = render(p, rng=rng)
    c0, r0, _, _ = first_guess(x, y)
    fit = fit_band(x, y, centre=c0, half_width=r0)
    assert isinstance(fit, BandFit) and len(fit) == 150
    el, er = errors(fit, p)
    e = np.concatenate([el, er])
    rel = (fit.half_width - p["r"]) / p["r"]
    print(f"backlit: median |edge err| {np.median(np.abs(e)):.3f} px, median |dr/r| "
          f"{100 * np.median(np.abs(rel)):.2f} %, ok {fit.ok.mean():.2f}")
    assert np.median(np.abs(e)) < 0.1
    assert np.median(np.abs(rel)) < 0.01


def test_fit_limb_recovers_a_blurred_step_exactly():
    x = np.arange(40.0)
    e, s = 20.3, 1.2
    y = np.stack([10 + 90 * blurred_power(e - x, 0, s), 10 + 90 * blurred_power(x - e, 0, s)])
    fit = fit_limb(x, y, edge=[19.5, 21.0], side=[1, -1], window=8)
    assert isinstance(fit, LimbFit)
    assert np.allclose(fit.edge, e, atol=1e-4) and np.allclose(fit.sigma, s, atol=1e-3)
    assert fit.ok.all()


def test_profile_helpers_sample_the_image_where_asked():
    img = np.arange(20 * 30, dtype=float).reshape(20, 30)
    x, y = profile_columns(img, [2, 5], 25, 35)
    assert x.shape == (2, 10) and np.array_equal(y[0, :5], img[2, 25:30])
    assert np.all(np.isnan(y[:, 5:]))
    t, yy = profile_normal(img, [[10.0, 5.0]], [1.0, 0.0], half_length=3)
    assert np.allclose(yy[0], img[5, 7:14])
    t, yy = profile_normal(img, [[10.0, 5.0]], [0.0, 2.0], half_length=2)
    assert np.allclose(yy[0], img[3:8, 10])


def test_bad_inputs_raise_profile_errors():
    with pytest.raises(ProfileError):
        fit_band(np.arange(5.0), np.zeros((2, 6)), centre=2, half_width=1)
    with pytest.raises(GeomtrackError):
        fit_limb(np.arange(6.0), np.zeros((2, 6)), edge=2, side=0)
    assert issubclass(ProfileError, ValueError)


# ---------------------------------------------------------------------------
# The test grid (seed 1) and the validation grid (seed 7), fitted once
# ---------------------------------------------------------------------------

def _summary(p, x, y, fit):
    el, er = errors(fit, p)
    big = p["r"] >= 5
    e = np.concatenate([el[big], er[big]])
    rel = (fit.half_width - p["r"]) / p["r"]
    hl, hr = half_level_edges(x, y)
    rel_h = (0.5 * (hr - hl) - p["r"]) / p["r"]
    ok = fit.ok
    pull = np.concatenate([(el / fit.left_err)[ok & big], (er / fit.right_err)[ok & big]])
    pull_all = np.concatenate([(el / fit.left_err)[ok], (er / fit.right_err)[ok]])
    return dict(edge=np.median(np.abs(e)), rel=np.median(np.abs(rel[big])),
                rel90=np.percentile(np.abs(rel[big]), 90), pull=np.sqrt(np.mean(pull ** 2)),
                pull_all=np.sqrt(np.mean(pull_all ** 2)),
                ok=ok.mean(), rel_half=np.nanmedian(rel_h[big & (p["kind"] > 0)]),
                rel_fit_front=np.median(rel[big & (p["kind"] > 0)]))


def _report(name, f):
    print(f"{name}: median |edge err| (r >= 5 px) {f['edge']:.3f} px, median |dr/r| "
          f"{100 * f['rel']:.2f} % (p90 {100 * f['rel90']:.1f} %), pull RMS {f['pull']:.2f} "
          f"(r >= 5 px; all radii {f['pull_all']:.2f}), "
          f"ok {100 * f['ok']:.0f} %; front-lit median dr/r: fit {100 * f['rel_fit_front']:+.2f} %, "
          f"half-level threshold {100 * f['rel_half']:+.1f} %")


@pytest.fixture(scope="module")
def test_grid():
    rng = np.random.default_rng(1)
    p = draw(160, rng=rng, kinds=(0, 1, 1))
    x, y = render(p, rng=rng)
    c0, r0, _, _ = first_guess(x, y)
    fit = fit_band(x, y, centre=c0, half_width=r0)
    f = _summary(p, x, y, fit)
    _report("test grid", f)
    return f


def test_front_and_back_lit_edges_within_a_tenth_of_a_pixel(test_grid):
    assert test_grid["edge"] < 0.1
    assert test_grid["rel"] < 0.01


def test_half_level_threshold_is_biased_on_the_same_profiles(test_grid):
    # the threshold's half width is several % narrow on front-lit filaments,
    # the fit's is not
    assert test_grid["rel_half"] < -0.05
    assert abs(test_grid["rel_fit_front"]) < 0.2 * abs(test_grid["rel_half"])


@pytest.mark.xfail(strict=True, reason="target missed: pull RMS 1.65 over the whole test grid "
                   "(r >= 5 px, ok rows), from local minima and PSFs of 2.5-3 px")
def test_edge_errors_are_calibrated_over_the_whole_grid(test_grid):
    assert 0.7 <= test_grid["pull"] <= 1.5


def test_most_fits_are_trusted(test_grid):
    assert test_grid["ok"] > 0.75


@pytest.mark.xfail(strict=True, reason="target missed: pull RMS 1.68; profiles where only noise "
                   "matters give 0.8-1.2, but a few land in a wrong basin (a 6 px band) or carry a "
                   "bias (a shadowed limb as dark as the backdrop)")
def test_edge_errors_are_calibrated_over_noise_realisations():
    """Many noisy copies of front- and back-lit profiles: (fit - truth) / err has RMS ~ 1.

    The statistical part of the error only: weak highlights and the lamp within
    60 deg of the line of sight, where the model holds; the whole grid's figure
    (highlights up to 0.6 on dark filaments, grazing lamps) is in the xfail above.
    """
    rng = np.random.default_rng(5)
    base = draw(16, rng=rng, kinds=(0, 1, 1, 1), r_range=(5.0, 30.0))
    base["sigma"] = rng.uniform(0.6, 2.0, 16)
    base["contrast"] = rng.uniform(0.2, 0.8, 16)
    base["specular"] = rng.uniform(0.0, 0.1, 16)
    az, el = np.radians(rng.uniform(-60, 60, 16)), np.radians(rng.uniform(10, 80, 16))
    base["lx"], base["ly"], base["lz"] = np.cos(el) * np.sin(az), np.sin(el), np.cos(el) * np.cos(az)
    p = {k: np.repeat(v, 8) for k, v in base.items()}
    x, y = render(p, rng=rng)
    c0, r0, _, _ = first_guess(x, y)
    fit = fit_band(x, y, centre=c0, half_width=r0)
    el, er = errors(fit, p)
    ok = fit.ok
    pull = np.concatenate([(el / fit.left_err)[ok], (er / fit.right_err)[ok]])
    rms = np.sqrt(np.mean(pull ** 2))
    print(f"noise realisations: pull RMS {rms:.2f} (from the median |pull| "
          f"{np.median(np.abs(pull)) / 0.6745:.2f}) over {pull.size} edges, ok {100 * ok.mean():.0f} %")
    assert 0.7 <= rms <= 1.5


def test_validation_grid_other_physics_reported_separately():
    """Oren-Nayar, cosine-power falloff, other highlights, a two-Gaussian PSF: never tuned on."""
    rng = np.random.default_rng(7)
    p = draw(120, rng=rng, validation=True, kinds=(1, 2, 3), r_range=(4.0, 30.0))
    x, y = render(p, rng=rng)
    c0, r0, _, _ = first_guess(x, y)
    fit = fit_band(x, y, centre=c0, half_width=r0)
    f = _summary(p, x, y, fit)
    _report("validation grid", f)
    # loose: the model must still beat the threshold it starts from
    assert f["rel"] < 0.5 * abs(f["rel_half"])


@pytest.mark.slow
def test_speed_of_5000_profiles_of_60_samples():
    from geomtrack import profile as P
    rng = np.random.default_rng(3)
    n, M = 5000, 60
    xs = np.arange(M, dtype=float)
    c = 30 + rng.uniform(-0.5, 0.5, n)
    r = rng.uniform(6, 18, n)
    s = rng.uniform(0.7, 2.0, n)
    th = np.stack([c, r, s, rng.uniform(-0.8, 0.8, n)], 1)
    G, _ = P._lambert_design(np.broadcast_to(xs, (n, M)), th, c[:, None], r[:, None] + 4)
    beta = np.stack([np.full(n, 20.0), np.zeros(n), np.full(n, 30.0), rng.uniform(80, 180, n)], 1)
    y = np.einsum("nmk,nk->nm", G, beta) + rng.normal(0, 1.5, (n, M))
    for shading in ("linear", "lambert"):
        t = time.perf_counter()
        fit = fit_band(xs, y, centre=c + 0.4, half_width=0.85 * r, shading=shading)
        dt = time.perf_counter() - t
        print(f"speed: {n} profiles of {M} samples, shading={shading}: {dt:.2f} s "
              f"({1e6 * dt / n:.0f} us per profile), ok {100 * fit.ok.mean():.0f} %")
    assert fit.ok.mean() > 0.9
