"""The scene file reader: strict validation of the contract of docs/scene_format.md."""

import math
import re
import warnings

import numpy as np
import pytest

from geomtrack.scene import (LIMITS, MAX_COUNT, MIN_FILAMENT_PX, SceneError, SceneWarning,
                             load_scene,
                             scene_from_dict)


def test_documented_example_is_accepted(tmp_path):
    # The example of docs/scene_format.md, verbatim apart from its comments.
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


def test_embedded_paper_scene_is_the_papers_setup(paper_scene):
    pair = paper_scene.pair()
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
def test_bad_value_names_key_and_value(key, value, culprit, scene_raw):
    with pytest.raises(SceneError) as info:
        scene_from_dict(scene_raw(**{key: value}))
    assert culprit in str(info.value)
    assert repr(value) in str(info.value) or str(value) in str(info.value)


@pytest.mark.parametrize("key", ["filament__radius_mm", "filament__relaxed_length_mm",
                                 "clamps__separation_mm", "clamps__distance_mm"])
def test_missing_required_key_is_named(key, scene_raw):
    with pytest.raises(SceneError, match=key.split("__")[1]):
        scene_from_dict(scene_raw(**{key: None}))


def test_unknown_key_and_section_are_errors(scene_raw):
    with pytest.raises(SceneError, match="'radius'"):
        scene_from_dict(scene_raw(filament__radius=1.0))
    raw = scene_raw()
    raw["lights"] = {}
    with pytest.raises(SceneError, match=r"\[lights\]"):
        scene_from_dict(raw)


def test_missing_twist_protocol_is_an_error(scene_raw):
    with pytest.raises(SceneError, match="step_deg"):
        scene_from_dict(scene_raw(twist__step_deg=None))


def test_compressed_filaments_are_an_error(scene_raw):
    with pytest.raises(SceneError, match="clamps.distance_mm = 150.0"):
        scene_from_dict(scene_raw(clamps__distance_mm=150.0))


def test_overlapping_filaments_threshold_is_the_stretched_diameter(scene_raw):
    lam0 = 172.0 / 150.9
    d = 2 * 1.27 / math.sqrt(lam0)
    scene_from_dict(scene_raw(clamps__separation_mm=d * (1 + 1e-12)))
    with pytest.raises(SceneError, match="stretched filament diameter"):
        scene_from_dict(scene_raw(clamps__separation_mm=d * (1 - 1e-9)))


def test_angles_csv_is_relative_to_the_scene_and_checked_against_frames(tmp_path, scene_raw):
    (tmp_path / "angles.csv").write_text("theta_deg\n0\n1.5\n3.25\n")
    raw = scene_raw(twist__step_deg=None, twist__angles_csv="angles.csv")
    raw["twist"].pop("start_deg")
    scene = scene_from_dict(raw, path=tmp_path / "scene.toml")
    np.testing.assert_array_equal(scene.angles_deg(), [0.0, 1.5, 3.25])
    with pytest.raises(SceneError, match="3 angles but the sequence has 4 frames"):
        scene.angles_deg(4)


def test_unreadable_angles_csv_names_the_file(tmp_path, scene_raw):
    raw = scene_raw(twist__step_deg=None, twist__angles_csv="nowhere.csv")
    with pytest.raises(SceneError, match="nowhere.csv"):
        scene_from_dict(raw, path=tmp_path / "scene.toml")


def test_count_mismatch_with_frames_is_an_error(scene_raw):
    scene = scene_from_dict(scene_raw(twist__count=10))
    assert scene.angles_deg().shape == (10,)
    with pytest.raises(SceneError, match="twist.count = 10 but the sequence has 11 frames"):
        scene.angles_deg(11)


def test_perspective_render_needs_a_distance_outside_the_pair(scene_raw):
    with pytest.raises(SceneError, match="render.distance_mm"):
        scene_from_dict(scene_raw(render__camera="perspective"))
    with pytest.raises(SceneError, match="inside the filament pair"):
        scene_from_dict(scene_raw(render__camera="perspective", render__distance_mm=10.0))


def test_to_dict_round_trips(scene_raw):
    scene = scene_from_dict(scene_raw(render__seed=4, twist__count=7))
    again = scene_from_dict(scene.to_dict())
    assert again == scene


