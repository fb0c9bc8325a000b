"""Read and validate ``scene.toml``, the description of one experiment.

The format is the contract of ``docs/scene_format.md``: lengths in mm, modulus in
MPa, angles in degrees. Everything is validated here, once, and a bad file raises
:class:`SceneError` naming the key, the value and what was expected. Values are
checked in the file's units, before any conversion: finite, positive where they
must be, and within the ranges the model's float arithmetic is tested for
(:data:`LIMITS`). A value that is valid but looks like a unit mistake (a radius in
metres, a filament narrower than 2 px, twist angles in radians) is an error where
it cannot be real and a :class:`SceneWarning` where it could be. The model speaks
SI; :meth:`Scene.pair` is the one place where units are converted.

A synthetic scene adds a ``[render]`` section (see :class:`Render`), read by
:mod:`geomtrack.synth`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
import warnings
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

import geomtrack.model as model

from .errors import GeomtrackError
from .tables import read_text
from .units import M_PER_MM, MM_PER_M, MPA_PER_PA, PA_PER_MPA

__all__ = ["SceneError", "SceneWarning", "Scene", "Filament", "Clamps", "Twist",
           "Camera", "Torque", "Render", "load_scene", "scene_from_dict", "LIMITS",
           "MIN_FILAMENT_PX", "MAX_COUNT", "MAX_FILAMENTS"]


class SceneError(GeomtrackError, ValueError):
    """A scene file (or dictionary) that does not describe a valid experiment."""


class SceneWarning(UserWarning):
    """A valid scene value that looks like a unit mistake (metres for mm, radians
    for degrees); the message names the key and the likely mistake."""


#: Accepted ranges, in the scene's units, of the values the model computes with:
#: ``key -> (low, high)``, both inclusive (angles: of the magnitude). Within them,
#: and with ``clamps.separation_mm`` at most ``LIMITS["separation_over_radius"]``
#: times ``filament.radius_mm`` and ``LIMITS["separation_over_distance"]`` times
#: ``clamps.distance_mm``, ``model.solve`` runs in float64 without overflow,
#: underflow to zero or a division by zero (its contact geometry divides by zero
#: from W/R0 ~ 1e7, or W/L ~ 1e7: these bounds leave a margin of 10 to 100).
LIMITS = {
    "filament.radius_mm": (1e-6, 1e6),
    "filament.relaxed_length_mm": (1e-6, 1e6),
    "filament.shear_modulus_MPa": (1e-9, 1e9),
    "clamps.separation_mm": (1e-6, 1e6),
    "clamps.distance_mm": (1e-6, 1e6),
    "camera.px_per_mm": (1e-6, 1e6),
    "twist.angle_deg": (0.0, 1e7),
    "separation_over_radius": (0.0, 1e5),
    "separation_over_distance": (0.0, 1e2),
}

#: The most frames ``twist.count`` may announce: ten million (a day at over 100
#: frames/s), which bounds the angle arrays built from it; a TOML integer itself
#: has no size limit.
MAX_COUNT = 10_000_000

#: The most filaments ``filament.count`` may give: a ring of 2 to 6
#: (``model.FilamentBundle``); the measurement takes pairs only.
MAX_FILAMENTS = 6

#: The narrowest filament, in pixels, that the measurement can resolve: its
#: stretched diameter 2 R0/sqrt(L/L0) times the scale must reach this.
MIN_FILAMENT_PX = 2.0

#: Below these values a length in mm is more likely a length typed in metres (a
#: SceneWarning): 10 um for a radius, 2 mm for a filament or the clamp distance,
#: 0.2 mm for the separation.
_METRES_BELOW = {"filament.radius_mm": 0.01, "filament.relaxed_length_mm": 2.0,
                 "clamps.distance_mm": 2.0, "clamps.separation_mm": 0.2}

#: Above this a shear modulus in MPa exceeds any solid's (diamond ~5e5 MPa).
_MODULUS_ABOVE = 1e6


def _in_range(key):
    """A check: positive, finite and within ``LIMITS[key]``."""
    lo, hi = LIMITS[key]

    def check(name, value):
        _positive(name, value)
        if not lo <= value <= hi:
            raise SceneError(f"{name} = {value!r}: outside the accepted range "
                             f"[{lo:g}, {hi:g}] (see docs/scene_format.md)")
    return check


def _angle(name, value):
    """A check: a finite angle in degrees, within +-LIMITS["twist.angle_deg"]."""
    _finite(name, value)
    hi = LIMITS["twist.angle_deg"][1]
    if abs(value) > hi:
        raise SceneError(f"{name} = {value!r}: expected an angle within +-{hi:g} degrees")


def _positive(key, value):
    if not value > 0 or not math.isfinite(value):
        raise SceneError(f"{key} = {value!r}: expected a positive finite number")


def _non_negative(key, value):
    if not value >= 0 or not math.isfinite(value):
        raise SceneError(f"{key} = {value!r}: expected a non-negative finite number")


def _finite(key, value):
    if not math.isfinite(value):
        raise SceneError(f"{key} = {value!r}: expected a finite number")


def _fraction(key, value):
    if not 0 <= value <= 1:
        raise SceneError(f"{key} = {value!r}: expected a number between 0 and 1")


def _choice(*allowed):
    def check(key, value):
        if value not in allowed:
            raise SceneError(f"{key} = {value!r}: expected one of "
                             + ", ".join(repr(a) for a in allowed))
    return check


def _coerce(section, key, value, kind):
    """Check the TOML type of one value; ints are accepted where floats are."""
    name = f"{section}.{key}"
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{name} = {value!r}: expected a number")
        try:
            return float(value)
        except OverflowError:
            # a TOML integer has no size limit; a float does
            raise SceneError(f"{name} = {_short(value)}: expected a number within the "
                             "range of a float (about 1.8e308)") from None
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SceneError(f"{name} = {value!r}: expected a whole number")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{name} = {value!r}: expected true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise SceneError(f"{name} = {value!r}: expected a string")
        return value
    if callable(kind):  # a converter of its own (lists of the [render] section)
        return kind(name, value)
    raise TypeError(kind)  # pragma: no cover


def _short(value):
    """repr of a value, cut to 40 characters (a 400-digit integer stays readable)."""
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...{text[-8:]} ({len(text)} digits)"


_REQUIRED = object()


def _section(cls, raw, section, *, base=None):
    """Build dataclass ``cls`` from the table ``raw``, strictly.

    Each field of ``cls`` declares its TOML type, whether it is required, and a
    check, in its ``metadata``; unknown keys are an error.
    """
    if not isinstance(raw, dict):
        raise SceneError(f"[{section}] must be a table, not {raw!r}")
    known = {f.name: f for f in fields(cls) if f.metadata.get("toml", True)}
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise SceneError(f"[{section}] has unknown key {unknown[0]!r}; known keys: "
                         + ", ".join(sorted(known)))
    values = {}
    for name, f in known.items():
        if name not in raw:
            if f.metadata.get("required"):
                raise SceneError(f"[{section}] is missing the required key {name!r}")
            continue
        value = _coerce(section, name, raw[name], f.metadata["kind"])
        check = f.metadata.get("check")
        if check is not None:
            check(f"{section}.{name}", value)
        values[name] = value
    if base is not None:
        values.update(base)
    return cls(**values)


def _f(kind, default=_REQUIRED, check=None, **meta):
    md = {"kind": kind, "check": check, "required": default is _REQUIRED, **meta}
    if default is _REQUIRED:
        return field(metadata=md)
    return field(default=default, metadata=md)


def _count(key, value):
    if not 2 <= value <= MAX_FILAMENTS:
        raise SceneError(f"{key} = {_short(value)}: expected a whole number of filaments "
                         f"from 2 to {MAX_FILAMENTS} (a pair, or a ring of up to "
                         f"{MAX_FILAMENTS})")


def _load(key, value):
    """A check of ``clamps.load_N``: what ``model.solve(..., load=)`` accepts."""
    _finite(key, value)
    if value <= 0:
        raise SceneError(
            f"{key} = {value!r}: expected a positive tension on the sliding clamp, N (at "
            "zero load the untwisted filaments are slack and under a negative one "
            "compressed: they buckle or coil, which the model does not describe)")


@dataclass(frozen=True)
class Filament:
    """``[filament]``: relaxed radius R0 (mm), relaxed length L0 (mm), modulus mu (MPa)
    and the number of filaments ``count`` (2, the default: a pair; 3 to 6: a ring
    bundle, ``model.FilamentBundle``)."""
    radius_mm: float = _f(float, check=_in_range("filament.radius_mm"))
    relaxed_length_mm: float = _f(float, check=_in_range("filament.relaxed_length_mm"))
    shear_modulus_MPa: float = _f(float, check=_in_range("filament.shear_modulus_MPa"))
    count: int = _f(int, 2, _count)


@dataclass(frozen=True)
class Clamps:
    """``[clamps]``: separation W (mm) and exactly one of the clamp distance L (mm) and
    the load on the sliding clamp (N).

    ``distance_mm``: the sliding clamp held at L (fixed distance). ``load_N``: the
    sliding clamp free, pulled away from the fixed one by a constant force; its
    distance then follows the twist, L(theta). In load mode ``distance_mm`` holds,
    once the scene is built, the clamp distance of the *untwisted* filaments under
    that load, L_u = lambda_u L0 (``model.untwisted_length``): the only clamp
    distance the model's parameters need there (the first frame's, at zero twist),
    derived and never written back (:meth:`Scene.to_dict` leaves it out).
    ``distance_from_load`` is then the (load, L_u) pair it was derived from.
    """
    separation_mm: float = _f(float, check=_in_range("clamps.separation_mm"))
    distance_mm: float | None = _f(float, None, _in_range("clamps.distance_mm"))
    load_N: float | None = _f(float, None, _load)
    distance_from_load: tuple | None = field(default=None, metadata={"toml": False})

    @property
    def load_mode(self):
        """True when the sliding clamp is under a prescribed load (``load_N``)."""
        return self.load_N is not None


@dataclass(frozen=True)
class Twist:
    """``[twist]``: the twist angle of every frame.

    Either ``start_deg`` (default 0) and ``step_deg``, or ``angles_csv`` (one
    angle in degrees per line). ``count`` is the number of frames: required to
    render, optional to measure (where a mismatch with the frames is an error).
    """
    start_deg: float = _f(float, 0.0, _angle)
    step_deg: float | None = _f(float, None, lambda k, v: (
        (math.isfinite(v) and v != 0) or _raise(f"{k} = {v!r}: expected a finite, "
                                                "non-zero angle step")) and _angle(k, v))
    angles_csv: str | None = _f(str, None)
    count: int | None = _f(int, None, lambda k, v: 1 <= v <= MAX_COUNT or _raise(
        f"{k} = {_short(v)}: expected a whole number of frames from 1 to {MAX_COUNT:,}"))
    angles_from_csv: tuple | None = field(default=None, metadata={"toml": False})

    def angles_deg(self, n_frames=None):
        """Twist angle of each frame, degrees.

        Parameters
        ----------
        n_frames : int, optional
            Number of frames in the sequence. Required when neither ``count``
            nor ``angles_csv`` fixes it; a mismatch with them is an error.

        Returns
        -------
        angles : (n_frames,) ndarray of float, degrees
        """
        if self.angles_from_csv is not None:
            angles = np.asarray(self.angles_from_csv, dtype=float)
            if n_frames is not None and n_frames != angles.size:
                raise SceneError(f"twist.angles_csv lists {angles.size} angles but the "
                                 f"sequence has {n_frames} frames")
            return angles
        n = self.count
        if n is not None and n_frames is not None and n != n_frames:
            raise SceneError(f"twist.count = {n} but the sequence has {n_frames} frames")
        if n is None:
            n = n_frames
        if n is None:
            raise SceneError("twist.count is needed: the number of frames is not known")
        _check_last_angle(self.start_deg, self.step_deg, n)
        return self.start_deg + self.step_deg * np.arange(n, dtype=float)


def _check_last_angle(start, step, n):
    """The last angle of a start/step protocol of n frames must stay in range."""
    last = start + step * (n - 1)
    hi = LIMITS["twist.angle_deg"][1]
    if not abs(last) <= hi:
        raise SceneError(f"twist.step_deg = {step!r} over {n} frames ends at "
                         f"{last:.6g} degrees: expected angles within +-{hi:g} degrees")


def _raise(message):
    raise SceneError(message)


@dataclass(frozen=True)
class Camera:
    """``[camera]``: the image scale ``px_per_mm`` (without it the pipeline
    calibrates) and the ``tone`` curve the camera writes its values with
    (``"linear"`` or ``"srgb"``; ``"auto"``, the default, takes 8-bit frames as
    sRGB and any other type as linear: :func:`geomtrack.tone.resolve`)."""
    px_per_mm: float | None = _f(float, None, _in_range("camera.px_per_mm"))
    tone: str = _f(str, "auto", _choice("auto", "linear", "srgb"))


@dataclass(frozen=True)
class Torque:
    """``[torque]``: a measured torque record, CSV with columns theta_deg, torque_Nmm."""
    csv: str | None = _f(str, None)


def _numbers(count):
    """Converter of a TOML list of ``count`` numbers to a tuple of floats."""
    def convert(name, value):
        if (not isinstance(value, (list, tuple)) or len(value) != count
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)):
            raise SceneError(f"{name} = {value!r}: expected a list of {count} numbers")
        return tuple(float(v) for v in value)
    return convert


def _names(name, value):
    """Converter of a TOML list of strings to a tuple."""
    if not isinstance(value, (list, tuple)) or any(not isinstance(v, str) for v in value):
        raise SceneError(f"{name} = {value!r}: expected a list of strings")
    return tuple(value)


def _albedo(key, value):
    if not all(0 <= v <= 1 for v in value):
        raise SceneError(f"{key} = {list(value)!r}: expected three albedos between 0 and 1")


def _window(key, value):
    lo, hi = value
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SceneError(f"{key} = {list(value)!r}: expected [start, end] in mm with "
                         "start < end, both finite")


#: Objects that ``render.objects`` can put in the image margins.
RENDER_OBJECTS = ("ruler", "cable", "label")


def _objects_check(key, value):
    for v in value:
        if v not in RENDER_OBJECTS:
            raise SceneError(f"{key} = {list(value)!r}: unknown object {v!r}; expected "
                             "some of " + ", ".join(repr(o) for o in RENDER_OBJECTS))
    if len(set(value)) != len(value):
        raise SceneError(f"{key} = {list(value)!r}: an object is listed twice")


def _range(lo, hi, *, open_lo=False):
    def check(key, value):
        ok = (lo < value if open_lo else lo <= value) and value <= hi
        if not ok or not math.isfinite(value):
            raise SceneError(f"{key} = {value!r}: expected a number "
                             + (f"above {lo:g}" if open_lo else f"from {lo:g}")
                             + f" up to {hi:g}")
    return check


#: Direction of the default lamp (``light_azimuth_deg``, ``light_elevation_deg``): the
#: lamp vector (0.35, -1, -0.45) of the first renderer, up and to the image's left.
DEFAULT_LIGHT_AZIMUTH_DEG = math.degrees(math.atan2(-0.35, 0.45))
DEFAULT_LIGHT_ELEVATION_DEG = math.degrees(math.atan2(1.0, math.hypot(0.35, 0.45)))


@dataclass(frozen=True)
class Render:
    """``[render]``: how :mod:`geomtrack.synth` draws a synthetic experiment.

    Every key has a default; ``docs/render.md`` documents each one. The true
    scale ``px_per_mm`` defaults to ``camera.px_per_mm``. In short: image size
    (``width_px``, ``height_px``; default: fit the pair and clamps), camera
    (``"orthographic"`` or ``"perspective"`` at ``distance_mm`` from the axis),
    ``axis_offset_px`` and ``axis_tilt_deg``, ``lighting`` (``"backlit"`` or
    ``"front"``), ``polarity`` (``"dark"`` or ``"bright"`` objects),
    ``clamps_visible``, ``background`` (``"flat"``, ``"gradient"``,
    ``"vignetting"``, ``"texture"``), ``contrast``, ``blur_px`` (PSF sigma),
    ``photons`` (at full scale, Poisson) and ``read_noise`` (Gaussian, fraction
    of full scale), ``bit_depth`` (8 or 16), ``channels`` (1 or 3),
    ``jpeg_quality`` (0: none), ``supersample`` (anti-aliasing of edge pixels),
    ``geometry`` (``"model"`` or ``"closed_form"``) and ``seed``. The front lamp's
    direction (``light_azimuth_deg``, ``light_elevation_deg``) and shading
    (``ambient``, ``specular``, ``specular_exponent``); colour albedos
    (``filament_rgb``, ``background_rgb``, with ``channels = 3``); the backdrop
    texture (``texture_rms``, ``texture_grain``, ``texture_on``); other
    ``objects`` in the margins; a crop window (``crop_z_mm``, ``crop_x_mm``);
    the front lamp's shadow on a backdrop ``shadow_distance_mm`` behind the axis
    (``shadow_softness_mm``, ``shadow_strength``; 0 mm: no shadow).
    """
    px_per_mm: float | None = _f(float, None, _positive)
    width_px: int | None = _f(int, None, lambda k, v: v >= 8 or _raise(
        f"{k} = {v!r}: expected at least 8 pixels"))
    height_px: int | None = _f(int, None, lambda k, v: v >= 8 or _raise(
        f"{k} = {v!r}: expected at least 8 pixels"))
    camera: str = _f(str, "orthographic", _choice("orthographic", "perspective"))
    distance_mm: float | None = _f(float, None, _positive)
    axis_offset_px: float = _f(float, 0.0, _finite)
    axis_tilt_deg: float = _f(float, 0.0, lambda k, v: abs(v) <= 45 or _raise(
        f"{k} = {v!r}: expected a tilt between -45 and 45 degrees"))
    lighting: str = _f(str, "backlit", _choice("backlit", "front"))
    polarity: str = _f(str, "dark", _choice("dark", "bright"))
    clamps_visible: bool = _f(bool, True)
    background: str = _f(str, "flat", _choice("flat", "gradient", "vignetting", "texture"))
    contrast: float = _f(float, 0.6, _fraction)
    blur_px: float = _f(float, 0.7, _non_negative)
    photons: float = _f(float, 4000.0, _non_negative)
    read_noise: float = _f(float, 0.002, _non_negative)
    bit_depth: int = _f(int, 8, _choice(8, 16))
    channels: int = _f(int, 1, _choice(1, 3))
    jpeg_quality: int = _f(int, 0, lambda k, v: 0 <= v <= 100 or _raise(
        f"{k} = {v!r}: expected 0 (no JPEG) or a quality from 1 to 100"))
    supersample: int = _f(int, 3, lambda k, v: 1 <= v <= 8 or _raise(
        f"{k} = {v!r}: expected a whole number from 1 to 8"))
    geometry: str = _f(str, "model", _choice("model", "closed_form"))
    seed: int = _f(int, 0)
    light_azimuth_deg: float = _f(float, DEFAULT_LIGHT_AZIMUTH_DEG, _range(-360.0, 360.0))
    light_elevation_deg: float = _f(float, DEFAULT_LIGHT_ELEVATION_DEG,
                                    _range(0.0, 90.0, open_lo=True))
    ambient: float = _f(float, 0.25, _fraction)
    specular: float = _f(float, 0.18, _fraction)
    specular_exponent: float = _f(float, 40.0, _range(1.0, 10000.0))
    filament_rgb: tuple | None = _f(_numbers(3), None, _albedo)
    background_rgb: tuple | None = _f(_numbers(3), None, _albedo)
    texture_rms: float = _f(float, 0.015, _range(0.0, 0.3))
    texture_grain: float = _f(float, 0.0, _range(0.0, 0.3))
    texture_on: str = _f(str, "image", _choice("image", "backdrop"))
    objects: tuple = _f(_names, (), _objects_check)
    crop_z_mm: tuple | None = _f(_numbers(2), None, _window)
    crop_x_mm: tuple | None = _f(_numbers(2), None, _window)
    shadow_distance_mm: float = _f(float, 0.0, _range(0.0, 10000.0))
    shadow_softness_mm: float = _f(float, 1.0, _non_negative)
    shadow_strength: float = _f(float, 0.5, _fraction)

    def __post_init__(self):
        if self.shadow_distance_mm > 0 and self.lighting != "front":
            raise SceneError(f"render.shadow_distance_mm = {self.shadow_distance_mm!r} casts "
                             "the front lamp's shadow on the backdrop: expected "
                             f'render.lighting = "front", not {self.lighting!r}')
        for key in ("filament_rgb", "background_rgb"):
            if getattr(self, key) is not None and self.channels != 3:
                raise SceneError(f"render.{key} = {list(getattr(self, key))!r} needs "
                                 f"render.channels = 3, not {self.channels!r}")
        for key, size in (("crop_z_mm", self.height_px), ("crop_x_mm", self.width_px)):
            if getattr(self, key) is not None and size is not None:
                side = "height_px" if key == "crop_z_mm" else "width_px"
                raise SceneError(f"render.{key} and render.{side} = {size!r} both set the "
                                 "image size: expected one of them")


@dataclass(frozen=True)
class Scene:
    """One experiment: the filaments, the clamps, the twist protocol and the optics.

    Attributes hold the file's values in its units (mm, MPa, degrees); use
    :meth:`pair` for the SI parameters of :mod:`model`.
    """
    filament: Filament
    clamps: Clamps
    twist: Twist
    camera: Camera = Camera()
    torque: Torque = Torque()
    render: Render | None = None
    path: Path | None = None

    def __post_init__(self):
        _check_fields(self)
        _clamp_mode(self)
        R0 = self.filament.radius_mm
        L0 = self.filament.relaxed_length_mm
        L = self.clamps.distance_mm
        W = self.clamps.separation_mm
        n = self.filament.count
        if L < L0:
            raise SceneError(f"clamps.distance_mm = {L!r} is below "
                             f"filament.relaxed_length_mm = {L0!r}: expected L >= L0 "
                             "(the filaments cannot be compressed)"
                             + _small_lengths_hint(("clamps.distance_mm", L)))
        d = 2 * R0 / math.sqrt(L / L0)
        where = "at the untwisted clamp distance under clamps.load_N, " \
            if self.clamps.load_mode else "at "
        if n == 2 and W < d:
            raise SceneError(f"clamps.separation_mm = {W!r} is below the stretched filament "
                             f"diameter 2 R0/sqrt(L/L0) = {d:.6g} mm {where}L = {L:.6g} mm: "
                             "the filaments would overlap before any twist"
                             + _small_lengths_hint(("clamps.separation_mm", W)))
        if n > 2 and W * math.sin(math.pi / n) < d:
            raise SceneError(f"clamps.separation_mm = {W!r} with filament.count = {n} puts "
                             f"neighbouring filaments W sin(pi/{n}) = "
                             f"{W * math.sin(math.pi / n):.6g} mm apart, below the stretched "
                             f"filament diameter 2 R0/sqrt(L/L0) = {d:.6g} mm {where}L = "
                             f"{L:.6g} mm: the filaments would overlap before any twist")
        tw = self.twist
        if tw.angles_csv is not None and tw.step_deg is not None:
            raise SceneError("[twist] gives both step_deg and angles_csv: expected one of them")
        if tw.angles_csv is None and tw.step_deg is None:
            raise SceneError("[twist] is missing the required key 'step_deg' "
                             "(or 'angles_csv')")
        if tw.angles_from_csv is not None:
            n = len(tw.angles_from_csv)
            if tw.count is not None and tw.count != n:
                raise SceneError(f"twist.count = {tw.count} but twist.angles_csv = "
                                 f"{tw.angles_csv!r} lists {n} angles: expected the same "
                                 "number (or no count)")
            k = _direction_change(tw.angles_from_csv)
            if k is not None:  # a Twist built in Python, not read by _read_angles
                raise SceneError(f"twist.angles_csv: angle {k} ({tw.angles_from_csv[k]!r}) "
                                 f"turns back after {tw.angles_from_csv[k - 1]!r}: expected "
                                 "angles that only increase or only decrease")
        r = self.render
        if r is not None:
            if r.px_per_mm is None and self.camera.px_per_mm is None:
                raise SceneError("[render] is missing the required key 'px_per_mm' "
                                 "(or give camera.px_per_mm)")
            if r.camera == "perspective":
                if r.distance_mm is None:
                    raise SceneError("render.camera = 'perspective' needs render.distance_mm, "
                                     "the distance from the twist axis to the pinhole")
                if r.distance_mm <= W / 2 + R0:
                    raise SceneError(f"render.distance_mm = {r.distance_mm!r} puts the camera "
                                     f"inside the filament pair: expected more than "
                                     f"{W / 2 + R0:.6g} mm")
            if r.jpeg_quality and r.bit_depth != 8:
                raise SceneError(f"render.jpeg_quality = {r.jpeg_quality!r} needs "
                                 f"render.bit_depth = 8, not {r.bit_depth!r}")
        _check_units(self)

    # --- derived values -------------------------------------------------
    @property
    def true_px_per_mm(self):
        """Scale of a synthetic scene's images (render.px_per_mm or camera.px_per_mm)."""
        if self.render is not None and self.render.px_per_mm is not None:
            return self.render.px_per_mm
        return self.camera.px_per_mm

    def angles_deg(self, n_frames=None):
        """Twist angle of each frame, degrees; see :meth:`Twist.angles_deg`."""
        return self.twist.angles_deg(n_frames)

    @property
    def load_N(self):
        """The prescribed load on the sliding clamp, N, or None (fixed distance)."""
        return self.clamps.load_N

    @property
    def count(self):
        """The number of filaments, 2 to :data:`MAX_FILAMENTS`."""
        return self.filament.count

    def pair(self):
        """The filaments in SI units: a :class:`model.FilamentPair` for two, a
        :class:`model.FilamentBundle` for a ring of three or more.

        Its L is ``clamps.distance_mm``: under a load, the untwisted filaments'
        clamp distance, which ``model.solve(..., load=)`` does not use (the pair only
        has to be valid); pass :meth:`solve_options` to the model for the load.
        """
        kw = dict(R0=self.filament.radius_mm * M_PER_MM,
                  L0=self.filament.relaxed_length_mm * M_PER_MM,
                  L=self.clamps.distance_mm * M_PER_MM, W=self.clamps.separation_mm * M_PER_MM,
                  mu=self.filament.shear_modulus_MPa * PA_PER_MPA)
        if self.filament.count == 2:
            return model.FilamentPair(**kw)
        return model.FilamentBundle(n=self.filament.count, **kw)

    def solve_options(self):
        """The clamp condition as keywords of ``model.solve``: ``{"load": F}`` (N) in
        load mode, ``{}`` at fixed distance."""
        return {} if self.clamps.load_N is None else {"load": float(self.clamps.load_N)}

    def require_pair(self, what="measurement"):
        """Raise :class:`SceneError` unless the scene has two filaments.

        The measurement's geometry (two bands symmetric about the axis, one double
        helix) is that of a pair; a ring of three or more can be modelled and
        rendered, not measured.
        """
        n = self.filament.count
        if n != 2:
            raise SceneError(f"filament.count = {n}: {what} is for pairs of filaments "
                             "(filament.count = 2); a ring of three or more can be "
                             "modelled (geomtrack model) and rendered (geomtrack render), "
                             "not measured")

    def torque_csv_path(self):
        """Absolute path of the torque record, or None."""
        if self.torque.csv is None:
            return None
        return _resolve(self.path, self.torque.csv)

    def to_dict(self):
        """The scene as a TOML-shaped dictionary (for provenance and round trips)."""
        out = {}
        for name in ("filament", "clamps", "twist", "camera", "torque", "render"):
            sec = getattr(self, name)
            if sec is None:
                continue
            d = {f.name: getattr(sec, f.name) for f in fields(sec)
                 if f.metadata.get("toml", True) and getattr(sec, f.name) is not None}
            if name == "filament" and d.get("count") == 2:
                del d["count"]          # the default: a pair's dict is as it always was
            if name == "camera" and d.get("tone") == "auto":
                del d["tone"]           # the default: a file that leaves it out
            if name == "clamps" and sec.load_N is not None:
                d.pop("distance_mm", None)  # derived from the load, not the file's
            if d or name in ("filament", "clamps", "twist"):
                out[name] = d
        return out

    def replace(self, **sections):
        """A copy with whole sections, or ``section_key=value`` items, replaced.

        Examples
        --------
        >>> s2 = scene.replace(render_seed=3, twist_count=10)  # doctest: +SKIP
        """
        new = {}
        for key, value in sections.items():
            if hasattr(self, key):
                new[key] = value
                continue
            sec, _, item = key.partition("_")
            if not hasattr(self, sec) or not item:
                raise SceneError(f"unknown scene item {key!r}")
            base = new.get(sec, getattr(self, sec))
            if base is None and sec == "render":
                base = Render()
            new[sec] = replace(base, **{item: value})
        return replace(self, **new)


