"""Exit status of `geomtrack measure` (and the rules behind it): 0, 2, 3, 4, 130.

The rules are checked on the stand-in measurement of tests/test_run.py, whose
rows are known in advance; the real measurement is checked on parts of the
``paper_coarse`` fixture (its first frames, re-written): all ok (0), one file
truncated (3), only frames before contact (4).
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

import geomtrack.run
from geomtrack.cli import build_parser, main
from geomtrack.exitstatus import (EXIT_NOT_ALL_OK, EXIT_NOTHING_IN_CONTACT, EXIT_OK, EXIT_USAGE,
                                  run_status, status_groups)
from geomtrack.results import read_result

from test_cli_measure import SCENE
from test_run import FAKE

ROOT = Path(__file__).resolve().parents[1]
PAPER_COARSE = ROOT / "fixtures" / "paper_coarse"


@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(geomtrack.run, "default_pipeline", lambda: FAKE)


def fake_case(tmp_path, levels, *, step=10.0):
    """A folder of flat frames whose grey levels are the stand-in's L_B (13 fails, 17 is
    'no filament found'); the stand-in puts contact at theta >= 30 deg."""
    text = SCENE.format(count=f"count = {len(levels)}").replace("step_deg = 10.0",
                                                                  f"step_deg = {step}")
    (tmp_path / "scene.toml").write_text(text)
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, v in enumerate(levels):
        cv2.imwrite(str(frames / f"img{i:02d}.png"), np.full((20, 30), v, np.uint8))
    return tmp_path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def measure(case, capsys, *extra):
    return run(["measure", case / "scene.toml", case / "frames", "--out", case / "r.h5",
                "--no-progress", *extra], capsys)


# --- the rules, on the stand-in ------------------------------------------------------
def test_every_frame_ok_is_status_0(tmp_path, fake, capsys):
    code, out, err = measure(fake_case(tmp_path, [5, 50, 60, 70, 80, 90]), capsys)
    assert code == EXIT_OK, err
    assert "measured: 6 of 6 frames ok" in out
    assert "not ok" not in out
    assert (tmp_path / "r.h5").is_file()


def test_some_frames_not_ok_is_status_3_and_the_line_says_how_many_and_why(tmp_path, fake,
                                                                           capsys):
    # frames 2 and 5 raise, frame 6 finds no filament; the others are in contact and ok
    case = fake_case(tmp_path, [5, 50, 13, 70, 80, 13, 17, 90])
    code, out, err = measure(case, capsys)
    assert code == EXIT_NOT_ALL_OK, err
    res = read_result(case / "r.h5")  # the result was written all the same
    assert int(res.ok.sum()) == 5
    line = re.search(r"^not ok: (\d+) of (\d+) frames: (.*)$", out, re.M)
    assert line, out
    assert (int(line[1]), int(line[2])) == (3, 8)
    # grouped by reason, most frequent first; the exception type kept, its text dropped
    assert line[3] == "failed: RuntimeError (2), no filament found (1)"


def test_nothing_in_contact_measured_is_status_4(tmp_path, fake, capsys):
    # in contact from 30 deg on, but every frame there fails
    case = fake_case(tmp_path, [5, 50, 60, 13, 13, 13])
    code, out, err = measure(case, capsys)
    assert code == EXIT_NOTHING_IN_CONTACT, err
    assert (case / "r.h5").is_file()
    assert "no frame in contact was measured ok" in out
    assert "not ok: 3 of 6 frames: failed: RuntimeError (3)" in out


def test_no_theta_c_is_status_4_even_with_every_frame_ok(tmp_path, fake, capsys):
    # 1-degree steps from 0: no frame reaches the stand-in's contact at 30 deg
    case = fake_case(tmp_path, [5, 50, 60, 70], step=1.0)
    code, out, err = measure(case, capsys)
    assert code == EXIT_NOTHING_IN_CONTACT, err
    assert "measured: 4 of 4 frames ok" in out
    assert "no theta_c was found" in out
    assert np.isnan(read_result(case / "r.h5").theta_c_deg)


def test_a_usage_error_is_status_2_before_any_work(tmp_path, fake, capsys):
    case = fake_case(tmp_path, [5, 50, 60])
    with pytest.raises(SystemExit) as exc:  # argparse's own
        main(["measure", str(case / "scene.toml")])
    assert exc.value.code == 2
    assert "required: frames, --out" in capsys.readouterr().err
    # a bad input: the scene says 4 frames, the folder holds 3
    (case / "scene.toml").write_text(SCENE.format(count="count = 4"))
    code, out, err = measure(case, capsys)
    assert code == 2
    assert err.count("\n") == 1 and "error:" in err
    assert not (case / "r.h5").exists()


def test_ctrl_c_is_status_130_in_one_line(tmp_path, fake, capsys, monkeypatch):
    case = fake_case(tmp_path, [5, 50, 60])

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(geomtrack.run, "measure_sequence", interrupted)
    code, out, err = measure(case, capsys)
    assert code == 130
    assert err == "geomtrack measure: interrupted\n"
    assert not (case / "r.h5").exists()


def test_status_groups_drop_what_varies_from_frame_to_frame():
    status = ["ok", "suspect: the helix ends disagree by 0.35 mm",
              "suspect: the helix ends disagree by 1.2 mm", "helix end out of view",
              "unreadable: cannot decode frame 3 (a.png) at /x/a.png: truncated",
              "unreadable: cannot read frame 9 (b.png): Permission denied", "ok"]
    assert status_groups(status) == [("suspect: the helix ends disagree by N mm", 2),
                                     ("unreadable", 2), ("helix end out of view", 1)]


def test_run_status_follows_the_rows():
    class Result:
        status = np.array(["ok", "ok", "failed: X: y"])
        contact = np.array([False, True, True])
        theta_c_deg = 12.0

    assert run_status(Result).code == EXIT_NOT_ALL_OK
    Result.status = np.array(["ok", "ok", "ok"])
    assert run_status(Result).code == EXIT_OK
    assert run_status(Result).lines() == []
    Result.contact = np.array([False, False, True])
    Result.status = np.array(["ok", "ok", "suspect: z"])  # a suspect frame is not ok
    assert run_status(Result).code == EXIT_NOTHING_IN_CONTACT
    Result.status = np.array(["ok", "ok", "ok"])
    Result.theta_c_deg = float("nan")
    assert run_status(Result).code == EXIT_NOTHING_IN_CONTACT


@pytest.mark.parametrize("verb", ["measure", "demo"])
def test_help_documents_the_exit_status(verb, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args([verb, "--help"])
    text = capsys.readouterr().out
    assert "exit status:" in text
    for code in ("0", "2", "3", "4", "130") + (("5",) if verb == "demo" else ()):
        assert re.search(rf"^  {code} +\S", text, re.M), code
    assert "--workers auto|N" in text


def test_readme_documents_the_exit_status():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Exit status", 1)[1].split("\n## ", 1)[0]
    for code in ("0", "2", "3", "4", "5", "130"):
        assert re.search(rf"^\| `{code}` \|", section, re.M), code


# --- the real measurement, on the first frames of the paper_coarse fixture --------------
def coarse_case(tmp_path, n, *, fmt="h5", truncate=()):
    """The first n frames of paper_coarse (30-degree steps; contact at 173 deg) and its
    scene with count = n, as an HDF5 stack or a PNG folder (frames in `truncate` cut
    to half their bytes)."""
    with h5py.File(PAPER_COARSE / "stack.h5", "r") as f:
        frames = f["frames"][:n]
    text = (PAPER_COARSE / "scene.toml").read_text()
    assert "count = 61" in text
    (tmp_path / "scene.toml").write_text(text.replace("count = 61", f"count = {n}"))
    if fmt == "h5":
        spec = tmp_path / "frames.h5"
        with h5py.File(spec, "w") as f:
            f.create_dataset("frames", data=frames, chunks=(1, *frames.shape[1:]))
        return tmp_path, f"{spec}:/frames"
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, img in enumerate(frames):
        path = folder / f"frame_{i:03d}.png"
        cv2.imwrite(str(path), img)
        if i in truncate:
            data = path.read_bytes()
            path.write_bytes(data[:len(data) // 2])
    return tmp_path, str(folder)


def real_measure(case, spec, capsys):
    return run(["measure", case / "scene.toml", spec, "--out", case / "r.h5",
                "--no-progress", "--workers", "1"], capsys)


def test_real_frames_all_ok_are_status_0(tmp_path, capsys):
    case, spec = coarse_case(tmp_path, 9)  # 0 to 240 deg: contact from frame 6
    code, out, err = real_measure(case, spec, capsys)
    assert code == EXIT_OK, out + err
    assert "measured: 9 of 9 frames ok" in out


def test_real_frames_with_a_truncated_file_are_status_3(tmp_path, capsys):
    case, spec = coarse_case(tmp_path, 9, fmt="png", truncate=(7,))
    code, out, err = real_measure(case, spec, capsys)
    assert code == EXIT_NOT_ALL_OK, out + err
    assert "not ok: 1 of 9 frames: unreadable (1)" in out
    res = read_result(case / "r.h5")
    assert res.status[7].startswith("unreadable") and res.ok.sum() == 8
    assert np.isfinite(res.theta_c_deg)


def test_real_frames_before_contact_only_are_status_4(tmp_path, capsys):
    case, spec = coarse_case(tmp_path, 5)  # 0 to 120 deg; theta_c is 173 deg
    code, out, err = real_measure(case, spec, capsys)
    assert code == EXIT_NOTHING_IN_CONTACT, out + err
    assert "measured: 5 of 5 frames ok" in out
    assert "no frame in contact was measured ok" in out
    assert (case / "r.h5").is_file()


@pytest.mark.slow
def test_the_whole_paper_coarse_fixture_is_status_0(tmp_path, capsys):
    code, out, err = run(["measure", PAPER_COARSE / "scene.toml", PAPER_COARSE / "stack.h5",
                          "--out", tmp_path / "r.h5", "--no-progress"], capsys)
    assert code == EXIT_OK, out + err


# --- Ctrl-C as a terminal sends it: to the whole process group --------------------------
def _children(pid):
    """Process ids of the children of ``pid`` (from /proc; empty if it is gone)."""
    found = []
    for path in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            found += [int(p) for p in path.read_text().split()]
        except OSError:
            pass
    return found


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_ctrl_c_while_workers_start_prints_one_line_and_no_worker_traceback(tmp_path):
    case, spec = coarse_case(tmp_path, 9)
    cmd = [sys.executable, "-m", "geomtrack.cli", "measure", str(case / "scene.toml"), spec,
           "--out", str(case / "r.h5"), "--no-progress", "--workers", "2"]
    # A shell starts a background job with SIGINT ignored, and an ignored signal
    # stays ignored through exec: a suite run in the background would hand that to
    # the CLI, which would then finish and exit 0. A terminal's Ctrl-C reaches a
    # process that has the default disposition, as the child gets here.
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        # a worker is being started once the parent has a child other than the
        # resource tracker: interrupt then, while it imports
        deadline = time.monotonic() + 60
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            if proc.poll() is not None:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before its workers started"
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert err == "geomtrack measure: interrupted\n", err
    assert not (case / "r.h5").exists()


def test_a_ctrl_c_swallowed_by_a_garbage_collectors_callback_is_raised_again():
    # Python drops a KeyboardInterrupt raised inside a weak reference's callback
    # ("Exception ignored in ..."), and h5py's objects have such callbacks:
    # `geomtrack render` interrupted 3 s into an 80-frame HDF5 stack wrote every
    # frame and exited 0. The CLI's handler remembers the signal, and the frame
    # loops raise it again (geomtrack.interrupt), with no traceback printed.
    code = (
        "import os, signal, time, weakref\n"
        "from geomtrack.interrupt import install, check\n"
        "install()\n"
        "class A: pass\n"
        "a = A()\n"
        "def callback(_):\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    time.sleep(0.5)\n"
        "r = weakref.ref(a, callback)\n"
        "del a\n"
        "print('went on', flush=True)\n"
        "try:\n"
        "    check()\n"
        "except KeyboardInterrupt:\n"
        "    print('raised again')\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=60,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout == "went on\nraised again\n", proc.stdout + proc.stderr
    assert proc.stderr == "", proc.stderr


def test_an_input_error_leaves_no_output_folder_behind(tmp_path, fake, capsys):
    # The verbs make their outputs' folders before any work (a folder that cannot
    # be made fails early); a run stopped by an input error wrote nothing and
    # took them away again, but not a folder that was there already
    case = fake_case(tmp_path, [5, 50, 60])
    (tmp_path / "kept").mkdir()
    for out in (tmp_path / "new" / "sub" / "r.h5", tmp_path / "kept" / "a" / "r.h5"):
        code, _, err = run(["measure", case / "scene.toml", tmp_path / "no_such_frames",
                            "--out", out, "--csv", out.with_suffix(".csv"), "--no-progress"],
                           capsys)
        assert code == EXIT_USAGE and "no_such_frames" in err, err
    assert not (tmp_path / "new").exists()
    assert (tmp_path / "kept").is_dir() and not any((tmp_path / "kept").iterdir())
    # a run that wrote its result keeps its folder
    code, _, err = measure(case, capsys)
    code, _, err = run(["measure", case / "scene.toml", case / "frames", "--out",
                        tmp_path / "made" / "r.h5", "--no-progress"], capsys)
    assert (tmp_path / "made" / "r.h5").is_file(), err


@pytest.mark.parametrize("guarded", [False, True])
def test_a_script_calling_with_workers_at_its_top_level_is_measured_and_told(tmp_path, guarded):
    # A worker process imports the main script again ("spawn"): a call at the
    # script's top level would start a run of its own in each worker, which died
    # in multiprocessing's bootstrapping error, and the parent said only "a
    # worker process died ... (out of memory? a crash in a library?)". The
    # README's own example did that when saved as a script. Now such a call is
    # measured in one process, with a warning naming the script's line; under
    # the guard the workers are used, and nothing is said.
    scene, stack = str(PAPER_COARSE / "scene.toml"), str(PAPER_COARSE / "stack.h5")
    call = (f"r = geomtrack.measure_sequence(geomtrack.load_scene({scene!r}), {stack!r}, "
            "workers=2, progress=False)\n"
            "print(r.provenance['workers'], int(r.ok.sum()), len(r))\n")
    body = ("import geomtrack\n" + ("if __name__ == '__main__':\n    " + call.replace("\n", "\n    ")
                                    if guarded else call))
    script = tmp_path / "measure_it.py"
    script.write_text(body)
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    workers, ok, n = map(int, proc.stdout.split())
    assert ok == n
    if guarded:
        assert workers == 2 and "top level" not in proc.stderr, proc.stderr
    else:
        assert workers == 1, proc.stdout
        assert "measure_it.py:2: UserWarning: measure_sequence(workers=2) was called at the " \
               "top level of measure_it.py" in proc.stderr, proc.stderr
