"""``import geomtrack`` is enough: render, measure, write, read, compare, report.

Only ``geomtrack.`` names are used, and every figure is checked against the truth the renderer returns or
against the model solved here.
"""

import math

import numpy as np
import pytest

import geomtrack

from conftest import unrendered_figures

SCENE = """
[filament]
radius_mm = 1.27
relaxed_length_mm = 150.87719298245614
shear_modulus_MPa = 1.43

[clamps]
separation_mm = 40.0
distance_mm = 172.0

[twist]
start_deg = 0.0
step_deg = 60.0
count = 8

[camera]
px_per_mm = 8.0

[render]
px_per_mm = 8.0
blur_px = 0.8
seed = 1
"""


def test_the_public_names_are_all_there():
    for name in ("load_scene", "Scene", "open_frames", "measure_sequence", "read_result",
                 "write_result", "compare", "write_report", "model", "synth", "GeomtrackError"):
        assert name in geomtrack.__all__ and getattr(geomtrack, name) is not None, name
    assert issubclass(geomtrack.SceneError, geomtrack.GeomtrackError)
    assert callable(geomtrack.model.solve) and callable(geomtrack.synth.render_sequence)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("api")
    (tmp / "scene.toml").write_text(SCENE)
    scene = geomtrack.load_scene(tmp / "scene.toml")
    assert isinstance(scene, geomtrack.Scene)
    images, truth = [], []
    for image, t in geomtrack.synth.render_sequence(scene):
        images.append(image)
        truth.append(t)
    return tmp, scene, np.stack(images), truth


def test_render_measure_write_read_compare_report(rendered):
    import geomtrack.results

    tmp, scene, frames, truth = rendered
    source = geomtrack.open_frames(frames)
    assert len(source) == 8
    result = geomtrack.measure_sequence(scene, source, progress=False)
    assert len(result) == 8 and result.ok.sum() >= 6, result.status
    # against the renderer's truth, frame by frame
    contact = np.array([t["contact"] for t in truth], dtype=bool)
    ok = result.ok
    np.testing.assert_array_equal(result.contact[ok], contact[ok])
    L_B = np.array([t["L_B_mm"] for t in truth])
    both = ok & contact & result.contact
    assert both.sum() >= 3
    assert np.max(np.abs(result.L_B_mm[both] - L_B[both])) < 0.3     # mm, the target

    for name in ("r.h5", "r.csv"):
        geomtrack.write_result(result, tmp / name)
        back = geomtrack.read_result(tmp / name)
        np.testing.assert_array_equal(back.L_B_mm, result.L_B_mm)
        np.testing.assert_array_equal(back.status, result.status)
        assert back.px_per_mm == result.px_per_mm == 8.0
        assert back.theta_c_deg == result.theta_c_deg or (
            math.isnan(back.theta_c_deg) and math.isnan(result.theta_c_deg))

    cmp = geomtrack.compare(tmp / "r.csv", tmp / "scene.toml")
    sol = geomtrack.model.solve(scene.pair(), np.radians(result.theta_deg))
    np.testing.assert_allclose(cmp.model.L_B_mm, 1e3 * sol.L_B, rtol=1e-12)
    assert cmp.summary["theta_c_model_consistent_deg"] == pytest.approx(
        math.degrees(sol.theta_c), rel=1e-12)
    r = cmp.residual("L_B", "model (consistent radius)")
    assert r.n >= 3 and r.max_abs < 0.3

    # built, not rendered: this test reads the report's tables; test_report.py and
    # test_demo.py look at rendered figures
    with unrendered_figures():
        report = geomtrack.write_report(cmp, tmp / "out" / "report")   # parents made
    assert report.name == "report.md" and report.is_file()
    assert (report.parent / "residuals.csv").is_file()
    t = np.genfromtxt(report.parent / "per_frame.csv", names=True, delimiter=",")
    np.testing.assert_array_equal(t["L_B_measured_mm"], result.L_B_mm)


def test_errors_are_package_errors_and_wrong_types_are_type_errors(tmp_path):
    with pytest.raises(geomtrack.GeomtrackError, match="nowhere"):
        geomtrack.load_scene(tmp_path / "nowhere.toml")
    with pytest.raises(geomtrack.GeomtrackError):
        geomtrack.read_result(tmp_path / "nothing.h5")
    with pytest.raises(TypeError):
        geomtrack.read_result(12)
    with pytest.raises(TypeError):
        geomtrack.write_report("not a comparison", tmp_path / "rep")
    with pytest.raises(TypeError):
        geomtrack.compare(None, tmp_path / "scene.toml")
    # the writers' file errors are package errors too, and still the built-in ones
    from geomtrack.atomic import atomic_path

    (tmp_path / "out.csv").write_text("old")
    for target, builtin in ((tmp_path / "out.csv", FileExistsError),
                            (tmp_path / "nowhere" / "out.csv", FileNotFoundError)):
        with pytest.raises(geomtrack.GeomtrackError) as info:
            with atomic_path(target):
                pass  # pragma: no cover
        assert isinstance(info.value, builtin)


PAIR = dict(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)


@pytest.mark.parametrize("call, names", [
    (lambda: geomtrack.open_frames(123), ("frames", "int")),
    (lambda: geomtrack.open_frames(None), ("frames", "NoneType")),
    (lambda: geomtrack.measure_sequence(1, 2), ("scene", "int", "Scene")),
    (lambda: geomtrack.model.solve("pair", [1.0]), ("pair", "str", "FilamentPair")),
    (lambda: geomtrack.model.theta_c("pair"), ("pair", "str", "FilamentPair")),
    (lambda: geomtrack.model.solve(geomtrack.model.FilamentPair(**PAIR), "abc"),
     ("theta", "str")),
    (lambda: geomtrack.model.solve(geomtrack.model.FilamentPair(**PAIR), None),
     ("theta", "NoneType")),
    (lambda: geomtrack.model.solve(geomtrack.model.FilamentPair(**PAIR), [1.0, None]),
     ("theta", "list")),
    (lambda: geomtrack.model.FilamentPair(**{**PAIR, "R0": "a"}), ("R0", "str", "real")),
    (lambda: geomtrack.model.FilamentPair(**{**PAIR, "mu": None}), ("mu", "NoneType")),
    (lambda: geomtrack.model.FilamentPair(**{**PAIR, "W": True}), ("W", "bool")),
])
def test_a_wrong_type_is_a_type_error_naming_the_argument_and_the_type(call, names):
    with pytest.raises(TypeError) as info:
        call()
    assert not isinstance(info.value, geomtrack.GeomtrackError)  # not bad input: a bug
    for name in names:
        assert name in str(info.value)


def test_a_bad_value_of_the_right_type_stays_a_value_error(tmp_path):
    with pytest.raises(geomtrack.model.ModelError, match="R0 = -0.001"):
        geomtrack.model.FilamentPair(**{**PAIR, "R0": -1e-3})
    with pytest.raises(geomtrack.GeomtrackError, match="no such folder"):
        geomtrack.open_frames(str(tmp_path / "nowhere"))


def test_an_unknown_fixture_is_a_package_error_and_writes_nothing(tmp_path):
    from geomtrack.synth import fixtures

    with pytest.raises(geomtrack.GeomtrackError, match="no fixture named 'nope'") as info:
        fixtures.fixture_scene("nope")
    assert isinstance(info.value, KeyError)          # a lookup in FIXTURES, as before
    with pytest.raises(geomtrack.GeomtrackError):
        fixtures.write_fixture("nope", tmp_path)
    assert list(tmp_path.iterdir()) == []
