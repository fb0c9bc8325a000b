"""``geomtrack demo`` end to end, on a reduced version of the paper's set-up."""

import csv
import math
import shutil

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.atomic import OutputError
from geomtrack.cli import main
from geomtrack.demo import DemoTargets, demo_scene, demo_targets, run_demo
from geomtrack.exitstatus import EXIT_DEMO_INACCURATE, EXIT_OK
from geomtrack.results import read_result

from conftest import unrendered_figures


@pytest.fixture(scope="module")
def small_demo(tmp_path_factory):
    # The paper's pair, coarser in angle and in pixels so the whole chain runs in
    # seconds: one turn in 30-degree steps, 7 of its 13 frames in contact (theta_c is
    # 173 deg); the targets follow the scale and the step, not the number of frames.
    scene = demo_scene().replace(twist_step_deg=30.0, twist_count=13,
                                 render_px_per_mm=8.0, camera_px_per_mm=8.0)
    out = tmp_path_factory.mktemp("demo") / "out"
    # rendered and measured in this process: two render workers' start-ups cost
    # more than their 13 small frames (the frames are the same whoever renders
    # them: test_synth.py; the default "auto" asks for one render process per CPU:
    # test_the_demo_renders_with_a_process_per_cpu_by_default). The README's two
    # figures are rendered; the others are built (test_report.py renders them all)
    with unrendered_figures(except_for=DEMO_DRAWN):
        summary = run_demo(out, scene=scene, progress=False, workers=1)
    return scene, out, summary


#: The figures of the README (bundle length and torque), rendered from the demo's
#: real measurement.
DEMO_DRAWN = ("bundle_length.png", "torque.png")


#: Targets no measurement can meet.
STRICT = DemoTargets(1e-9, 1e-9, 1e-9, 1e-9, "impossible, for this test")


@pytest.fixture(scope="module")
def strict_demo(small_demo, tmp_path_factory):
    # One short run serves two tests: it replaces an earlier demo (a copy of the
    # module's folder) and it is held to targets no measurement can meet.
    scene, earlier, _ = small_demo
    out = tmp_path_factory.mktemp("again") / "out"
    shutil.copytree(earlier, out)
    tiny = scene.replace(twist_step_deg=90.0, twist_count=3)  # 0 to 180 deg: contact at 180
    # its figures are built, not rendered: small_demo renders the README's two, and
    # neither test here looks at this report's pixels; in this process, as small_demo
    with unrendered_figures():
        summary = run_demo(out, scene=tiny, progress=False, targets=STRICT, workers=1)
    return tiny, out, summary


def test_demo_writes_the_promised_files(small_demo):
    _, out, summary = small_demo
    for name in ("torque.csv", "result.h5", "result.csv", "report/report.md",
                 "report/residuals.csv", "report/bundle_length.png", "report/torque.png"):
        assert (out / name).is_file(), name
    for name in DEMO_DRAWN:      # rendered: a PNG image, not the stand-in's empty file
        assert (out / "report" / name).read_bytes().startswith(b"\x89PNG\r\n\x1a\n"), name
    assert not (out / "stack.h5").exists()  # frames are dropped unless asked for
    assert summary.report == out / "report" / "report.md"