def test_replace_validates_again(scene_raw):
    scene = scene_from_dict(scene_raw())
    assert scene.replace(render_seed=3).render.seed == 3
    with pytest.raises(SceneError):
        scene.replace(clamps_distance_mm=100.0)


# --- plausibility in the scene's units ------------------------------------------------
def _quiet(raw):
    """scene_from_dict with every SceneWarning turned into an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        return scene_from_dict(raw)


def test_the_paper_scene_raises_no_warning(scene_raw):
    _quiet(scene_raw(twist__count=1801))


def test_a_radius_in_metres_is_an_error_with_a_camera_and_a_warning_without(scene_raw):
    # 0.8 mm typed in metres: 0.03 px wide at 18 px/mm
    with pytest.raises(SceneError, match=r"filament\.radius_mm = 0\.0008.*px.*metres"):
        scene_from_dict(scene_raw(filament__radius_mm=0.0008))
    with pytest.warns(SceneWarning, match=r"filament\.radius_mm = 0\.0008 .*metres") as rec:
        scene = scene_from_dict(scene_raw(filament__radius_mm=0.0008, camera__px_per_mm=None))
    assert scene.filament.radius_mm == 0.0008      # a warning: the value is kept
    # attributed to the line that built the scene, not to the validation code
    assert {w.filename for w in rec} == {__file__}


@pytest.mark.parametrize("key, value", [
    ("filament__relaxed_length_mm", 0.1509), ("clamps__distance_mm", 0.172),
    ("clamps__separation_mm", 0.04)])
def test_lengths_in_metres_warn_naming_the_key(scene_raw, key, value):
    # the whole scene in metres, so that each length is consistent with the others
    metres = {"filament__radius_mm": 0.00127, "filament__relaxed_length_mm": 0.1509,
              "clamps__separation_mm": 0.04, "clamps__distance_mm": 0.172,
              "camera__px_per_mm": None}
    with pytest.warns(SceneWarning) as record:
        scene_from_dict(scene_raw(**metres))
    dotted = key.replace("__", ".")
    assert any(dotted in str(w.message) and "metres" in str(w.message) for w in record)


def test_the_2_px_threshold_is_the_stretched_diameter_times_the_scale(scene_raw):
    lam0 = 172.0 / 150.9
    px = 3.0
    # R0 whose stretched diameter 2 R0/sqrt(lambda0) is exactly MIN_FILAMENT_PX / px
    r_min = MIN_FILAMENT_PX / px * math.sqrt(lam0) / 2
    # frames at the camera's scale: below the threshold they cannot be measured
    _quiet(scene_raw(filament__radius_mm=r_min * (1 + 1e-9), camera__px_per_mm=px))
    with pytest.raises(SceneError, match=r"camera\.px_per_mm"):
        scene_from_dict(scene_raw(filament__radius_mm=r_min * (1 - 1e-9), camera__px_per_mm=px))
    # a synthetic scene may still draw them: a warning naming the render scale
    over = {"render__px_per_mm": px, "camera__px_per_mm": 50.0}
    _quiet(scene_raw(filament__radius_mm=r_min * (1 + 1e-9), **over))
    with pytest.warns(SceneWarning, match=r"render\.px_per_mm = 3\.0 .*px wide"):
        scene_from_dict(scene_raw(filament__radius_mm=r_min * (1 - 1e-9), **over))


def test_a_coarse_camera_is_named_as_such_not_as_metres(scene_raw):
    # the paper's 1.27 mm radius is a plausible length: at 0.5 px/mm the scale is the
    # problem, and no "1.27 m would be 1270 mm" is offered
    with pytest.raises(SceneError) as exc:
        scene_from_dict(scene_raw(camera__px_per_mm=0.5))
    msg = str(exc.value)
    assert "camera.px_per_mm = 0.5 px/mm is too coarse" in msg, msg
    need = MIN_FILAMENT_PX / (2 * 1.27 / math.sqrt(172.0 / 150.9))
    assert f"at least {need:.3g} px/mm" in msg, msg
    assert "metres" not in msg and "1270" not in msg
    # the render's scale alike, as a warning
    with pytest.warns(SceneWarning, match=r"render\.px_per_mm = 0\.5 px/mm is too coarse") \
            as rec:
        scene_from_dict(scene_raw(render__px_per_mm=0.5))
    assert not [w for w in rec if "metres" in str(w.message) and "px wide" in str(w.message)]
    # a radius that does look like metres keeps its hint
    with pytest.raises(SceneError, match=r"0\.0008 m would be filament\.radius_mm = 0\.8"):
        scene_from_dict(scene_raw(filament__radius_mm=0.0008))


def test_lengths_in_metres_beside_a_separation_in_mm_get_the_metres_hint(scene_raw):
    # L0 and L typed in metres, W in mm: W/L = 233, beyond the tested geometry; the
    # likely mistake is named with the mm each would be
    with pytest.raises(SceneError) as exc:
        scene_from_dict(scene_raw(filament__relaxed_length_mm=0.1509,
                                  clamps__distance_mm=0.172))
    msg = str(exc.value)
    assert "233 times" in msg and "not tested beyond" in msg, msg
    assert "0.1509 m would be filament.relaxed_length_mm = 150.9" in msg, msg
    assert "0.172 m would be clamps.distance_mm = 172" in msg, msg
    # lengths of a plausible size beyond the ratio get no metres hint
    with pytest.raises(SceneError) as exc:
        scene_from_dict(scene_raw(filament__radius_mm=0.1, filament__relaxed_length_mm=3.0,
                                  clamps__distance_mm=3.2, clamps__separation_mm=400.0,
                                  camera__px_per_mm=None))
    assert "not tested beyond" in str(exc.value) and "metres" not in str(exc.value)


@pytest.mark.parametrize("key, value, culprit", [
    # each of these used to crash inside the model or the conversion to SI
    ("filament__radius_mm", 1e-308, "filament.radius_mm"),        # ZeroDivisionError
    ("clamps__separation_mm", 1e308, "clamps.separation_mm"),     # OverflowError
    ("clamps__distance_mm", 10 ** 400, "clamps.distance_mm"),     # int too large
    ("filament__shear_modulus_MPa", 1e-320, "filament.shear_modulus_MPa"),
    ("filament__shear_modulus_MPa", 1e308, "filament.shear_modulus_MPa"),
    ("filament__relaxed_length_mm", 1e-300, "filament.relaxed_length_mm"),
    ("camera__px_per_mm", 1e300, "camera.px_per_mm"),
    ("camera__px_per_mm", float("inf"), "camera.px_per_mm"),
    ("twist__start_deg", 1e308, "twist.start_deg"),
    ("twist__step_deg", -1e300, "twist.step_deg"),
    ("twist__step_deg", float("nan"), "twist.step_deg"),
])
def test_values_outside_the_float_safe_range_are_scene_errors(scene_raw, key, value,
                                                              culprit):
    with pytest.raises(SceneError, match=culprit.replace(".", r"\.")) as info:
        scene_from_dict(scene_raw(**{key: value}))
    assert len(str(info.value)) < 400          # a 400-digit value is cut short


def test_an_angle_of_the_csv_outside_the_range_names_its_line(tmp_path, scene_raw):
    (tmp_path / "angles.csv").write_text("theta_deg\n0\n1e300\n")
    raw = scene_raw(twist__step_deg=None, twist__angles_csv="angles.csv")
    with pytest.raises(SceneError, match=r"twist\.angles_csv: line 3 .*1e300"):
        scene_from_dict(raw, path=tmp_path / "scene.toml")


def test_a_start_step_protocol_that_leaves_the_range_names_step_deg(scene_raw):
    hi = LIMITS["twist.angle_deg"][1]
    with pytest.raises(SceneError, match=r"twist\.step_deg"):
        scene_from_dict(scene_raw(twist__step_deg=hi / 10, twist__count=12))
    scene = scene_from_dict(scene_raw(twist__step_deg=hi / 10))   # count unknown yet
    assert scene.angles_deg(11)[-1] == pytest.approx(hi)
    with pytest.raises(SceneError, match=r"twist\.step_deg"):
        scene.angles_deg(12)


@pytest.mark.parametrize("over, culprit", [
    ({"filament__radius_mm": 1e-4, "camera__px_per_mm": None}, "clamps.separation_mm"),
    ({"clamps__distance_mm": 0.3, "filament__relaxed_length_mm": 0.25,
      "camera__px_per_mm": None}, "clamps.distance_mm"),
])
def test_ratios_outside_the_tested_geometry_are_errors(scene_raw, over, culprit):
    with pytest.raises(SceneError, match=culprit.replace(".", r"\.")):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SceneWarning)
            scene_from_dict(scene_raw(**over))


def test_every_scene_within_the_limits_solves_to_finite_numbers():
    """Corners and random draws of the accepted ranges: model.solve runs without a
    float warning and gives finite arrays, so the limits are the model's."""
    import itertools

    import geomtrack.model as model

    lo, hi = LIMITS["filament.radius_mm"]
    wr_max = LIMITS["separation_over_radius"][1]
    wl_max = LIMITS["separation_over_distance"][1]
    rng = np.random.default_rng(7)
    cases = list(itertools.product([lo, 1.0, hi / 10], [1.0, 1 + 1e-9, wr_max / 2],
                                   [lo, 1.0, hi], [1.0, 1e3, 1e12],
                                   [LIMITS["filament.shear_modulus_MPa"][0]]))
    cases += [(10 ** rng.uniform(-6, 5), 10 ** rng.uniform(0, 4.9), 10 ** rng.uniform(-6, 6),
               10 ** rng.uniform(0, 6), 10 ** rng.uniform(-9, 9)) for _ in range(40)]
    theta = np.radians(np.linspace(-1800.0, 1800.0, 21))
    solved = 0
    for R0, wr, L0, lam, mu in cases:
        L = L0 * lam
        W = 2 * R0 / math.sqrt(lam) * wr
        if not (L <= hi and lo <= W <= hi and W <= wl_max * L and W <= wr_max * R0):
            continue
        raw = {"filament": {"radius_mm": R0, "relaxed_length_mm": L0,
                            "shear_modulus_MPa": mu},
               "clamps": {"separation_mm": W, "distance_mm": L}, "twist": {"step_deg": 1.0}}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SceneWarning)
            warnings.simplefilter("error", RuntimeWarning)
            sol = model.solve(scene_from_dict(raw).pair(), theta)
        for name in ("energy", "torque", "L_B", "R", "stretch"):
            assert np.all(np.isfinite(getattr(sol, name))), (R0, W, L0, L, mu, name)
        solved += 1
    assert solved >= 40


