"""Mutations of a valid scene through ``geomtrack model`` and ``geomtrack measure``.

Every mutation (a deleted key, a wrong type, zero, a negative, NaN, infinities,
denormal and huge numbers, duplicate tables, unknown keys, files that are not
UTF-8 or carry a byte-order mark, angle lists of every shape) must end in exit
status 0 or 2 with no traceback: a bad scene is one line naming its culprit, and a
scene that is accepted gives finite numbers where numbers must be finite. The
frames are three small rendered ones, made once per session.
"""

import math
import random
from pathlib import Path

import numpy as np
import pytest

from geomtrack.cli import main
from geomtrack.results import read_result
from geomtrack.scene import LIMITS, scene_from_dict
from geomtrack.synth import write_stack

#: A small pair (33 mm between the clamps, 1 mm filaments 6 mm apart) that draws
#: quickly; contact from about 143 degrees, so frames at 0, 90 and 180 degrees
#: hold both shapes.
BASE = {
    "filament": {"radius_mm": 1.0, "relaxed_length_mm": 30.0, "shear_modulus_MPa": 1.0},
    "clamps": {"separation_mm": 6.0, "distance_mm": 33.0},
    "twist": {"start_deg": 0.0, "step_deg": 90.0, "count": 3},
    "camera": {"px_per_mm": 8.0},
}
N_FRAMES = 3

NUMBER_KEYS = [(s, k) for s, t in BASE.items() for k in t]

#: Values every number key is tried with, as TOML literals (10**400 and -10**400
#: are TOML integers of 401 digits).
SPECIAL = ["0", "-0.0", "-1.5", "nan", "inf", "-inf", "1e-308", "5e-324", "1e308",
           str(10 ** 400), str(-10 ** 400), "9223372036854775807", "1e-7", "1e7"]

#: Values of the wrong TOML type.
WRONG_TYPE = ['"1.0"', "true", "[1.0]", "{ a = 1 }", "1979-05-27T07:32:00Z"]


