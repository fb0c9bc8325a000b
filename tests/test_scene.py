"""The scene file reader: strict validation of shared/SCENE.md."""

import math
from importlib.resources import files

import numpy as np
import pytest

from geomtrack.scene import SceneError, load_scene, scene_from_dict


def _raw(**over):
    raw = {
        "filament": {"radius_mm": 1.27, "relaxed_length_mm": 150.9, "shear_modulus_MPa": 1.43},
        "clamps": {"separation_mm": 40.0, "distance_mm": 172.0},
        "twist": {"start_deg": 0.0, "step_deg": 1.0},
        "camera": {"px_per_mm": 18.0},
    }
    for key, value in over.items():
        section, _, item = key.partition("__")
        if value is None:
            raw[section].pop(item)
        else:
            raw.setdefault(section, {})[item] = value
    return raw


def test_shared_example_is_accepted(tmp_path):
    # The example of SCENE.md, verbatim apart from its comments.
    path = tmp_path / "scene.toml"
    path.write_text("""
[filament]
radius_mm = 1.27
relaxed_length_mm = 150.9
shear_modulus_MPa = 1.43

[clamps]
separation_mm = 40.0
distance_mm = 172.0

[twist]
start_deg = 0.0
step_deg = 1.0

[camera]
px_per_mm = 18.0

[torque]
""")
    scene = load_scene(path)
    assert scene.camera.px_per_mm == 18.0
    np.testing.assert_array_equal(scene.angles_deg(4), [0.0, 1.0, 2.0, 3.0])


def test_embedded_paper_scene_is_the_papers_setup():
    scene = load_scene(files("geomtrack") / "data" / "paper.toml")
    pair = scene.pair()
    assert pair.R0 == pytest.approx(1.27e-3)
    assert pair.L == pytest.approx(0.172)
    assert pair.L / pair.L0 == pytest.approx(1.14, rel=1e-12)
    assert pair.W == pytest.approx(0.040)
    assert pair.mu == pytest.approx(1.43e6)


@pytest.mark.parametrize("key, value, culprit", [
    ("filament__radius_mm", -1.0, "filament.radius_mm"),
    ("filament__radius_mm", 0, "filament.radius_mm"),
    ("filament__shear_modulus_MPa", 0.0, "filament.shear_modulus_MPa"),
    ("clamps__distance_mm", float("nan"), "clamps.distance_mm"),
    ("clamps__separation_mm", "40", "clamps.separation_mm"),
    ("camera__px_per_mm", -3.0, "camera.px_per_mm"),
    ("twist__count", 0, "twist.count"),
    ("twist__step_deg", True, "twist.step_deg"),
    ("twist__step_deg", 0.0, "twist.step_deg"),
])
def test_bad_value_names_key_and_value(key, value, culprit):
    with pytest.raises(SceneError) as info:
        scene_from_dict(_raw(**{key: value}))
    assert culprit in str(info.value)
    assert repr(value) in str(info.value) or str(value) in str(info.value)


@pytest.mark.parametrize("key", ["filament__radius_mm", "filament__relaxed_length_mm",
                                 "clamps__separation_mm", "clamps__distance_mm"])
def test_missing_required_key_is_named(key):
    with pytest.raises(SceneError, match=key.split("__")[1]):
        scene_from_dict(_raw(**{key: None}))


def test_unknown_key_and_section_are_errors():
    with pytest.raises(SceneError, match="'radius'"):
        scene_from_dict(_raw(filament__radius=1.0))
    raw = _raw()
    raw["lights"] = {}
    with pytest.raises(SceneError, match=r"\[lights\]"):
        scene_from_dict(raw)


def test_missing_twist_protocol_is_an_error():
    with pytest.raises(SceneError, match="step_deg"):
        scene_from_dict(_raw(twist__step_deg=None))


def test_compressed_filaments_are_an_error():
    with pytest.raises(SceneError, match="clamps.distance_mm = 150.0"):
        scene_from_dict(_raw(clamps__distance_mm=150.0))


def test_overlapping_filaments_threshold_is_the_stretched_diameter():
    lam0 = 172.0 / 150.9
    d = 2 * 1.27 / math.sqrt(lam0)
    scene_from_dict(_raw(clamps__separation_mm=d * (1 + 1e-12)))
    with pytest.raises(SceneError, match="stretched filament diameter"):
        scene_from_dict(_raw(clamps__separation_mm=d * (1 - 1e-9)))


def test_angles_csv_is_relative_to_the_scene_and_checked_against_frames(tmp_path):
    (tmp_path / "angles.csv").write_text("theta_deg\n0\n1.5\n3.25\n")
    raw = _raw(twist__step_deg=None, twist__angles_csv="angles.csv")
    raw["twist"].pop("start_deg")
    scene = scene_from_dict(raw, path=tmp_path / "scene.toml")
    np.testing.assert_array_equal(scene.angles_deg(), [0.0, 1.5, 3.25])
    with pytest.raises(SceneError, match="3 angles but the sequence has 4 frames"):
        scene.angles_deg(4)


def test_unreadable_angles_csv_names_the_file(tmp_path):
    raw = _raw(twist__step_deg=None, twist__angles_csv="nowhere.csv")
    with pytest.raises(SceneError, match="nowhere.csv"):
        scene_from_dict(raw, path=tmp_path / "scene.toml")


def test_count_mismatch_with_frames_is_an_error():
    scene = scene_from_dict(_raw(twist__count=10))
    assert scene.angles_deg().shape == (10,)
    with pytest.raises(SceneError, match="twist.count = 10 but the sequence has 11 frames"):
        scene.angles_deg(11)


def test_perspective_render_needs_a_distance_outside_the_pair():
    with pytest.raises(SceneError, match="render.distance_mm"):
        scene_from_dict(_raw(render__camera="perspective"))
    with pytest.raises(SceneError, match="inside the filament pair"):
        scene_from_dict(_raw(render__camera="perspective", render__distance_mm=10.0))


def test_to_dict_round_trips():
    scene = scene_from_dict(_raw(render__seed=4, twist__count=7))
    again = scene_from_dict(scene.to_dict())
    assert again == scene


def test_replace_validates_again():
    scene = scene_from_dict(_raw())
    assert scene.replace(render_seed=3).render.seed == 3
    with pytest.raises(SceneError):
        scene.replace(clamps_distance_mm=100.0)
