"""The camera's tone curve: what a pixel value says about the light that made it.

A blurred edge is a step in *light*: the optics add light, so a point-symmetric
PSF makes the edge's profile point-symmetric about its half-level in linear
values, and that is where the half-level crossing finds the edge exactly. Most
cameras do not write light: their 8-bit files (JPEG, PNG, video) are encoded with
the sRGB tone curve (IEC 61966-2-1), roughly value = light^(1/2.2). In encoded
values a dark filament on a light backdrop then looks narrower by about 0.4 of
the blur sigma on each side (at the contrast of a backlit silhouette), and a
bright one on a dark backdrop wider. Machine-vision cameras with gamma off and
16-bit scientific cameras write linear values.

``[camera] tone`` says which the frames are (``docs/scene_format.md``):
``"linear"`` (the values are proportional to light) or ``"srgb"`` (decoded
with :func:`decode` before anything is measured). Left out (``"auto"``, the
default), :func:`resolve` takes it from the frames' type, as image files
conventionally mean it: 8-bit frames are sRGB-encoded (the PNG and JPEG
conventions, and what cameras write), 16-bit and floating-point ones linear.
The renderer applies :func:`encode` with the same key and the same rule, so a
scene renders what its camera writes.
"""

from __future__ import annotations

import functools

import numpy as np

from .errors import GeomtrackError

__all__ = ["AUTO", "TONES", "decode", "encode", "resolve"]

#: The tone curves a frame can be written with.
TONES = ("linear", "srgb")
#: ``camera.tone`` left out: the curve follows from the frames' type (:func:`resolve`).
AUTO = "auto"

# IEC 61966-2-1: the linear toe below 0.0031308 (light) / 0.04045 (encoded)
_TOE_LIGHT, _TOE_CODE, _SLOPE, _GAMMA, _OFFSET = 0.0031308, 0.04045, 12.92, 2.4, 0.055


class ToneError(GeomtrackError, ValueError):
    """An unknown tone curve."""


def _check(tone):
    if tone not in TONES:
        raise ToneError(f"tone = {tone!r}: expected one of {', '.join(map(repr, TONES))}")


def resolve(tone, dtype):
    """The tone curve of frames of ``dtype`` whose camera's ``tone`` is as stated.

    Parameters
    ----------
    tone : {"auto", "linear", "srgb"}
    dtype : numpy dtype (or anything :class:`numpy.dtype` takes)
        The frames' type, as read from the file.

    Returns
    -------
    str
        ``tone`` itself where stated; for ``"auto"``, ``"srgb"`` for 8-bit
        frames (an 8-bit PNG, JPEG or video frame is sRGB-encoded unless it says
        otherwise) and ``"linear"`` for any other type (16-bit scientific
        cameras and floating-point stacks hold light).
    """
    if tone != AUTO:
        _check(tone)
        return tone
    return "srgb" if np.dtype(dtype) == np.uint8 else "linear"


def _unit(frame):
    """Integer frames to float32 in [0, 1] by their dtype's range; floats as they are."""
    a = np.asarray(frame)
    if a.dtype.kind in "iu":
        return a.astype(np.float32) * np.float32(1 / np.iinfo(a.dtype).max)
    return a.astype(np.float32, copy=False)


def decode(frame, tone):
    """Pixel values to light.

    Parameters
    ----------
    frame : ndarray, any shape
        Integer levels (scaled by their dtype's full range) or floats in [0, 1].
    tone : {"linear", "srgb"}

    Returns
    -------
    light : ndarray
        ``frame`` itself for ``"linear"`` (not copied, dtype kept); for
        ``"srgb"`` float32 in [0, 1], proportional to the light (the inverse of
        the sRGB curve, channel by channel).
    """
    _check(tone)
    if tone == "linear":
        return np.asarray(frame)
    a = np.asarray(frame)
    if a.dtype in (np.uint8, np.uint16):
        # every level's light once, then a lookup: the same values, bit for bit,
        # at an eighth of the time on a 9.6-megapixel colour frame
        return _levels_to_light(a.dtype.str)[a]
    return _srgb_to_light(_unit(a))


def _srgb_to_light(v):
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= _TOE_CODE, v / _SLOPE,
                    ((v + _OFFSET) / (1 + _OFFSET)) ** _GAMMA).astype(np.float32)


@functools.lru_cache(maxsize=None)
def _levels_to_light(dtype):
    """The light (float32) of every level of an unsigned integer dtype, sRGB-decoded."""
    levels = np.arange(np.iinfo(dtype).max + 1, dtype=dtype)
    table = _srgb_to_light(_unit(levels))
    table.flags.writeable = False
    return table


def encode(light, tone):
    """Light in [0, 1] to the camera's values in [0, 1] (float64), before quantisation.

    Parameters
    ----------
    light : ndarray
    tone : {"linear", "srgb"}
    """
    _check(tone)
    x = np.asarray(light, dtype=np.float64)
    if tone == "linear":
        return x
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= _TOE_LIGHT, _SLOPE * x,
                    (1 + _OFFSET) * np.power(x, 1 / _GAMMA) - _OFFSET)
