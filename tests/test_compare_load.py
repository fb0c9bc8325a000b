"""geomtrack compare and the report in load mode: the contraction against the model
(an independent model.solve under the load) and against the twisted-string formula
(written out here again), and the contraction figure."""

import csv
import json
import math

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.comparison import (REF_KINEMATIC, REF_MODEL, CompareError, compare)
from geomtrack.report import CONTRACTION_FIGURE, FIGURES, write_report
from geomtrack.results import MeasureResult
from geomtrack.scene import scene_from_dict

LOAD = 5.37
OFFSET = 0.04      # mm added to the model's contraction: the "measurement" error


@pytest.fixture(scope="module")
def scene():
    from conftest import build_raw

    return scene_from_dict(build_raw(clamps__distance_mm=None, clamps__load_N=LOAD,
                                     twist__step_deg=20.0, twist__count=46))


@pytest.fixture(scope="module")
def solution(scene):
    theta = np.radians(scene.angles_deg())
    return model.solve(scene.pair(), theta, load=LOAD)


@pytest.fixture(scope="module")
def cmp(scene, solution):
    th = scene.angles_deg()
    n = th.size
    c = solution.contact
    nan = np.full(n, np.nan)
    L_B = np.where(c, solution.L_B * 1e3, 0.0)
    R = np.where(c, solution.R * 1e3, np.nan)
    contraction = solution.contraction * 1e3 + OFFSET
    # with the load mode's per-frame columns of the sliding clamp
    res = MeasureResult(
        frame=np.arange(n), theta_deg=th, contact=c, L_B_mm=L_B,
        L_B_err_mm=np.where(c, 0.3, 0.0), R_mm=R, R_err_mm=np.where(c, 0.01, np.nan),
        pitch_mm=nan, z_top_mm=nan, z_bottom_mm=nan, status=np.array(["ok"] * n),
        stages=np.array(["test"] * n), theta_c_deg=math.degrees(solution.theta_c),
        theta_c_err_deg=0.1, theta_c_method="test", px_per_mm=18.0,
        R_360_mm=float(np.interp(360.0, th, R)), provenance={},
        L_mm=solution.L * 1e3 - OFFSET, contraction_mm=contraction)
    return compare(res, scene)


def kinematic(theta_deg, L_s, R):
    # L^2 + (theta R)^2 = L_s^2 for two strands touching from zero twist
    return L_s - np.sqrt(L_s ** 2 - (np.radians(theta_deg) * R) ** 2)


def test_contraction_rows_against_an_independent_solve(cmp, solution, scene):
    con = cmp.contraction
    np.testing.assert_allclose(con["model_mm"], solution.contraction * 1e3, rtol=1e-12,
                               atol=1e-12)
    r = cmp.residual("contraction", REF_MODEL)
    assert r.n == scene.angles_deg().size
    assert r.mean == pytest.approx(OFFSET, rel=1e-9)
    assert r.rms == pytest.approx(OFFSET, rel=1e-9)
    L_s = float(model.untwisted_length(scene.pair(), LOAD)) * 1e3
    R = 1.27 / math.sqrt(L_s / 150.9)
    kin = kinematic(scene.angles_deg(), L_s, R)
    np.testing.assert_allclose(con["kinematic_mm"], kin, rtol=1e-12, atol=1e-12)
    rk = cmp.residual("contraction", REF_KINEMATIC)
    d = solution.contraction * 1e3 + OFFSET - kin
    assert rk.rms == pytest.approx(math.sqrt(np.mean(d ** 2)), rel=1e-9)
    # with W = 40 mm the straight filaments shorten by the chord: far above the
    # strands-touching formula (the comparison is not vacuous)
    assert solution.contraction[-1] * 1e3 > 3 * kin[-1]


def test_load_mode_model_curves_are_the_load_solution(cmp, solution):
    np.testing.assert_allclose(cmp.model.L_mm, solution.L * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cmp.model.axial_force_N, LOAD, rtol=1e-9)
    assert "L_B_closed_mm" not in cmp.model.columns
    assert cmp.summary["load_N"] == LOAD
    assert cmp.summary["contraction_final_model_mm"] == pytest.approx(
        solution.contraction[-1] * 1e3, rel=1e-12)
    assert math.isclose(cmp.theta_c["consistent_deg"], math.degrees(solution.theta_c))


