"""`geomtrack measure`: arguments, what it prints, what it writes, and user errors.

The measurement itself is the stand-in of tests/test_run.py (injected through
``geomtrack.run.default_pipeline``), so these tests check the verb's plumbing;
the slow test at the end runs the real measurement on a rendered sequence.
"""

import re
import shutil

import cv2
import h5py
import numpy as np
import pytest

import geomtrack.run
from geomtrack.cli import main
from geomtrack.results import read_result

from conftest import coarse_paper_toml
from test_run import FAKE

SCENE = """
[filament]
radius_mm = 1.27
relaxed_length_mm = 150.9
shear_modulus_MPa = 1.43

[clamps]
separation_mm = 40.0
distance_mm = 172.0

[twist]
start_deg = 0.0
step_deg = 10.0
{count}
[camera]
px_per_mm = 12.5
"""


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(geomtrack.run, "default_pipeline", lambda: FAKE)


@pytest.fixture
def case(tmp_path):
    (tmp_path / "scene.toml").write_text(SCENE.format(count="count = 6"))
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, v in enumerate([5, 50, 60, 13, 80, 90]):
        cv2.imwrite(str(frames / f"img{i}.png"), np.full((20, 30), v, np.uint8))
    return tmp_path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_measure_writes_the_result_and_prints_theta_c(case, fake, capsys):
    # frame 3 fails: the result is written and the exit status is 3 (tests/test_cli_exit.py)
    out, out_csv = case / "r.h5", case / "r.csv"
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                                "--csv", out_csv, "--no-progress"], capsys)
    assert code == 3, stderr
    res = read_result(out)
    m = re.search(r"^theta_c_deg = (\S+) \+- (\S+) \((.*)\)$", stdout, re.M)
    # the stand-in's theta_c is the first ok frame in contact: frame 3 (30 deg) failed
    assert m and float(m[1]) == res.theta_c_deg == 40.0
    assert m[3] == res.theta_c_method
    assert re.search(r"^stages skipped: calibration\b", stdout, re.M)
    assert re.search(r"^calibration: px_per_mm = 12.5$", stdout, re.M)
    assert "method = camera.px_per_mm" in stdout
    assert "measured: 5 of 6 frames ok" in stdout
    assert "not ok: 1 of 6 frames: failed: RuntimeError (1)" in stdout
    np.testing.assert_allclose(res.L_B_mm[[4, 5]], [80, 90])
    assert res.status[3].startswith("failed:")
    assert out_csv.read_text().splitlines()[0].startswith("frame,theta_deg,contact,L_B_mm")
    with h5py.File(out) as f:
        assert "scene" in f.attrs and "provenance" in f.attrs
    assert stderr == ""


def test_progress_bar_goes_to_stderr(case, fake, capsys):
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out",
                                case / "r.h5"], capsys)
    assert code == 3
    assert "geomtrack measure" in stderr and "6/6" in stderr
    assert "6/6" not in stdout


def test_workers_option(case, fake, capsys):
    code, _, stderr = run(["measure", case / "scene.toml", case / "frames", "--out",
                           case / "r.h5", "--workers", "2", "--no-progress"], capsys)
    assert code == 3, stderr
    res = read_result(case / "r.h5")
    assert res.provenance["workers"] == 2
    np.testing.assert_allclose(res.L_B_mm[[4, 5]], [80, 90])


def test_existing_result_is_refused_before_the_run_and_force_overwrites(case, fake, capsys,
                                                                       monkeypatch):
    out = case / "r.h5"
    out.write_bytes(b"old")
    calls = []
    monkeypatch.setattr(geomtrack.run, "default_pipeline", lambda: calls.append(1) or FAKE)
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                                "--no-progress"], capsys)
    assert code == 2 and "r.h5 exists" in stderr and "--force" in stderr
    assert calls == [] and out.read_bytes() == b"old"
    # --force replaces only a geomtrack file (changed on purpose): refused before the run
    code, _, stderr = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                           "--force", "--no-progress"], capsys)
    assert code == 2 and "r.h5 is not replaced, even with --force" in stderr
    assert calls == [] and out.read_bytes() == b"old"
    out.unlink()
    code, _, _ = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                      "--no-progress"], capsys)
    assert code == 3
    code, _, _ = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                      "--force", "--no-progress"], capsys)
    assert code == 3 and len(read_result(out)) == 6


def test_warnings_are_one_line_on_stderr(case, capsys, monkeypatch):
    import dataclasses
    import warnings

    from test_run import fake_find_view

    def warning_view(image, scene, **kw):
        warnings.warn("scale estimates disagree by 2 %", UserWarning)
        return fake_find_view(image, scene, **kw)

    monkeypatch.setattr(geomtrack.run, "default_pipeline",
                        lambda: dataclasses.replace(FAKE, find_view=warning_view))
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out",
                                case / "r.h5", "--no-progress"], capsys)
    assert code == 3
    assert stderr == "geomtrack measure: warning: scale estimates disagree by 2 %\n"


def test_frame_count_mismatch_is_a_user_error(case, fake, capsys):
    (case / "scene.toml").write_text(SCENE.format(count="count = 7"))
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out",
                                case / "r.h5", "--no-progress"], capsys)
    assert code == 2
    assert "twist.count = 7 but the sequence has 6 frames" in stderr
    assert not (case / "r.h5").exists()


