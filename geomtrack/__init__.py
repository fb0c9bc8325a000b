"""geomtrack: measure twisted filament pairs in camera frames and compare with the model.

The measuring side lives here (scene files, frame readers, segmentation,
measurement, synthetic rendering, comparison); the elasto-geometric model is
the separate package :mod:`model`.
"""

from importlib.metadata import PackageNotFoundError, version as _version

from .scene import Scene, SceneError, load_scene

try:
    __version__ = _version("geomtrack")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = ["Scene", "SceneError", "load_scene", "__version__"]