# --- the clamp condition ------------------------------------------------------------
def _clamp_mode(scene):
    """Exactly one of ``clamps.distance_mm`` and ``clamps.load_N``; in load mode put
    the untwisted clamp distance under the load into ``clamps.distance_mm``.

    A distance derived from an earlier load (``clamps.distance_from_load``, as a
    :meth:`Scene.replace` of the load carries it) is derived again; a distance that
    differs from the derived one was given alongside the load: both, an error.
    """
    cl = scene.clamps
    derived = cl.distance_from_load
    given = cl.distance_mm is not None and not (
        derived is not None and cl.load_N is not None and cl.distance_mm == derived[1])
    if given and cl.load_N is not None:
        raise SceneError(f"[clamps] gives both distance_mm = {cl.distance_mm!r} and load_N "
                         f"= {cl.load_N!r}: expected exactly one of 'distance_mm' (the "
                         "sliding clamp held at that distance) and 'load_N' (the sliding "
                         "clamp free under that load)")
    if cl.load_N is None:
        if cl.distance_mm is None:
            raise SceneError("[clamps] needs exactly one of 'distance_mm' (the sliding clamp "
                             "held at that distance, mm) and 'load_N' (the sliding clamp "
                             "free under that load, N); neither is given")
        if derived is not None:
            object.__setattr__(scene, "clamps", replace(cl, distance_from_load=None))
        return
    L_u = _untwisted_distance_mm(scene.filament, cl)
    object.__setattr__(scene, "clamps", replace(cl, distance_mm=L_u,
                                                distance_from_load=(cl.load_N, L_u)))


