"""Shared builders of the tests: the paper's set-up as a scene, a TOML dict, a file
and a model pair, and a small scene for quick runs.

Fixtures that return functions (``scene_raw``, ``make_scene``, ``write_scene``)
build variants: ``make_scene(clamps__separation_mm=10.0)`` is the paper's scene
with one key replaced (``section__key``; ``None`` removes the key).
``unrendered_reports`` (and the context manager ``unrendered_figures``) lets a test
write reports without rendering their figures, where the pixels are not its subject.

Under pytest-xdist (``--dist loadfile``, the project's default) each test file runs on
one worker, so a file's module-scoped fixtures and module-level caches are built
once; a session-scoped fixture is built at most once per worker, or once per run
where it goes through :func:`built_once`. The longest files are handed out first
(:data:`LONGEST_FIRST`), so that no long file starts when the others are done.
"""

import contextlib
import fcntl
import math
import os
import shutil
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

import geomtrack.model as model
from geomtrack.scene import load_scene, scene_from_dict

#: The packaged scene of the paper's set-up (R0 = 1.27 mm, L = 172 mm, L/L0 = 1.14,
#: W = 40 mm, mu = 1.43 MPa).
PAPER_TOML = Path(str(files("geomtrack") / "data" / "paper.toml"))

#: The paper's set-up as the tables of a scene.toml (mm, MPa, degrees).
PAPER_RAW = {
    "filament": {"radius_mm": 1.27, "relaxed_length_mm": 150.9, "shear_modulus_MPa": 1.43},
    "clamps": {"separation_mm": 40.0, "distance_mm": 172.0},
    "twist": {"start_deg": 0.0, "step_deg": 1.0},
    "camera": {"px_per_mm": 18.0},
}


def build_raw(base=None, **over):
    """A scene dictionary: ``base`` (default the paper's) with ``section__key=value``
    items replaced or added, and removed where the value is None."""
    raw = {k: dict(v) for k, v in (PAPER_RAW if base is None else base).items()}
    for key, value in over.items():
        section, _, item = key.partition("__")
        if not item:
            raise KeyError(f"{key!r}: expected section__key")
        if value is None:
            raw.get(section, {}).pop(item, None)
        else:
            raw.setdefault(section, {})[item] = value
    return raw


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def toml_text(raw):
    """TOML text of a scene dictionary of flat tables (numbers, strings, booleans and
    lists of them): ``Scene.to_dict()`` round-trips through it."""
    lines = []
    for section, table in raw.items():
        lines.append(f"[{section}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


def short_pair_raw(*, W=12.0, R0=1.27, start_deg=0.0, step_deg=10.0, count=None,
                   px_per_mm=None, render=None):
    """The measurement tests' quick pair as a scene dictionary: filaments of radius R0
    (L0 = 70 mm, mu = 1.43 MPa) clamped 80 mm and W apart, a camera scale and a
    ``[render]`` table where given."""
    raw = {"filament": {"radius_mm": R0, "relaxed_length_mm": 70.0, "shear_modulus_MPa": 1.43},
           "clamps": {"separation_mm": W, "distance_mm": 80.0},
           "twist": {"start_deg": start_deg, "step_deg": step_deg}}
    if count is not None:
        raw["twist"]["count"] = count
    if px_per_mm is not None:
        raw["camera"] = {"px_per_mm": px_per_mm}
    if render is not None:
        raw["render"] = dict(render)
    return raw


def small_raw(W=6.0, R0=1.0):
    """A 33 mm pair of 1 mm filaments (L0 = 30 mm, mu = 1 MPa), W apart: quick to
    simulate as rods, no camera."""
    return {"filament": {"radius_mm": R0, "relaxed_length_mm": 30.0,
                         "shear_modulus_MPa": 1.0},
            "clamps": {"separation_mm": W, "distance_mm": 33.0},
            "twist": {"step_deg": 1.0}}


@pytest.fixture
def paper_toml():
    """Path of the packaged paper scene file."""
    return PAPER_TOML


@pytest.fixture
def paper_scene():
    """The packaged paper scene, loaded."""
    return load_scene(PAPER_TOML)


@pytest.fixture
def paper_pair():
    """The paper's pair in SI units, as model.FilamentPair."""
    return model.FilamentPair(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)


@pytest.fixture
def scene_raw():
    """``scene_raw(**over)``: the paper's scene dictionary with items replaced."""
    return build_raw


@pytest.fixture
def make_scene():
    """``make_scene(**over, path=None)``: a validated Scene of the paper's set-up
    with items replaced (see :func:`build_raw`)."""
    def make(*, path=None, base=None, **over):
        return scene_from_dict(build_raw(base, **over), path=path)
    return make


@pytest.fixture
def small_scene():
    """``small_scene(W=6.0, R0=1.0)``: the quick pair of :func:`small_raw`, validated."""
    def make(W=6.0, R0=1.0):
        return scene_from_dict(small_raw(W=W, R0=R0))
    return make


@pytest.fixture
def write_scene(tmp_path):
    """``write_scene(raw=None, name="scene.toml", **over)``: write a scene.toml in
    tmp_path (default the paper's dictionary, with items replaced) and return its path."""
    def write(raw=None, *, name="scene.toml", **over):
        path = tmp_path / name
        path.write_text(toml_text(build_raw(raw, **over)))
        return path
    return write


def coarse_paper_toml():
    """The packaged paper scene's text at 60-degree steps (8 frames) and 8 px/mm."""
    text = (files("geomtrack") / "data" / "paper.toml").read_text()
    return (text.replace("step_deg = 10.0", "step_deg = 60.0").replace("count = 181", "count = 8")
            .replace("px_per_mm = 15.0", "px_per_mm = 8.0"))


def built_once(tmp_path_factory, name, build):
    """A folder ``name`` filled by ``build(folder)`` once per test run, however many
    xdist workers ask for it.

    The workers' temporary folders share a parent (the run's own, new each run):
    the first worker to ask builds the folder there under a lock, the others wait
    for it and reuse it; without xdist it is built in the session's folder. The
    folder is read-only to its users.
    """
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent
    folder = root / name
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # released when the file is closed
        if not (root / f"{name}.done").exists():
            if folder.exists():                  # a build that failed part way
                shutil.rmtree(folder)
            folder.mkdir()
            build(folder)
            (root / f"{name}.done").touch()
    return folder


@pytest.fixture(scope="session")
def coarse_paper_png(tmp_path_factory):
    """Folder of the rendered PNG frames (and their truth) of :func:`coarse_paper_toml`.

    Rendered once per test run (:func:`built_once`) for every test that measures
    real frames of it; read-only: a test that writes beside the frames copies the
    folder first.
    """
    from geomtrack.synth import write_stack

    def build(tmp):
        (tmp / "scene.toml").write_text(coarse_paper_toml())
        write_stack(load_scene(tmp / "scene.toml"), tmp / "frames", fmt="png",
                    progress=False)

    return built_once(tmp_path_factory, "coarse_paper", build) / "frames"


@contextlib.contextmanager
def unrendered_figures(*, except_for=()):
    """Reports written inside the block build every figure but do not render it
    (those named in ``except_for``, file names such as ``"torque.png"``, are rendered).

    Rendering (constrained layout and Agg) is nine tenths of a report's time. A
    test whose property is not the figures' pixels (a verb's arguments and exit
    status, a folder replaced or kept, a table's numbers, a figure's absence)
    still runs every figure function, whose Figure must hold axes, and gets an
    empty file in place of each PNG; reading one as an image fails loudly. The
    rendered figures are checked by test_report.py's ``report`` (every figure) and
    ``rods_report`` (the figures that draw the rods), by the no-loop and no-contact
    reports there (every figure), by test_compare_load.py's load-mode report (the
    figures that draw the sliding clamp) and by test_demo.py (the two figures of
    the README, from real measured frames).
    """
    import geomtrack.report as rep

    save = rep._save
    keep = frozenset(except_for)

    def some(fig, path):
        return save(fig, path) if path.name in keep else unrendered_save(fig, path)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rep, "_save", some if keep else unrendered_save)
        yield


