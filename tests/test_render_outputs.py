"""The render verb checks its outputs like every other verb (cli.prepare_outputs).

An output on the scene is refused, --force or not; a file or folder geomtrack
did not write is never replaced; the package's own stacks, PNG folders, TIFFs
with their truth and torque records are replaced with --force; missing output
folders are created.
"""

import numpy as np
import pytest

from geomtrack import synth
from geomtrack.atomic import MARKER, folder_is_ours, is_geomtrack_file
from geomtrack.cli import main
from geomtrack.comparison import read_torque_record
from geomtrack.frames import open_frames

TOML = """[filament]
radius_mm = 1.0
relaxed_length_mm = 30.0
shear_modulus_MPa = 1.43
[clamps]
separation_mm = 6.0
distance_mm = 33.0
[twist]
step_deg = 150.0
count = 3
[render]
px_per_mm = 4.0
seed = 3
"""


@pytest.fixture
def scene(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(TOML)
    return path


def render(capsys, scene, *opts):
    code = main(["render", str(scene), *map(str, opts), "--no-progress"])
    _, err = capsys.readouterr()
    if code:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
    return code, err


@pytest.mark.parametrize("force", [(), ("--force",)])
@pytest.mark.parametrize("opt", ["--out", "--tiff", "--png-dir", "--torque"])
def test_an_output_on_the_scene_is_refused_even_with_force(tmp_path, scene, capsys, opt,
                                                           force):
    before = scene.read_bytes()
    target = tmp_path if opt == "--png-dir" else scene   # the folder holding the scene
    where = [] if opt in ("--out", "--tiff", "--png-dir") else ["--out", tmp_path / "s.h5"]
    code, err = render(capsys, scene, *where, opt, target, *force)
    assert code == 2
    assert "input scene" in err and str(target) in err
    assert scene.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


@pytest.mark.parametrize("opt,name", [("--out", "s.h5"), ("--tiff", "s.tif"),
                                      ("--torque", "t.csv"), ("--tiff", "s.tif.truth.csv"),
                                      ("--torque", "t.json")])
def test_a_foreign_file_is_not_replaced_even_with_force(tmp_path, scene, capsys, opt, name):
    foreign = tmp_path / name
    foreign.write_text("theta_deg,torque_Nmm\n1,2\n")
    target = tmp_path / ("s.tif" if name.startswith("s.tif") else
                         "t.csv" if name.startswith("t.") else name)
    where = [] if opt != "--torque" else ["--out", tmp_path / "s.h5"]
    code, err = render(capsys, scene, *where, opt, target, "--force")
    assert code == 2
    assert str(foreign) in err and "not replaced" in err
    assert foreign.read_text() == "theta_deg,torque_Nmm\n1,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"scene.toml", name})


def test_a_foreign_folder_is_not_replaced_even_with_force(tmp_path, scene, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "mine.txt").write_text("keep")
    code, err = render(capsys, scene, "--png-dir", frames, "--force")
    assert code == 2 and "not replaced" in err and str(frames) in err
    assert sorted(p.name for p in frames.iterdir()) == ["mine.txt"]
    # a PNG folder with one file added is not replaced either
    (frames / "mine.txt").unlink()
    assert render(capsys, scene, "--png-dir", frames, "--force")[0] == 0
    (frames / "notes.txt").write_text("mine")
    code, err = render(capsys, scene, "--png-dir", frames, "--force")
    assert code == 2 and "notes.txt" in err
    assert (frames / "notes.txt").read_text() == "mine"


def test_a_folder_or_file_of_the_wrong_kind_is_refused(tmp_path, scene, capsys):
    (tmp_path / "s.h5").mkdir()
    code, err = render(capsys, scene, "--out", tmp_path / "s.h5", "--force")
    assert code == 2 and "is a folder" in err
    (tmp_path / "frames").write_text("x")
    code, err = render(capsys, scene, "--png-dir", tmp_path / "frames", "--force")
    assert code == 2 and "is a file" in err


@pytest.mark.parametrize("fmt", ["--out", "--png-dir", "--tiff"])
def test_the_renders_own_outputs_are_replaced_with_force(tmp_path, scene, capsys, fmt):
    name = {"--out": "s.h5", "--png-dir": "frames", "--tiff": "s.tif"}[fmt]
    out, tq = tmp_path / name, tmp_path / "torque.csv"
    assert render(capsys, scene, fmt, out, "--torque", tq)[0] == 0
    assert is_geomtrack_file(tq) and is_geomtrack_file(tq.with_suffix(".json"))
    if fmt == "--png-dir":
        assert folder_is_ours(out, "frames") is None and (out / MARKER).exists()
    else:
        assert is_geomtrack_file(out)
    if fmt == "--tiff":
        for p in synth.truth_paths(out, "tiff"):
            assert is_geomtrack_file(p), p
    code, err = render(capsys, scene, fmt, out, "--torque", tq)
    assert code == 2 and "exists" in err
    assert render(capsys, scene, fmt, out, "--torque", tq, "--force")[0] == 0
    assert len(open_frames(str(out))) == 3
    assert synth.read_truth(out)["frame"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_missing_output_folders_are_created(tmp_path, scene, capsys):
    for fmt, out in (("--out", tmp_path / "a" / "b" / "s.h5"),
                     ("--png-dir", tmp_path / "c" / "d" / "frames"),
                     ("--tiff", tmp_path / "e" / "s.tif")):
        tq = out.parent / "t" / "torque.csv"
        assert render(capsys, scene, fmt, out, "--torque", tq)[0] == 0
        assert len(open_frames(str(out))) == 3
        assert tq.is_file()


def test_the_torque_record_is_a_table_with_sidecar_the_reader_reads(tmp_path):
    theta = np.array([0.0, 1.5, 3.0, 1e-17 + 4.5])
    torque = np.array([0.0, 0.1, 1 / 3, -2.5e-9])
    path = tmp_path / "torque.csv"
    synth.write_torque_csv(path, theta, torque)
    assert path.read_text().splitlines()[0] == "theta_deg,torque_Nmm"
    rec = read_torque_record(path)
    np.testing.assert_array_equal(rec.theta_deg, theta)
    np.testing.assert_array_equal(rec.torque_Nmm, torque)
    side = path.with_suffix(".json").read_text()
    assert '"columns"' in side and '"N mm"' in side
    assert is_geomtrack_file(path)
    # the library function replaces its own record, as it always did
    synth.write_torque_csv(path, theta[:2], torque[:2])
    assert len(read_torque_record(path).theta_deg) == 2


@pytest.mark.parametrize("name", ["frames", "frames.tif", "frames.csv"])
def test_render_out_takes_its_format_from_the_extension(capsys, scene, tmp_path, name):
    # --out is an HDF5 stack: any other extension (or none) is a usage error,
    # before any rendering, and nothing is written
    code, err = render(capsys, scene, "--out", tmp_path / name)
    assert code == 2 and "--out" in err and ".h5" in err
    assert not (tmp_path / name).exists()


@pytest.mark.parametrize("name", ["s.h5", "s.png", "s.csv", "stack"])
def test_render_tiff_takes_its_format_from_the_extension(capsys, scene, tmp_path, name):
    # --tiff writes TIFF pages: under any name but .tif/.tiff it is a usage error
    # naming the option, the path and the extensions, before any rendering
    code, err = render(capsys, scene, "--tiff", tmp_path / name)
    assert code == 2, err
    assert "--tiff" in err and str(tmp_path / name) in err and ".tif or .tiff" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]
