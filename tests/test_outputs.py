"""Nothing lost, nothing half-written: every output checked before the run, inputs kept.

The reproducers of the failures these guard against: an output folder where a
file is expected, a read-only or unwritable folder, a full disk, an output
that is (or holds, or lies in) an input, --force replacing a file geomtrack did
not write, temporaries left by a killed run, private file modes, a torque row
silently dropped, a worker's traceback on Ctrl-C.
"""

import errno
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import geomtrack.atomic as atomic
import geomtrack.results as results
import geomtrack.run
from geomtrack.atomic import (OutputError, clean_stale, folder_is_ours, is_geomtrack_file,
                              refuse_inputs)
from geomtrack.cli import main
from geomtrack.comparison import CompareError, read_torque_record
from geomtrack.results import read_result, write_result
from test_results import make_result

ROOT = Path(__file__).resolve().parents[1]
F = ROOT / "fixtures" / "paper_coarse"


@pytest.fixture
def case(tmp_path):
    """A folder holding a copy of the coarse fixture's scene and frames."""
    shutil.copy(F / "scene.toml", tmp_path / "scene.toml")
    shutil.copy(F / "stack.h5", tmp_path / "stack.h5")
    return tmp_path


@pytest.fixture
def no_run(monkeypatch):
    """measure_sequence replaced by a recorder: a refusal must come before any frame."""
    calls = []

    def record(*a, **kw):
        calls.append(a)
        raise AssertionError("the run started")

    monkeypatch.setattr(geomtrack.run, "measure_sequence", record)
    return calls


def cli(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(err, *needles):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert str(n) in lines[0], (n, lines[0])
    return lines[0]


def snapshot(folder):
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(Path(folder).rglob("*"))}


# --------------------------------------------------------------------------
# 1. an output that cannot be written is refused before the first frame
# --------------------------------------------------------------------------
def test_out_an_existing_folder_is_refused_before_the_run_even_with_force(case, no_run,
                                                                          capsys):
    (case / "out.h5").mkdir()
    code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                        "--out", case / "out.h5", "--force", "--no-progress"], capsys)
    assert code == 2 and no_run == []
    one_line_error(err, case / "out.h5", "is a folder")


def test_an_unwritable_folder_is_refused_before_the_run(case, no_run, capsys, monkeypatch):
    # as root, permission bits do not stop writes: the probe's own creation is made to
    # fail the way a folder without write permission makes it fail
    real = atomic.tempfile.mkstemp

    def denied(*a, dir=None, **kw):
        if Path(dir) == case / "ro":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        return real(*a, dir=dir, **kw)

    (case / "ro").mkdir()
    monkeypatch.setattr(atomic.tempfile, "mkstemp", denied)
    code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                        "--out", case / "ro" / "r.h5", "--no-progress"], capsys)
    assert code == 2 and no_run == []
    one_line_error(err, case / "ro" / "r.h5", "not writable", "Permission denied")
    code, _, err = cli(["model", case / "scene.toml", "--to-deg", "10",
                        "--out", case / "ro" / "c.csv"], capsys)
    assert code == 2
    one_line_error(err, "c.csv", "not writable")
    assert list((case / "ro").iterdir()) == []


@pytest.fixture
def mounted(tmp_path):
    """Mount a tmpfs (root only); yields a function mount(options) -> folder."""
    done = []

    def mount(options, name):
        where = tmp_path / name
        where.mkdir()
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
                           capture_output=True, timeout=20)
        if r.returncode != 0:
            pytest.skip(f"mount refused: {r.stderr.decode().strip()}")
        done.append(where)
        return where

    yield mount
    for where in done:
        subprocess.run(["umount", str(where)], capture_output=True, timeout=20)


def test_a_read_only_file_system_is_refused_before_the_run(case, no_run, capsys, mounted):
    ro = mounted("ro,size=64k", "ro")
    code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                        "--out", ro / "r.h5", "--no-progress"], capsys)
    assert code == 2 and no_run == []
    one_line_error(err, ro / "r.h5", "not writable", "Read-only file system")


