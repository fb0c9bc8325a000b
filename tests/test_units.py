"""geomtrack.units: the lab's mm, MPa and degrees become the model's SI once, the
same way wherever a set-up enters the model; the energy columns follow model.TERMS."""

import math

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack import curves, units
from geomtrack import validation_frames as vf
from geomtrack.report import _C
from geomtrack.scene import load_scene, scene_from_dict

from conftest import PAPER_RAW, PAPER_TOML


def test_the_factors_are_the_plain_powers_of_ten_and_the_degree():
    assert (units.M_PER_MM, units.MM_PER_M) == (0.001, 1000.0)
    assert (units.PA_PER_MPA, units.MPA_PER_PA) == (1e6, 1e-6)
    assert (units.NMM_PER_NM, units.MJ_PER_J) == (1000.0, 1000.0)
    assert units.DEG_PER_RAD == math.degrees(1.0)
    assert sorted(units.__all__) == sorted(k for k in vars(units) if k.isupper())


def test_curves_re_exports_the_same_factors():
    for name in ("MM_PER_M", "NMM_PER_NM", "MJ_PER_J", "DEG_PER_RAD"):
        assert name in curves.__all__
        assert getattr(curves, name) is getattr(units, name)


@pytest.mark.parametrize("count", [2, 3])
def test_scene_pair_is_the_file_values_converted_by_hand(count):
    raw = {k: dict(v) for k, v in PAPER_RAW.items()}
    raw["filament"]["count"] = count
    p = scene_from_dict(raw).pair()
    assert isinstance(p, model.FilamentPair if count == 2 else model.FilamentBundle)
    # exactly, to the last bit: mm times 1e-3, MPa times 1e6
    assert (p.R0, p.L0, p.L, p.W, p.mu) == (1.27 * 1e-3, 150.9 * 1e-3, 172.0 * 1e-3,
                                            40.0 * 1e-3, 1.43 * 1e6)


def test_load_mode_clamp_distance_is_the_models_untwisted_length_in_mm():
    raw = {k: dict(v) for k, v in PAPER_RAW.items()}
    raw["clamps"] = {"separation_mm": 40.0, "load_N": 5.37}
    sc = scene_from_dict(raw)
    L_u = model.untwisted_length(sc.pair(), 5.37) / 1e-3
    assert sc.clamps.distance_mm == pytest.approx(L_u, rel=1e-12)


def test_a_validation_case_enters_the_model_as_its_scene_file_does(tmp_path):
    case = vf.CASES[sorted(vf.CASES)[0]]
    sc = load_scene(vf.write_scene(case, tmp_path, quick=True))
    a, b = case.pair(), sc.pair()
    assert (a.R0, a.L0, a.L, a.W, a.mu) == (b.R0, b.L0, b.L, b.W, b.mu)


def test_energy_columns_follow_model_terms():
    energy_rows = [row for row in curves.COLUMNS if row[0].startswith("E_")]
    assert energy_rows[:-1] == [(f"E_{t}_mJ", "mJ", f"E_{t}", 1e3) for t in model.TERMS]
    # the total comes first, then the terms in the model's order, then the load's
    # potential energy (0 at fixed distance), which the total also holds
    names = [row[0] for row in curves.COLUMNS]
    assert names[names.index("energy_mJ") + 1:] == [f"E_{t}_mJ" for t in model.TERMS] + [
        "E_load_mJ"]


def test_energy_columns_are_the_solutions_terms_in_mJ():
    pair = load_scene(PAPER_TOML).pair()
    theta = np.array([0.0, 90.0, 400.0, 1000.0])
    c = curves.model_curves(pair, theta)
    for t in model.TERMS:
        np.testing.assert_array_equal(c.columns[f"E_{t}_mJ"],
                                      np.asarray(getattr(c.solution, f"E_{t}")) * 1e3)


def test_every_energy_term_has_its_own_colour_in_the_report():
    colours = [_C[t] for t in model.TERMS]
    assert len(set(colours)) == len(model.TERMS)