def test_bad_frames_are_a_user_error(case, fake, capsys):
    code, _, stderr = run(["measure", case / "scene.toml", case / "nowhere", "--out",
                           case / "r.h5", "--no-progress"], capsys)
    assert code == 2 and "nowhere" in stderr and "Traceback" not in stderr
    cv2.imwrite(str(case / "frames" / "img9.png"), np.zeros((21, 30), np.uint8))
    (case / "scene.toml").write_text(SCENE.format(count=""))
    code, _, stderr = run(["measure", case / "scene.toml", case / "frames", "--out",
                           case / "r.h5", "--no-progress"], capsys)
    assert code == 2 and "img9.png" in stderr and "21 x 30" in stderr
    assert not (case / "r.h5").exists()


@pytest.mark.parametrize("workers", ["0", "two"])
def test_bad_worker_count_is_refused_by_argparse(case, capsys, workers):
    with pytest.raises(SystemExit) as exc:
        main(["measure", str(case / "scene.toml"), str(case / "frames"), "--out",
              str(case / "r.h5"), "--workers", workers])
    assert exc.value.code == 2
    assert "--workers" in capsys.readouterr().err


@pytest.fixture(scope="module")
def rendered_png(tmp_path_factory, coarse_paper_png):
    from geomtrack.scene import load_scene
    from geomtrack.synth import read_truth

    tmp = tmp_path_factory.mktemp("png")
    scene_path = tmp / "scene.toml"
    scene_path.write_text(coarse_paper_toml())
    scene = load_scene(scene_path)
    assert scene.camera.px_per_mm == 8.0 and len(scene.angles_deg()) == 8
    # the session's rendering of this scene (write_stack(scene, tmp / "frames", fmt="png"))
    shutil.copytree(coarse_paper_png, tmp / "frames")
    return tmp, scene_path, scene, read_truth(tmp / "frames")


def test_real_measurement_of_a_rendered_png_folder(rendered_png, capsys):
    from geomtrack.frames import open_frames
    from geomtrack.run import default_pipeline

    tmp, scene_path, scene, truth = rendered_png
    code, stdout, stderr = run(["measure", scene_path, tmp / "frames", "--out", tmp / "r.h5",
                                "--csv", tmp / "r.csv", "--no-progress", "--force"], capsys)
    res = read_result(tmp / "r.h5")
    assert code == (0 if res.ok.all() else 3), stderr  # 3: some frame not ok
    assert len(res) == 8 and res.px_per_mm == 8.0 and "calibration" in res.stages_skipped
    theta_c = float(re.search(r"^theta_c_deg = (\S+)", stdout, re.M)[1])
    assert theta_c == pytest.approx(res.theta_c_deg, rel=1e-5)
    # the rows are what measure_frame says of the decoded PNGs
    pipe = default_pipeline()
    opts = pipe.default_options()
    src = open_frames(tmp / "frames")
    view = pipe.find_view(src.grey(0), scene, px_per_mm=8.0, options=opts)
    for i in range(len(src)):
        row = pipe.measure_frame(src.grey(i), view, scene, float(res.theta_deg[i]),
                                 options=opts)
        assert res.status[i] == row["status"]
        np.testing.assert_allclose(res.L_B_mm[i], row["L_B_mm"])


def test_real_measurement_contact_matches_the_truth(rendered_png, capsys):
    tmp, scene_path, scene, truth = rendered_png
    code, _, stderr = run(["measure", scene_path, tmp / "frames", "--out", tmp / "r2.h5",
                           "--no-progress"], capsys)
    res = read_result(tmp / "r2.h5")
    assert code == (0 if res.ok.all() else 3), stderr  # 3: some frame not ok
    ok = res.ok
    assert ok.sum() >= 6, res.status
    np.testing.assert_array_equal(res.contact[ok], np.asarray(truth["contact"], bool)[ok])


def test_out_csv_writes_a_plain_table_and_its_sidecar_not_hdf5(case, fake, capsys):
    import json

    out = case / "res" / "r.csv"            # a missing folder is created
    code, stdout, stderr = run(["measure", case / "scene.toml", case / "frames", "--out", out,
                                "--no-progress"], capsys)
    assert code == 3, stderr
    assert not out.read_bytes().startswith(b"\x89HDF")
    t = np.genfromtxt(out, names=True, delimiter=",")
    assert t.shape == (6,) and t.dtype.names[:3] == ("frame", "theta_deg", "contact")
    np.testing.assert_allclose(t["L_B_mm"][[4, 5]], [80, 90])
    side = json.loads((case / "res" / "r.json").read_text())
    theta_c = float(re.search(r"^theta_c_deg = (\S+)", stdout, re.M)[1])
    assert side["theta_c_deg"] == theta_c == 40.0 and side["px_per_mm"] == 12.5
    assert "scene" in side["provenance"]
    res = read_result(out)
    assert res.theta_c_deg == 40.0 and res.status[3].startswith("failed:")
    assert str(case / "res" / "r.json") in stdout


@pytest.mark.parametrize("flag, name", [("--out", "r.txt"), ("--csv", "r.h5")])
def test_an_unknown_extension_is_refused_before_the_run(case, fake, capsys, flag, name):
    argv = ["measure", case / "scene.toml", case / "frames", "--no-progress"]
    argv += ["--out", case / "new" / "r.h5"] if flag == "--csv" else []
    argv += [flag, case / "new" / name]
    code, _, stderr = run(argv, capsys)
    assert code == 2 and name in stderr and ".csv" in stderr and flag in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert not (case / "new").exists()
