"""The fixture set regenerates bit for bit from its scene files, and stays in budget."""

from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from geomtrack import synth
from geomtrack.scene import load_scene
from geomtrack.synth import fixtures, read_truth

ROOT = Path(__file__).resolve().parent.parent
FIXTURE_DIR = ROOT / "fixtures"
BUDGET = 40_000_000  # bytes
NAMES = sorted(fixtures.FIXTURES)


def test_fixture_set_is_complete_and_within_budget():
    present = sorted(p.parent.name for p in FIXTURE_DIR.glob("*/stack.h5"))
    assert present == NAMES
    total = sum(p.stat().st_size for p in FIXTURE_DIR.rglob("*") if p.is_file())
    assert total <= BUDGET


#: Fixtures whose last frame is drawn by the same renderer path as paper_coarse's at
#: the same size, the geometry aside: more cases of the check, run with -m slow (and
#: regenerated whole by test_every_fixture_regenerates_exactly there).
SAME_PATH_AS_PAPER_COARSE = ("prestretch_large", "prestretch_tiny")


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow)
                                  if n in SAME_PATH_AS_PAPER_COARSE else n for n in NAMES])
def test_fixture_frames_regenerate_bit_for_bit(name):
    folder = FIXTURE_DIR / name
    # The scene file is what geomtrack.synth.fixtures writes, and says what it covers.
    text = (folder / "scene.toml").read_text()
    assert text == fixtures.fixture_toml(name)
    assert text.startswith(f"# Fixture {name}: {fixtures.FIXTURES[name].description}.\n")
    scene = load_scene(folder / "scene.toml")
    truth = read_truth(folder / "stack.h5")
    n = truth["frame"].size
    assert n == len(scene.angles_deg())
    np.testing.assert_array_equal(truth["theta_deg"], scene.angles_deg())
    with h5py.File(folder / "stack.h5", "r") as f:
        ds = f["frames"]
        for k in (n - 1,):
            # Render from the stored geometry: this checks the renderer, whatever
            # later refinements of the model do to the last bits of L_B and R.
            img, _ = synth.render_frame(scene, truth["theta_deg"][k], index=k,
                                        L_B_mm=truth["L_B_mm"][k], R_mm=truth["R_mm"][k])
            stored = ds[k]
            assert stored.dtype == img.dtype and stored.shape == img.shape
            assert np.array_equal(stored, img), (
                f"{name} frame {k} differs from a fresh render: the renderer changed, or "
                f"numpy {np.__version__} / OpenCV {cv2.__version__} draw noise, blur or "
                "JPEG differently from the versions that made the fixtures; rerun "
                "scripts/make_fixtures.py if the change is intended")


@pytest.mark.parametrize("name", NAMES)
def test_fixture_truth_is_current(name):
    """The stored truth is what synth computes now (else: run scripts/make_fixtures.py)."""
    folder = FIXTURE_DIR / name
    scene = load_scene(folder / "scene.toml")
    stored = read_truth(folder / "stack.h5")
    now = synth.sequence_truth(scene)
    for k in synth.FRAME_TRUTH_KEYS:
        np.testing.assert_allclose(stored[k], now[k], rtol=1e-9, atol=1e-12,
                                   err_msg=f"{name}: {k} is stale; run scripts/make_fixtures.py")
    for k in synth.SEQUENCE_TRUTH_KEYS:
        if isinstance(now[k], str):
            assert stored[k] == now[k], k
        else:
            np.testing.assert_allclose(stored[k], now[k], rtol=1e-9, err_msg=k)


def _regenerates_exactly(name, tmp_path):
    fixtures.write_fixture(name, tmp_path)
    new, old = tmp_path / name / "stack.h5", FIXTURE_DIR / name / "stack.h5"
    assert (tmp_path / name / "scene.toml").read_bytes() == \
        (FIXTURE_DIR / name / "scene.toml").read_bytes()
    with h5py.File(new, "r") as a, h5py.File(old, "r") as b:
        assert a["frames"].shape == b["frames"].shape
        for k in range(a["frames"].shape[0]):
            assert a["frames"][k].tobytes() == b["frames"][k].tobytes(), (name, k)
        for key in b["truth"]:
            np.testing.assert_array_equal(a["truth"][key][()], b["truth"][key][()])
        assert dict(a.attrs) == dict(b.attrs)


def test_smallest_fixture_regenerates_exactly(tmp_path):
    _regenerates_exactly("sixteen_bit", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_every_fixture_regenerates_exactly(name, tmp_path):
    _regenerates_exactly(name, tmp_path)


#: The fixtures of the appearances a lab camera sees (front light, colour, clutter,
#: close-ups, nearly touching filaments): each has frames on both sides of theta_c.
APPEARANCES = ("front_bright", "front_colour", "front_shadow", "clutter", "cropped", "near_touching_front",
               "near_touching_backlit", "front_perspective_tilt")


@pytest.mark.parametrize("name", APPEARANCES)
def test_appearance_fixtures_are_what_they_say(name):
    scene = load_scene(FIXTURE_DIR / name / "scene.toml")
    truth = read_truth(FIXTURE_DIR / name / "stack.h5")
    steps = np.diff(truth["theta_deg"])
    assert np.all((steps >= 2) & (steps <= 10)) and 15 <= truth["frame"].size <= 40
    assert truth["contact"].min() == 0 and truth["contact"].max() == 1  # both sides of theta_c
    r = scene.render
    if name.startswith("near_touching"):
        d = 2 * scene.filament.radius_mm / np.sqrt(scene.clamps.distance_mm
                                                   / scene.filament.relaxed_length_mm)
        assert 1.0 < scene.clamps.separation_mm / d <= 1.1
    if name == "cropped":
        # The clamps are outside the frame; late frames lose one or both helix ends.
        assert truth["z0_row_px"] < -0.5 and truth["zL_row_px"] > truth["height_px"] - 0.5
        late = truth["contact"] == 1
        assert truth["top_in_view"][late].max() == 1
        assert truth["bottom_in_view"][late].min() == 0 and truth["bottom_in_view"][-1] == 0
        assert truth["crop_z0_mm"] == r.crop_z_mm[0]
    if name == "clutter":
        assert truth["objects"] == "ruler,cable,label" and r.texture_rms >= 0.1
    if name == "front_colour":
        with h5py.File(FIXTURE_DIR / name / "stack.h5", "r") as f:
            assert f["frames"].shape[-1] == 3
    if name == "front_shadow":
        assert r.shadow_distance_mm > 0 and r.shadow_strength > 0
    if name.startswith("front"):
        assert r.lighting == "front"


def test_the_script_is_a_command_line_over_the_package_module(tmp_path):
    import subprocess
    import sys

    script = ROOT / "scripts" / "make_fixtures.py"
    out = subprocess.run([sys.executable, str(script), "--list"], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    listed = [line.split()[0] for line in out.splitlines()]
    assert listed == list(fixtures.FIXTURES)
    for name, fx in fixtures.FIXTURES.items():
        assert fx.description in out and fx.name == name