def unrendered_save(fig, path):
    """What :func:`unrendered_figures` puts in place of the report's ``_save``: the
    figure must hold axes; its file is written empty."""
    assert fig.axes, f"{path.name}: a figure without axes"
    path.write_bytes(b"")
    return fig


@pytest.fixture
def unrendered_reports():
    """Reports without rendered figures in this test (:func:`unrendered_figures`)."""
    with unrendered_figures():
        yield


def jump_down_bracket(loop, theta, M):
    """The scan's two angles around the torque-control loop's jump down: where the
    lower stable branch (rising, before the peak) reaches M_min."""
    lower = np.flatnonzero(theta < loop.theta_peak)
    k = lower[np.searchsorted(M[lower], loop.M_min)]
    return theta[k - 1], theta[k]


def scan_loop_area(loop, theta, M):
    """Area of the loop polygon drawn from a torque scan (shoelace; independent of
    the energy): up the lower branch to the peak, across to the jump up, back down
    the upper branch to M_min."""
    lo = np.flatnonzero((theta > loop.theta_jump_down) & (theta < loop.theta_peak))
    hi = np.flatnonzero((theta > loop.theta_min) & (theta < loop.theta_jump_up))
    x = np.concatenate([[loop.theta_jump_down], theta[lo], [loop.theta_peak],
                        [loop.theta_jump_up], theta[hi][::-1], [loop.theta_min]])
    y = np.concatenate([[loop.M_min], M[lo], [loop.M_peak], [loop.M_peak], M[hi][::-1],
                        [loop.M_min]])
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))



# --------------------------------------------------------------------------
# Scheduling under pytest-xdist
# --------------------------------------------------------------------------
#: The test files that take longest (seconds of setup and calls, most first), handed
#: to the xdist workers before all others: with ``--dist loadfile`` a file runs whole
#: on one worker, so a long file started last keeps one worker busy while the other
#: has nothing left to do. The rest follow in collection order and fill in at the end.
#: An out-of-date list costs balance, never a test.
LONGEST_FIRST = ("test_calibration.py", "test_view.py", "test_demo.py", "test_measure.py",
                 "test_hard_frames.py", "test_report.py", "test_workers.py",
                 "test_synth.py", "test_fixtures.py", "test_model_solve.py",
                 "test_stack.py", "test_compare_load.py", "test_fuzz_scene.py",
                 "test_annotate.py", "test_cli_measure.py", "test_model_properties.py")


def pytest_configure(config):
    # xdist (3.6 and later) otherwise hands out files by their number of tests, most
    # first: the longest files here have few, slow tests and would start last
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))   # stable
