"""geomtrack model: the curves in lab units, CSV and HDF5, atomic writes, hysteresis."""

import json
import math

import h5py
import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.cli import main
from geomtrack.curves import COLUMNS, read_curves_csv, scene_curves, write_curves
from geomtrack.scene import load_scene

@pytest.fixture
def paper(write_scene):
    """The paper's scene.toml with L0 = L/1.14 exactly, in tmp_path."""
    return write_scene(filament__relaxed_length_mm=172 / 1.14)


def test_csv_holds_every_column_in_lab_units(paper, tmp_path, capsys):
    out = tmp_path / "curve.csv"
    assert main(["model", str(paper), "--to-deg", "720", "--step-deg", "2",
                 "--out", str(out)]) == 0
    cols, meta = read_curves_csv(out)
    assert list(cols) == [c[0] for c in COLUMNS]
    theta = np.arange(0, 721, 2.0)
    np.testing.assert_array_equal(cols["theta_deg"], theta)
    pair = load_scene(paper).pair()
    sol = model.solve(pair, np.radians(theta))
    np.testing.assert_allclose(cols["torque_Nmm"], sol.torque * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["energy_mJ"], sol.energy * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["L_B_mm"], sol.L_B * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["R_mm"], sol.R * 1e3, rtol=1e-15)
    np.testing.assert_allclose(cols["helix_angle_deg"], np.degrees(sol.helix_angle),
                               rtol=1e-15)
    np.testing.assert_array_equal(cols["contact"], sol.contact)
    assert math.isclose(float(meta["theta_c_deg"]), math.degrees(sol.theta_c))
    assert meta["radius"] == "consistent" and meta["terms"] == "twist,stretch,bend,contact"
    assert "both filaments" in meta["bending_filaments"]
    assert meta["units"]["torque_Nmm"] == "N mm" and meta["columns"] == list(cols)
    # a plain table: one header row, numpy reads it with no options
    t = np.genfromtxt(out, names=True, delimiter=",")
    assert t.dtype.names == tuple(c[0] for c in COLUMNS)
    np.testing.assert_array_equal(t["torque_Nmm"], cols["torque_Nmm"])
    side = json.loads((tmp_path / "curve.json").read_text())
    assert side["theta_c_deg"] == meta["theta_c_deg"] and side["L_mm"] == 172.0
    assert "theta_c_deg = " in capsys.readouterr().out


def test_an_old_hash_header_csv_is_still_read(tmp_path):
    old = tmp_path / "old.csv"
    old.write_text("# geomtrack model curves\n# theta_c_deg = 173.5\n# radius = consistent\n"
                   "# units: theta_deg [deg], torque_Nmm [N mm]\ntheta_deg,torque_Nmm\n"
                   "0,0\n1,0.25\n")
    cols, meta = read_curves_csv(old)
    np.testing.assert_array_equal(cols["torque_Nmm"], [0.0, 0.25])
    assert meta["theta_c_deg"] == 173.5 and meta["radius"] == "consistent"


def test_model_creates_a_missing_output_folder(paper, tmp_path):
    out = tmp_path / "new" / "deeper" / "curve.h5"
    assert main(["model", str(paper), "--to-deg", "10", "--out", str(out)]) == 0
    with h5py.File(out) as f:
        assert f["theta_deg"].shape == (11,)


def test_hdf5_carries_units_and_provenance(paper, tmp_path):
    out = tmp_path / "curve.h5"
    assert main(["model", str(paper), "--to-deg", "360", "--radius", "frozen",
                 "--terms", "twist,stretch", "--bending-filaments", "1",
                 "--out", str(out)]) == 0
    with h5py.File(out) as f:
        assert f["torque_Nmm"].attrs["unit"] == "N mm"
        assert f["E_bend_mJ"][:].max() == 0
        assert f.attrs["radius"] == "frozen" and f.attrs["terms"] == "twist,stretch"
        assert f.attrs["bending_filaments"].startswith("1")
        theta = f["theta_deg"][:]
        M = f["torque_Nmm"][:]
    pair = load_scene(paper).pair()
    sol = model.solve(pair, np.radians(theta), radius="frozen", terms=("twist", "stretch"))
    np.testing.assert_allclose(M, sol.torque * 1e3, rtol=1e-15)


def test_refuses_to_overwrite_without_force_and_leaves_no_temp_files(paper, tmp_path,
                                                                     capsys):
    out = tmp_path / "curve.csv"
    out.write_text("keep me")
    assert main(["model", str(paper), "--to-deg", "10", "--out", str(out)]) == 2
    assert out.read_text() == "keep me"
    assert "--force" in capsys.readouterr().err
    # --force replaces only a file geomtrack wrote: this one is kept (changed on purpose)
    assert main(["model", str(paper), "--to-deg", "10", "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert "curve.csv is not replaced, even with --force" in err and len(err.splitlines()) == 1
    assert out.read_text() == "keep me"
    out.unlink()
    assert main(["model", str(paper), "--to-deg", "5", "--out", str(out)]) == 0
    assert main(["model", str(paper), "--to-deg", "10", "--out", str(out), "--force"]) == 0
    assert out.read_text().startswith("theta_deg,contact,")
    assert len(out.read_text().splitlines()) == 1 + 11      # the new curve, 0..10 deg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.csv", "curve.json",
                                                           "scene.toml"]


def test_a_failing_write_leaves_nothing_behind(paper, tmp_path):
    curves = scene_curves(load_scene(paper), to_deg=10)
    curves.columns.pop("R_mm")          # make the writer fail half-way
    with pytest.raises(KeyError):
        write_curves(curves, tmp_path / "c.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


@pytest.mark.parametrize("argv, match", [
    (["--out", "c.txt"], "ending in .csv"),
    (["--out", "c.csv", "--terms", "twist,bad"], "'bad'"),
    (["--out", "c.csv", "--step-deg", "0"], "step_deg = 0.0"),
    ([], "--out"),
])
def test_bad_requests_end_with_one_line_and_status_2(paper, tmp_path, capsys, argv, match,
                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["model", str(paper), "--to-deg", "10"] + argv) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c.csv").exists()


def test_hysteresis_prints_the_loop_in_lab_units(write_scene, capsys):
    p = write_scene(filament__relaxed_length_mm=172 / 1.01, clamps__separation_mm=16 * 2.54)
    assert main(["model", "--hysteresis", str(p)]) == 0
    out = dict(line.split(" = ") for line in capsys.readouterr().out.strip().splitlines())
    h = model.hysteresis(load_scene(p).pair())
    assert math.isclose(float(out["M_peak_Nmm"]), h.M_peak * 1e3, rel_tol=1e-5)
    assert math.isclose(float(out["theta_jump_up_deg"]), math.degrees(h.theta_jump_up),
                        rel_tol=1e-5)
    assert math.isclose(float(out["area_mJ"]), h.area * 1e3, rel_tol=1e-5)


def test_hysteresis_says_there_is_no_loop_for_touching_filaments(write_scene, capsys):
    p = write_scene(filament__relaxed_length_mm=172 / 1.01, clamps__separation_mm=2.54)
    assert main(["model", "--hysteresis", str(p)]) == 0
    assert "no hysteresis loop" in capsys.readouterr().out