def test_a_modulus_in_pascals_warns(scene_raw):
    with pytest.warns(SceneWarning, match=r"filament\.shear_modulus_MPa.*Pa"):
        scene_from_dict(scene_raw(filament__shear_modulus_MPa=1.43e6))


def test_a_step_of_exactly_round_degrees_in_radians_is_an_error(scene_raw):
    for k in (1.0, 0.5, 2.5):
        with pytest.raises(SceneError, match=rf"twist\.step_deg.*{k:g} degrees in radians"):
            scene_from_dict(scene_raw(twist__step_deg=math.radians(k)))
    # rounded to six digits it is 1 degree in radians to 1e-6 only: a warning, since
    # a six-digit degree step can match that closely by chance
    with pytest.warns(SceneWarning, match=r"twist\.step_deg.*1 degrees in radians"):
        scene_from_dict(scene_raw(twist__step_deg=0.0174533))
    # short decimal steps are degree steps, however small; large steps of many
    # decimals are degrees too (their k would be within 1e-6 of a 0.01 grid by chance)
    for step in (0.01, 0.25, 0.001, 0.0175, 123.4567, 36.1234, 7.123456):
        scene_from_dict(scene_raw(twist__step_deg=step))


def test_an_angles_csv_in_radians_is_an_error_or_a_warning(tmp_path, scene_raw):
    raw = scene_raw(twist__step_deg=None, twist__start_deg=None,
                    twist__angles_csv="angles.csv")
    path = tmp_path / "scene.toml"
    exact = np.radians(np.arange(0.0, 1801.0, 1.0))      # five turns, every degree
    (tmp_path / "angles.csv").write_text("\n".join(repr(float(a)) for a in exact) + "\n")
    with pytest.raises(SceneError, match=r"twist\.angles_csv.*1 degrees in radians"):
        scene_from_dict(raw, path=path)
    # written with four decimals the steps are no longer exact: a warning, that names
    # the key and the radians
    (tmp_path / "angles.csv").write_text("\n".join(f"{a:.4f}" for a in exact) + "\n")
    with pytest.warns(SceneWarning, match=r"twist\.angles_csv.*31\.41.*radians"):
        scene_from_dict(raw, path=path)