#: The figures that draw the sliding clamp (the contraction, and the bundle length
#: against the model at each frame's clamp distance): rendered here. The others do
#: not read it; they are test_report.py's, rendered there, and are built here.
LOAD_DRAWN = (CONTRACTION_FIGURE, "bundle_length.png")


def test_report_draws_the_contraction_figure(cmp, tmp_path):
    from conftest import unrendered_figures

    with unrendered_figures(except_for=LOAD_DRAWN):
        path = write_report(cmp, tmp_path / "rep")
    out = path.parent
    md = path.read_text()
    assert (out / CONTRACTION_FIGURE).is_file() and f"]({CONTRACTION_FIGURE})" in md
    for name in LOAD_DRAWN:      # rendered: a PNG image, not the stand-in's empty file
        assert (out / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n"), name
    assert "## Contraction (load mode)" in md and "sqrt(L_s^2 - (theta r)^2)" in md
    for name in FIGURES:
        if name not in ("torque.png", "energy.png"):
            assert (out / name).is_file(), name
    with open(out / "per_frame.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    got = np.array([float(r["contraction_model_mm"]) for r in rows])
    np.testing.assert_allclose(got, cmp.contraction["model_mm"], rtol=1e-15)
    assert "contraction_kinematic_mm" in rows[0] and "L_B_closed_form_mm" not in rows[0]
    summ = json.loads((out / "summary.json").read_text())
    assert summ["summary"]["contraction_rms_vs_model_mm"] == pytest.approx(OFFSET)


def test_fixed_distance_report_has_no_contraction_figure(tmp_path, unrendered_reports):
    from conftest import build_raw

    sc = scene_from_dict(build_raw(twist__step_deg=30.0, twist__count=13))
    sol = model.solve(sc.pair(), np.radians(sc.angles_deg()))
    n = sol.theta.size
    c = sol.contact
    nan = np.full(n, np.nan)
    res = MeasureResult(
        frame=np.arange(n), theta_deg=sc.angles_deg(), contact=c,
        L_B_mm=np.where(c, sol.L_B * 1e3, 0.0), L_B_err_mm=np.full(n, 0.3),
        R_mm=np.where(c, sol.R * 1e3, np.nan), R_err_mm=np.full(n, 0.01), pitch_mm=nan,
        z_top_mm=nan, z_bottom_mm=nan, status=np.array(["ok"] * n),
        stages=np.array(["t"] * n), theta_c_deg=173.0, theta_c_err_deg=0.1,
        theta_c_method="test", px_per_mm=18.0, R_360_mm=1.2, provenance={})
    cm = compare(res, sc)
    assert cm.contraction is None
    path = write_report(cm, tmp_path / "rep")
    assert not (path.parent / CONTRACTION_FIGURE).exists()
    assert "Contraction" not in path.read_text()


def test_rods_are_refused_in_load_mode(cmp, scene):
    with pytest.raises(CompareError, match="fixed clamp distance"):
        compare(_result_like(cmp), scene, rods="nowhere.csv")


def _result_like(cmp):
    m = cmp.measured
    n = m["theta_deg"].size
    return MeasureResult(
        frame=m["frame"], theta_deg=m["theta_deg"], contact=m["contact"],
        L_B_mm=m["L_B_mm"], L_B_err_mm=m["L_B_err_mm"], R_mm=m["R_mm"],
        R_err_mm=m["R_err_mm"], pitch_mm=np.full(n, np.nan), z_top_mm=m["z_top_mm"],
        z_bottom_mm=m["z_bottom_mm"], status=m["status"], stages=np.array(["t"] * n),
        theta_c_deg=170.0, theta_c_err_deg=0.1, theta_c_method="t", px_per_mm=18.0,
        R_360_mm=1.2, provenance={})