def _untwisted_distance_mm(fil, cl):
    """L_u = lambda_u L0, mm: the clamp distance of the untwisted filaments under
    ``clamps.load_N`` (``model.untwisted_length``; a ring of n filaments carries the
    load with n of them)."""
    R0, L0 = fil.radius_mm * M_PER_MM, fil.relaxed_length_mm * M_PER_MM
    mu = fil.shear_modulus_MPa * PA_PER_MPA
    n = fil.count
    # the model's lambda_u lies in [1, 1 + tau], tau = F / (n pi R0^2 mu): a pair
    # stretched to the top of that bracket is valid whenever the untwisted
    # filaments under the load do not overlap (checked on L_u afterwards)
    tau = cl.load_N / (n * math.pi * R0 * R0 * mu)
    L_top = L0 * (1.0 + tau)
    try:
        if n == 2:
            pair = model.FilamentPair(R0=R0, L0=L0, L=L_top, W=cl.separation_mm * M_PER_MM,
                                      mu=mu)
            scale = None
        else:
            b = model.FilamentBundle(n=n, R0=R0, L0=L0, L=L_top, W=cl.separation_mm * M_PER_MM,
                                     mu=mu)
            pair, scale = b.equivalent_pair, b.scale()
    except model.ModelError:
        raise SceneError(f"clamps.separation_mm = {cl.separation_mm!r} with filament.count = "
                         f"{n}: the filaments overlap at the clamps even stretched by "
                         f"clamps.load_N = {cl.load_N!r}") from None
    L_u = model.untwisted_length(pair, cl.load_N, scale=scale) / M_PER_MM if math.isfinite(L_top) \
        else math.inf
    hi = LIMITS["clamps.distance_mm"][1]
    if not L_u <= hi:
        raise SceneError(f"clamps.load_N = {cl.load_N!r} stretches the untwisted filaments "
                         f"to a clamp distance of {L_u:.6g} mm: expected at most {hi:g} mm "
                         "(the accepted range of clamps.distance_mm)")
    return L_u