def test_a_short_run_in_degrees_that_could_be_radians_warns_only_below_contact(scene_raw):
    # 0 to 31.4 in steps of 0.0175: five turns in radians, or 31 degrees
    with pytest.warns(SceneWarning, match=r"twist\.step_deg.*never reaching contact"):
        scene_from_dict(scene_raw(twist__step_deg=0.0175, twist__count=1796))
    # the same steps past theta_c (173 degrees here) are a real fine scan
    _quiet(scene_raw(twist__start_deg=150.0, twist__step_deg=0.0175, twist__count=1796))
    # whole-degree frames before contact are an ordinary short run
    _quiet(scene_raw(twist__count=10))


def test_a_written_scene_file_loads_as_its_dictionary(write_scene, make_scene, tmp_path):
    path = write_scene(render__seed=5, twist__count=12, torque__csv="torque.csv")
    scene = load_scene(path)
    assert scene == make_scene(render__seed=5, twist__count=12, torque__csv="torque.csv",
                               path=path)
    assert scene.torque_csv_path() == tmp_path / "torque.csv"


def test_replace_checks_every_key_again(make_scene):
    scene = make_scene()
    for item, value, culprit in (("camera_px_per_mm", -1.0, "camera.px_per_mm"),
                                 ("filament_shear_modulus_MPa", 1e-320,
                                  "filament.shear_modulus_MPa"),
                                 ("twist_step_deg", 1e308, "twist.step_deg")):
        with pytest.raises(SceneError, match=culprit.replace(".", r"\.")):
            scene.replace(**{item: value})


