"""The rendered fixture set: names, scenes and the function that writes one.

Every fixture is a synthetic experiment with exact ground truth, rendered by
:mod:`geomtrack.synth` from its ``scene.toml`` alone (the render seed is in the
file), so writing it again gives the same frames byte for byte. The fixtures of
the repository (``fixtures/NAME/``: ``scene.toml`` and ``stack.h5``) are written
by ``python scripts/make_fixtures.py``, a command line over this module, and the
tests check that they regenerate exactly.

The set must stay under 40 MB. Shot and read noise are incompressible (about 4
bits per pixel at the default 4000 photons: 1.3 MB per frame of the paper's
set-up at 15 px/mm), so the long sequences are rendered with the optical blur and
8-bit quantisation but without sensor noise or with a good camera's low noise
(20000 photo-electrons) at 6-10 px/mm, and the default noise lives in the fixtures
that are about it, with few frames or a shorter set-up.

Examples
--------
>>> from geomtrack.synth import fixtures
>>> fixtures.FIXTURES["sixteen_bit"].description
'16-bit frames with the default noise, shorter pair'
>>> scene = fixtures.fixture_scene("sixteen_bit")      # a validated Scene
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from .geometry import RenderError

__all__ = ["Fixture", "FixtureError", "FIXTURES", "PAPER", "SHORT", "SHORT_LOAD", "QUIET",
           "LOW_NOISE", "NEAR_W",
           "to_toml", "fixture_toml", "fixture_scene", "write_fixture",
           "holds_every_fixture", "write_readme"]


@dataclass(frozen=True)
class Fixture:
    """One fixture of the set.

    Attributes
    ----------
    name : str
        Its folder name.
    description : str
        What it covers (one sentence, no final full stop).
    scene : dict of str to dict
        Its ``scene.toml`` as TOML-shaped sections (mm, MPa, degrees; the
        render seed in ``render.seed``). Read it, do not change it: take
        :func:`fixture_scene` for a Scene.
    """
    name: str
    description: str
    scene: dict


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
#: The shorter pair in load mode: the sliding clamp free under its pre-stretch
#: tension, 2 pi R0^2 mu (lambda0 - lambda0^-2) = 5.37 N at L/L0 = 1.14.
SHORT_LOAD = {**SHORT, "clamps": {"separation_mm": 12.0, "load_N": 5.37}}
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
        raw["camera"].pop("px_per_mm")
    elif camera == "true":  # the scene states the true scale: no calibration needed
        raw["camera"]["px_per_mm"] = raw["render"]["px_per_mm"]
    # Rendered as a camera with gamma off writes (the fixtures predate the
    # renderer's sRGB default for 8-bit frames): stated, since a scene that
    # leaves the tone out takes 8-bit frames as sRGB-encoded.
    raw["camera"]["tone"] = "linear"
    return raw


# name -> (what it covers, TOML-shaped scene); wrapped into Fixture below
_TABLE = {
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
    "front_shadow": (
        "front lit dark filaments 8 mm in front of a light backdrop: the lamp (upper "
        "right, 70 degrees up) casts their soft shadow beside them",
        _scene(PAPER, seed=24, twist={"start_deg": 120.0, "step_deg": 10.0, "count": 16},
               render={**LOW_NOISE, "px_per_mm": 6.0, "lighting": "front",
                       "contrast": 0.7, "specular": 0.1, "light_azimuth_deg": 60.0,
                       "light_elevation_deg": 70.0, "shadow_distance_mm": 8.0,
                       "shadow_softness_mm": 0.8, "shadow_strength": 0.6},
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
    "load_short": (
        "load mode: the shorter pair under a 5.37 N load on the free sliding clamp, "
        "which moves up frame by frame as the pair contracts, 10 px/mm, low sensor noise",
        _scene(SHORT_LOAD, seed=25, twist={"step_deg": 150.0, "count": 13},
               render={**LOW_NOISE, "px_per_mm": 10.0}, camera="true")),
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
    """A TOML-shaped dict of sections as ``scene.toml`` text.

    Parameters
    ----------
    raw : dict of str to dict
        Sections of flat tables: booleans, integers, finite floats (written by
        ``repr``, so they read back bit for bit), strings and lists of them.
    comment : str
        Written first, each line as a ``#`` comment.

    Returns
    -------
    text : str

    Raises
    ------
    ValueError
        A float that is not finite (no fixture scene holds one).
    TypeError
        A value of any other type.
    """
    lines = [f"# {line}" for line in comment.splitlines()]
    for sec, items in raw.items():
        lines += ["", f"[{sec}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in items.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


#: Every fixture, by name, in the order of the set (read-only).
FIXTURES = MappingProxyType({name: Fixture(name, what, raw)
                             for name, (what, raw) in _TABLE.items()})
del _TABLE


class FixtureError(RenderError, KeyError):
    """No fixture of that name (a KeyError too, as a lookup in :data:`FIXTURES`)."""

    def __str__(self):
        return str(self.args[0]) if self.args else ""


def _fixture(name):
    try:
        return FIXTURES[name]
    except KeyError:
        raise FixtureError(f"no fixture named {name!r}: expected one of "
                           f"{', '.join(FIXTURES)}") from None


def fixture_toml(name):
    """The ``scene.toml`` text of fixture ``name``: what :func:`write_fixture` writes.

    Its first lines are comments naming the fixture, what it covers and the
    command that regenerates it.
    """
    fx = _fixture(name)
    return to_toml(fx.scene, comment=f"Fixture {name}: {fx.description}.\n"
                                     "Regenerate with: python scripts/make_fixtures.py "
                                     "--only " + name)


def fixture_scene(name, *, path=None):
    """Fixture ``name`` as a validated :class:`geomtrack.scene.Scene`.

    Parameters
    ----------
    name : str
    path : path-like, optional
        Where its ``scene.toml`` is (or will be): the scene's path.
    """
    from ..scene import scene_from_dict

    return scene_from_dict(copy.deepcopy(_fixture(name).scene), path=path)


def write_fixture(name, out_root, *, progress=False):
    """Write ``out_root/name/scene.toml`` and ``out_root/name/stack.h5``.

    Parameters
    ----------
    name : str
        A key of :data:`FIXTURES`.
    out_root : path-like
        The folder of the set; ``out_root/name`` is created if missing and its
        two files replaced.
    progress : bool
        Show a progress bar while rendering.

    Returns
    -------
    folder : pathlib.Path
        ``out_root/name``.

    Notes
    -----
    The stack is rendered from the scene alone
    (:func:`geomtrack.synth.write_stack`, gzip level 9), so the same code and
    library versions write the same frames, truth and attributes.
    """
    from ..atomic import atomic_path
    from .stacks import write_stack

    _fixture(name)                       # an unknown name creates no folder
    folder = Path(out_root) / name
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / "scene.toml", force=True) as tmp:
        Path(tmp).write_text(fixture_toml(name))
    scene = fixture_scene(name, path=folder / "scene.toml")
    write_stack(scene, folder / "stack.h5", progress=progress, force=True, compression=9)
    return folder


def holds_every_fixture(out_root):
    """Whether ``out_root`` has the ``stack.h5`` of every fixture of the set."""
    return all((Path(out_root) / name / "stack.h5").is_file() for name in FIXTURES)


def write_readme(out_root):
    """``out_root/README.md``: what each fixture covers, its frames and size.

    ``out_root`` must hold every fixture (:func:`holds_every_fixture`).
    """
    import h5py

    rows = ["# Fixtures", "",
            "Rendered synthetic experiments with exact ground truth, written by",
            "`python scripts/make_fixtures.py`, which regenerates them with the frames bit",
            "for bit, truth to within a few ulp (CPU-dependent last bits of libm), as",
            "`tests/test_fixtures.py` checks. Each folder holds `scene.toml` and `stack.h5`",
            "(`/frames`, `/truth`; see `docs/render.md`).", "",
            "| fixture | covers | frames | image (px) | px/mm | MB |",
            "|---------|--------|--------|------------|-------|----|"]
    total = 0
    for name, fx in FIXTURES.items():
        what, raw = fx.description, fx.scene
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
    from ..atomic import atomic_path

    with atomic_path(Path(out_root) / "README.md", force=True) as tmp:
        Path(tmp).write_text("\n".join(rows) + "\n")