# --- plausibility in the scene's units ---------------------------------------------
def _check_fields(scene):
    """Each section's per-key checks again, for sections built in Python (a
    :meth:`Scene.replace`, a dataclass made by hand) rather than read from TOML."""
    for name in ("filament", "clamps", "twist", "camera", "torque", "render"):
        sec = getattr(scene, name)
        if sec is None:
            continue
        for f in fields(sec):
            check = f.metadata.get("check")
            value = getattr(sec, f.name)
            if check is None or value is None:
                continue
            if f.metadata.get("kind") is float:
                try:
                    value = float(value)     # numpy scalars too
                except (TypeError, ValueError, OverflowError):
                    raise SceneError(f"{name}.{f.name} = {_short(value)}: expected a "
                                     "number") from None
            check(f"{name}.{f.name}", value)


def _check_units(scene):
    """Errors and warnings for values that are valid one by one but look like a unit
    mistake, or that together leave the range the model is tested for."""
    fil, cl = scene.filament, scene.clamps
    R0, L0 = fil.radius_mm, fil.relaxed_length_mm
    W, L = cl.separation_mm, cl.distance_mm
    ratio = W / R0
    hi = LIMITS["separation_over_radius"][1]
    if ratio > hi:
        raise SceneError(f"clamps.separation_mm = {W!r} is {ratio:.3g} times "
                         f"filament.radius_mm = {R0!r}: expected at most {hi:g} times "
                         "(the model's contact geometry is not tested beyond; "
                         f"{_metres_hint('filament.radius_mm', R0)})")
    hi = LIMITS["separation_over_distance"][1]
    if W > hi * L:
        # lengths in metres beside a separation in mm are the usual way to get here
        raise SceneError(f"clamps.separation_mm = {W!r} is {W / L:.3g} times "
                         f"clamps.distance_mm = {L!r}: expected at most {hi:g} times "
                         "(the model is not tested beyond)"
                         + _small_lengths_hint(("filament.relaxed_length_mm", L0),
                                               ("clamps.distance_mm", L)))
    d = 2 * R0 / math.sqrt(L / L0)            # stretched diameter, eq. (R)
    scales = [("camera.px_per_mm", scene.camera.px_per_mm)]
    if scene.render is not None:
        scales.append(("render.px_per_mm", scene.render.px_per_mm))
    for key, px in scales:
        if px is None or d * px >= MIN_FILAMENT_PX:
            continue
        # the diameter shrinks with the stretch too: a relaxed length in metres
        # (L/L0 of a thousand) is the likelier culprit when it is the small one
        culprit = (("filament.relaxed_length_mm", L0)
                   if L0 < _METRES_BELOW["filament.relaxed_length_mm"] <= R0 * MM_PER_M
                   else ("filament.radius_mm", R0))
        # metres only where the length looks it (the rule of every metres hint);
        # a filament of a plausible size is simply too thin for the scale
        cause = (f"{_metres_hint(*culprit)}, or {key} wrong?"
                 if culprit[1] < _METRES_BELOW[culprit[0]] else
                 f"{key} = {px!r} px/mm is too coarse a scale for this filament: "
                 f"expected at least {MIN_FILAMENT_PX / d:.3g} px/mm")
        text = (f"filament.radius_mm = {R0!r} and L/L0 = {L / L0:.4g} with {key} = {px!r} "
                f"give a stretched filament {d * px:.3g} px wide, below the "
                f"{MIN_FILAMENT_PX:g} px the measurement resolves ({cause})")
        if key == "camera.px_per_mm":
            # frames at this scale cannot be measured: nothing useful can follow
            raise SceneError(text)
        # a synthetic scene can still be drawn, e.g. to see the measurement fail
        _warn(text)
    for key, value in (("filament.radius_mm", R0), ("filament.relaxed_length_mm", L0),
                       ("clamps.distance_mm", L), ("clamps.separation_mm", W)):
        if value < _METRES_BELOW[key]:
            _warn(f"{key} = {value!r} mm is very small: {_metres_hint(key, value)}")
    mu = fil.shear_modulus_MPa
    if mu > _MODULUS_ABOVE:
        _warn(f"filament.shear_modulus_MPa = {mu!r} MPa exceeds any solid's "
              f"shear modulus: a value in Pa? ({mu!r} Pa = {mu * MPA_PER_PA:.6g} MPa)")
    _check_twist_units(scene)


