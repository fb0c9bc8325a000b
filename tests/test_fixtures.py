"""The fixture set regenerates from its scene files (frames bit for bit, truth to
within a few ulp: CPU-dependent last bits of libm), and stays in budget."""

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

#: How far a regenerated (or recomputed) float of the truth may be from the stored
#: one. The truth holds results of libm functions such as arctan2 (model.contact_angle,
#: phase_deg, L_B_mm, z_top_mm, theta_c_deg), whose last bit depends on the CPU's
#: vector kernels: numpy's AVX-512 SVML arctan2 is 1 ulp off where the scalar one is
#: correctly rounded. The pixels do not depend on it, so frames compare bit for bit.
TRUTH_MAXULP = 4


def _assert_same_truth_value(new, old, what):
    """Floats to within TRUTH_MAXULP ulp (NaN equal to NaN); ints, bools, strings exactly."""
    new, old = np.asarray(new), np.asarray(old)
    assert new.shape == old.shape, (what, new.shape, old.shape)
    if old.dtype.kind in "fc" or new.dtype.kind in "fc":
        assert new.dtype == old.dtype, (what, new.dtype, old.dtype)
        try:
            np.testing.assert_array_max_ulp(new, old, maxulp=TRUTH_MAXULP)
        except AssertionError as exc:
            raise AssertionError(f"{what}: {exc}") from None
    else:
        assert new.dtype.kind == old.dtype.kind, (what, new.dtype, old.dtype)
        np.testing.assert_array_equal(new, old, err_msg=what)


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
    """The stored truth is what synth computes now, floats to within TRUTH_MAXULP ulp as
    test_every_fixture_regenerates_exactly compares them (else: run
    scripts/make_fixtures.py)."""
    folder = FIXTURE_DIR / name
    scene = load_scene(folder / "scene.toml")
    stored = read_truth(folder / "stack.h5")
    now = synth.sequence_truth(scene)
    for k in synth.FRAME_TRUTH_KEYS + synth.SEQUENCE_TRUTH_KEYS:
        _assert_same_truth_value(stored[k], now[k],
                                 f"{name}: {k} is stale; run scripts/make_fixtures.py")


def _regenerates_exactly(name, tmp_path):
    """What the project promises of a regeneration: scene.toml and every frame bit for
    bit, the file's attributes exactly, the truth's floats to within TRUTH_MAXULP ulp
    (see there: libm's last bit is the CPU's) and its other values exactly."""
    fixtures.write_fixture(name, tmp_path)
    new, old = tmp_path / name / "stack.h5", FIXTURE_DIR / name / "stack.h5"
    assert (tmp_path / name / "scene.toml").read_bytes() == \
        (FIXTURE_DIR / name / "scene.toml").read_bytes()
    with h5py.File(new, "r") as a, h5py.File(old, "r") as b:
        assert a["frames"].shape == b["frames"].shape
        assert a["frames"].dtype == b["frames"].dtype
        for k in range(a["frames"].shape[0]):
            assert a["frames"][k].tobytes() == b["frames"][k].tobytes(), (name, k)
        assert sorted(a["truth"]) == sorted(b["truth"])
        for key in b["truth"]:
            _assert_same_truth_value(a["truth"][key][()], b["truth"][key][()],
                                     f"{name}: /truth/{key}")
        assert sorted(a["truth"].attrs) == sorted(b["truth"].attrs)
        for key in b["truth"].attrs:
            _assert_same_truth_value(a["truth"].attrs[key], b["truth"].attrs[key],
                                     f"{name}: /truth attribute {key}")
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


#: The quickest fixture to write whole: 3 frames of 1035 x 332 px (paper_noisy has 2,
#: but of 2832 x 752 px).
SMALLEST = "sixteen_bit"


def test_the_script_writes_one_fixture_into_another_folder(tmp_path):
    # --only into a folder without the rest of the set: the stack is written and no
    # README, which would be the table of the whole set (it crashed on the first
    # fixture missing there before).
    import subprocess
    import sys

    subprocess.run([sys.executable, str(ROOT / "scripts" / "make_fixtures.py"), "--only",
                    SMALLEST, "--out", str(tmp_path)], check=True, timeout=600,
                   capture_output=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [SMALLEST]
    with h5py.File(tmp_path / SMALLEST / "stack.h5", "r") as a, \
            h5py.File(FIXTURE_DIR / SMALLEST / "stack.h5", "r") as b:
        assert a["frames"].shape == b["frames"].shape and a["frames"].dtype == b["frames"].dtype
        for k in range(b["frames"].shape[0]):
            assert a["frames"][k].tobytes() == b["frames"][k].tobytes(), k


def test_the_readme_of_a_whole_set_is_the_committed_one(tmp_path):
    # A folder holding every fixture (here: links to the committed ones) gets the
    # table, and fixtures/README.md is that table.
    for name in NAMES:
        (tmp_path / name).symlink_to(FIXTURE_DIR / name, target_is_directory=True)
    assert fixtures.holds_every_fixture(tmp_path)
    assert not fixtures.holds_every_fixture(FIXTURE_DIR / SMALLEST)
    fixtures.write_readme(tmp_path)
    assert (tmp_path / "README.md").read_text() == (FIXTURE_DIR / "README.md").read_text()


def test_a_band_cut_by_the_frame_side_below_the_clamp_does_not_stop_the_top_fit():
    # front_bright rolled by 5 degrees: the left filament runs out of the frame's
    # side for a few mm below the fixed clamp, and what is left of the pair there
    # was two rows of two bands that the top fit took for its segment ("only 2
    # rows of the top straight bands: too few to fit" on 13 of 24 frames). The
    # segment below them is 470 rows long.
    d = FIXTURE_DIR / "front_bright"
    sc = load_scene(d / "scene.toml")
    truth = read_truth(d / "stack.h5")
    with h5py.File(d / "stack.h5", "r") as f:
        frames = f["frames"][[0, 10, 14]]
    h, w = frames.shape[1:3]
    m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), 5.0, 1.0)
    rolled = [cv2.warpAffine(a, m, (w, h), flags=cv2.INTER_CUBIC,
                             borderMode=cv2.BORDER_REPLICATE) for a in frames]
    from geomtrack.measure import measure_frame
    from geomtrack.view import find_view
    view = find_view(rolled[0], sc)
    assert view.axis_tilt_deg == pytest.approx(5.0, abs=0.2)
    angles = sc.angles_deg(len(truth["theta_deg"]))
    for img, k in zip(rolled[1:], (10, 14)):
        r = measure_frame(img, view, sc, angles[k])
        assert r["status"] == "ok"
        assert abs(r["L_B_mm"] - truth["L_B_mm"][k]) <= 0.3