def test_demo_summary_agrees_with_its_own_files(small_demo):
    scene, out, summary = small_demo
    result = read_result(out / "result.h5")
    assert summary.theta_c_measured_deg == pytest.approx(result.theta_c_deg)
    assert summary.n_frames == len(result.theta_deg) == scene.twist.count
    pair = scene.pair()
    assert summary.theta_c_model_deg == pytest.approx(math.degrees(model.theta_c(pair)))
    hyst = model.hysteresis(pair)
    assert summary.M_peak_Nmm == pytest.approx(1e3 * hyst.M_peak)
    assert summary.M_min_Nmm == pytest.approx(1e3 * hyst.M_min)
    # the errors against the model, from model.solve here
    sol = model.solve(pair, np.radians(result.theta_deg))
    inside = np.asarray(result.contact, bool) & np.asarray(sol.contact, bool)
    err = np.abs(result.L_B_mm - 1e3 * sol.L_B)[inside]
    assert summary.L_B_err_model_mm[1] == pytest.approx(np.nanmax(err), rel=1e-9, abs=1e-12)
    # The report's table says the same as the summary.
    with open(out / "report" / "residuals.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows, "empty residual table"
    text = (out / "report" / "report.md").read_text()
    assert f"{summary.theta_c_measured_deg:.2f}" in text


def test_demo_measures_the_rendered_truth(small_demo):
    scene, _, summary = small_demo
    # The accuracy targets for coarse images (5 px/mm: median |L_B error| <= 1 mm,
    # |R error| <= 3 %) and 30-degree steps (|theta_c error| <= 3 degrees).
    assert summary.n_ok == summary.n_frames
    assert summary.L_B_err_truth_mm[0] <= 1.0
    assert summary.R_err_truth_pct[0] <= 3.0
    assert abs(summary.theta_c_measured_deg - summary.theta_c_truth_deg) <= 3.0
    assert np.isfinite(summary.theta_c_measured_err_deg)


def test_demo_refuses_a_folder_that_is_not_its_own(tmp_path, capsys):
    (tmp_path / "precious.txt").write_text("keep me")
    assert main(["demo", "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "--force" in err
    assert (tmp_path / "precious.txt").read_text() == "keep me"


def test_demo_replaces_an_earlier_demo(small_demo, strict_demo):
    scene, out, _ = small_demo
    # a file the demo did not write makes the folder not the demo's (changed on purpose:
    # it used to be deleted with the folder)
    (out / "leftover.txt").write_text("from the user")
    tiny = scene.replace(twist_step_deg=90.0, twist_count=3)
    with pytest.raises(OutputError, match="leftover.txt"):
        run_demo(out, scene=tiny, progress=False, force=True)
    assert (out / "leftover.txt").read_text() == "from the user"
    (out / "leftover.txt").unlink()
    # the run over an earlier demo (without the leftover): strict_demo's, over a copy
    # of this module's demo folder
    _, out, _ = strict_demo
    assert len(read_result(out / "result.h5").theta_deg) == 3


def test_demo_meets_its_stated_targets_and_says_so(small_demo):
    scene, _, summary = small_demo
    # 8 px/mm and 30-degree steps: the coarse targets, theta_c within 3 degrees
    assert summary.targets == demo_targets(scene)
    assert (summary.targets.L_B_median_mm, summary.targets.R_median_pct,
            summary.targets.theta_c_deg) == (1.0, 3.0, 3.0)
    assert summary.missed == ()
    assert summary.exit_status == EXIT_OK
    assert any(line.startswith("accuracy targets: met") for line in summary.lines())


def test_demo_targets_follow_the_scale_and_the_step():
    paper = demo_targets(demo_scene())          # 15 px/mm, 10-degree steps
    assert (paper.L_B_median_mm, paper.L_B_max_mm, paper.R_median_pct,
            paper.theta_c_deg) == (0.3, 1.0, 1.0, 1.0)
    fine = demo_targets(demo_scene().replace(twist_step_deg=1.0, twist_count=11))
    assert fine.theta_c_deg == 0.5


def test_a_demo_that_misses_its_targets_exits_5_and_names_them(strict_demo):
    # targets no measurement can meet: the real measurement must be reported as missing them
    _, _, summary = strict_demo
    assert summary.exit_status == EXIT_DEMO_INACCURATE
    assert {m.split(" ")[1] for m in summary.missed} >= {"|L_B", "|R"}
    line = [x for x in summary.lines() if x.startswith("accuracy targets: MISSED")]
    assert line and "median |L_B error|" in line[0] and "|theta_c error|" in line[0]


@pytest.mark.parametrize("cpus, frames, want", [(2, 13, 2), (8, 3, 3), (1, 13, 1)])
def test_the_demo_renders_with_a_process_per_cpu_by_default(monkeypatch, tmp_path, cpus,
                                                            frames, want):
    import geomtrack.demo
    import geomtrack.synth

    class Rendered(Exception):
        """Raised in place of rendering: the request is all this test looks at."""

    asked = {}

    def write_stack(scene, out, *, workers, **kw):
        asked["workers"] = workers
        raise Rendered

    monkeypatch.setattr(geomtrack.synth, "write_stack", write_stack)
    monkeypatch.setattr(geomtrack.demo, "usable_cpus", lambda: cpus)
    scene = demo_scene().replace(twist_step_deg=30.0, twist_count=frames)
    with pytest.raises(Rendered):
        run_demo(tmp_path / "d", scene=scene, progress=False)
    assert asked["workers"] == want   # one per usable CPU, at most one per frame
    with pytest.raises(Rendered):
        run_demo(tmp_path / "d", scene=scene, progress=False, workers=3, force=True)
    assert asked["workers"] == 3      # a number is taken as given


def test_the_demo_command_exits_with_the_summary_status(monkeypatch, tmp_path, capsys):
    import geomtrack.demo

    class Summary:
        exit_status = EXIT_DEMO_INACCURATE

        def lines(self):
            return ["accuracy targets: MISSED: something"]

    monkeypatch.setattr(geomtrack.demo, "run_demo", lambda *a, **k: Summary())
    assert main(["demo", "--out", str(tmp_path / "d"), "--quiet"]) == EXIT_DEMO_INACCURATE
    assert "MISSED" in capsys.readouterr().out


@pytest.mark.parametrize("stop", [KeyboardInterrupt, RuntimeError])
def test_a_demo_stopped_midway_leaves_the_earlier_folder_or_none(small_demo, tmp_path,
                                                                 monkeypatch, stop):
    import geomtrack.run

    scene, earlier, _ = small_demo
    # one frame: the stop comes after the frames are written, however many there are
    tiny = scene.replace(twist_step_deg=90.0, twist_count=1)

    def stopped(*a, **kw):  # after the frames and the torque record are written
        raise stop("stopped while measuring")

    monkeypatch.setattr(geomtrack.run, "measure_sequence", stopped)
    # a new folder: none at all, and no temporary left beside it
    with pytest.raises(stop):
        run_demo(tmp_path / "new", scene=tiny, progress=False, workers=1)
    assert list(tmp_path.iterdir()) == []
    # an earlier demo: left byte for byte as it was
    out = tmp_path / "again"
    shutil.copytree(earlier, out)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(stop):
        run_demo(out, scene=tiny, progress=False, workers=1)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again"]


def test_the_demo_records_the_folder_it_was_asked_for(small_demo):
    # written in a temporary sibling, it names the final folder in what it records
    _, out, summary = small_demo
    assert summary.out_dir == out and summary.report == out / "report" / "report.md"
    for name in ("result.json", "report/report.md", "report/summary.json"):
        text = (out / name).read_text()
        assert "geomtrack-tmp" not in text, name
    assert f"{out}/stack.h5:/frames" in (out / "result.json").read_text()
    assert f"{out}/torque.csv" in (out / "report" / "report.md").read_text()


def test_theta_c_is_printed_with_the_digits_of_its_error():
    # a 0.003-degree error printed to two decimals read "+- 0.00"
    from geomtrack.demo import _value_err
    assert _value_err(173.27124, 0.0035) == "173.2712 +- 0.0035"
    assert _value_err(173.3, 0.06) == "173.300 +- 0.060"
    assert _value_err(1.0, 0.0996) == "1.00 +- 0.10"          # two figures, once rounded
    assert _value_err(170.0, 1.28) == "170.00 +- 1.28"