def _warn(text):
    """A SceneWarning attributed to the first caller outside this module (the line
    that loaded or built the scene), not to the validation inside it."""
    level, frame = 2, sys._getframe(1)
    # "<string>" is the __init__ that dataclasses generate; replace() runs in theirs
    skip = (__file__, "<string>", dataclasses.__file__)
    while frame is not None and frame.f_code.co_filename in skip:
        frame, level = frame.f_back, level + 1
    warnings.warn(text, SceneWarning, stacklevel=level)


def _metres_hint(key, value):
    return f"a length in metres? ({value!r} m would be {key} = {value * MM_PER_M:.6g})"


def _small_lengths_hint(*items):
    """``"; "`` and the metres hint of each (key, value) below its
    :data:`_METRES_BELOW` (an error's likely cause), or ``""``."""
    hints = [_metres_hint(k, v) for k, v in items if v < _METRES_BELOW[k]]
    return "".join(f"; {h}" for h in hints)


def _round_degrees_in_radians(values, rel):
    """The whole degrees (to 0.01) that ``values`` are in radians, if they all are.

    Returns None unless every value is below 1, is k pi/180 to ``rel`` relative, k a
    multiple of 0.01 degrees, and some value is not a short decimal itself (0.5 or
    0.25 are degree steps, 0.0174533 is not).
    """
    v = np.abs(np.asarray(values, dtype=float))
    v = v[v > 0]
    # a step of a radian (57 degrees) or more is not a radian step anyone takes, and
    # above it a tolerance on k would grow towards the 0.01 grid of k itself
    if v.size == 0 or np.any(v >= 1.0):
        return None
    k = np.degrees(v)
    near = np.round(k, 2)
    if np.any(near == 0) or np.any(np.abs(k - near) > rel * k):
        return None
    if np.all(np.abs(v - np.round(v, 3)) <= 1e-12 * np.maximum(v, 1.0)):
        return None
    return near


