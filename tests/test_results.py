"""Result files: HDF5 and CSV round trips, provenance attributes, atomic writes, no clobbering."""

import csv
import json
import math
import os

import h5py
import numpy as np
import pytest

from geomtrack.atomic import OutputError
import geomtrack.results as results
from geomtrack.results import (COLUMNS, FORMAT, MeasureResult, ResultError, read_result,
                               write_result)


def make_result(n=6, seed=0):
    rng = np.random.default_rng(seed)
    theta = 7.5 * np.arange(n)
    contact = theta >= 15
    L_B = np.where(contact, rng.uniform(1, 100, n), 0.0)
    R = np.where(contact, rng.uniform(1, 1.3, n), np.nan)
    status = np.array(["ok"] * n, dtype=object)
    status[1] = "unreadable: frame 1 (f1.png), a comma, and ünïcode"
    L_B[1] = R[1] = np.nan
    return MeasureResult(
        frame=np.arange(n), theta_deg=theta, contact=contact, L_B_mm=L_B,
        L_B_err_mm=np.full(n, 0.05), R_mm=R, R_err_mm=np.full(n, 0.01),
        pitch_mm=np.full(n, np.nan), z_top_mm=rng.uniform(0, 80, n),
        z_bottom_mm=rng.uniform(90, 172, n), status=status.astype(str),
        stages=np.array(["straight_fit"] * 2 + ["helix_search+pitch"] * (n - 2)),
        theta_c_deg=14.25, theta_c_err_deg=0.125, theta_c_method="onset fit",
        px_per_mm=15.0, R_360_mm=math.nan,
        calibration={"method": "camera.px_per_mm", "px_per_mm": 15.0,
                     "disagreement": np.float64(0.004)},
        stages_skipped=("calibration",),
        provenance={"geomtrack_version": "0.1.0", "date": "2026-12-13T01:00:00+00:00",
                    "frames": "folder x: 6 image files", "scene": {"clamps": {"W": 40.0}},
                    "options": {"downsample": 2}, "n_ok": np.int64(5)})


def assert_same(a, b):
    for name in COLUMNS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("theta_c_deg", "theta_c_err_deg", "px_per_mm", "R_360_mm"):
        x, y = getattr(a, name), getattr(b, name)
        assert x == y or (math.isnan(x) and math.isnan(y)), name
    assert a.theta_c_method == b.theta_c_method
    assert a.stages_skipped == b.stages_skipped
    assert json.loads(results.to_json(a.calibration)) == b.calibration
    assert json.loads(results.to_json(a.provenance)) == b.provenance


def test_hdf5_round_trip(tmp_path):
    res = make_result()
    write_result(res, tmp_path / "r.h5")
    assert_same(res, read_result(tmp_path / "r.h5"))


def test_hdf5_layout_matches_the_contract(tmp_path):
    res = make_result()
    write_result(res, tmp_path / "r.h5")
    with h5py.File(tmp_path / "r.h5") as f:
        assert set(f["frames"]) == set(COLUMNS)
        assert f["frames/contact"].dtype == np.uint8
        np.testing.assert_array_equal(f["frames/contact"][()], res.contact.astype(int))
        assert f["frames/status"].asstr()[1] == res.status[1]
        assert f["frames/L_B_mm"].attrs["units"] == "mm"
        a = f.attrs
        assert a["format"] == FORMAT and a["n_frames"] == 6
        assert a["theta_c_deg"] == 14.25 and a["px_per_mm"] == 15.0
        assert json.loads(a["calibration"])["disagreement"] == 0.004
        assert json.loads(a["stages_skipped"]) == ["calibration"]
        assert a["geomtrack_version"] == "0.1.0" and a["date"].startswith("2026-12-13")
        assert json.loads(a["scene"]) == {"clamps": {"W": 40.0}}
        assert json.loads(a["options"]) == {"downsample": 2}
        assert "6 image files" in a["frames"]


