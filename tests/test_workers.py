"""Worker processes: how many, who reads the frames, same rows, and never outliving the parent.

Speed is measured in scripts/bench_measure.py, never asserted here.
"""

import dataclasses
import multiprocessing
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

import geomtrack.run
from geomtrack.frames import open_frames
from geomtrack.results import write_result
from geomtrack.run import measure_sequence
from geomtrack.scene import load_scene
from geomtrack.errors import GeomtrackError
from geomtrack.workers import PIXELS_PER_WORKER, WorkersError, resolve_workers, usable_cpus

from test_cli_exit import _children, coarse_case
from test_run import FAKE, fake_measure_frame, levels_stack, make_scene

ROOT = Path(__file__).resolve().parents[1]
LINUX_PROC = pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs /proc")


# --- how many ------------------------------------------------------------------------
def test_auto_is_one_per_cpu_but_at_most_one_per_450_megapixels():
    mpx = 1_000_000
    assert PIXELS_PER_WORKER == 450 * mpx
    big = 9_600_000  # a 9.6-megapixel frame: one process per 47 frames at most
    assert resolve_workers("auto", n_frames=1000, frame_pixels=big, cpus=2) == 2
    assert resolve_workers("auto", n_frames=1000, frame_pixels=big, cpus=8) == 8
    assert resolve_workers("auto", n_frames=300, frame_pixels=big, cpus=8) == 6
    assert resolve_workers("auto", n_frames=94, frame_pixels=big, cpus=2) == 2
    # fewer than two processes' worth of pixels, or one CPU: this process alone
    assert resolve_workers("auto", n_frames=93, frame_pixels=big, cpus=8) == 1
    assert resolve_workers("auto", n_frames=10_000, frame_pixels=20 * 30, cpus=8) == 1
    assert resolve_workers("auto", n_frames=1000, frame_pixels=big, cpus=1) == 1
    assert resolve_workers("AUTO", n_frames=1000, frame_pixels=big, cpus=2) == 2
    assert resolve_workers(3, n_frames=1, frame_pixels=1) == 3  # a number is taken as given
    assert 1 <= usable_cpus() <= (os.cpu_count() or 1)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "two", None])
def test_a_bad_worker_count_is_refused(bad):
    # the package's error (so the CLI reports it as bad input), still a ValueError,
    # naming the value given and what is expected
    with pytest.raises(WorkersError, match="workers") as info:
        resolve_workers(bad, n_frames=100, frame_pixels=100)
    assert isinstance(info.value, GeomtrackError) and isinstance(info.value, ValueError)
    msg = str(info.value)
    assert repr(bad) in msg and "auto" in msg and ">= 1" in msg


def test_auto_is_recorded_with_the_number_it_chose():
    res = measure_sequence(make_scene(), levels_stack([5, 50, 60]), pipeline=FAKE,
                           progress=False, workers="auto")
    assert res.provenance["workers_requested"] == "auto"
    assert res.provenance["workers"] == 1  # three frames: not worth a worker


# --- who reads the frames --------------------------------------------------------------
#: Environment variable naming the file a worker creates once it has measured a frame.
_WORKER_MEASURED = "GEOMTRACK_TEST_WORKER_MEASURED"


def slow_here(image, view, scene, theta_deg, *, options=None):
    """The stand-in: in the parent, half a second per frame until a worker process
    has measured one, a twentieth of a second after; none in a worker.
    ``pitch_mm`` says who measured the frame (1: a worker process)."""
    in_worker = multiprocessing.parent_process() is not None
    marker = Path(os.environ[_WORKER_MEASURED])
    if in_worker:
        marker.touch()
    else:
        # slow while the worker starts, so that it comes up with frames left; once
        # it measures, slow enough that it is handed frames between the parent's
        time.sleep(0.05 if marker.exists() else 0.5)
    row = fake_measure_frame(image, view, scene, theta_deg, options=options)
    return {**row, "pitch_mm": float(in_worker)}


def _counted_source(tmp_path, levels):
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        f["frames"] = levels_stack(levels)
    source = open_frames(f"{path}:/frames")
    read_here = []
    original = source._read
    source._read = lambda i: read_here.append(i) or original(i)  # this process only
    return source, read_here


def test_workers_read_their_own_frames_the_parent_sends_indices(tmp_path, monkeypatch):
    monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", False)
    levels = [5, 50, 60, 70, 80, 90]
    source, read_here = _counted_source(tmp_path, levels)
    res = measure_sequence(make_scene(), source, pipeline=FAKE, progress=False, workers=2)
    assert read_here == [0]  # for the view: every frame was read by a worker
    assert res.provenance["frames_measured_by_workers"] == len(levels)
    np.testing.assert_array_equal(res.z_top_mm, levels)  # each row from its own frame


def test_the_parent_measures_frames_it_reads_itself_beside_its_worker(tmp_path, monkeypatch):
    monkeypatch.setenv(_WORKER_MEASURED, str(tmp_path / "a_worker_measured"))
    levels = list(range(20, 80))
    source, read_here = _counted_source(tmp_path, levels)
    pipe = dataclasses.replace(FAKE, measure_frame=slow_here)
    res = measure_sequence(make_scene(step=1.0), source, pipeline=pipe, progress=False,
                           workers=2)
    by_workers = res.provenance["frames_measured_by_workers"]
    by_worker = res.pitch_mm == 1.0
    assert by_workers == by_worker.sum()
    # frame 0 is read for the view and again by whoever measures it; a frame a
    # worker measures is read by that worker alone
    assert 0 < by_workers < len(levels)
    assert len(read_here) == 1 + len(levels) - by_workers
    np.testing.assert_array_equal(res.z_top_mm, levels)
    # the parent measured frames while the worker started, and went on once it was
    # up: two measuring processes for workers=2, not a parent that only hands out
    first = int(np.argmax(by_worker))
    assert first > 0 and not by_worker[first:].all()


