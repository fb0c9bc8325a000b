"""Worker processes: how many, who reads the frames, same rows, and never outliving the parent.

Speed is measured in scripts/bench_measure.py, never asserted here.
"""

import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from geomtrack.frames import open_frames
from geomtrack.results import write_result
from geomtrack.run import measure_sequence
from geomtrack.scene import load_scene
from geomtrack.workers import FRAMES_PER_WORKER, resolve_workers, usable_cpus

from test_cli_exit import _children, coarse_case
from test_run import FAKE, levels_stack, make_scene

ROOT = Path(__file__).resolve().parents[1]
LINUX_PROC = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


# --- how many ------------------------------------------------------------------------
def test_auto_is_one_per_cpu_but_at_most_one_per_frames_per_worker():
    n = FRAMES_PER_WORKER
    assert resolve_workers("auto", n_frames=1000, cpus=2) == 2
    assert resolve_workers("auto", n_frames=1000, cpus=8) == 8
    assert resolve_workers("auto", n_frames=3 * n, cpus=8) == 3
    # fewer than two workers' worth of frames, or one CPU: this process
    assert resolve_workers("auto", n_frames=2 * n - 1, cpus=8) == 1
    assert resolve_workers("auto", n_frames=1000, cpus=1) == 1
    assert resolve_workers("AUTO", n_frames=1000, cpus=2) == 2
    assert resolve_workers(3, n_frames=1) == 3  # a number is taken as given
    assert 1 <= usable_cpus() <= (os.cpu_count() or 1)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "two", None])
def test_a_bad_worker_count_is_refused(bad):
    with pytest.raises(ValueError, match="workers"):
        resolve_workers(bad, n_frames=100)


def test_auto_is_recorded_with_the_number_it_chose():
    res = measure_sequence(make_scene(), levels_stack([5, 50, 60]), pipeline=FAKE,
                           progress=False, workers="auto")
    assert res.provenance["workers_requested"] == "auto"
    assert res.provenance["workers"] == 1  # three frames: not worth a worker


# --- who reads the frames --------------------------------------------------------------
def test_the_parent_reads_frame_0_only_and_workers_read_the_rest(tmp_path):
    path = tmp_path / "s.h5"
    levels = [5, 50, 60, 70, 80, 90]
    with h5py.File(path, "w") as f:
        f["frames"] = levels_stack(levels)
    source = open_frames(f"{path}:/frames")
    read_here = []
    original = source._read
    source._read = lambda i: read_here.append(i) or original(i)  # this process only
    res = measure_sequence(make_scene(), source, pipeline=FAKE, progress=False, workers=2)
    assert read_here == [0]  # for the view: every other frame was read by a worker
    np.testing.assert_array_equal(res.z_top_mm, levels)  # each row from its own frame


# --- same rows whatever the number of workers ------------------------------------------
@pytest.mark.parametrize("fmt", ["png", "h5"])
def test_real_rows_are_byte_identical_with_one_and_two_workers(tmp_path, fmt):
    case, spec = coarse_case(tmp_path, 9, fmt=fmt)
    scene = load_scene(case / "scene.toml")
    runs, tables = [], []
    for workers in (1, 2):
        res = measure_sequence(scene, spec, workers=workers, progress=False)
        assert res.provenance["workers"] == workers
        out = case / f"w{workers}.csv"
        write_result(res, out)
        runs.append(res)
        tables.append(out.read_bytes())
    one, two = runs
    assert one.ok.sum() == 9 and one.contact.sum() == 3  # a real measurement, in contact
    assert tables[0] == tables[1]  # the per-frame table, byte for byte
    for name in ("contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
                 "z_top_mm", "z_bottom_mm", "status", "stages"):
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    assert (one.theta_c_deg, one.theta_c_err_deg) == (two.theta_c_deg, two.theta_c_err_deg)


# --- never outliving the parent -------------------------------------------------------
def _alive(pid):
    """True if ``pid`` runs (a zombie, dead but not yet reaped, does not count)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _wait_gone(pids, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


@LINUX_PROC
def test_kill_9_of_a_measuring_parent_leaves_no_worker_and_no_resource_tracker(tmp_path):
    n = 40
    case, spec = coarse_case(tmp_path, n)
    cmd = [sys.executable, "-m", "geomtrack.cli", "measure", str(case / "scene.toml"), spec,
           "--out", str(case / "r.h5"), "--workers", "2"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    done = []  # frames done, from the progress bar on standard error

    def follow(stream):
        for chunk in iter(lambda: stream.read1(4096), b""):
            done.extend(int(k) for k in re.findall(rb"(\d+)/%d" % n, chunk))

    reader = threading.Thread(target=follow, args=(proc.stderr,), daemon=True)
    reader.start()
    children = []
    try:
        # measuring: the workers have started (a worker killed while it starts
        # ends as soon as its start-up reaches the check of its parent)
        deadline = time.monotonic() + 120
        while (not done or max(done) < 8) and time.monotonic() < deadline:
            assert proc.poll() is None, "the run ended before it could be killed"
            time.sleep(0.05)
        children = _children(proc.pid)
        assert len(children) == 3, f"expected the resource tracker and two workers: {children}"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        left = _wait_gone(children, 5.0)
    finally:
        for pid in _children(proc.pid) + children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)  # our own children: never leave them behind
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert max(done) < n, "the run ended before it was killed"
    assert left == [], f"still alive 5 s after kill -9 of their parent: {left}"


_ORPHAN = textwrap.dedent("""
    import multiprocessing, os, sys, time
    sys.path.insert(0, {root!r})
    import geomtrack.workers as w

    def child(parent, mode):
        if mode == "poll":
            w._prctl_pdeathsig = lambda sig: False   # as where prctl does not exist
        print(w.die_with_parent(parent), flush=True)
        time.sleep(120)

    if __name__ == "__main__":
        p = multiprocessing.get_context("spawn").Process(target=child,
                                                         args=(os.getpid(), sys.argv[1]))
        p.start()
        print(p.pid, flush=True)
        time.sleep(120)
""")


@LINUX_PROC
@pytest.mark.parametrize("mode", ["prctl", "poll"])
def test_a_worker_dies_with_its_parent_by_either_means(tmp_path, mode):
    script = tmp_path / "orphan.py"
    script.write_text(_ORPHAN.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, str(script), mode], stdout=subprocess.PIPE,
                            text=True, start_new_session=True)
    pid = None
    try:
        pid = int(proc.stdout.readline())
        assert proc.stdout.readline().strip() == mode  # the means it armed
        assert _alive(pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        left = _wait_gone([pid], 5.0)
    finally:
        if pid is not None and _alive(pid):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert left == []