# --- the text of angles_csv and scene.toml ---------------------------------------
def _angles_scene(tmp_path, scene_raw, data, **twist):
    (tmp_path / "angles.csv").write_bytes(data)
    raw = scene_raw(twist__step_deg=None, twist__start_deg=None,
                    twist__angles_csv="angles.csv",
                    **{f"twist__{k}": v for k, v in twist.items()})
    return scene_from_dict(raw, path=tmp_path / "scene.toml")


def test_an_angles_csv_that_is_not_utf8_is_a_scene_error_naming_the_key(tmp_path, scene_raw):
    with pytest.raises(SceneError, match=r"twist\.angles_csv.*not UTF-8.*0xff at offset 4"):
        _angles_scene(tmp_path, scene_raw, b"0\n1\n\xff2\n")
    # UTF-16 (as some spreadsheets save "Unicode text") is named as such
    with pytest.raises(SceneError, match=r"twist\.angles_csv.*UTF-16"):
        _angles_scene(tmp_path, scene_raw, "0\n1\n2\n".encode("utf-16"))


def test_a_utf8_byte_order_mark_is_not_a_header(tmp_path, scene_raw):
    # before, the mark made "\ufeff0" unparsable and the first angle was skipped
    scene = _angles_scene(tmp_path, scene_raw, "\ufeff0\n1.5\n3\n".encode())
    np.testing.assert_array_equal(scene.angles_deg(), [0.0, 1.5, 3.0])
    scene = _angles_scene(tmp_path, scene_raw, "\ufefftheta_deg\n0\n1.5\n".encode())
    np.testing.assert_array_equal(scene.angles_deg(), [0.0, 1.5])


@pytest.mark.parametrize("angles, line", [
    ([0, 1, 2, 1.5], 4), ([0, 1, 1, 2, 2, 0], 6), ([5, 4, 4, 4.5], 4), ([0, 0, 1, 0], 4)])
def test_an_angle_list_that_changes_direction_names_the_line(tmp_path, scene_raw, angles,
                                                             line):
    data = ("theta_deg\n" + "\n".join(repr(float(a)) for a in angles) + "\n").encode()
    # the header is line 1: angle k (from 0) is on line k + 2
    with pytest.raises(SceneError, match=rf"twist\.angles_csv: line {line + 1} .*changes "
                                         "direction"):
        _angles_scene(tmp_path, scene_raw, data)