def _check_twist_units(scene):
    """Twist angles that look like radians typed into a degree field."""
    tw = scene.twist
    key = "twist.step_deg" if tw.angles_from_csv is None else "twist.angles_csv"
    if tw.angles_from_csv is None:
        probe = [tw.step_deg] if tw.step_deg is not None else []
    else:
        probe = np.diff(np.asarray(tw.angles_from_csv, dtype=float))
    shown = f"{probe[0]!r}" if key == "twist.step_deg" else "every step"
    # k pi/180 to 1e-9 (nine digits) with k a round number is not a degree step
    # anybody chooses: it is k degrees converted to radians. To 1e-6 (six digits
    # typed) one step in a few hundred of the form 0.abcdef matches by chance.
    for rel, exact in ((1e-9, True), (1e-6, False)):
        k = _round_degrees_in_radians(probe, rel) if len(probe) else None
        if k is None:
            continue
        text = (f"{key}: {shown} is {k[0]:g} degrees in radians{'' if exact else ' (to 1e-6)'};"
                f" this field is in degrees (give {k[0]:g} per frame, not "
                f"{math.radians(k[0]):.6g})")
        if exact:
            raise SceneError(text)
        _warn(text)
        break
    angles = None
    if tw.angles_from_csv is not None:
        angles = np.asarray(tw.angles_from_csv, dtype=float)
    elif tw.count is not None and tw.step_deg is not None:
        _check_last_angle(tw.start_deg, tw.step_deg, tw.count)
        angles = tw.start_deg + tw.step_deg * np.arange(tw.count, dtype=float)
    if angles is None or angles.size < 2:
        return
    top = float(np.max(np.abs(angles)))
    step = float(np.median(np.abs(np.diff(angles))))
    tc = math.degrees(_frozen_theta_c(scene))
    # Radians in a degree field: a span of half a turn to ten turns in radians
    # (pi to 63) with sub-degree steps (a degree is 0.017 rad) that in degrees
    # never reaches contact. A short run before contact in degrees can look the
    # same: a warning, not an error.
    if step < 0.2 and math.pi <= top <= 63.0 and top < tc:
        _warn(f"{key}: the twist goes to {top:.6g} degrees in steps of {step:.3g}, "
              f"never reaching contact (theta_c = {tc:.2f} degrees): angles in "
              f"radians? ({top:.6g} rad = {math.degrees(top):.6g} degrees)")