# --------------------------------------------------------------------------
# 2. a full disk: one line, the old file intact, no temporary, no crash
# --------------------------------------------------------------------------
def test_a_full_disk_mid_write_keeps_the_old_file(tmp_path, monkeypatch, capsys):
    out = tmp_path / "r.h5"
    write_result(make_result(seed=1), out)
    before = out.read_bytes()
    real = results._write_hdf5

    def full(result, path):
        real(result, path)                     # half of it on disk, then no room
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(results, "_write_hdf5", full)
    with pytest.raises(OutputError) as info:
        write_result(make_result(seed=2), out, force=True)
    msg = str(info.value)
    assert "\n" not in msg and str(out) in msg and "No space left on device" in msg
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]


_FULL_DISK = """
import sys
sys.path.insert(0, {root!r}); sys.path.insert(0, {tests!r})
from pathlib import Path
from geomtrack.atomic import OutputError
from geomtrack.results import write_result
from test_results import make_result
out = Path({out!r})
try:
    write_result(make_result(n={n}, seed=3), out, force=True)
except OutputError as exc:
    print("ERROR", exc)
else:
    print("WROTE")
"""


@pytest.mark.parametrize("n", [400, 5000])
def test_a_real_full_disk_is_one_error_and_no_crash(tmp_path, mounted, n):
    disk = mounted("size=64k", f"small{n}")
    out = disk / "r.h5"
    write_result(make_result(n=6, seed=1), out)
    before = out.read_bytes()
    # fill the disk up to a few kB
    with open(disk / "filler", "wb") as fh:
        try:
            fh.write(b"\0" * (64 * 1024 - len(before) - 8 * 1024))
        except OSError:
            pass
    code = _FULL_DISK.format(root=str(ROOT), tests=str(ROOT / "tests"), out=str(out), n=n)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr            # no segmentation fault, no traceback
    line = r.stdout.strip()
    if line == "WROTE":                          # it fitted: it must read back whole
        assert len(read_result(out)) == n
    else:
        assert line.startswith("ERROR") and str(out) in line and "\n" not in line
        assert out.read_bytes() == before
    assert sorted(p.name for p in disk.iterdir()) == ["filler", "r.h5"]
    if n == 5000:
        assert line.startswith("ERROR")          # 5000 rows never fit in 8 kB


# --------------------------------------------------------------------------
# 3. an output that is, holds or lies inside an input is refused, --force or not
# --------------------------------------------------------------------------
def test_compare_out_the_inputs_folder_deletes_nothing(case, capsys):
    write_result(make_result(), case / "r.h5")
    (case / "notes.txt").write_text("unrelated")
    before = snapshot(case)
    code, _, err = cli(["compare", case / "r.h5", case / "scene.toml", "--out", case,
                        "--force"], capsys)
    assert code == 2
    one_line_error(err, "contains the input")
    assert snapshot(case) == before


def test_compare_out_the_result_itself_is_refused(case, capsys):
    write_result(make_result(), case / "r.h5")
    before = snapshot(case)
    code, _, err = cli(["compare", case / "r.h5", case / "scene.toml",
                        "--out", case / "r.h5", "--force"], capsys)
    assert code == 2
    one_line_error(err, "r.h5 is the input result")
    assert snapshot(case) == before and (case / "r.h5").is_file()


def test_measure_out_the_frames_file_is_refused(case, no_run, capsys):
    before = (case / "stack.h5").read_bytes()
    for out in (case / "stack.h5", case / "sub" / ".." / "stack.h5"):
        code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                            "--out", out, "--force", "--no-progress"], capsys)
        assert code == 2 and no_run == []
        one_line_error(err, "is the input frames")
    (case / "link.h5").symlink_to(case / "stack.h5")
    code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                        "--out", case / "link.h5", "--force", "--no-progress"], capsys)
    assert code == 2 and no_run == []
    one_line_error(err, "link.h5 is the input frames")
    assert (case / "stack.h5").read_bytes() == before


def test_measure_csv_onto_the_scene_is_refused(case, no_run, capsys):
    before = (case / "scene.toml").read_bytes()
    for csv in (case / "scene.toml", case / "scene.csv"):
        if csv.suffix == ".csv":
            os.symlink(case / "scene.toml", csv)
        code, _, err = cli(["measure", case / "scene.toml", f"{case}/stack.h5:/frames",
                            "--out", case / "r.h5", "--csv", csv, "--force",
                            "--no-progress"], capsys)
        assert code == 2 and no_run == []
        one_line_error(err, csv)
    assert (case / "scene.toml").read_bytes() == before


