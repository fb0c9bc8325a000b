"""geomtrack.report and ``geomtrack compare``: a complete, honest, atomic report folder.

The numbers in the written tables are checked against the Comparison they came from
(itself checked against truth and the model in test_compare.py) and, for the
headline rows, against the truth directly.
"""

import csv
import json
import os
import re
import shutil

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.atomic import OutputError
from geomtrack import __version__
from geomtrack.cli import main
from geomtrack.comparison import REF_MODEL, REF_TRUTH, compare
from geomtrack.errors import GeomtrackError
from geomtrack.report import FIGURES, RODS_FIGURE, write_report
from geomtrack.results import MeasureResult, write_result
from geomtrack.scene import load_scene
from geomtrack.synth import sequence_truth

from conftest import PAPER_TOML, unrendered_save


def _scene():
    """The packaged paper scene (a plain function: module-scoped fixtures call it)."""
    return load_scene(PAPER_TOML)


def _truth(scene):
    t = sequence_truth(scene)
    out = {k: np.asarray(t[k], dtype=float) for k in ("theta_deg", "L_B_mm", "R_mm")}
    out["contact"] = np.asarray(t["contact"]) > 0
    out["theta_c_deg"] = float(t["theta_c_deg"])
    return out


L_B_OFFSET = 0.4       # mm, put into the measurement
THETA_C_SHIFT = -0.8   # deg
TORQUE_OFFSET = 0.15   # N mm


def _result(truth):
    c = truth["contact"]
    n = c.size
    nan = np.full(n, np.nan)
    R = np.where(c, truth["R_mm"], np.nan)
    return MeasureResult(
        frame=np.arange(n), theta_deg=truth["theta_deg"], contact=c,
        L_B_mm=np.where(c, truth["L_B_mm"] + L_B_OFFSET, 0.0),
        L_B_err_mm=np.where(c, 0.3, 0.0), R_mm=R, R_err_mm=np.where(c, 0.01, np.nan),
        pitch_mm=nan, z_top_mm=nan, z_bottom_mm=nan, status=np.array(["ok"] * n),
        stages=np.array(["test"] * n), theta_c_deg=truth["theta_c_deg"] + THETA_C_SHIFT,
        theta_c_err_deg=0.2, theta_c_method="test-onset", px_per_mm=15.0,
        R_360_mm=float(np.interp(360.0, truth["theta_deg"], R)),
        calibration={"method": "given"}, stages_skipped=("pitch",),
        provenance={"frames": "tests/test_report.py synthetic frames", "date": "today"})


def _torque(scene):
    theta = np.arange(0.0, 721.0)
    m = 1e3 * model.solve(scene.pair(), np.deg2rad(theta)).torque + TORQUE_OFFSET
    return theta, m


@pytest.fixture(scope="module")
def inputs():
    scene = _scene()
    truth = _truth(scene)
    return scene, truth, _result(truth), _torque(scene)


@pytest.fixture(scope="module")
def comparison(inputs):
    scene, truth, res, torque = inputs
    return compare(res, scene, torque=torque, truth=truth)


_FIGURES = {}   # file name -> the matplotlib Figure the report fixture saved there


@pytest.fixture(scope="module")
def report(comparison, tmp_path_factory):
    import geomtrack.report as rep

    out = tmp_path_factory.mktemp("rep") / "report"
    save = rep._save

    def keep(fig, path):
        _FIGURES[path.name] = fig
        return save(fig, path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rep, "_save", keep)
        path = write_report(comparison, out)
    return out, path


def _png_size(path):
    from matplotlib.image import imread

    return imread(path).shape


def test_report_has_every_figure_and_table(report):
    out, path = report
    assert path == out / "report.md"
    md = path.read_text()
    for name in FIGURES:
        assert (out / name).is_file(), name
        assert f"]({name})" in md, name
        h, w, _ = _png_size(out / name)
        assert h >= 300 and w >= 500
    # every link in report.md resolves
    for link in re.findall(r"\]\(([^)]+)\)", md):
        assert (out / link).is_file(), link
    for name in ("residuals.csv", "per_frame.csv", "summary.json"):
        assert (out / name).is_file()
    # no temporary folder left beside it
    assert sorted(p.name for p in out.parent.iterdir()) == ["report"]