def _frozen_theta_c(scene):
    """theta_c of the frozen radius, eq. (thetac) with R = R0/sqrt(lambda0), rad."""
    R0, L0 = scene.filament.radius_mm, scene.filament.relaxed_length_mm
    W, L = scene.clamps.separation_mm, scene.clamps.distance_mm
    # a ring's helices touch at radius r = R/sin(pi/n) (plane section)
    n = scene.filament.count
    R = R0 / math.sqrt(L / L0) / (1.0 if n == 2 else math.sin(math.pi / n))
    return 2.0 * math.atan2(math.sqrt(max((W - 2 * R) * (W + 2 * R), 0.0)), 2 * R)


def _resolve(base, name):
    p = Path(name)
    if not p.is_absolute() and base is not None:
        p = Path(base).parent / p
    return p


_SECTIONS = {"filament": Filament, "clamps": Clamps, "twist": Twist,
             "camera": Camera, "torque": Torque, "render": Render}
_REQUIRED_SECTIONS = ("filament", "clamps", "twist")


def scene_from_dict(raw, *, path=None):
    """Validate a TOML-shaped dictionary and return a :class:`Scene`.

    Parameters
    ----------
    raw : dict
        Tables ``filament``, ``clamps``, ``twist`` (required), ``camera``,
        ``torque``, ``render`` (optional), keyed as in ``scene.toml``.
    path : path-like, optional
        The file the dictionary came from; relative paths inside resolve
        against its folder.
    """
    if not isinstance(raw, dict):
        raise SceneError(f"a scene must be a table of sections, not {type(raw).__name__}")
    unknown = sorted(set(raw) - set(_SECTIONS))
    if unknown:
        raise SceneError(f"unknown section [{unknown[0]}]; known sections: "
                         + ", ".join(f"[{s}]" for s in _SECTIONS))
    for s in _REQUIRED_SECTIONS:
        if s not in raw:
            raise SceneError(f"the scene has no [{s}] section")
    parts = {}
    for name, cls in _SECTIONS.items():
        if name not in raw:
            continue
        base = None
        if name == "twist" and isinstance(raw[name], dict) and "angles_csv" in raw[name]:
            base = {"angles_from_csv": _read_angles(path, raw[name]["angles_csv"])}
        parts[name] = _section(cls, raw[name], name, base=base)
    return Scene(**parts, path=None if path is None else Path(path))


