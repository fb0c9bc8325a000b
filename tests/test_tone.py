"""The camera's tone curve: decoding sRGB frames to light before the edges are found."""

import warnings

import numpy as np
import pytest

from geomtrack import synth
from geomtrack.errors import GeomtrackError
from geomtrack.frames import to_grey
from geomtrack.run import measure_sequence
from geomtrack.scene import SceneError, scene_from_dict
from geomtrack.tone import decode, encode


def _srgb_reference(v):
    # IEC 61966-2-1, written out independently of geomtrack.tone
    return np.array([x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in v])


def test_decode_is_the_standard_curve_and_encode_its_inverse():
    levels = np.arange(256, dtype=np.uint8)
    light = decode(levels, "srgb")
    assert light.dtype == np.float32
    np.testing.assert_allclose(light, _srgb_reference(levels / 255.0), rtol=2e-6, atol=1e-7)
    assert np.all(np.diff(light) > 0)
    x = np.linspace(0, 1, 10001)
    np.testing.assert_allclose(decode(encode(x, "srgb"), "srgb"), x, atol=2e-7)
    # 16-bit levels are scaled by their own range
    np.testing.assert_allclose(decode(np.array([65535, 32768], np.uint16), "srgb"),
                               _srgb_reference([1.0, 32768 / 65535]), rtol=2e-6)
    lin = np.array([3, 200], np.uint8)
    assert decode(lin, "linear") is lin


def test_an_unknown_tone_is_an_error_naming_it():
    with pytest.raises(GeomtrackError, match="'gamma'"):
        decode(np.zeros(3), "gamma")
    with pytest.raises(SceneError, match="camera.tone"):
        scene_from_dict(_raw("gamma"))


def test_colour_is_decoded_channel_by_channel_before_the_luma():
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, size=(6, 5, 3), dtype=np.uint8)
    grey = to_grey(rgb, tone="srgb")
    want = _srgb_reference(rgb.reshape(-1) / 255.0).reshape(rgb.shape) @ [0.299, 0.587, 0.114]
    assert grey.dtype == np.float32
    np.testing.assert_allclose(grey, want, atol=2e-5)
    # the luma of the encoded values, decoded, is another number: the order matters
    assert np.abs(decode(to_grey(rgb), "srgb") - want).max() > 0.01


def _raw(tone, **render):
    return {"filament": {"radius_mm": 1.0, "relaxed_length_mm": 60 / 1.1,
                         "shear_modulus_MPa": 1.0},
            "clamps": {"separation_mm": 12.0, "distance_mm": 60.0},
            "twist": {"start_deg": 0.0, "step_deg": 300.0, "count": 2},
            "camera": {"px_per_mm": 4.0, "tone": tone},
            "render": {"photons": 0.0, "read_noise": 0.0, "contrast": 0.9, **render}}


def test_the_renderer_writes_what_an_srgb_camera_writes():
    lin, _ = synth.render_frame(scene_from_dict(_raw("linear")), 300.0)
    enc, _ = synth.render_frame(scene_from_dict(_raw("srgb")), 300.0)
    assert lin.dtype == enc.dtype == np.uint8
    # each is the same light, quantised once: in light, within half a level of
    # the linear frame plus half a level of the sRGB one (slope 2.3 at the top)
    err = np.abs(decode(enc, "srgb") - lin / 255.0)
    assert err.max() <= (0.5 + 0.5 * 2.3) / 255
    assert np.abs(enc.astype(int) - lin).max() > 20      # and the values differ


@pytest.fixture(scope="module")
def srgb_sequence():
    out = list(synth.render_sequence(scene_from_dict(_raw("srgb"))))
    return np.stack([o[0] for o in out]), np.array([o[1]["R_mm"] for o in out])


def test_srgb_frames_decoded_give_the_true_radius(srgb_sequence):
    frames, R_true = srgb_sequence
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = measure_sequence(scene_from_dict(_raw("srgb")), frames, progress=False)
    assert res.view["tone"] == "srgb"
    assert "sRGB" in res.provenance["grey_conversion"]
    assert list(res.status) == ["ok", "ok"]
    assert abs(res.calibration["disagreement"]) < 0.01
    assert abs(res.R_mm[1] / R_true[1] - 1) < 0.01


def test_srgb_frames_taken_as_light_look_narrow_and_the_warning_says_why(srgb_sequence):
    frames, R_true = srgb_sequence
    with pytest.warns(UserWarning, match="camera.tone = 'srgb'"):
        res = measure_sequence(scene_from_dict(_raw("linear")), frames, progress=False)
    # a dark silhouette's half-level in encoded values lies inside the edge
    assert res.calibration["disagreement"] < -0.02
    assert res.R_mm[1] / R_true[1] - 1 < -0.015


