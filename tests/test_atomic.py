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
