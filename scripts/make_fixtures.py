"""Regenerate the rendered fixtures in ``fixtures/<name>/`` (scene.toml + stack.h5).

Every fixture is a synthetic experiment with exact ground truth, rendered by
:mod:`geomtrack.synth` from its ``scene.toml`` alone (the seed is in the file), so
running this script again rewrites the same frames byte for byte;
``tests/test_fixtures.py`` checks it.

The set must stay under 40 MB. Shot and read noise are incompressible (about 4
bits per pixel at the default 4000 photons: 1.3 MB per frame of the paper's
set-up at 15 px/mm), so the long sequences are rendered with the optical blur and
8-bit quantisation but without sensor noise or with a good camera's low noise
(20000 photo-electrons) at 6-10 px/mm, and the default noise lives in the fixtures
that are about it, with few frames or a shorter set-up.

Usage::

    python scripts/make_fixtures.py [--out fixtures] [--only NAME ...] [--list]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from pathlib import Path

# The fixtures are made by this tree's code, not by an installed geomtrack.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from geomtrack.scene import scene_from_dict  # noqa: E402
from geomtrack.synth import write_stack  # noqa: E402

#: The paper's set-up (Fig. 2): R0 = 1.27 mm, L = 172 mm, L/L0 = 1.14, W = 40 mm.
PAPER = {
    "filament": {"radius_mm": 1.27, "relaxed_length_mm": 172.0 / 1.14,
                 "shear_modulus_MPa": 1.43},
    "clamps": {"separation_mm": 40.0, "distance_mm": 172.0},
    "twist": {"start_deg": 0.0, "step_deg": 30.0, "count": 61},
    "camera": {"px_per_mm": 15.0},
    "render": {"px_per_mm": 15.0, "blur_px": 0.8},
}
#: A shorter pair of the same filament (W/L0 = 1/4.4, L/L0 = 1.14) for noisy fixtures.
SHORT = {
    "filament": {"radius_mm": 1.27, "relaxed_length_mm": 60.0 / 1.14,
                 "shear_modulus_MPa": 1.43},
    "clamps": {"separation_mm": 12.0, "distance_mm": 60.0},
    "twist": {"start_deg": 0.0, "step_deg": 180.0, "count": 9},
    "camera": {"px_per_mm": 15.0},
    "render": {"px_per_mm": 15.0},
}
QUIET = {"photons": 0.0, "read_noise": 0.0}  # blur and 8-bit quantisation only
#: A good camera's sensor noise: 20000 photo-electrons at full scale, 0.1 % read noise.
LOW_NOISE = {"photons": 20000.0, "read_noise": 0.001}
#: W within 10 % of the stretched diameter 2 R0/sqrt(lambda0) of the paper's filament.
NEAR_W = 1.08 * 2 * 1.27 / math.sqrt(1.14)


def _scene(base, *, seed, filament=None, clamps=None, twist=None, render=None, camera=True):
    raw = copy.deepcopy(base)
    for sec, over in (("filament", filament), ("clamps", clamps), ("twist", twist),
                      ("render", render)):
        if over:
            raw[sec].update(over)
    raw["render"]["seed"] = seed
    if camera is False:
        raw.pop("camera")
    elif camera == "true":  # the scene states the true scale: no calibration needed
        raw["camera"]["px_per_mm"] = raw["render"]["px_per_mm"]
    return raw


# name -> (what it covers, TOML-shaped scene)
FIXTURES = {
    "paper_coarse": (
        "the paper's set-up, 30 degree steps over five turns, 15 px/mm, no sensor noise",
        _scene(PAPER, seed=1, render=QUIET)),
    "paper_noisy": (
        "the paper's set-up with the default sensor noise, 15 px/mm, at 0 and 5 turns",
        _scene(PAPER, seed=2, twist={"step_deg": 1800.0, "count": 2})),
    "fine_contact": (
        "1 degree steps through theta_c of the paper's set-up",
        _scene(PAPER, seed=3, twist={"start_deg": 166.0, "step_deg": 1.0, "count": 16},
               render=QUIET)),
    "touching": (
        "W = 1.02 D0: filaments nearly touching, contact after a small twist",
        _scene(PAPER, seed=4, clamps={"separation_mm": 1.02 * 2 * 1.27},
               twist={"step_deg": 15.0, "count": 37}, render=QUIET)),
    "prestretch_large": (
        "large pre-stretch L/L0 = 1.3 (paper's W and R0)",
        _scene(PAPER, seed=5, filament={"relaxed_length_mm": 172.0 / 1.3},
               twist={"step_deg": 60.0, "count": 31}, render=QUIET)),
    "prestretch_tiny": (
        "tiny pre-stretch L/L0 = 1.01 (the hysteresis figure's dL/L0 = 1 %)",
        _scene(PAPER, seed=6, filament={"relaxed_length_mm": 172.0 / 1.01},
               twist={"step_deg": 60.0, "count": 31}, render=QUIET)),
    "lowres": (
        "low resolution, 5 px/mm, default sensor noise",
        _scene(PAPER, seed=7, twist={"step_deg": 200.0, "count": 10},
               render={"px_per_mm": 5.0, "blur_px": 0.6}, camera=False)),
    "perspective_tilt": (
        "pinhole camera 800 mm from the axis, axis tilted by 3 degrees and offset",
        _scene(PAPER, seed=8, twist={"step_deg": 60.0, "count": 31},
               render={**QUIET, "camera": "perspective", "distance_mm": 800.0,
                       "axis_tilt_deg": 3.0, "axis_offset_px": 7.0}, camera=False)),
    "front_lit": (
        "front lighting: diffuse shading and specular highlights, gradient backdrop",
        _scene(PAPER, seed=9, twist={"step_deg": 120.0, "count": 16},
               render={**QUIET, "lighting": "front", "background": "gradient"})),
    "inverted": (
        "bright filaments on a dark ground (polarity bright), vignetting",
        _scene(PAPER, seed=10, twist={"step_deg": 120.0, "count": 16},
               render={**QUIET, "polarity": "bright", "background": "vignetting"})),
    "noisy_blurry": (
        "strong noise (300 photons, 1 % read noise) and a 2.5 px blur, shorter pair",
        _scene(SHORT, seed=11, twist={"step_deg": 300.0, "count": 6},
               render={"photons": 300.0, "read_noise": 0.01,
                                       "blur_px": 2.5, "contrast": 0.4})),
    "jpeg": (
        "JPEG quality 60 after default noise, faint backdrop texture, shorter pair",
        _scene(SHORT, seed=12, render={"jpeg_quality": 60, "background": "texture"})),
    "sixteen_bit": (
        "16-bit frames with the default noise, shorter pair",
        _scene(SHORT, seed=13, twist={"step_deg": 720.0, "count": 3},
               render={"bit_depth": 16})),
    "front_bright": (
        "front lit bright glossy filaments on a dark backdrop, grey, low sensor noise",
        _scene(PAPER, seed=14, twist={"start_deg": 110.0, "step_deg": 10.0, "count": 24},
               render={**LOW_NOISE, "px_per_mm": 7.0, "lighting": "front",
                       "polarity": "bright", "contrast": 0.85, "specular": 0.35,
                       "specular_exponent": 60.0}, camera="true")),
    "front_colour": (
        "front lit matte dark-red filaments on a light backdrop, colour (3 channels), "
        "lamp from the upper right",
        _scene(PAPER, seed=15, twist={"start_deg": 120.0, "step_deg": 10.0, "count": 20},
               render={**QUIET, "px_per_mm": 6.0, "lighting": "front", "channels": 3,
                       "filament_rgb": [0.55, 0.08, 0.06],
                       "background_rgb": [0.93, 0.91, 0.86], "specular": 0.03,
                       "specular_exponent": 10.0, "ambient": 0.3,
                       "light_azimuth_deg": 35.0, "light_elevation_deg": 50.0},
               camera="true")),
    "clutter": (
        "front lit on a textured backdrop (texture_rms 0.1) with a ruler, a cable and "
        "a label in the margins, no sensor noise",
        _scene(PAPER, seed=16, twist={"start_deg": 130.0, "step_deg": 8.0, "count": 16},
               render={**QUIET, "px_per_mm": 6.0, "lighting": "front",
                       "background": "texture", "texture_rms": 0.1, "texture_on": "backdrop", "objects": ["ruler", "cable", "label"]},
               camera="true")),
    "cropped": (
        "close-up at 20 px/mm of the middle, z in [74, 96] mm: clamps out of the frame, "
        "the helix ends leave it in the late frames (bottom first)",
        _scene(PAPER, seed=17, twist={"start_deg": 140.0, "step_deg": 10.0, "count": 40},
               render={**LOW_NOISE, "px_per_mm": 20.0, "crop_z_mm": [74.0, 96.0],
                       "crop_x_mm": [-10.0, 10.0]}, camera="true")),
    "near_touching_front": (
        "W = 1.08 x the stretched diameter, front lit: the filaments nearly touch",
        _scene(PAPER, seed=18, clamps={"separation_mm": NEAR_W},
               twist={"step_deg": 4.0, "count": 30},
               render={**LOW_NOISE, "px_per_mm": 8.0, "lighting": "front"}, camera="true")),
    "near_touching_backlit": (
        "W = 1.08 x the stretched diameter, backlit: the filaments nearly touch",
        _scene(PAPER, seed=19, clamps={"separation_mm": NEAR_W},
               twist={"step_deg": 4.0, "count": 30},
               render={**LOW_NOISE, "px_per_mm": 8.0}, camera="true")),
    "front_perspective_tilt": (
        "front lit bright on dark, pinhole camera 500 mm from the axis, axis tilted "
        "by -4 degrees and offset",
        _scene(PAPER, seed=20, twist={"start_deg": 100.0, "step_deg": 10.0, "count": 24},
               render={**QUIET, "px_per_mm": 6.0, "lighting": "front", "polarity": "bright",
                       "contrast": 0.8, "camera": "perspective", "distance_mm": 500.0,
                       "axis_tilt_deg": -4.0, "axis_offset_px": -6.0}, camera="true")),
}


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(type(v))


def to_toml(raw, *, comment=""):
    """A TOML-shaped dict of sections as ``scene.toml`` text."""
    lines = [f"# {line}" for line in comment.splitlines()]
    for sec, items in raw.items():
        lines += ["", f"[{sec}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in items.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def make(name, out_root, *, progress=False):
    """Write ``out_root/name/scene.toml`` and ``stack.h5``; returns the folder."""
    what, raw = FIXTURES[name]
    folder = Path(out_root) / name
    folder.mkdir(parents=True, exist_ok=True)
    text = to_toml(raw, comment=f"Fixture {name}: {what}.\n"
                                "Regenerate with: python scripts/make_fixtures.py --only " + name)
    (folder / "scene.toml").write_text(text)
    scene = scene_from_dict(raw, path=folder / "scene.toml")
    write_stack(scene, folder / "stack.h5", progress=progress, force=True, compression=9)
    return folder


def write_readme(out_root):
    """``out_root/README.md``: what each fixture covers, its frames and size."""
    import h5py

    rows = ["# Fixtures", "",
            "Rendered synthetic experiments with exact ground truth, written by",
            "`python scripts/make_fixtures.py` (bit-identical on regeneration; checked by",
            "`tests/test_fixtures.py`). Each folder holds `scene.toml` and `stack.h5`",
            "(`/frames`, `/truth`; see `docs/render.md`).", "",
            "| fixture | covers | frames | image (px) | px/mm | MB |",
            "|---------|--------|--------|------------|-------|----|"]
    total = 0
    for name, (what, raw) in FIXTURES.items():
        folder = Path(out_root) / name
        size = sum(p.stat().st_size for p in folder.iterdir())
        total += size
        with h5py.File(folder / "stack.h5", "r") as f:
            shape = f["frames"].shape
            dtype = f["frames"].dtype
        ppm = raw["render"]["px_per_mm"]
        size_px = " x ".join(str(k) for k in shape[1:])  # height x width [x channels]
        rows.append(f"| `{name}` | {what} | {shape[0]} | {size_px} {dtype} "
                    f"| {ppm:g} | {size / 1e6:.2f} |")
    rows += ["", f"Total: {total / 1e6:.2f} MB (budget 40 MB)."]
    (Path(out_root) / "README.md").write_text("\n".join(rows) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "fixtures"))
    ap.add_argument("--only", nargs="+", choices=sorted(FIXTURES), metavar="NAME")
    ap.add_argument("--list", action="store_true", help="list the fixtures and exit")
    ap.add_argument("--progress", action="store_true")
    args = ap.parse_args(argv)
    if args.list:
        for name, (what, _) in FIXTURES.items():
            print(f"{name:18s} {what}")
        return 0
    total = 0
    for name in args.only or FIXTURES:
        folder = make(name, args.out, progress=args.progress)
        size = sum(p.stat().st_size for p in folder.iterdir())
        total += size
        print(f"{name:18s} {size / 1e6:7.2f} MB  {folder}", flush=True)
    if not args.only:
        print(f"{'total':18s} {total / 1e6:7.2f} MB")
    write_readme(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