def test_shaded_srgb_frames_taken_as_light_get_the_tone_hint():
    # front-lit dark filaments 16 px wide, written through the sRGB curve: read
    # as light, the fitted limbs lie inside the silhouette, and the check's
    # warning names the tone; told the tone, the width is right
    from geomtrack.view import find_view

    raw = _raw("srgb", lighting="front", contrast=0.95, px_per_mm=8.0)
    raw["camera"]["px_per_mm"] = 8.0
    img, _ = synth.render_frame(scene_from_dict(raw), 0.0)
    raw["camera"]["tone"] = "linear"
    with pytest.warns(UserWarning, match="camera.tone = 'srgb'"):
        v = find_view(img, scene_from_dict(raw))
    assert v.shaded and v.calibration["disagreement"] < -0.05
    raw["camera"]["tone"] = "srgb"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = find_view(img, scene_from_dict(raw))
    assert abs(v.calibration["disagreement"]) < 0.02


def _raw_untold(**render):
    raw = _raw("linear", **render)
    del raw["camera"]["tone"]
    return raw


def test_a_tone_left_out_follows_from_the_frames_type():
    from geomtrack.tone import resolve
    assert resolve("auto", np.uint8) == "srgb"
    assert resolve("auto", np.uint16) == resolve("auto", np.float32) == "linear"
    assert resolve("linear", np.uint8) == "linear" and resolve("srgb", np.uint16) == "srgb"
    with pytest.raises(GeomtrackError, match="'gamma'"):
        resolve("gamma", np.uint8)
    sc = scene_from_dict(_raw_untold())
    assert sc.camera.tone == "auto"
    # a file that leaves it out round-trips without it; a stated linear stays stated
    assert "tone" not in sc.to_dict().get("camera", {})
    assert scene_from_dict(_raw("linear")).to_dict()["camera"]["tone"] == "linear"


def test_the_renderer_writes_8_bit_frames_through_srgb_and_16_bit_as_light():
    untold, _ = synth.render_frame(scene_from_dict(_raw_untold()), 300.0)
    srgb, _ = synth.render_frame(scene_from_dict(_raw("srgb")), 300.0)
    np.testing.assert_array_equal(untold, srgb)
    deep, _ = synth.render_frame(scene_from_dict(_raw_untold(bit_depth=16)), 300.0)
    deep_lin, _ = synth.render_frame(scene_from_dict(_raw("linear", bit_depth=16)), 300.0)
    np.testing.assert_array_equal(deep, deep_lin)


def test_untold_8_bit_frames_are_decoded_and_the_provenance_says_why(srgb_sequence):
    frames, R_true = srgb_sequence
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # nothing to warn about: the guess is right
        res = measure_sequence(scene_from_dict(_raw_untold()), frames, progress=False)
    assert res.view["tone"] == "srgb"
    assert "not stated" in res.provenance["grey_conversion"]
    assert "sRGB" in res.provenance["grey_conversion"]
    assert list(res.status) == ["ok", "ok"]
    assert abs(res.R_mm[1] / R_true[1] - 1) < 0.01


def test_linear_8_bit_frames_left_untold_look_wide_and_the_warning_says_why():
    # a camera with gamma off, its tone not stated: decoded as sRGB, a dark
    # silhouette's half level moves out into the backdrop
    lin = list(synth.render_sequence(scene_from_dict(_raw("linear"))))
    frames = np.stack([o[0] for o in lin])
    with pytest.warns(UserWarning, match="camera.tone = 'linear'"):
        res = measure_sequence(scene_from_dict(_raw_untold()), frames, progress=False)
    assert res.view["tone"] == "srgb"
    assert res.calibration["disagreement"] > 0.02
    # stated, the same frames measure right
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = measure_sequence(scene_from_dict(_raw("linear")), frames, progress=False)
    assert abs(res.calibration["disagreement"]) < 0.01
    assert abs(res.R_mm[1] / lin[1][1]["R_mm"] - 1) < 0.01


def test_an_srgb_sequence_is_read_in_its_levels_and_clipping_is_caught(srgb_sequence):
    # the reader keeps a grey sRGB frame's integer levels (measure_frame decodes
    # the region it measures): the same numbers as the frames decoded first,
    # and a frame clipped at full scale is caught, as it is not among floats
    frames, _ = srgb_sequence
    sc = scene_from_dict(_raw_untold())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = measure_sequence(sc, frames, progress=False)
        lin = scene_from_dict(_raw("linear"))
        light = np.stack([decode(f, "srgb") for f in frames])   # floats: taken as light
        ref = measure_sequence(lin, light, progress=False)
    np.testing.assert_array_equal(res.R_mm, ref.R_mm)
    np.testing.assert_array_equal(res.L_B_mm, ref.L_B_mm)
    clipped = frames.copy()
    clipped[1] = np.clip(clipped[1].astype(int) * 2, 0, 255).astype(np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = measure_sequence(sc, clipped, progress=False)
    assert res.status[1].startswith("saturated")