def test_residual_csv_round_trips_the_numbers(report, comparison):
    out, _ = report
    with open(out / "residuals.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(comparison.residuals)
    for row, r in zip(rows, comparison.residuals):
        assert (row["quantity"], row["reference"], row["unit"]) == (r.quantity, r.reference,
                                                                     r.unit)
        for k in ("rms", "mean", "max_abs", "theta_min_deg", "theta_max_deg"):
            assert float(row[k]) == pytest.approx(getattr(r, k), rel=1e-15, nan_ok=True)
        assert int(row["n"]) == r.n


def test_written_table_reports_what_was_put_in(report, inputs):
    """The CSV read back, checked against the perturbations and the truth directly."""
    out, _ = report
    scene, truth, res, (theta_t, m_t) = inputs
    with open(out / "residuals.csv", newline="") as fh:
        rows = {(r["quantity"], r["reference"]): r for r in csv.DictReader(fh)}
    lb = rows[("L_B", REF_TRUTH)]
    assert float(lb["rms"]) == pytest.approx(L_B_OFFSET, rel=1e-9)
    assert int(lb["n"]) == truth["contact"].sum()
    assert lb["unit"] == "mm"
    tc = rows[("theta_c", REF_TRUTH)]
    assert float(tc["mean"]) == pytest.approx(THETA_C_SHIFT, abs=1e-9)
    assert tc["unit"] == "deg"
    tq = rows[("torque", REF_MODEL)]
    assert float(tq["mean"]) == pytest.approx(TORQUE_OFFSET, rel=1e-9)
    assert tq["unit"] == "N mm"
    assert float(tq["theta_max_deg"]) == theta_t[-1]
    en = rows[("energy", REF_MODEL)]
    assert en["unit"] == "mJ"
    assert rows[("R/R_360", REF_MODEL)]["unit"] == "%"


def test_markdown_shows_the_table_and_the_summary(report, comparison):
    out, path = report
    md = path.read_text()
    s = comparison.summary
    # the L_B-vs-truth row carries the RMS the comparison computed
    r = comparison.residual("L_B", REF_TRUTH)
    line = next(li for li in md.splitlines()
                if li.startswith("| L_B | synthetic truth | mm |"))
    assert r.rms == pytest.approx(L_B_OFFSET, rel=1e-9)
    assert "| 0.400 |" in line                    # three significant figures
    tc = f"{s['theta_c_model_consistent_deg']:.2f}"
    assert f"| model, consistent radius | {tc} |" in md
    summ = json.loads((out / "summary.json").read_text())
    assert summ["summary"]["theta_c_diff_truth_deg"] == pytest.approx(THETA_C_SHIFT, abs=1e-9)


def test_report_says_how_it_was_obtained(report, comparison):
    _, path = report
    md = path.read_text()
    assert comparison.warnings == () and "Warning" not in md
    assert f"geomtrack {__version__}" in md
    assert "radius mode **consistent**" in md
    assert "frozen" in md
    for term in ("twist", "stretch", "bend", "contact"):
        assert term in md
    assert "both filaments" in md                  # bending_filaments = 2
    assert "tests/test_report.py synthetic frames" in md   # the measurement's provenance
    assert "theta_c by test-onset" in md
    assert "stages skipped: pitch" in md
    assert "trapezoid" in md


def test_existing_report_is_refused_and_left_alone(report, comparison):
    out, _ = report
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    with pytest.raises(FileExistsError, match=str(out)):
        write_report(comparison, out)
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_force_replaces_and_a_failure_leaves_the_old_report(tmp_path, comparison, report,
                                                           monkeypatch, unrendered_reports):
    out = tmp_path / "r"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    # a folder geomtrack did not write is not replaced, even with force (changed on purpose)
    with pytest.raises(OutputError, match="r is not replaced, even with --force"):
        write_report(comparison, out, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["stale.txt"]
    (out / "stale.txt").unlink()
    out.rmdir()
    # an earlier report: a copy of the module's (the same folder write_report writes
    # for this comparison, without drawing its figures a second time)
    shutil.copytree(report[0], out)
    (out / "report.md").write_text("the earlier report")
    write_report(comparison, out, force=True)      # an earlier report: replaced
    assert (out / "report.md").read_text() != "the earlier report"
    assert (out / ".geomtrack-folder").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]

    import geomtrack.report as rep

    def boom(cmp, path):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(rep, "_fig_bundle_length", boom)
    marker = (out / "report.md").read_text()
    with pytest.raises(RuntimeError, match="figure failed"):
        write_report(comparison, out, force=True)
    assert (out / "report.md").read_text() == marker          # old report intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]  # no temp left
    with pytest.raises(RuntimeError):
        write_report(comparison, tmp_path / "new")
    assert not (tmp_path / "new").exists()


def test_cli_compare_end_to_end(tmp_path, inputs, capsys, unrendered_reports):
    scene, truth, res, (theta_t, m_t) = inputs
    write_result(res, tmp_path / "result.h5")
    (tmp_path / "torque.csv").write_text(
        "theta_deg,torque_Nmm\n" + "".join(f"{float(t)!r},{float(v)!r}\n"
                                            for t, v in zip(theta_t, m_t)))
    scene_path = PAPER_TOML
    args = ["compare", str(tmp_path / "result.h5"), str(scene_path),
            "--torque", str(tmp_path / "torque.csv"), "--out", str(tmp_path / "rep")]
    # an existing folder is refused without --force: exit status 2, one line naming it
    (tmp_path / "rep").mkdir()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "exists" in err and str(tmp_path / "rep") in err
    assert main(args + ["--force"]) == 0
    text = capsys.readouterr().out
    assert "theta_c_deg = " in text and "report:" in text
    tc = float(re.search(r"theta_c_deg = ([-0-9.]+)", text).group(1))
    assert tc == pytest.approx(truth["theta_c_deg"] + THETA_C_SHIFT, abs=1e-3)
    with open(tmp_path / "rep" / "residuals.csv", newline="") as fh:
        rows = {(r["quantity"], r["reference"]): r for r in csv.DictReader(fh)}
    assert float(rows[("torque", REF_MODEL)]["mean"]) == pytest.approx(TORQUE_OFFSET,
                                                                       rel=1e-9)
    # a bad torque file is a user error naming the line
    (tmp_path / "bad.csv").write_text("theta_deg,torque_Nmm\n0,1\n1,x\n")
    bad = args[:4] + [str(tmp_path / "bad.csv"), "--out", str(tmp_path / "rep2")]
    assert main(bad) == 2
    assert "line 3" in capsys.readouterr().err
    assert not (tmp_path / "rep2").exists()


def test_cli_compare_with_truth_from_a_stack(tmp_path, capsys, write_scene,
                                             unrendered_reports):
    from geomtrack import synth as stack

    scene = _scene().replace(twist_step_deg=60.0, twist_count=13, render_width_px=96,
                             render_height_px=320, render_px_per_mm=1.5,
                             camera_px_per_mm=1.5, render_supersample=1)
    stack.write_stack(scene, tmp_path / "stack.h5", fmt="h5", progress=False)
    truth = stack.read_truth(tmp_path / "stack.h5")
    t = {k: np.asarray(truth[k], dtype=float) for k in ("theta_deg", "L_B_mm", "R_mm")}
    t["contact"] = np.asarray(truth["contact"]) > 0
    t["theta_c_deg"] = float(truth["theta_c_deg"])
    write_result(_result(t), tmp_path / "result.h5")
    scene_path = write_scene(scene.to_dict())
    assert main(["compare", str(tmp_path / "result.h5"), str(scene_path),
                 "--truth", str(tmp_path / "stack.h5"), "--out", str(tmp_path / "rep")]) == 0
    with open(tmp_path / "rep" / "residuals.csv", newline="") as fh:
        rows = {(r["quantity"], r["reference"]): r for r in csv.DictReader(fh)}
    assert float(rows[("L_B", REF_TRUTH)]["rms"]) == pytest.approx(L_B_OFFSET, rel=1e-9)


def test_cli_compare_reports_only_the_packages_truth_errors_as_bad_input(
        tmp_path, inputs, capsys, monkeypatch, unrendered_reports):
    import geomtrack.synth
    from geomtrack.synth.stacks import StackError

    scene, truth, res, _ = inputs
    write_result(res, tmp_path / "result.h5")
    (tmp_path / "stack.h5").write_bytes(b"")  # read_truth is replaced below
    args = ["compare", str(tmp_path / "result.h5"), str(PAPER_TOML),
            "--truth", str(tmp_path / "stack.h5"), "--out", str(tmp_path / "rep")]

    def bad_input(path):
        raise StackError(f"{path} has no /truth group: not a synthetic stack")

    monkeypatch.setattr(geomtrack.synth, "read_truth", bad_input)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "--truth" in err and "no /truth group" in err

    def bug(path):  # a plain ValueError is a bug of the code, not bad input
        raise ValueError("operands could not be broadcast together")

    monkeypatch.setattr(geomtrack.synth, "read_truth", bug)
    with pytest.raises(ValueError, match="broadcast") as info:
        main(args)
    assert not isinstance(info.value, GeomtrackError)


def test_a_pair_without_hysteresis_or_torque_record_says_so(tmp_path):
    # W just above the stretched diameter: in contact almost at once, monotonic torque.
    scene = _scene()
    R0, lam0 = scene.filament.radius_mm, scene.clamps.distance_mm / \
        scene.filament.relaxed_length_mm
    scene = scene.replace(clamps_separation_mm=2 * R0 / np.sqrt(lam0) * 1.001,
                          twist_step_deg=20.0, twist_count=37)
    truth = _truth(scene)
    cmp = compare(_result(truth), scene, truth=truth)
    assert not cmp.summary["has_loop"]
    assert np.isnan(cmp.summary["M_peak_model_Nmm"])
    assert cmp.summary["hysteresis_area_mJ"] == 0.0
    assert cmp.control.stable.all()
    md = write_report(cmp, tmp_path / "r").read_text()
    assert "monotonic" in md
    # and without a torque record the report says so and draws no record figures
    assert "No torque record" in md
    assert not (tmp_path / "r" / "torque.png").exists()
    assert not (tmp_path / "r" / "energy.png").exists()
    for name in ("bundle_length.png", "radius.png", "energy_components.png",
                 "torque_control.png"):
        assert (tmp_path / "r" / name).exists()


def test_report_folder_permissions_are_not_private(report):
    out, _ = report
    umask = os.umask(0)
    os.umask(umask)
    assert (out.stat().st_mode & 0o777) == (0o777 & ~umask)


def test_cli_compare_bad_inputs_are_one_line_errors(tmp_path, capsys):
    scene_path = str(PAPER_TOML)
    (tmp_path / "not.h5").write_text("not hdf5")
    for argv, words in (
            (["compare", str(tmp_path / "not.h5"), scene_path], ["not.h5"]),
            (["compare", str(tmp_path / "missing.h5"), scene_path], ["missing.h5"]),
            (["compare", str(tmp_path / "not.h5"), str(tmp_path / "no.toml")], ["no.toml"]),
    ):
        assert main(argv + ["--out", str(tmp_path / "rep")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("geomtrack compare: error:") and err.count("\n") == 1
        for w in words:
            assert w in err
    assert not (tmp_path / "rep").exists()


def test_a_sequence_that_never_touches_still_reports(tmp_path):
    # Ten frames up to 90 deg: no contact, no theta_c, no R_360 in the measurement.
    scene = _scene().replace(twist_step_deg=10.0, twist_count=10)
    truth = _truth(scene)
    assert not truth["contact"].any()
    n = truth["theta_deg"].size
    nan = np.full(n, np.nan)
    res = MeasureResult(frame=np.arange(n), theta_deg=truth["theta_deg"],
                        contact=np.zeros(n, bool), L_B_mm=np.zeros(n), L_B_err_mm=nan,
                        R_mm=nan, R_err_mm=nan, pitch_mm=nan, z_top_mm=nan,
                        z_bottom_mm=nan, status=np.array(["ok"] * n),
                        stages=np.array([""] * n), theta_c_method="no onset seen",
                        provenance={"scene": {"clamps": {"separation_mm": 41.0}}})
    cmp = compare(res, scene, truth=truth)
    assert cmp.residual("L_B", REF_MODEL).n == 0
    assert np.isnan(cmp.summary["theta_c_diff_consistent_deg"])
    with pytest.raises(KeyError):
        cmp.residual("R/R_360", REF_MODEL)          # no R_360 to normalise by
    md = write_report(cmp, tmp_path / "r").read_text()
    assert "| L_B | model (consistent radius) | mm | n/a | n/a | n/a | n/a | 0 |" in md
    # measured with W = 41 mm, compared with a W = 40 mm scene: said up front
    assert "**Warning:** clamps.separation_mm = 40.0 in this scene but 41.0" in md
    assert (tmp_path / "r" / "radius.png").exists()


def test_every_axis_carries_a_unit_and_every_curve_a_legend(report):
    unit = re.compile(r"\((deg|mm|N mm|mJ|-)\)|\(-\), log scale")
    assert sorted(_FIGURES) == sorted(FIGURES)
    for name, fig in _FIGURES.items():
        for ax in fig.axes:
            if ax.get_xlabel():           # shared x axes label only the bottom panel
                assert unit.search(ax.get_xlabel()), (name, ax.get_xlabel())
            assert unit.search(ax.get_ylabel()), (name, ax.get_ylabel())
            legend = ax.get_legend()
            assert legend is not None, name
            labels = [t.get_text() for t in legend.get_texts()]
            drawn = [ln.get_label() for ln in ax.get_lines() + ax.collections
                     if not ln.get_label().startswith("_")]
            assert labels and set(drawn) <= set(labels), (name, drawn, labels)
        assert any(ax.get_xlabel() for ax in fig.axes)


# --------------------------------------------------------------------------
# With a Cosserat-rod table (geomtrack rods)
# --------------------------------------------------------------------------
ROD_TORQUE_OFFSET = 0.3    # N mm, rods above the full model
ROD_L_B_OFFSET = -2.0      # mm, rods' bundle shorter where the model touches
ROD_THETA = np.arange(0.0, 1081.0, 5.0)


def _rods_csv(scene, path):
    """A rods table that is the full model plus known offsets, as geomtrack rods writes it."""
    from geomtrack.rods import RodsResult, write_rods_csv

    sol = model.solve(scene.pair(), np.deg2rad(ROD_THETA))
    touch = np.asarray(sol.contact, bool)
    m = 1e3 * np.asarray(sol.torque) + ROD_TORQUE_OFFSET
    n = ROD_THETA.size
    write_rods_csv(path, RodsResult(
        theta_deg=ROD_THETA, torque_top_Nmm=m, torque_bottom_Nmm=m + 0.05,
        axial_force_N=np.full(n, 0.5),
        L_B_mm=np.where(touch, np.maximum(1e3 * np.asarray(sol.L_B) + ROD_L_B_OFFSET, 0.1),
                        0.0),
        min_gap_mm=np.where(touch, -0.01, 0.5), kinetic_energy_mJ=np.zeros(n),
        drag_torque_Nmm=np.full(n, 0.05),
        meta={"pyelastica": "1.0.0", "elements": 60, "dt": 5e-6, "rate": 2.5,
              "R0_mm": scene.filament.radius_mm}))
    return path, touch, sol


_ROD_FIGURES = {}

#: The figures that draw the rods' rows (the rods' own, and the rods' curves on the
#: bundle length and the torque): rendered by rods_report. The other figures do not
#: read the rods: they are the report fixture's, rendered there, and are built here
#: (their axes, labels and legends checked) but not rendered.
RODS_DRAWN = (RODS_FIGURE, "bundle_length.png", "torque.png")


@pytest.fixture(scope="module")
def rods_report(inputs, tmp_path_factory):
    import geomtrack.report as rep

    scene, truth, res, torque = inputs
    tmp = tmp_path_factory.mktemp("rods")
    path, touch, sol = _rods_csv(scene, tmp / "rods.csv")
    cmp = compare(res, scene, torque=torque, truth=truth, rods=path)
    save = rep._save

    def keep(fig, p):
        _ROD_FIGURES[p.name] = fig
        return save(fig, p) if p.name in RODS_DRAWN else unrendered_save(fig, p)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rep, "_save", keep)
        md = write_report(cmp, tmp / "report")
    return cmp, md.parent, md.read_text(), touch, sol


def _check_units_and_legends(figures):
    unit = re.compile(r"\((deg|mm|N mm|mJ|-)\)|\(-\), log scale")
    for name, fig in figures.items():
        for ax in fig.axes:
            if ax.get_xlabel():           # shared x axes label only the bottom panel
                assert unit.search(ax.get_xlabel()), (name, ax.get_xlabel())
            assert unit.search(ax.get_ylabel()), (name, ax.get_ylabel())
            legend = ax.get_legend()
            assert legend is not None, name
            labels = [t.get_text() for t in legend.get_texts()]
            drawn = [ln.get_label() for ln in ax.get_lines() + ax.collections
                     if not ln.get_label().startswith("_")]
            assert labels and set(drawn) <= set(labels), (name, drawn, labels)


def _line(ax, label):
    (ln,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return ln.get_xdata(), ln.get_ydata()


def test_rods_figure_carries_the_rods_and_both_models(rods_report):
    from geomtrack.report import RODS_FIGURE

    cmp, out, md, touch, sol = rods_report
    assert sorted(_ROD_FIGURES) == sorted(FIGURES + (RODS_FIGURE,))
    _check_units_and_legends(_ROD_FIGURES)
    h, w, _ = _png_size(out / RODS_FIGURE)
    assert h >= 500 and w >= 900
    (tq, lb), (dtq, dlb) = _ROD_FIGURES[RODS_FIGURE].axes[:2], _ROD_FIGURES[RODS_FIGURE].axes[2:]
    rods_m = 1e3 * np.asarray(sol.torque) + ROD_TORQUE_OFFSET
    x, y = _line(tq, "Cosserat rods (PyElastica), top clamp")
    assert np.array_equal(x, ROD_THETA) and np.allclose(y, rods_m, rtol=1e-8)
    x, y = _line(tq, "model, full (twist, stretch, bend, contact)")
    assert np.allclose(y, 1e3 * np.asarray(sol.torque), rtol=1e-9, atol=1e-12)
    ts = model.solve(cmp.scene.pair(), np.deg2rad(ROD_THETA), terms=("twist", "stretch"))
    x, y = _line(tq, "model, twist + stretch only")
    assert np.allclose(y, 1e3 * np.asarray(ts.torque), rtol=1e-9, atol=1e-12)
    x, y = _line(dtq, "full model - rods")
    assert np.allclose(y, -ROD_TORQUE_OFFSET, rtol=1e-6)
    x, y = _line(lb, "Cosserat rods (PyElastica)")
    assert np.all(y[~touch] == 0) and np.all(y[touch] > 0)
    x, y = _line(dlb, "full model - rods")
    assert np.allclose(y[touch & (1e3 * np.asarray(sol.L_B) > 2.1)], -ROD_L_B_OFFSET,
                       rtol=1e-6)
    # the existing figures carry the rods too, on their own range
    x, _ = _line(_ROD_FIGURES["bundle_length.png"].axes[0], "Cosserat rods (PyElastica)")
    assert x.size and x.max() <= cmp.dense.theta_deg[-1]
    x, y = _line(_ROD_FIGURES["torque.png"].axes[0], "Cosserat rods (PyElastica), top clamp")
    assert x.max() <= cmp.torque.theta_deg[-1] and np.allclose(
        y, np.interp(x, ROD_THETA, rods_m), rtol=1e-8)


def test_rods_rows_in_the_written_tables(rods_report):
    from geomtrack.comparison import REF_RODS_FULL, REF_RODS_TWIST_STRETCH

    cmp, out, md, touch, sol = rods_report
    with open(out / "residuals.csv", newline="") as fh:
        rows = {(r["quantity"], r["reference"]): r for r in csv.DictReader(fh)}
    full = rows[("torque", REF_RODS_FULL)]
    assert float(full["rms"]) == pytest.approx(ROD_TORQUE_OFFSET, rel=1e-6)
    assert float(full["mean"]) == pytest.approx(-ROD_TORQUE_OFFSET, rel=1e-6)
    assert (float(full["theta_min_deg"]), float(full["theta_max_deg"])) == (0.0, 1080.0)
    assert full["unit"] == "N mm" and int(full["n"]) == ROD_THETA.size
    assert ("L_B", REF_RODS_TWIST_STRETCH) in rows
    assert rows[("L_B", REF_RODS_FULL)]["unit"] == "mm"
    # the measured rows are still there, untouched
    assert float(rows[("L_B", REF_TRUTH)]["mean"]) == pytest.approx(L_B_OFFSET, rel=1e-9)
    # Markdown: the same row, for a reader, with its theta range
    assert (f"| torque | {REF_RODS_FULL} | N mm | 0.300 | -0.300 | 0.300 | 0 to 1080 | "
            f"{ROD_THETA.size} |") in md
    assert "model minus rods" in md and "](rods.png)" in md
    # how the rods were obtained, from the CSV's header
    for words in ("60 elements per rod", "dt = 5e-06 s", "2.5 rad/s", "PyElastica 1.0.0"):
        assert words in md, words
    # row by row
    with open(out / "rods_vs_model.csv", newline="") as fh:
        per = list(csv.DictReader(fh))
    assert len(per) == ROD_THETA.size
    d = [float(r["torque_model_full_Nmm"]) - float(r["torque_rods_top_Nmm"]) for r in per]
    assert np.allclose(d, -ROD_TORQUE_OFFSET, rtol=1e-6)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["summary"]["rods_torque_rms_full"] == pytest.approx(ROD_TORQUE_OFFSET,
                                                                      rel=1e-6)
    assert summary["provenance"]["rods"]["meta"]["elements"] == 60


def test_without_rods_the_report_has_no_rods(report):
    out, path = report
    md = path.read_text()
    assert "Cosserat" not in md and "rods" not in md
    assert not (out / "rods.png").exists() and not (out / "rods_vs_model.csv").exists()


def test_cli_compare_with_rods(tmp_path, inputs, capsys, unrendered_reports):
    from geomtrack.comparison import REF_RODS_FULL

    scene, truth, res, _ = inputs
    write_result(res, tmp_path / "result.h5")
    rods, _, _ = _rods_csv(scene, tmp_path / "rods.csv")
    scene_path = str(PAPER_TOML)
    args = ["compare", str(tmp_path / "result.h5"), scene_path, "--rods", str(rods),
            "--out", str(tmp_path / "rep")]
    assert main(args) == 0
    assert "rods: full model - rods" in capsys.readouterr().out
    with open(tmp_path / "rep" / "residuals.csv", newline="") as fh:
        rows = {(r["quantity"], r["reference"]): r for r in csv.DictReader(fh)}
    assert float(rows[("torque", REF_RODS_FULL)]["rms"]) == pytest.approx(ROD_TORQUE_OFFSET,
                                                                         rel=1e-6)
    assert (tmp_path / "rep" / "rods.png").is_file()
    # a bad rods table: exit status 2, one line naming the file, no report
    (tmp_path / "bad_rods.csv").write_text("theta_deg,torque_Nmm\n0,1\n")
    bad = args[:4] + [str(tmp_path / "bad_rods.csv"), "--out", str(tmp_path / "rep2")]
    assert main(bad) == 2
    err = capsys.readouterr().err
    assert err.startswith("geomtrack compare: error:") and err.count("\n") == 1
    assert str(tmp_path / "bad_rods.csv") in err
    assert not (tmp_path / "rep2").exists()


def _rig_record_args(tmp_path, inputs):
    """A CSV result and a rig's torque record in radians and N m (semicolons, decimal
    commas, a BOM and a comment), and the compare arguments that read them."""
    scene, truth, res, (theta_t, m_t) = inputs
    write_result(res, tmp_path / "result.csv")
    # radians and N m, semicolon-delimited with decimal commas, a BOM and a comment
    body = "".join(f"{float(t):.17g};{float(v) / 1e3:.17g}\n".replace(".", ",")
                   for t, v in zip(np.deg2rad(theta_t), m_t))
    (tmp_path / "rig.txt").write_text("\ufeff# rig export\nstep;pos;load\n".replace(
        "step;", "") + body, encoding="utf-8")
    scene_path = PAPER_TOML
    out = tmp_path / "deeper" / "still" / "rep"        # missing folders are created
    args = ["compare", str(tmp_path / "result.csv"), str(scene_path),
            "--torque", str(tmp_path / "rig.txt"), "--out", str(out),
            "--torque-columns", "pos,load", "--torque-units", "rad,Nm"]
    return args, out


def test_cli_compare_reads_a_csv_result_and_a_torque_record_in_other_units(
        tmp_path, inputs, capsys, unrendered_reports):
    args, out = _rig_record_args(tmp_path, inputs)
    assert main(args) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "decimal comma" in err and "1000" not in err
    t = np.genfromtxt(out / "residuals.csv", names=True, delimiter=",", dtype=None,
                      encoding="utf-8")
    row = t[(t["quantity"] == "torque") & (t["reference"] == REF_MODEL)][0]
    assert row["mean"] == pytest.approx(TORQUE_OFFSET, rel=1e-6)


@pytest.mark.slow
def test_cli_compare_warns_of_a_torque_record_read_in_the_wrong_unit(tmp_path, inputs, capsys,
                                                                     unrendered_reports):
    # (slow: a second report; the warning's words are test_compare.py's
    # test_a_record_off_by_a_factor_1000_is_flagged_with_the_likely_unit, and the
    # verb's printing of warnings the decimal-comma note of the test above)
    args, _ = _rig_record_args(tmp_path, inputs)
    # the same record read as N mm is 1/1000 of the model: the warning names the fix
    assert main(args[:-1] + ["rad,Nmm", "--force"]) == 0
    err = capsys.readouterr().err
    # (the record's 0.15 N mm offset makes it ~1/950 of the model's, printed to 2 digits)
    assert re.search(r"about 1/(9|10)\d\d of the model's torque", err), err
    assert "N m read as N mm" in err and "--torque-units rad,Nm" in err


def test_a_full_disk_while_writing_the_report_keeps_the_old_one(tmp_path, comparison, report,
                                                                monkeypatch,
                                                                unrendered_reports):
    import errno

    import geomtrack.report as rep

    out = tmp_path / "r"
    shutil.copytree(report[0], out)     # the old report: the module's, copied
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full(*args):        # _markdown(cmp, figures, sheet)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(rep, "_markdown", full)
    with pytest.raises(OutputError) as info:
        write_report(comparison, out, force=True)
    msg = str(info.value)
    assert "\n" not in msg and str(out) in msg and "No space left on device" in msg
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


# --------------------------------------------------------------------------
# The figures themselves (matplotlib objects the report saved)
# --------------------------------------------------------------------------
def _errorbar(ax, label_part):
    for c in ax.containers:
        if label_part in (c.get_label() or ""):
            return c
    raise AssertionError(f"no error bars labelled {label_part!r} in {ax.get_title()!r}")


def _bar_half_lengths(container):
    (bars,) = container.lines[2]
    return np.array([abs(seg[1][1] - seg[0][1]) / 2 for seg in bars.get_segments()])


def test_bundle_length_has_a_residual_panel_of_measured_minus_model(report, comparison):
    fig = _FIGURES["bundle_length.png"]
    assert len(fig.axes) == 2
    top, res = fig.axes
    assert res.get_ylabel() == "residual (mm)"
    c = _errorbar(res, "measured - model")
    x, y = c.lines[0].get_data()
    m, mod = comparison.measured, comparison.model
    use = m["ok"] & (m["contact"] | mod.contact)
    # an independent computation of the same residual, frame by frame
    np.testing.assert_allclose(x, m["theta_deg"][use])
    np.testing.assert_allclose(y, (m["L_B_mm"] - mod.L_B_mm)[use])
    # the offset put into the measurement shows where both have contact
    both = (m["contact"] & mod.contact)[use]
    assert np.median(y[both]) == pytest.approx(L_B_OFFSET, abs=0.05)
    np.testing.assert_allclose(_bar_half_lengths(c), m["L_B_err_mm"][use])


def test_model_line_is_drawn_above_the_measured_markers(report):
    top = _FIGURES["bundle_length.png"].axes[0]
    (model_line,) = [ln for ln in top.get_lines()
                     if ln.get_label() == "model, consistent radius (energy minimum)"]
    markers = _errorbar(top, "measured").lines[0]
    assert model_line.get_zorder() > markers.get_zorder()


def _theta_c(ax):
    lines = {ln.get_label().split(" =")[0]: ln for ln in ax.get_lines()
             if ln.get_label().startswith("theta_c ")}
    return lines["theta_c measured"], lines["theta_c model"]


@pytest.mark.parametrize("name", ["bundle_length.png", "radius.png", "torque.png",
                                  "energy.png"])
def test_measured_and_model_theta_c_lines_are_told_apart(report, comparison, name):
    from matplotlib.colors import to_rgba

    ax = next(a for a in _FIGURES[name].axes if any(
        ln.get_label().startswith("theta_c measured") for ln in a.get_lines()))
    meas, mod = _theta_c(ax)
    assert to_rgba(meas.get_color()) != to_rgba(mod.get_color())
    assert meas.get_linestyle() != mod.get_linestyle()
    assert meas.get_xdata()[0] == pytest.approx(comparison.theta_c["measured_deg"])
    assert mod.get_xdata()[0] == pytest.approx(comparison.theta_c["consistent_deg"])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert meas.get_label() in legend and mod.get_label() in legend


def test_every_line_of_energy_components_is_in_its_legend(report, comparison):
    fig = _FIGURES["energy_components.png"]
    for ax in fig.axes:
        legend = {t.get_text() for t in ax.get_legend().get_texts()}
        for ln in ax.get_lines():
            assert ln.get_label() in legend, (ax.get_title(), ln.get_label())
        # the contact angle's line too
        assert any(t.startswith("theta_c model") for t in legend)


def test_radius_error_bars_are_the_measured_errors(report, comparison):
    m = comparison.measured
    sel = m["ok"] & m["contact"] & np.isfinite(m["R_mm"]) & np.isfinite(m["R_err_mm"])
    left, right = _FIGURES["radius.png"].axes
    c = _errorbar(right, "measured helix radius")
    np.testing.assert_allclose(_bar_half_lengths(c), m["R_err_mm"][sel])
    # normalised by R_360 on the left, the bars with it
    c = _errorbar(left, "measured R / R_360")
    np.testing.assert_allclose(_bar_half_lengths(c),
                               m["R_err_mm"][sel] / comparison.R_360["measured_mm"])
    # with a truth the legend says how the bars compare with the errors made
    t = comparison.truth
    use = sel & t["contact"]
    pull = np.sqrt(np.mean(((m["R_mm"] - t["R_mm"])[use] / m["R_err_mm"][use]) ** 2))
    assert f"pull RMS vs truth {pull:.3g}"[:22] in c.get_label()


def test_radius_figure_shows_every_error_bar_and_keeps_its_legends_off_the_points(report):
    # a new user's report had its legends over the middle of both panels (the
    # bars' label is long) and the largest bars cut off at the top
    fig = _FIGURES["radius.png"]
    fig.canvas.draw()
    for ax, label in zip(fig.axes, ("measured R / R_360", "measured helix radius")):
        (bars,) = _errorbar(ax, label).lines[2]
        ends = np.array([[seg[0][1], seg[1][1]] for seg in bars.get_segments()])
        lo, hi = ax.get_ylim()
        assert lo <= ends.min() and ends.max() <= hi, (ax.get_title(), lo, hi)
        box, legend = ax.get_window_extent(), ax.get_legend().get_window_extent()
        assert not box.overlaps(legend), ax.get_title()
        # and inside the figure
        whole = fig.bbox
        assert whole.x0 <= legend.x0 and legend.x1 <= whole.x1 and whole.y0 <= legend.y0


def test_report_without_frames_says_there_is_no_contact_sheet(report):
    from geomtrack.report import SHEET_FIGURE

    out, path = report
    md = path.read_text()
    assert "No contact sheet of annotated frames: the frames were not given" in md
    assert not (out / SHEET_FIGURE).exists()
