"""Outputs are never seen half-written, and never overwritten unasked."""

import pytest

from geomtrack.atomic import atomic_path, commit


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target, force=True) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_existing_file_is_refused_before_writing_unless_forced(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old")
    with pytest.raises(FileExistsError, match="out.csv"):
        with atomic_path(target) as tmp:  # pragma: no cover - never entered
            raise AssertionError(tmp)
    with atomic_path(target, force=True) as tmp:
        with open(tmp, "w") as fh:
            fh.write("new")
    assert target.read_text() == "new"


def test_a_file_that_appears_meanwhile_is_not_replaced(tmp_path):
    target = tmp_path / "out.csv"
    with pytest.raises(FileExistsError, match="out.csv"):
        with atomic_path(target) as tmp:
            with open(tmp, "w") as fh:
                fh.write("mine")
            target.write_text("someone else's")
    assert target.read_text() == "someone else's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_deferred_move_waits_for_the_caller(tmp_path):
    target = tmp_path / "out.h5"
    with atomic_path(target, move=False) as tmp:
        with open(tmp, "w") as fh:
            fh.write("data")
        assert not target.exists()
        commit(tmp, target, force=False)
    assert target.read_text() == "data"


def test_missing_folder_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        with atomic_path(tmp_path / "nowhere" / "out.csv"):
            pass  # pragma: no cover


# --------------------------------------------------------------------------
# folders, several files at once, output folders, formats by extension
# --------------------------------------------------------------------------
import os  # noqa: E402

from geomtrack.atomic import (OutputError, atomic_folder, atomic_paths,  # noqa: E402
                              ensure_parent, output_format)


def test_a_folder_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "rep"
    with pytest.raises(RuntimeError):
        with atomic_folder(target) as tmp:
            (tmp / "a.txt").write_text("half")
            assert not target.exists()
            raise RuntimeError("figure failed")
    assert sorted(os.listdir(tmp_path)) == []
    with atomic_folder(target) as tmp:
        (tmp / "a.txt").write_text("whole")
        assert tmp.parent == tmp_path and not target.exists()
    assert (target / "a.txt").read_text() == "whole"
    assert sorted(os.listdir(tmp_path)) == ["rep"]
    mode = target.stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o777 & ~umask          # not mkdtemp's private 0o700


def test_an_existing_folder_is_replaced_only_with_force(tmp_path):
    target = tmp_path / "rep"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(FileExistsError, match="rep"):
        with atomic_folder(target):
            raise AssertionError("never entered")  # pragma: no cover
    with pytest.raises(RuntimeError):
        with atomic_folder(target, force=True) as tmp:
            (tmp / "new.txt").write_text("new")
            raise RuntimeError("boom")
    assert sorted(os.listdir(target)) == ["old.txt"]   # the old folder survives a failure
    with atomic_folder(target, force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(os.listdir(target)) == ["new.txt"]
    assert sorted(os.listdir(tmp_path)) == ["rep"]     # nothing left aside


def test_a_folder_that_appears_meanwhile_is_left_alone(tmp_path):
    target = tmp_path / "rep"
    with pytest.raises(FileExistsError, match="appeared"):
        with atomic_folder(target) as tmp:
            (tmp / "mine.txt").write_text("mine")
            target.mkdir()
            (target / "theirs.txt").write_text("theirs")
    assert sorted(os.listdir(target)) == ["theirs.txt"]
    assert sorted(os.listdir(tmp_path)) == ["rep"]


def test_several_files_move_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "r.csv", tmp_path / "r.json"
    b.write_text("old")
    with pytest.raises(FileExistsError, match="r.json"):
        with atomic_paths([a, b]):
            raise AssertionError("never entered")  # pragma: no cover
    assert not a.exists()
    with pytest.raises(RuntimeError):
        with atomic_paths([a, b], force=True) as (ta, tb):
            open(ta, "w").write("table")
            open(tb, "w").write("side")
            raise RuntimeError("late failure")
    assert not a.exists() and b.read_text() == "old"
    with atomic_paths([a, b], force=True) as (ta, tb):
        open(ta, "w").write("table")
        open(tb, "w").write("side")
    assert a.read_text() == "table" and b.read_text() == "side"
    assert sorted(os.listdir(tmp_path)) == ["r.csv", "r.json"]
    with pytest.raises(OutputError, match="same file"):
        with atomic_paths([a, tmp_path / "." / "r.csv"], force=True):
            pass  # pragma: no cover


def test_ensure_parent_makes_missing_folders_and_names_a_blocked_one(tmp_path):
    out = ensure_parent(tmp_path / "a" / "b" / "r.h5")
    assert out == tmp_path / "a" / "b" / "r.h5" and (tmp_path / "a" / "b").is_dir()
    assert not out.exists()
    ensure_parent(out)                                   # existing folder: fine
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="file"):
        ensure_parent(tmp_path / "file" / "r.h5")


@pytest.mark.parametrize("name, fmt", [("r.h5", "h5"), ("r.HDF5", "h5"), ("r.csv", "csv"),
                                       ("dir.v2/r.Csv", "csv")])
def test_the_format_is_the_extension(name, fmt):
    assert output_format(name) == fmt


@pytest.mark.parametrize("name", ["r.txt", "r", "r.csv.gz", "r.json"])
def test_other_extensions_are_an_error_naming_path_and_choices(name):
    with pytest.raises(OutputError) as exc:
        output_format(name, what="--out")
    msg = str(exc.value)
    assert repr(name) in msg and ".csv" in msg and ".h5" in msg and "--out" in msg