def _literal(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value + '"'
    return repr(value)


def toml_of(tables, extra=""):
    """TOML text of ``tables`` (values already TOML literals, or Python values)."""
    out = []
    for section, table in tables.items():
        out.append(f"[{section}]")
        for key, value in table.items():
            out.append(f"{key} = {value if isinstance(value, _Raw) else _literal(value)}")
        out.append("")
    return "\n".join(out) + extra


class _Raw(str):
    """A TOML literal written as is."""


def _tables(**changes):
    """BASE with ``section__key`` set to a literal (_Raw), a value, or removed (None)."""
    t = {s: dict(v) for s, v in BASE.items()}
    for name, value in changes.items():
        s, _, k = name.partition("__")
        if value is None:
            t.get(s, {}).pop(k, None)
        else:
            t.setdefault(s, {})[k] = value
    return t


def _angles(*values, header="theta_deg\n"):
    return (header + "".join(f"{v}\n" for v in values)).encode()


def mutations():
    """(id, scene bytes, {file name: bytes} written beside it), deterministic."""
    cases = []

    seen = set()

    def add(name, text, files=None):
        data = text.encode() if isinstance(text, str) else text
        key = data + repr(sorted((files or {}).items())).encode()
        if key not in seen:          # a random draw may repeat a listed case
            seen.add(key)
            cases.append((name, data, files or {}))

    add("valid", toml_of(BASE))
    # deleted keys and sections
    for s, k in NUMBER_KEYS:
        add(f"del-{s}.{k}", toml_of(_tables(**{f"{s}__{k}": None})))
    for s in BASE:
        add(f"del-[{s}]", toml_of({x: t for x, t in BASE.items() if x != s}))
    # special numbers and wrong types, every key
    for s, k in NUMBER_KEYS:
        for v in SPECIAL + WRONG_TYPE:
            add(f"{s}.{k}={v[:24]}", toml_of(_tables(**{f"{s}__{k}": _Raw(v)})))
    # the edges of the accepted ranges, and just beyond
    for key, (lo, hi) in LIMITS.items():
        s, _, k = key.partition(".")
        if s not in BASE or k not in BASE[s]:
            continue
        for v in (lo, hi, lo * (1 - 1e-9), hi * (1 + 1e-9)):
            add(f"{key}@{float(v)!r}", toml_of(_tables(**{f"{s}__{k}": float(v)})))
    # unknown keys and sections, duplicate tables and keys
    for s in BASE:
        add(f"unknown-key-{s}", toml_of(_tables(**{f"{s}__colour": "red"})))
    add("unknown-section", toml_of(BASE, "[lens]\nfocal_mm = 50\n"))
    add("duplicate-table", toml_of(BASE, "[camera]\npx_per_mm = 8.0\n"))
    add("duplicate-key", toml_of(BASE).replace("distance_mm = 33.0",
                                               "distance_mm = 33.0\ndistance_mm = 34.0"))
    add("dotted-key", toml_of(BASE).replace("radius_mm = 1.0", "radius_mm.x = 1.0"))
    add("section-not-table", toml_of({k: v for k, v in BASE.items() if k != "camera"})
        .replace("[filament]", "camera = 8.0\n[filament]"))
    add("array-of-tables", toml_of(BASE).replace("[clamps]", "[[clamps]]"))
    add("render-section", toml_of(_tables(render__seed=1)))
    add("render-bad", toml_of(_tables(render__bit_depth=12)))
    add("torque-missing-file", toml_of(_tables(torque__csv="nowhere.csv")))
    # whole files
    text = toml_of(BASE)
    add("empty-file", b"")
    add("whitespace-file", b"  \n\n\t\n")
    add("bom", b"\xef\xbb\xbf" + text.encode())
    add("latin-1", text.replace("# ", "").encode() + "# r\u00e9glage\n".encode("latin-1"))
    add("utf-16", text.encode("utf-16"))
    add("nul-byte", text.encode() + b"\x00")
    add("binary", bytes(range(256)))
    add("truncated", text.encode()[: len(text) // 2])
    add("crlf", text.replace("\n", "\r\n").encode())
    add("not-toml", b"filament: {radius_mm: 1.0}\n")
    # angles_csv variants (three frames)
    tw = dict(twist__start_deg=None, twist__step_deg=None, twist__count=None,
              twist__angles_csv="angles.csv")
    with_csv = toml_of(_tables(**tw))
    for name, data in [
            ("ok", _angles(0, 90, 180)),
            ("no-header", _angles(0, 90, 180, header="")),
            ("bom", b"\xef\xbb\xbf" + _angles(0, 90, 180, header="")),
            ("bom-header", b"\xef\xbb\xbf" + _angles(0, 90, 180)),
            ("latin-1", "theta \u00b0\n0\n90\n180\n".encode("latin-1")),
            ("utf-16", "0\n90\n180\n".encode("utf-16")),
            ("crlf", b"0\r\n90\r\n180\r\n"),
            ("csv-columns", b"theta_deg,frame\n0,0\n90,1\n180,2\n"),
            ("comments", b"# twist\n0  # start\n90\n\n180\n"),
            ("repeated", _angles(0, 90, 90)),
            ("all-same", _angles(45, 45, 45)),
            ("decreasing", _angles(180, 90, 0)),
            ("turns-back", _angles(0, 180, 90)),
            ("two", _angles(0, 90)),
            ("four", _angles(0, 90, 180, 270)),
            ("empty", b""),
            ("header-only", b"theta_deg\n"),
            ("nan", _angles(0, "nan", 180)),
            ("inf", _angles(0, 90, "inf")),
            ("huge", _angles(0, 90, "1e308")),
            ("denormal", _angles(0, "5e-324", "1e-308")),
            ("text", _angles(0, "ninety", 180)),
            ("binary", bytes(range(256))),
            ("radians", _angles(0.0, math.radians(90), math.radians(180))),
    ]:
        add(f"angles-{name}", with_csv, {"angles.csv": data})
    add("angles-count-3", toml_of(_tables(**{**tw, "twist__count": 3})),
        {"angles.csv": _angles(0, 90, 180)})
    add("angles-count-2", toml_of(_tables(**{**tw, "twist__count": 2})),
        {"angles.csv": _angles(0, 90, 180)})
    add("angles-and-step", toml_of(_tables(twist__angles_csv="angles.csv")),
        {"angles.csv": _angles(0, 90, 180)})
    add("angles-missing", with_csv)
    add("angles-is-folder", toml_of(_tables(**{**tw, "twist__angles_csv": "."})))
    add("angles-not-string", toml_of(_tables(**{**tw, "twist__angles_csv": _Raw("3")})))
    # random combinations of several bad or edge values, seeded
    rng = random.Random(20261216)
    # (no scale far above the frames' here: see SCALE_CASE)
    pool = SPECIAL + WRONG_TYPE + ["1.0", "40.0", "0.5", "100", "1e-6", "3"]
    for n in range(30):
        picks = rng.sample(NUMBER_KEYS, rng.randint(2, 4))
        ch = {f"{s}__{k}": _Raw(rng.choice(pool)) for s, k in picks}
        if rng.random() < 0.2:
            ch[f"{picks[0][0]}__{picks[0][1]}"] = None
        add(f"random-{n}", toml_of(_tables(**ch)))
    return cases


CASES = mutations()

#: camera.px_per_mm = 1e6, the top of its range, on frames drawn at 8 px/mm: the
#: measurement sizes its crops from the given scale and view.deskew asks for an
#: image of about 1e7 x 4e7 px (it ran out of memory and took the test run with
#: it). It runs in a child process under a 1.5 GB address-space limit, and must
#: end in a one-line error naming the key (the view refuses a scale 4 times off).
SCALE_CASE = "camera.px_per_mm@1000000.0"


def test_there_are_at_least_200_distinct_mutations():
    assert len(CASES) >= 200
    assert len({name for name, _, _ in CASES}) == len(CASES)
    assert SCALE_CASE in {name for name, _, _ in CASES}
    assert len({data + repr(sorted(files.items())).encode() for _, data, files in CASES}) \
        == len(CASES)


@pytest.fixture(scope="session")
def frames_dir(tmp_path_factory):
    """Three frames of BASE at 0, 90 and 180 degrees, rendered once."""
    raw = {**BASE, "render": {"supersample": 1, "seed": 1}}
    out = tmp_path_factory.mktemp("fuzz") / "frames"
    write_stack(scene_from_dict(raw), out, fmt="png", progress=False)
    return out


def _run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _run_limited(argv, *, limit=1_500_000_000, timeout=60):
    """main(argv) in a child process whose address space is capped at ``limit``."""
    import subprocess
    import sys

    code = ("import resource, sys\n"
            f"resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))\n"
            "from geomtrack.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    p = subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                       text=True, timeout=timeout, cwd=Path(__file__).parents[1])
    return p.returncode, p.stdout, p.stderr


def _accepted(scene_path):
    try:
        from geomtrack.scene import load_scene
        return load_scene(scene_path)
    except ValueError:
        return None


#: The random combinations run in the fast suite (the first ones drawn); the rest
#: run with -m slow. Every listed mutation runs in both.
FAST_RANDOM = 10


def _marks(name):
    if name.startswith("random-") and int(name.split("-")[1]) >= FAST_RANDOM:
        return [pytest.mark.slow]
    return []


@pytest.mark.parametrize("name, data, files", [
    pytest.param(*c, id=c[0], marks=_marks(c[0]))
    for c in CASES])
def test_a_mutated_scene_is_one_line_or_finite_results(tmp_path, frames_dir, capsys, name,
                                                       data, files):
    scene = tmp_path / "scene.toml"
    scene.write_bytes(data)
    for fname, content in files.items():
        (tmp_path / fname).write_bytes(content)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # SceneWarnings are allowed; crashes are not
        loaded = _accepted(scene)
        accepted = loaded is not None

        # the model verb, over a small range that reaches contact
        curve = tmp_path / "curve.csv"
        code, out, err = _run(["model", scene, "--out", curve, "--to-deg", 360,
                               "--step-deg", 30], capsys)
        assert "Traceback" not in out + err
        assert code in (0, 2), err
        if code == 2:
            lines = [ln for ln in err.splitlines() if ln.strip()]
            assert len(lines) == 1 and lines[0].startswith("geomtrack model: error: "), err
        if accepted:
            assert code == 0, err
            rows = [ln.split(",") for ln in curve.read_text().splitlines()
                    if ln and not ln.startswith("#")]
            header, table = rows[0], np.array(rows[1:], dtype=float)
            assert table.shape == (13, len(header))
            for col, values in zip(header, table.T):
                assert np.all(np.isfinite(values)), (col, values)
            assert "theta_c_deg = " in out
            assert math.isfinite(float(out.split("theta_c_deg = ")[1].split()[0]))
        else:
            assert code == 2

        # the measure verb, on the three rendered frames
        result = tmp_path / "result.h5"
        argv = ["measure", scene, frames_dir, "--out", result, "--no-progress"]
        # a scale far above the frames' would exhaust the memory in-process (above)
        if accepted and (loaded.camera.px_per_mm or 0) >= 1e4:
            assert name == SCALE_CASE, "a new case of a scale far above the frames'"
            code, out, err = _run_limited(argv)
            assert code == 2 and "camera.px_per_mm" in err, (code, err)
            return
        code, out, err = _run(argv, capsys)
    assert "Traceback" not in out + err
    # 0: every frame ok; 3: written, some frames not ok; 4: written, nothing in
    # contact measured or no theta_c; 2: refused before any work
    assert code in (0, 2, 3, 4), err
    errors = [ln for ln in err.splitlines() if ln.startswith("geomtrack measure: error")]
    if code == 2:
        assert len(errors) == 1, err
        assert not result.exists()
        return
    assert accepted and not errors
    r = read_result(result)
    assert len(r.theta_deg) == N_FRAMES
    assert np.all(np.isfinite(r.theta_deg))
    assert math.isfinite(r.px_per_mm) and r.px_per_mm > 0
    # theta_c is a number or NaN (not measured), never infinite
    assert not math.isinf(r.theta_c_deg)
    ok = np.asarray(r.ok, bool)
    assert (code == 0) == bool(ok.all()) or code == 4, (code, list(r.status))
    assert np.all(np.isfinite(np.asarray(r.L_B_mm)[ok]))
    touching = ok & (np.asarray(r.contact) == 1)
    assert np.all(np.isfinite(np.asarray(r.R_mm)[touching]))
    assert set(np.unique(np.asarray(r.contact)[ok])) <= {0, 1}


def test_the_valid_scene_measures_its_frames(tmp_path, frames_dir, capsys):
    # the fuzz above means something only if the unmutated scene gets measured
    scene = tmp_path / "scene.toml"
    scene.write_text(toml_of(BASE))
    code, out, err = _run(["measure", scene, frames_dir, "--out", tmp_path / "r.h5",
                           "--no-progress"], capsys)
    assert code == 0, err
    r = read_result(tmp_path / "r.h5")
    np.testing.assert_array_equal(r.theta_deg, [0.0, 90.0, 180.0])
    assert int(np.sum(r.ok)) >= 2, list(r.status)
    assert list(np.asarray(r.contact)[np.asarray(r.ok, bool)])[-1] == 1


def test_a_frame_cut_short_is_unreadable_and_the_run_goes_on(tmp_path, frames_dir, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    for p in sorted(frames_dir.glob("*.png")):
        (frames / p.name).write_bytes(p.read_bytes())
    last = sorted(frames.glob("*.png"))[1]
    last.write_bytes(last.read_bytes()[:-40])          # frame 1 lost its last 40 bytes
    scene = tmp_path / "scene.toml"
    scene.write_text(toml_of(BASE))
    code, out, err = _run(["measure", scene, frames, "--out", tmp_path / "r.h5",
                           "--no-progress"], capsys)
    assert code == 3, err       # written, one frame not ok
    assert "not ok: 1 of 3 frames: unreadable" in out, out
    r = read_result(tmp_path / "r.h5")
    assert r.status[1].startswith("unreadable:") and "truncated" in r.status[1]
    assert not r.status[0].startswith("unreadable") and not r.status[2].startswith(
        "unreadable")