def _read_angles(path, name):
    """The angles of ``twist.angles_csv``: UTF-8 text (a byte-order mark is allowed),
    one angle in degrees per line, an optional header line, ``#`` comments; the
    first column of a CSV. Repeated angles are replicates; the list must not change
    direction."""
    if not isinstance(name, str):
        raise SceneError(f"twist.angles_csv = {name!r}: expected a file name")
    p = _resolve(path, name)
    text = read_text(p, what=f"twist.angles_csv = {name!r} ({p})", error=SceneError)
    angles, lines = [], []
    for i, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip().rstrip(",")
        if not line:
            continue
        try:
            value = float(line.split(",")[0])
        except ValueError:
            if not angles and i == 1:  # a header line
                continue
            raise SceneError(f"twist.angles_csv: line {i} of {p} is {line!r}, "
                             "expected an angle in degrees") from None
        if not math.isfinite(value):
            raise SceneError(f"twist.angles_csv: line {i} of {p} is {line!r}, "
                             "expected a finite angle")
        if abs(value) > LIMITS["twist.angle_deg"][1]:
            raise SceneError(f"twist.angles_csv: line {i} of {p} is {line!r}, expected "
                             f"an angle within +-{LIMITS['twist.angle_deg'][1]:g} degrees")
        angles.append(value)
        lines.append(i)
    if not angles:
        raise SceneError(f"twist.angles_csv: {p} lists no angles")
    k = _direction_change(angles)
    if k is not None:
        raise SceneError(f"twist.angles_csv: line {lines[k]} of {p} is {angles[k]!r} after "
                         f"{angles[k - 1]!r} on line {lines[k - 1]}: the twist changes "
                         "direction; expected angles that only increase or only decrease "
                         "(repeated angles are allowed)")
    return tuple(angles)


def _direction_change(angles):
    """Index of the first angle that turns back against the list's direction, or None.

    The direction is that of the first step that is not zero; repeated angles
    (replicate frames at one angle) never count as a turn.
    """
    d = np.diff(np.asarray(angles, dtype=float))
    moving = np.flatnonzero(d)
    if moving.size == 0:
        return None
    sign = np.sign(d[moving[0]])
    back = np.flatnonzero(np.sign(d) == -sign)
    return None if back.size == 0 else int(back[0]) + 1


def load_scene(path):
    """Read and validate a ``scene.toml`` file.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    scene : Scene

    Raises
    ------
    SceneError
        The file cannot be read or parsed, or a key is unknown, missing or bad;
        the message names the key and the value.
    """
    p = Path(path)
    # TOML is UTF-8; a byte-order mark (as some Windows editors write) is skipped
    text = read_text(p, what=f"scene file {p}", error=SceneError)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{p} is not valid TOML: {exc}") from None
    return scene_from_dict(raw, path=p)
