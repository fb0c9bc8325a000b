"""Scene keys of the load mode and of ring bundles: ``[clamps] load_N`` (exactly one of
it and ``distance_mm``) and ``[filament] count``; the measurement refuses rings."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import geomtrack.model as model
from geomtrack.scene import SceneError, scene_from_dict

LOAD = 5.37  # N


def load_raw(scene_raw, **over):
    return scene_raw(clamps__distance_mm=None, clamps__load_N=LOAD, **over)


def test_untwisted_distance_solves_the_tension_law(scene_raw):
    # independent: 2 pi R0^2 mu (lambda - lambda^-2) = F (eq. sig_N), by brentq
    sc = scene_from_dict(load_raw(scene_raw))
    R0, L0, mu = 1.27e-3, 150.9e-3, 1.43e6
    lam = brentq(lambda x: 2 * math.pi * R0 ** 2 * mu * (x - x ** -2) - LOAD, 1.0, 3.0,
                 xtol=1e-15)
    assert sc.clamps.distance_mm == pytest.approx(lam * 150.9, rel=1e-12)
    assert sc.load_N == LOAD and sc.clamps.load_mode
    assert sc.solve_options() == {"load": LOAD}
    # the model's zero-twist equilibrium under the load is at that distance
    sol = model.solve(sc.pair(), np.array([0.0]), **sc.solve_options())
    assert sol.L[0] * 1e3 == pytest.approx(sc.clamps.distance_mm, rel=1e-12)
    assert abs(sol.contraction[0]) < 1e-12


def test_ring_untwisted_distance_carries_the_load_with_n_filaments(scene_raw):
    sc = scene_from_dict(load_raw(scene_raw, filament__count=4))
    R0, mu = 1.27e-3, 1.43e6
    lam = brentq(lambda x: 4 * math.pi * R0 ** 2 * mu * (x - x ** -2) - LOAD, 1.0, 3.0,
                 xtol=1e-15)
    assert sc.clamps.distance_mm == pytest.approx(lam * 150.9, rel=1e-12)
    assert isinstance(sc.pair(), model.FilamentBundle) and sc.pair().n == 4


@pytest.mark.parametrize("distance, load", [(172.0, LOAD), (None, None)])
def test_exactly_one_of_distance_and_load(scene_raw, distance, load):
    raw = scene_raw(clamps__distance_mm=distance, clamps__load_N=load)
    with pytest.raises(SceneError) as info:
        scene_from_dict(raw)
    assert "distance_mm" in str(info.value) and "load_N" in str(info.value)


@pytest.mark.parametrize("load", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_or_non_finite_load_is_an_error(scene_raw, load):
    with pytest.raises(SceneError, match="clamps.load_N"):
        scene_from_dict(load_raw(scene_raw) | {"clamps": {"separation_mm": 40.0,
                                                          "load_N": load}})
    # the model refuses the same loads
    if math.isfinite(load):
        with pytest.raises(model.ModelError):
            model.solve(scene_from_dict(scene_raw()).pair(), np.array([0.0]), load=load)


def test_load_scene_round_trips_without_the_derived_distance(scene_raw):
    sc = scene_from_dict(load_raw(scene_raw, filament__count=3))
    d = sc.to_dict()
    assert "distance_mm" not in d["clamps"] and d["clamps"]["load_N"] == LOAD
    assert d["filament"]["count"] == 3
    assert scene_from_dict(d) == sc
    # a pair's dictionary is as it always was: no count key
    assert "count" not in scene_from_dict(scene_raw()).to_dict()["filament"]


def test_replace_of_the_load_derives_the_distance_again(scene_raw):
    sc = scene_from_dict(load_raw(scene_raw))
    light = sc.replace(clamps_load_N=1.0)
    assert light.clamps.distance_mm < sc.clamps.distance_mm
    assert light == scene_from_dict(load_raw(scene_raw) | {
        "clamps": {"separation_mm": 40.0, "load_N": 1.0}})
    with pytest.raises(SceneError, match="both"):
        sc.replace(clamps_distance_mm=180.0)


@pytest.mark.parametrize("count", [1, 7, 0])
def test_count_outside_2_to_6_is_an_error(scene_raw, count):
    with pytest.raises(SceneError, match="filament.count"):
        scene_from_dict(scene_raw(filament__count=count))


def test_ring_neighbours_must_not_overlap(scene_raw):
    # six filaments on a 5 mm circle: neighbours 2.5 mm apart, diameter 2.38 mm: fine;
    # on 4.5 mm: 2.25 mm apart, overlap
    d = 2 * 1.27 / math.sqrt(172.0 / 150.9)
    scene_from_dict(scene_raw(filament__count=6, clamps__separation_mm=2 * d * 1.001))
    with pytest.raises(SceneError, match="neighbouring filaments"):
        scene_from_dict(scene_raw(filament__count=6, clamps__separation_mm=2 * d * 0.999))


def test_measurement_refuses_a_ring(scene_raw, tmp_path):
    from geomtrack.run import measure_sequence

    sc = scene_from_dict(scene_raw(filament__count=3))
    with pytest.raises(SceneError, match="measurement is for pairs"):
        measure_sequence(sc, np.zeros((2, 16, 16), np.uint8), workers=1, progress=False)


def test_measure_cli_refuses_a_ring(write_scene, tmp_path, capsys):
    from geomtrack.cli import main

    path = write_scene(filament__count=5)
    frames = tmp_path / "none"
    frames.mkdir()
    assert main(["measure", str(path), str(frames), "--out", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err
    assert "measurement is for pairs" in err and "filament.count = 5" in err
    assert not (tmp_path / "r.h5").exists()