@pytest.mark.parametrize("angles", [[0, 0, 1, 1, 1, 2], [3, 2, 2, 1], [200, 200, 200], [4]])
def test_repeated_angles_are_replicates_and_allowed(tmp_path, scene_raw, angles):
    data = "\n".join(repr(float(a)) for a in angles).encode()
    scene = _angles_scene(tmp_path, scene_raw, data)
    np.testing.assert_array_equal(scene.angles_deg(), angles)


def test_count_is_checked_against_the_angle_list(tmp_path, scene_raw):
    data = "\n".join(str(a) for a in range(61)).encode()
    with pytest.raises(SceneError, match=r"twist\.count = 60 but twist\.angles_csv .*61 "
                                         "angles"):
        _angles_scene(tmp_path, scene_raw, data, count=60)
    assert _angles_scene(tmp_path, scene_raw, data, count=61).angles_deg().size == 61


def test_a_twist_built_in_python_that_turns_back_is_refused(make_scene):
    scene = make_scene()
    from geomtrack.scene import Twist
    with pytest.raises(SceneError, match="turns back"):
        scene.replace(twist=Twist(angles_csv="a.csv", angles_from_csv=(0.0, 2.0, 1.0)))


def test_a_scene_file_with_a_byte_order_mark_loads(tmp_path, paper_toml):
    path = tmp_path / "scene.toml"
    path.write_bytes(b"\xef\xbb\xbf" + paper_toml.read_bytes())
    assert load_scene(path).to_dict() == load_scene(paper_toml).to_dict()


def test_a_scene_file_that_is_not_utf8_names_the_file_and_byte(tmp_path, paper_toml):
    path = tmp_path / "scene.toml"
    path.write_bytes(paper_toml.read_bytes().replace(b"[clamps]", b"[cl\xe4mps]"))
    with pytest.raises(SceneError, match=r"scene file .*scene\.toml is not UTF-8 text: "
                                         "byte 0xe4"):
        load_scene(path)


@pytest.mark.parametrize("key", ["filament__radius_mm", "filament__relaxed_length_mm",
                                 "filament__shear_modulus_MPa", "clamps__separation_mm",
                                 "clamps__distance_mm", "camera__px_per_mm"])
@pytest.mark.parametrize("value", [0.0, 5e-324, 1e-308, 1e308, math.inf, 10 ** 400])
def test_denormal_and_huge_values_name_the_scene_key_not_an_si_quantity(scene_raw, key,
                                                                      value):
    name = key.replace("__", ".")
    with pytest.raises(SceneError) as info:
        scene_from_dict(scene_raw(**{key: value}))
    text = str(info.value)
    assert text.startswith(name + " = "), text
    # the model's own names (R0 = 0.0 m, mu = inf Pa) never reach the user
    assert not re.search(r"\b(R0|L0|L|W|mu) = ", text), text


@pytest.mark.parametrize("count", [10 ** 22, 10 ** 400, MAX_COUNT + 1])
def test_a_huge_count_is_a_scene_error_not_an_overflow(scene_raw, count):
    # before, 10**22 frames overflowed float() in the check of the last angle
    with pytest.raises(SceneError, match=r"twist\.count = .*from 1 to 10,000,000") as info:
        scene_from_dict(scene_raw(twist__count=count, twist__step_deg=1e-9))
    assert len(str(info.value)) < 200


def test_the_largest_count_is_a_scene(scene_raw):
    # (once: a scene of 10 million angles takes a second to check)
    assert scene_from_dict(scene_raw(twist__count=MAX_COUNT,
                                     twist__step_deg=1e-5)).twist.count == MAX_COUNT


@pytest.mark.parametrize("key, value, named", [
    ("clamps_separation_mm", 0.04, "clamps.separation_mm = 40"),
    ("clamps_distance_mm", 0.172, "clamps.distance_mm = 172"),
    ("filament_relaxed_length_mm", 0.172 / 1.14, "filament.relaxed_length_mm = 150.877"),
])
def test_a_single_length_in_metres_is_named_as_the_likely_mistake(key, value, named,
                                                                paper_toml):
    # each of these fails a check of its own (overlap, compression, a filament
    # under 2 px), whose message named no unit mistake, or blamed the radius
    base = load_scene(paper_toml)
    with pytest.raises(SceneError) as info:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            base.replace(**{key: value})
    assert "metres?" in str(info.value) and named in str(info.value), str(info.value)