def test_an_output_inside_a_frames_folder_or_matching_a_glob_is_refused(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        (frames / f"f{i}.png").write_bytes(b"x")
    with pytest.raises(OutputError, match="lies inside the input frames"):
        refuse_inputs([("--out", frames / "r.h5")], [("frames", frames)])
    with pytest.raises(OutputError, match="matches the input frames"):
        refuse_inputs([("--out", frames / "f9.png")], [("frames", f"{frames}/*.png")])
    with pytest.raises(OutputError, match="is the input frames"):
        refuse_inputs([("--out", frames / "f1.png")], [("frames", f"{frames}/*.png")])
    refuse_inputs([("--out", frames / "r.h5")], [("frames", f"{frames}/*.png")])  # fine
    refuse_inputs([("--out", tmp_path / "r.h5")], [("frames", frames)])          # fine


def test_model_out_the_scenes_angle_list_is_refused(tmp_path, capsys):
    text = (F / "scene.toml").read_text()
    text = text.replace("start_deg = 0.0\nstep_deg = 30.0\ncount = 61",
                        'angles_csv = "angles.csv"\ncount = 3')
    assert "angles_csv" in text
    (tmp_path / "scene.toml").write_text(text)
    (tmp_path / "angles.csv").write_text("0\n30\n60\n")
    code, _, err = cli(["model", tmp_path / "scene.toml", "--to-deg", "10",
                        "--out", tmp_path / "angles.csv", "--force"], capsys)
    assert code == 2
    one_line_error(err, "is the input twist.angles_csv")
    assert (tmp_path / "angles.csv").read_text() == "0\n30\n60\n"


def test_compare_out_inside_the_torque_records_folder_is_fine_but_onto_it_not(case,
                                                                             capsys):
    write_result(make_result(), case / "r.h5")
    (case / "t.csv").write_text("theta_deg,torque_Nmm\n0,0\n1,1\n")
    code, _, err = cli(["compare", case / "r.h5", case / "scene.toml", "--torque",
                        case / "t.csv", "--out", case / "t.csv", "--force"], capsys)
    assert code == 2
    one_line_error(err, "is the input --torque")
    assert (case / "t.csv").read_text() == "theta_deg,torque_Nmm\n0,0\n1,1\n"


# --------------------------------------------------------------------------
# 4. --force replaces only what geomtrack wrote
# --------------------------------------------------------------------------
def test_only_geomtrack_files_count_as_geomtrack_files(tmp_path):
    write_result(make_result(), tmp_path / "r.h5", csv=tmp_path / "r.csv")
    assert is_geomtrack_file(tmp_path / "r.h5")
    assert is_geomtrack_file(tmp_path / "r.csv") and is_geomtrack_file(tmp_path / "r.json")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = np.arange(3)
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    (tmp_path / "other.json").write_text('{"columns": ["x"]}')
    (tmp_path / "other.h5.txt").write_text("text")
    for name in ("other.h5", "other.csv", "other.h5.txt", "missing.h5"):
        assert not is_geomtrack_file(tmp_path / name), name
    # a JSON whose CSV does not have its columns is not a sidecar
    assert not is_geomtrack_file(tmp_path / "other.json")
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert "geomtrack_version" in f.attrs


def test_force_refuses_a_foreign_hdf5_and_replaces_a_geomtrack_one(tmp_path):
    with h5py.File(tmp_path / "r.h5", "w") as f:
        f["precious"] = np.arange(3)
    with pytest.raises(OutputError, match="not a file geomtrack wrote"):
        write_result(make_result(), tmp_path / "r.h5", force=True)
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert list(f) == ["precious"]
    (tmp_path / "r.h5").unlink()
    write_result(make_result(seed=1), tmp_path / "r.h5")
    write_result(make_result(seed=2), tmp_path / "r.h5", force=True)
    assert read_result(tmp_path / "r.h5").L_B_mm[3] == make_result(seed=2).L_B_mm[3]


def test_a_report_folder_with_anything_else_in_it_is_not_replaced(tmp_path):
    folder = tmp_path / "rep"
    folder.mkdir()
    atomic.mark_folder(folder, "report", ["report.md"])
    (folder / "report.md").write_text("old")
    assert folder_is_ours(folder, "report") is None
    assert "report folder, not a demo folder" in folder_is_ours(folder, "demo")
    (folder / "mine.txt").write_text("keep")
    assert "mine.txt" in folder_is_ours(folder, "report")
    (folder / "mine.txt").unlink()
    (folder / ".geomtrack-folder").unlink()
    assert "not written by geomtrack" in folder_is_ours(folder, "report")


def test_demo_refuses_a_folder_that_is_not_its_own_even_with_force(tmp_path, capsys):
    (tmp_path / "precious.txt").write_text("keep me")
    code, _, err = cli(["demo", "--out", tmp_path, "--force", "--quiet"], capsys)
    assert code == 2
    one_line_error(err, tmp_path, "not replaced, even with --force")
    assert (tmp_path / "precious.txt").read_text() == "keep me"


# --------------------------------------------------------------------------
# 5. temporaries: recognisable, cleaned after a killed run; modes from the umask
# --------------------------------------------------------------------------
def dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_temporaries_of_dead_processes_are_removed_others_kept(tmp_path):
    stale = tmp_path / f".r.h5.geomtrack-tmp-{dead_pid()}-abc123"
    stale.write_text("half")
    stale_dir = tmp_path / f".rep.geomtrack-tmp-{dead_pid()}-x_9"
    (stale_dir / "sub").mkdir(parents=True)
    live = tmp_path / f".r.h5.geomtrack-tmp-{os.getppid()}-abc123"   # a live process
    live.write_text("being written")
    other = tmp_path / ".r.h5.12345.tmp"                              # not ours
    other.write_text("someone's")
    write_result(make_result(), tmp_path / "r.h5")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["r.h5", live.name, other.name])


