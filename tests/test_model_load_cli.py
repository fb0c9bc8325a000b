"""geomtrack model in load mode and for ring bundles: L_mm, axial_force_N and
contraction_mm against an independent model.solve; the twisted-string formula."""

import math

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.cli import main
from geomtrack.curves import (COLUMNS, CurvesError, model_curves, read_curves_csv,
                              twisted_string_contraction)
from geomtrack.scene import load_scene

LOAD = 5.37


def test_load_mode_columns_are_the_solution_under_the_load(write_scene, tmp_path, capsys):
    path = write_scene(clamps__distance_mm=None, clamps__load_N=LOAD)
    out = tmp_path / "curve.csv"
    assert main(["model", str(path), "--to-deg", "900", "--step-deg", "10",
                 "--out", str(out)]) == 0
    cols, meta = read_curves_csv(out)
    assert list(cols) == [c[0] for c in COLUMNS]
    sc = load_scene(path)
    theta = np.radians(np.arange(0, 901, 10.0))
    sol = model.solve(sc.pair(), theta, load=LOAD)
    np.testing.assert_allclose(cols["L_mm"], sol.L * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["contraction_mm"], sol.contraction * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["axial_force_N"], LOAD, rtol=1e-9)
    # the clamp really moves: L falls by millimetres over 2.5 turns
    assert cols["L_mm"][0] - cols["L_mm"][-1] > 1.0
    assert abs(cols["contraction_mm"][0]) < 1e-9 and np.all(np.diff(cols["contraction_mm"]) > 0)
    assert meta["load_N"] == LOAD and "prescribed load" in meta["clamp"]
    printed = capsys.readouterr().out
    assert "load_N = 5.37" in printed and "contraction_mm up to" in printed


def test_fixed_distance_contraction_is_zero_and_L_constant(paper_pair):
    c = model_curves(paper_pair, np.arange(0, 721, 20.0))
    assert np.all(c.contraction_mm == 0) and np.all(c.L_mm == paper_pair.L * 1e3)


def test_ring_curves_are_the_bundle_solution(write_scene, tmp_path):
    path = write_scene(filament__count=4)
    out = tmp_path / "ring.csv"
    assert main(["model", str(path), "--to-deg", "720", "--step-deg", "20",
                 "--out", str(out)]) == 0
    cols, meta = read_curves_csv(out)
    b = load_scene(path).pair()
    assert isinstance(b, model.FilamentBundle) and b.n == 4 and meta["filaments"] == 4
    sol = model.solve(b, np.radians(np.arange(0, 721, 20.0)))
    np.testing.assert_allclose(cols["torque_Nmm"], sol.torque * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["R_mm"], sol.R * 1e3, rtol=1e-15)
    assert math.isclose(meta["theta_c_deg"], math.degrees(sol.theta_c))


def test_closed_form_is_refused_for_load_and_rings(paper_pair):
    with pytest.raises(CurvesError, match="load mode"):
        model_curves(paper_pair, [0.0, 10.0], load=LOAD, with_closed_form=True)
    b = model.FilamentBundle(n=3, R0=paper_pair.R0, L0=paper_pair.L0, L=paper_pair.L,
                             W=paper_pair.W, mu=paper_pair.mu)
    with pytest.raises(CurvesError, match="ring of 3"):
        model_curves(b, [0.0, 10.0], with_closed_form=True)


def test_twisted_string_formula_is_the_inextensible_limit_of_the_model():
    # The model's own limit test (tests/test_load.py): W = 2 R0, stretch energy only,
    # mu -> infinity at fixed load; Richardson on 1e3 and 1e4 times the paper's mu.
    # Here the formula under test is the lab-unit one, fed L_u and R_u of the
    # stiffest solve, and compared with the extrapolated model contraction.
    R0, L0, load, mu = 1.27e-3, 0.15, 5.0, 1.43e6
    theta = np.linspace(0.0, 40.0, 11)
    c = {}
    for fac in (1e3, 1e4):
        pair = model.FilamentPair(R0=R0, L0=L0, L=L0 * 1.001, W=2 * R0, mu=mu * fac)
        sol = model.solve(pair, theta, load=load, terms=("stretch",))
        c[fac] = sol.contraction
        L_u = float(model.untwisted_length(pair, load))
    limit = c[1e4] + (c[1e4] - c[1e3]) / 9
    R_u = R0 / math.sqrt(L_u / L0)
    kin = twisted_string_contraction(np.degrees(theta), L_u * 1e3, R_u * 1e3) * 1e-3
    assert np.abs(limit - kin).max() <= 2e-6 * L0
    assert kin[-1] > 0.05 * L0            # a 6 % contraction: the check is not vacuous


def test_twisted_string_formula_geometry():
    # strand length conserved: L^2 + (theta r)^2 = L_s^2, r = R/sin(pi/n)
    th = np.array([0.0, 360.0, 1800.0])
    for n in (2, 3, 6):
        c = twisted_string_contraction(th, 100.0, 1.0, n=n)
        r = 1.0 / (1.0 if n == 2 else math.sin(math.pi / n))
        L = 100.0 - c
        np.testing.assert_allclose(L ** 2 + (np.radians(th) * r) ** 2, 100.0 ** 2,
                                   rtol=1e-13)
    assert np.isnan(twisted_string_contraction([1e5], 100.0, 1.0)[0])


def test_the_energy_columns_add_up_and_a_ring_has_its_helix_radius(write_scene, tmp_path):
    # a new user's run: under a load energy_mJ was 59.93 mJ more than its E_*
    # columns at 1800 degrees (the load's potential energy had no column), and a
    # ring of n filaments had no column for its helices' radius R/sin(pi/n)
    def columns(**over):
        out = tmp_path / f"c{len(list(tmp_path.iterdir()))}.csv"
        assert main(["model", str(write_scene(**over)), "--to-deg", "1800", "--step-deg",
                     "10", "--out", str(out)]) == 0
        return read_curves_csv(out)[0]

    for c in (columns(), columns(clamps__distance_mm=None, clamps__load_N=LOAD)):
        parts = sum(v for k, v in c.items() if k.startswith("E_") and k.endswith("_mJ"))
        np.testing.assert_allclose(parts, c["energy_mJ"], rtol=1e-12, atol=1e-12)
        on = c["contact"].astype(bool)
        np.testing.assert_allclose(c["helix_radius_mm"][on], c["R_mm"][on])
    assert np.max(c["E_load_mJ"]) > 50
    c = columns(filament__count=3)
    on = c["contact"].astype(bool)
    assert on.any() and not on.all()
    np.testing.assert_allclose(c["helix_radius_mm"][on], c["R_mm"][on] / math.sin(math.pi / 3))
    assert np.all(c["helix_radius_mm"][~on] == 0)
