"""Writing rendered stacks with truth (HDF5, PNG folder, TIFF) and the render verb."""

import json

import h5py
import numpy as np
import pytest

from geomtrack import synth
from geomtrack.cli import main
from geomtrack.frames import open_frames
from geomtrack.synth import StackError, read_truth, write_stack

from conftest import small_raw

#: The small pair of conftest, five frames 150 degrees apart at 6 px/mm.
STACK = dict(twist__step_deg=150.0, twist__count=5, render__px_per_mm=6.0, render__seed=11)


@pytest.fixture
def stack_scene(make_scene):
    """``stack_scene(**render)``: the scene of :data:`STACK`, render items replaced."""
    def make(**render):
        return make_scene(base=small_raw(), **STACK,
                          **{f"render__{k}": v for k, v in render.items()})
    return make


_RENDERED = {}


def _render_once(scene, **kw):
    """``render_sequence`` with each scene's frames rendered once in this module and
    handed out again as copies: the same frames bit for bit (a render depends on
    the scene and the frame index alone: test_synth.py's
    test_rendering_is_deterministic_per_seed_and_frame)."""
    from geomtrack.tables import to_json

    key = to_json(scene.to_dict())
    if key not in _RENDERED:
        _RENDERED[key] = list(synth.render_sequence(scene, **kw))
    for img, truth in _RENDERED[key]:
        yield img.copy(), dict(truth)


@pytest.fixture
def rendered_once(monkeypatch):
    """write_stack renders each scene once in this module, in tests whose subject is
    the files written (layout, truth tables, replacing, refusing, permissions, the
    render verb's arguments), not the rendering: test_stack_holds_the_rendered_frames_and_truth
    renders afresh."""
    import geomtrack.synth.stacks as stacks

    monkeypatch.setattr(stacks, "render_sequence", _render_once)


def _same_truth(a, b):
    assert set(a) == set(b)
    for k in a:
        if isinstance(a[k], str):
            assert a[k] == b[k], k
        else:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


@pytest.mark.parametrize("fmt,name", [("h5", "s.h5"), ("png", "frames"), ("tiff", "s.tif")])
def test_stack_holds_the_rendered_frames_and_truth(stack_scene, tmp_path, fmt, name):
    sc = stack_scene(channels=3) if fmt == "png" else stack_scene()
    out = write_stack(sc, tmp_path / name, fmt=fmt, progress=False)
    frames = open_frames(str(out))
    rendered = list(synth.render_sequence(sc))
    assert len(frames) == len(rendered)
    for k, (img, _) in enumerate(rendered):
        assert np.array_equal(frames[k], img)
    _same_truth(read_truth(out), synth.sequence_truth(sc))
    # Nothing temporary left behind.
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))  == []


def test_hdf5_layout(stack_scene, tmp_path, rendered_once):
    sc = stack_scene(bit_depth=16)
    out = write_stack(sc, tmp_path / "s.h5", progress=False)
    with h5py.File(out, "r") as f:
        ds = f["frames"]
        assert ds.dtype == np.uint16 and ds.shape[0] == 5
        assert ds.chunks == (1,) + ds.shape[1:]
        assert ds.compression == "gzip"
        assert set(f["truth"].keys()) == set(synth.FRAME_TRUTH_KEYS)
        assert f["truth"].attrs["theta_c_deg"] == synth.sequence_truth(sc)["theta_c_deg"]
        assert json.loads(f.attrs["scene"]) == json.loads(json.dumps(sc.to_dict()))  # tuples: lists
        assert f.attrs["seed"] == 11 and f.attrs["geomtrack_version"]
    assert len(open_frames(f"{out}:/frames")) == 5


@pytest.mark.parametrize("fmt,name", [("png", "frames"), ("tiff", "s.tif")])
def test_truth_files_are_a_plain_table_and_its_sidecar(stack_scene, tmp_path, fmt, name, rendered_once):
    from geomtrack.tables import read_table

    sc = stack_scene()
    out = write_stack(sc, tmp_path / name, fmt=fmt, progress=False)
    tcsv, tjson = synth.truth_paths(out, fmt)
    truth = synth.sequence_truth(sc)
    raw = tcsv.read_bytes()
    assert b"\r" not in raw and not raw.startswith(b"#")     # one header row, LF ends
    t = np.genfromtxt(tcsv, names=True, delimiter=",")        # no options needed
    np.testing.assert_array_equal(t["theta_deg"], truth["theta_deg"])
    np.testing.assert_array_equal(t["R_mm"], truth["R_mm"])   # repr: every bit back
    side = json.loads(tjson.read_text())                        # strict JSON: NaN is null
    assert side["columns"] == list(t.dtype.names)
    assert side["theta_c_deg"] == truth["theta_c_deg"] and side["seed"] == 11
    assert side["scene"] == json.loads(json.dumps(sc.to_dict()))
    cols, meta = read_table(tcsv)                               # the package's one reader
    assert list(cols) == side["columns"] and meta["seed"] == 11
    # a truth table of the earlier writer (CRLF line ends, csv's default) reads the same
    new = read_truth(out)
    tcsv.write_bytes(raw.replace(b"\n", b"\r\n"))
    _same_truth(read_truth(out), new)
    for k in ("frame", "contact"):
        assert read_truth(out)[k].dtype == new[k].dtype == (np.int64 if k == "frame"
                                                            else np.int8)
    # a damaged table is the package's error, naming the file and the column
    tcsv.write_text(raw.decode().replace(",1,", ",x,", 1))
    with pytest.raises(StackError, match="truth.csv"):
        read_truth(out)