# --- same rows whatever the number of workers ------------------------------------------
#: (workers, this process measures too): this process alone; two worker processes
#: alone, frames interleaved between them. Every row of the second run is a
#: worker's, so each worker's rows are checked against this process's own.
FAST_RUNS = ((1, True), (3, False))
#: The same and two more arrangements, run with -m slow: one worker process alone
#: (a case of the two alone), and two worker processes and this one (whose rows are
#: this process's, as in the first run, and the workers', as in the second; rows in
#: frame order whoever measures them: test_run.py's
#: test_workers_give_the_same_rows_in_frame_order).
ALL_RUNS = ((1, True), (2, False), (3, False), (3, True))


def _rows_are_byte_identical(tmp_path, fmt, runs_of, monkeypatch):
    case, spec = coarse_case(tmp_path, 9, fmt=fmt)
    scene = load_scene(case / "scene.toml")
    runs, tables = [], []
    for workers, here in runs_of:
        monkeypatch.setattr(geomtrack.run, "_PARENT_MEASURES", here)
        res = measure_sequence(scene, spec, workers=workers, progress=False)
        assert res.provenance["workers"] == workers
        if not here:
            assert res.provenance["frames_measured_by_workers"] == 9
        out = case / f"w{len(runs)}.csv"
        write_result(res, out)
        runs.append(res)
        tables.append(out.read_bytes())
    one = runs[0]
    assert one.ok.sum() == 9 and one.contact.sum() == 3  # a real measurement, in contact
    for other, table in zip(runs[1:], tables[1:]):
        assert table == tables[0]  # the per-frame table, byte for byte
        for name in ("contact", "L_B_mm", "L_B_err_mm", "R_mm", "R_err_mm", "pitch_mm",
                     "z_top_mm", "z_bottom_mm", "status", "stages"):
            np.testing.assert_array_equal(getattr(one, name), getattr(other, name),
                                          err_msg=name)
        assert (one.theta_c_deg, one.theta_c_err_deg) == (other.theta_c_deg,
                                                          other.theta_c_err_deg)


def test_real_rows_are_byte_identical_with_one_and_two_workers(tmp_path, monkeypatch):
    _rows_are_byte_identical(tmp_path, "h5", FAST_RUNS, monkeypatch)


# (png: five more worker start-ups for the same property; a worker reopening a
# folder by its spec reads the same frames: test_frames.py's
# test_workers_reopen_a_folder_by_its_exact_file_list)
@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["png", "h5"])
def test_real_rows_are_byte_identical_in_every_arrangement_of_workers(tmp_path, fmt,
                                                                      monkeypatch):
    _rows_are_byte_identical(tmp_path, fmt, ALL_RUNS, monkeypatch)


# --- never outliving the parent -------------------------------------------------------
def _alive(pid):
    """True if ``pid`` runs (a zombie, dead but not yet reaped, does not count)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _has_open(pid, name):
    """Whether process ``pid`` has a file called ``name`` open."""
    try:
        fds = list(Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False
    for fd in fds:
        try:
            if os.readlink(fd).endswith(name):
                return True
        except OSError:
            pass
    return False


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
    # all of paper_coarse's frames: the run is killed as soon as both workers
    # measure, and until they do the parent measures alone (slower still when the
    # suite's other processes share the cores): every frame gives them more time
    n = 61
    case, spec = coarse_case(tmp_path, n)
    # three measuring processes: this one and two worker processes
    cmd = [sys.executable, "-m", "geomtrack.cli", "measure", str(case / "scene.toml"), spec,
           "--out", str(case / "r.h5"), "--workers", "3"]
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
        # measuring: both workers have opened the frames (a worker does once its
        # start-up is over; one killed while it starts ends when it gets there)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            assert proc.poll() is None, "the run ended before it could be killed"
            children = _children(proc.pid)
            if sum(_has_open(pid, "frames.h5") for pid in children) == 2:
                break
            time.sleep(0.05)
        assert len(children) == 3, f"expected the resource tracker and two workers: {children}"
        assert sum(_has_open(pid, "frames.h5") for pid in children) == 2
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
    assert not done or max(done) < n, "the run ended before it was killed"
    assert left == [], f"still alive 5 s after kill -9 of their parent: {left}"


# The module is loaded from its file alone (it imports only the standard library and
# geomtrack.errors, found through a bare package whose __init__ is not run): through
# the package, each of the two processes would first import NumPy, SciPy and
# OpenCV, seconds of CPU for nothing the property needs. Workers with all of those
# loaded die with their parent too: test_kill_9_of_a_measuring_parent_leaves_no_worker_...
_ORPHAN = textwrap.dedent("""
    import importlib.util, multiprocessing, os, sys, time, types
    pkg = types.ModuleType("geomtrack")
    pkg.__path__ = [os.path.join({root!r}, "geomtrack")]
    sys.modules["geomtrack"] = pkg
    spec = importlib.util.spec_from_file_location(
        "geomtrack.workers", os.path.join({root!r}, "geomtrack", "workers.py"))
    w = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(w)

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