def test_a_killed_run_leaves_nothing_the_next_run_does_not_clean(tmp_path):
    code = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from geomtrack.atomic import atomic_path
        with atomic_path({str(tmp_path / "r.h5")!r}) as tmp:
            open(tmp, "w").write("half a file")
            print(tmp, flush=True)
            time.sleep(60)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    tmp = Path(p.stdout.readline().strip())
    assert tmp.exists() and atomic.TMP_TAG in tmp.name and f"-{p.pid}-" in tmp.name
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=20)
    assert tmp.exists()                      # SIGKILL: nothing could clean it then
    write_result(make_result(), tmp_path / "r.h5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600)])
def test_outputs_have_the_mode_the_umask_gives(tmp_path, mask, mode):
    from geomtrack.tables import write_table

    from geomtrack.curves import closed_form_curves, write_curves
    from geomtrack.scene import load_scene

    curves = closed_form_curves(load_scene(F / "scene.toml").pair(), np.arange(5.0))
    old = os.umask(mask)
    try:
        write_result(make_result(), tmp_path / "r.h5", csv=tmp_path / "r.csv")
        write_curves(curves, tmp_path / "c.h5")
        write_table(tmp_path / "t.csv", {"a": [1.0]}, meta={"k": 1})
        folder = tmp_path / "f"
        with atomic.atomic_folder(folder) as tmp:
            (tmp / "x.txt").write_text("x")
    finally:
        os.umask(old)
    for name in ("r.h5", "r.csv", "r.json", "c.h5", "t.csv", "t.json", "f/x.txt"):
        assert (tmp_path / name).stat().st_mode & 0o777 == mode, name
    assert folder.stat().st_mode & 0o777 == 0o777 & ~mask


def test_clean_stale_ignores_a_missing_folder(tmp_path):
    assert clean_stale(tmp_path / "nowhere") == []


# --------------------------------------------------------------------------
# 6. torque rows out of range or not finite are errors naming the line
# --------------------------------------------------------------------------
@pytest.mark.parametrize("row, needle", [("2,1e300", None), ("1e300,2", "1e+300 deg"),
                                         ("-2e7,1", "-2e7"), ("3,inf", None)])
def test_a_torque_row_out_of_range_is_an_error_naming_the_line(tmp_path, row, needle):
    p = tmp_path / "t.csv"
    p.write_text(f"theta_deg,torque_Nmm\n0,0\n1,0.5\n{row}\n")
    if row == "2,1e300":          # a huge but finite torque is a number: read as such
        rec = read_torque_record(p)
        assert rec.torque_Nmm.size == 3 and rec.torque_Nmm[-1] == 1e300
        return
    with pytest.raises(CompareError, match="line 4") as info:
        read_torque_record(p)
    if needle:
        assert needle in str(info.value)


def test_a_torque_record_in_turns_beyond_the_range_names_the_line(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("theta (turns),torque_Nmm\n0,0\n1,1\n40000,2\n")   # 1.44e7 deg
    with pytest.raises(CompareError, match="line 4.*within"):
        read_torque_record(p)


# --------------------------------------------------------------------------
# 7. Ctrl-C while workers start: one line, no worker traceback, status 130
# --------------------------------------------------------------------------
def children(pid):
    try:
        return Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return []


# 0.3 s is the fast representative (test_cli_exit.py interrupts earlier still, while
# the first worker imports); the other delays are more cases of it, run with -m slow
@pytest.mark.parametrize("delay", [pytest.param(0.0, marks=pytest.mark.slow), 0.3,
                                   pytest.param(1.0, marks=pytest.mark.slow)])
def test_ctrl_c_while_workers_start_is_one_line_and_status_130(tmp_path, delay):
    code = "import sys; from geomtrack.cli import main; sys.exit(main())"
    p = subprocess.Popen([sys.executable, "-c", code, "measure", str(F / "scene.toml"),
                          f"{F}/stack.h5:/frames", "--out", str(tmp_path / "r.h5"),
                          "--workers", "2", "--no-progress"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    # wait for the first process the run starts (a worker or the pool's helper), then
    # send Ctrl-C ``delay`` s later, while the workers are starting up
    t0 = time.monotonic()
    while not children(p.pid) and p.poll() is None and time.monotonic() - t0 < 90:
        time.sleep(0.01)
    if not children(p.pid):
        p.kill()
        p.communicate()
        pytest.skip("no worker process seen (not Linux /proc?)")
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGINT)     # what a terminal does: the whole group
    try:
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    if p.returncode == 0:
        pytest.skip(f"the run ended before the signal at {delay} s")
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines() == ["geomtrack measure: interrupted"], err
    assert not (tmp_path / "r.h5").exists()
    assert list(tmp_path.iterdir()) == []


def test_model_csv_on_a_real_full_disk_is_one_line_and_keeps_the_old_curve(case, mounted,
                                                                           capsys):
    disk = mounted("size=64k", "small")
    out = disk / "c.csv"
    assert cli(["model", case / "scene.toml", "--to-deg", "10", "--out", out], capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in disk.iterdir()}
    # 1801 angles of every column: far more than the 64 kB of the disk
    code, _, err = cli(["model", case / "scene.toml", "--out", out, "--force"], capsys)
    assert code == 2
    one_line_error(err, "No space left on device")
    assert {p.name: p.read_bytes() for p in disk.iterdir()} == before


# --------------------------------------------------------------------------
# the format from the extension: outputs that are CSV only refuse any other name
@pytest.mark.parametrize("name", ["rods.h5", "rods.txt", "rods"])
def test_rods_out_not_csv_is_refused_before_the_simulation(case, capsys, monkeypatch, name):
    import geomtrack.rods

    def started(*a, **kw):
        raise AssertionError("the simulation started")

    monkeypatch.setattr(geomtrack.rods, "simulate", started)
    before = snapshot(case)
    code, out, err = cli(["rods", case / "scene.toml", "--out", case / "sub" / name], capsys)
    assert code == 2
    one_line_error(err, "--out", name, ".csv")
    assert snapshot(case) == before          # not even the missing folder is created


@pytest.mark.parametrize("name", ["torque.h5", "torque.txt"])
def test_render_torque_not_csv_is_refused_before_rendering(case, capsys, monkeypatch, name):
    import geomtrack.synth

    def started(*a, **kw):
        raise AssertionError("the rendering started")

    monkeypatch.setattr(geomtrack.synth, "write_stack", started)
    before = snapshot(case)
    code, out, err = cli(["render", case / "scene.toml", "--out", case / "new.h5",
                          "--torque", case / name], capsys)
    assert code == 2
    one_line_error(err, "--torque", name, ".csv")
    assert snapshot(case) == before


def test_the_csv_writers_refuse_other_extensions_and_write_nothing(tmp_path):
    from geomtrack.synth import write_torque_csv
    from geomtrack.tables import write_table

    with pytest.raises(OutputError, match=r"t\.h5.*\.csv"):
        write_table(tmp_path / "t.h5", {"a": [1.0]}, meta={"k": 1})
    with pytest.raises(OutputError, match=r"m\.hdf5.*\.csv"):
        write_torque_csv(tmp_path / "m.hdf5", [0.0, 1.0], [0.0, 2.0])
    assert list(tmp_path.iterdir()) == []
    # a .csv name (any case) is still written
    assert write_torque_csv(tmp_path / "m.CSV", [0.0, 1.0], [0.0, 2.0]).is_file()