def test_csv_has_a_header_and_one_row_per_frame(tmp_path):
    res = make_result()
    write_result(res, tmp_path / "r.h5", csv=tmp_path / "r.csv")
    with open(tmp_path / "r.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == COLUMNS and len(rows) == 1 + len(res)
    table = {name: [r[k] for r in rows[1:]] for k, name in enumerate(rows[0])}
    # a plain table: the status's commas are made safe in the cell, kept in the sidecar
    assert table["status"][1] == res.status[1].replace(",", ";")
    assert read_result(tmp_path / "r.csv").status[1] == res.status[1]
    assert [int(v) for v in table["contact"]] == list(res.contact.astype(int))
    for name in ("theta_deg", "L_B_mm", "R_mm", "pitch_mm", "z_top_mm"):
        got = np.array([float(v) if v else np.nan for v in table[name]])
        np.testing.assert_array_equal(got, getattr(res, name), err_msg=name)
    assert table["R_mm"][0] == ""  # NaN is an empty field


def test_existing_outputs_are_refused_without_force(tmp_path):
    out, out_csv = tmp_path / "r.h5", tmp_path / "r.csv"
    out_csv.write_text("precious")
    with pytest.raises(FileExistsError, match="r.csv exists"):
        write_result(make_result(), out, csv=out_csv)
    assert not out.exists(), "nothing may be written when one output is refused"
    assert out_csv.read_text() == "precious"
    # --force replaces only files geomtrack wrote: not this one
    with pytest.raises(OutputError, match="r.csv is not replaced, even with --force"):
        write_result(make_result(), out, csv=out_csv, force=True)
    assert not out.exists() and out_csv.read_text() == "precious"
    out_csv.unlink()
    write_result(make_result(), out, csv=out_csv)
    write_result(make_result(seed=1), out, csv=out_csv, force=True)
    assert read_result(out).L_B_mm[3] == make_result(seed=1).L_B_mm[3]
    assert out_csv.read_text().startswith("frame,")
    with pytest.raises(FileExistsError, match="r.h5 exists"):
        write_result(make_result(), out)


def test_a_failing_write_leaves_nothing_behind(tmp_path, monkeypatch):
    out = tmp_path / "r.h5"
    write_result(make_result(seed=2), out)
    before = out.read_bytes()

    def broken(result, path, *sidecar):
        with open(path, "w") as fh:
            fh.write("half a file")
        raise OSError("disk full")

    monkeypatch.setattr(results, "_write_csv", broken)
    with pytest.raises(OutputError, match="cannot write .*r.h5: disk full"):
        write_result(make_result(), out, csv=tmp_path / "r.csv", force=True)
    assert out.read_bytes() == before, "the old result must survive a failed overwrite"
    assert sorted(os.listdir(tmp_path)) == ["r.h5"], "no temporary or partial file left"


def test_missing_folder_is_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_result(make_result(), tmp_path / "no" / "r.h5")


def test_columns_of_different_lengths_are_refused():
    res = make_result()
    cols = res.columns()
    cols["R_mm"] = cols["R_mm"][:-1]
    with pytest.raises(ResultError, match=r"column R_mm has shape \(5,\) but frame has "
                                          r"\(6,\)"):
        MeasureResult(**cols)


def test_reading_something_else_is_an_error(tmp_path):
    with h5py.File(tmp_path / "x.h5", "w") as f:
        f["frames"] = np.zeros((2, 3, 3))
    with pytest.raises(ResultError, match="not a geomtrack measurement result"):
        read_result(tmp_path / "x.h5")
    (tmp_path / "y.h5").write_text("text")
    with pytest.raises(ResultError, match="cannot open"):
        read_result(tmp_path / "y.h5")


def test_csv_result_is_plain_and_its_sidecar_holds_the_sequence_values(tmp_path):
    res = make_result()
    write_result(res, tmp_path / "r.csv")
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.json"]
    with open(tmp_path / "r.csv", "rb") as fh:
        assert not fh.read(8).startswith(b"\x89HDF")
    # numpy reads it with no options: one header row, one row per frame, NaN empty
    t = np.genfromtxt(tmp_path / "r.csv", names=True, delimiter=",")
    assert t.dtype.names == COLUMNS and t.shape == (len(res),)
    np.testing.assert_array_equal(t["theta_deg"], res.theta_deg)
    np.testing.assert_array_equal(t["R_mm"], res.R_mm)        # NaN where NaN
    np.testing.assert_array_equal(t["contact"], res.contact.astype(float))
    side = json.loads((tmp_path / "r.json").read_text())
    assert side["theta_c_deg"] == 14.25 and side["px_per_mm"] == 15.0
    assert side["R_360_mm"] is None                            # NaN is null in JSON
    assert side["units"]["L_B_mm"] == "mm" and side["format"] == FORMAT
    assert side["provenance"]["options"] == {"downsample": 2}
    assert_same(res, read_result(tmp_path / "r.csv"))


def test_the_format_comes_from_the_extension(tmp_path):
    with pytest.raises(results.OutputError, match=r"r\.txt.*\.csv, \.h5 or \.hdf5"):
        write_result(make_result(), tmp_path / "r.txt")
    with pytest.raises(results.OutputError, match="t.h5"):
        write_result(make_result(), tmp_path / "r.h5", csv=tmp_path / "t.h5")
    write_result(make_result(), tmp_path / "R.HDF5")
    with h5py.File(tmp_path / "R.HDF5") as f:
        assert f.attrs["format"] == FORMAT
    assert sorted(os.listdir(tmp_path)) == ["R.HDF5"]


def test_an_existing_sidecar_is_refused_too(tmp_path):
    (tmp_path / "r.json").write_text("mine")
    with pytest.raises(FileExistsError, match="r.json"):
        write_result(make_result(), tmp_path / "r.h5", csv=tmp_path / "r.csv")
    assert sorted(os.listdir(tmp_path)) == ["r.json"]


def test_an_old_hdf5_file_named_csv_is_still_read(tmp_path):
    res = make_result()
    write_result(res, tmp_path / "r.h5")
    os.rename(tmp_path / "r.h5", tmp_path / "old.csv")
    assert_same(res, read_result(tmp_path / "old.csv"))


def test_wrong_types_are_type_errors(tmp_path):
    with pytest.raises(TypeError, match="MeasureResult"):
        write_result({"frame": [0]}, tmp_path / "r.h5")
    with pytest.raises(TypeError, match="path"):
        read_result(3)
