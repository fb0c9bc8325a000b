"""Read and validate ``scene.toml``, the description of one experiment.

The format is the contract of ``shared/SCENE.md``: lengths in mm, modulus in MPa,
angles in degrees. Everything is validated here, once, and a bad file raises
:class:`SceneError` naming the key, the value and what was expected. The model
speaks SI; :meth:`Scene.pair` is the one place where units are converted.

A synthetic scene adds a ``[render]`` section (see :class:`Render`), read by
:mod:`geomtrack.synth`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from .errors import GeomtrackError

__all__ = ["SceneError", "Scene", "Filament", "Clamps", "Twist", "Camera",
           "Torque", "Render", "load_scene", "scene_from_dict"]


class SceneError(GeomtrackError, ValueError):
    """A scene file (or dictionary) that does not describe a valid experiment."""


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
        return float(value)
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


@dataclass(frozen=True)
class Filament:
    """``[filament]``: relaxed radius R0 (mm), relaxed length L0 (mm), modulus mu (MPa)."""
    radius_mm: float = _f(float, check=_positive)
    relaxed_length_mm: float = _f(float, check=_positive)
    shear_modulus_MPa: float = _f(float, check=_positive)


@dataclass(frozen=True)
class Clamps:
    """``[clamps]``: centre-to-centre separation W (mm) and clamp distance L (mm)."""
    separation_mm: float = _f(float, check=_positive)
    distance_mm: float = _f(float, check=_positive)


@dataclass(frozen=True)
class Twist:
    """``[twist]``: the twist angle of every frame.

    Either ``start_deg`` (default 0) and ``step_deg``, or ``angles_csv`` (one
    angle in degrees per line). ``count`` is the number of frames: required to
    render, optional to measure (where a mismatch with the frames is an error).
    """
    start_deg: float = _f(float, 0.0, _finite)
    step_deg: float | None = _f(float, None, lambda k, v: (math.isfinite(v) and v != 0) or _raise(
        f"{k} = {v!r}: expected a finite, non-zero angle step"))
    angles_csv: str | None = _f(str, None)
    count: int | None = _f(int, None, lambda k, v: v >= 1 or _raise(
        f"{k} = {v!r}: expected a whole number >= 1"))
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
        return self.start_deg + self.step_deg * np.arange(n, dtype=float)


def _raise(message):
    raise SceneError(message)


@dataclass(frozen=True)
class Camera:
    """``[camera]``: the image scale ``px_per_mm``; without it the pipeline calibrates."""
    px_per_mm: float | None = _f(float, None, _positive)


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
    ``objects`` in the margins; a crop window (``crop_z_mm``, ``crop_x_mm``).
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

    def __post_init__(self):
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
        R0 = self.filament.radius_mm
        L0 = self.filament.relaxed_length_mm
        L = self.clamps.distance_mm
        W = self.clamps.separation_mm
        if L < L0:
            raise SceneError(f"clamps.distance_mm = {L!r} is below "
                             f"filament.relaxed_length_mm = {L0!r}: expected L >= L0 "
                             "(the filaments cannot be compressed)")
        d = 2 * R0 / math.sqrt(L / L0)
        if W < d:
            raise SceneError(f"clamps.separation_mm = {W!r} is below the stretched filament "
                             f"diameter 2 R0/sqrt(L/L0) = {d:.6g} mm: the filaments would "
                             "overlap before any twist")
        tw = self.twist
        if tw.angles_csv is not None and tw.step_deg is not None:
            raise SceneError("[twist] gives both step_deg and angles_csv: expected one of them")
        if tw.angles_csv is None and tw.step_deg is None:
            raise SceneError("[twist] is missing the required key 'step_deg' "
                             "(or 'angles_csv')")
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

    def pair(self):
        """The filament pair in SI units, as :class:`model.FilamentPair`."""
        from geomtrack.model import FilamentPair

        mm = 1e-3
        return FilamentPair(R0=self.filament.radius_mm * mm,
                            L0=self.filament.relaxed_length_mm * mm,
                            L=self.clamps.distance_mm * mm,
                            W=self.clamps.separation_mm * mm,
                            mu=self.filament.shear_modulus_MPa * 1e6)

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
    if not isinstance(name, str):
        raise SceneError(f"twist.angles_csv = {name!r}: expected a file name")
    p = _resolve(path, name)
    try:
        text = p.read_text()
    except OSError as exc:
        raise SceneError(f"twist.angles_csv = {name!r}: cannot read {p}: {exc.strerror}") \
            from None
    angles = []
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
        angles.append(value)
    if not angles:
        raise SceneError(f"twist.angles_csv: {p} lists no angles")
    return tuple(angles)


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
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read scene file {p}: {exc.strerror}") from None
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{p} is not valid TOML: {exc}") from None
    return scene_from_dict(raw, path=p)