def test_existing_output_is_refused_without_force(stack_scene, tmp_path, rendered_once):
    sc = stack_scene()
    out = tmp_path / "s.h5"
    write_stack(sc, out, progress=False)
    stamp = out.read_bytes()
    with pytest.raises(FileExistsError, match="s.h5"):
        write_stack(sc.replace(render_seed=12), out, progress=False)
    assert out.read_bytes() == stamp
    write_stack(sc.replace(render_seed=12), out, progress=False, force=True)
    assert out.read_bytes() != stamp


def test_failed_render_leaves_no_output(stack_scene, tmp_path):
    sc = stack_scene().replace(twist_count=None)
    for fmt, name in (("h5", "s.h5"), ("png", "d"), ("tiff", "s.tif")):
        with pytest.raises(synth.RenderError, match="count"):
            write_stack(sc, tmp_path / name, fmt=fmt, progress=False)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(StackError, match="fmt = 'gif'"):
        write_stack(stack_scene(), tmp_path / "x.gif", fmt="gif")
    with pytest.raises(StackError, match="does not exist"):
        read_truth(tmp_path / "nothing.h5")


def test_the_stack_format_follows_the_extension(stack_scene, tmp_path, rendered_once):
    from geomtrack.atomic import OutputError

    sc = stack_scene()
    # no format given: HDF5 only under an HDF5 name, a TIFF under a TIFF name
    for name in ("a.csv", "s.png", "stack"):
        with pytest.raises(OutputError) as exc:
            write_stack(sc, tmp_path / name, progress=False)
        msg = str(exc.value)
        assert str(tmp_path / name) in msg and ".h5" in msg and ".tif" in msg, msg
        assert "fmt='png'" in msg               # the folder layout has no extension
    # a format given must agree with the name
    for fmt, name, expected in (("h5", "a.csv", ".hdf5"), ("h5", "s.tif", ".h5"),
                                ("tiff", "s.h5", ".tiff")):
        with pytest.raises(OutputError, match=rf"{fmt} stack .*{name}.*{expected}"):
            write_stack(sc, tmp_path / name, fmt=fmt, progress=False)
    assert list(tmp_path.iterdir()) == []        # refused before anything is written
    out = write_stack(sc, tmp_path / "s.TIFF", progress=False)
    assert len(open_frames(str(out))) == 5 and synth.truth_paths(out, "tiff")[0].exists()
    with h5py.File(write_stack(sc, tmp_path / "s.hdf5", progress=False), "r") as f:
        assert f["frames"].shape[0] == 5


def test_render_verb_writes_stack_and_torque(tmp_path, capsys, write_scene, rendered_once):
    toml = write_scene(small_raw(), **STACK)
    out, tq = tmp_path / "s.h5", tmp_path / "torque.csv"
    assert main(["render", str(toml), "--out", str(out), "--torque", str(tq),
                 "--no-progress"]) == 0
    said = capsys.readouterr().out
    truth = read_truth(out)
    assert f"theta_c_deg = {truth['theta_c_deg']:.6g}" in said
    assert tq.read_text().splitlines()[0] == "theta_deg,torque_Nmm"
    assert len(tq.read_text().splitlines()) == 6
    # A second run refuses to overwrite; --force replaces.
    assert main(["render", str(toml), "--out", str(out), "--no-progress"]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["render", str(toml), "--tiff", str(tmp_path / "s.tif"), "--no-progress"]) == 0
    assert len(open_frames(str(tmp_path / "s.tif"))) == 5


@pytest.mark.parametrize("fmt,name", [("h5", "s.h5"), ("png", "frames"), ("tiff", "s.tif")])
def test_a_failure_while_replacing_leaves_the_old_stack_whole(stack_scene, tmp_path, fmt, name,
                                                              rendered_once, monkeypatch):
    import geomtrack.synth.stacks as stacks

    sc = stack_scene()
    out = write_stack(sc, tmp_path / name, fmt=fmt, progress=False)
    before = sorted((p.relative_to(tmp_path), p.read_bytes()) for p in tmp_path.rglob("*")
                    if p.is_file())

    def broken(scene, **kw):  # renders one frame, then the process dies
        frames = synth.render_sequence(scene, **kw)
        yield next(frames)
        raise RuntimeError("disk full")

    monkeypatch.setattr(stacks, "render_sequence", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_stack(sc.replace(render_seed=12), out, fmt=fmt, progress=False, force=True)
    after = sorted((p.relative_to(tmp_path), p.read_bytes()) for p in tmp_path.rglob("*")
                   if p.is_file())
    assert after == before  # the old stack, byte for byte, and nothing temporary
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in tmp_path.iterdir() if not p.name.startswith("."))


def test_png_folder_is_replaced_whole_with_force(stack_scene, tmp_path, rendered_once):
    sc = stack_scene()
    out = write_stack(sc, tmp_path / "frames", fmt="png", progress=False)
    (out / "stale.txt").write_text("from an older run")
    write_stack(sc.replace(render_seed=12), out, fmt="png", progress=False, force=True)
    assert not (out / "stale.txt").exists()  # a new folder, not files written into the old
    assert len(open_frames(str(out))) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames"]


@pytest.mark.parametrize("fmt,name", [("h5", "s.h5"), ("png", "frames"), ("tiff", "s.tif")])
def test_stacks_get_the_permissions_of_a_plain_file(stack_scene, tmp_path, fmt, name, rendered_once):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        out = write_stack(stack_scene(), tmp_path / name, fmt=fmt, progress=False)
    finally:
        os.umask(mask)
    made = [out] + ([out / "truth.csv"] if fmt == "png" else [])
    for p in made:
        want = 0o755 if p.is_dir() else 0o644
        assert stat.S_IMODE(p.stat().st_mode) == want, p
