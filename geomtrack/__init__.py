"""geomtrack: measure twisted filament pairs in camera frames and compare with the model.

>>> import geomtrack
>>> scene = geomtrack.load_scene("scene.toml")                      # doctest: +SKIP
>>> result = geomtrack.measure_sequence(scene, "frames/")           # doctest: +SKIP
>>> comparison = geomtrack.compare(result, scene)                   # doctest: +SKIP
>>> geomtrack.write_report(comparison, "report/", frames="frames/")  # doctest: +SKIP
>>> geomtrack.annotate_frames(result, "frames/", "annotated/")      # doctest: +SKIP

The measuring side lives here (scene files, frame readers, segmentation,
measurement, synthetic rendering, comparison); the elasto-geometric model is
:mod:`geomtrack.model` (SI units, no I/O). Attributes other than the errors
and the scene are imported on first use, so ``import geomtrack`` stays light.
"""

import importlib
import importlib.util
import sys
from importlib.metadata import PackageNotFoundError, version as _version
from pathlib import Path

from .errors import GeomtrackError


def _source_tree_model():
    """Make ``model/`` importable as ``geomtrack.model`` when running from a checkout.

    Installed, setuptools puts ``model/`` inside the package; in a source tree
    (``python -m pytest`` from the repository puts it first on ``sys.path``) the
    folder sits beside ``geomtrack/`` instead, and is loaded under the same name.
    """
    here = Path(__file__).resolve().parent
    if (here / "model" / "__init__.py").is_file():
        return
    src = here.parent / "model" / "__init__.py"
    if not src.is_file() or "geomtrack.model" in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(
        "geomtrack.model", src, submodule_search_locations=[str(src.parent)])
    module = importlib.util.module_from_spec(spec)
    sys.modules["geomtrack.model"] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules["geomtrack.model"]
        raise


_source_tree_model()

from . import model  # noqa: E402
from .scene import Scene, SceneError, load_scene  # noqa: E402

try:
    __version__ = _version("geomtrack")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

# name -> (module, attribute or None for the module itself), imported on first use
_LAZY = {
    "open_frames": ("frames", "open_frames"),
    "measure_sequence": ("run", "measure_sequence"),
    "read_result": ("results", "read_result"),
    "write_result": ("results", "write_result"),
    "compare": ("comparison", "compare"),
    "write_report": ("report", "write_report"),
    "annotate_frames": ("annotate", "annotate_frames"),
    "synth": ("synth", None),
}

__all__ = ["load_scene", "Scene", "SceneError", "open_frames", "measure_sequence",
           "read_result", "write_result", "compare", "write_report", "annotate_frames",
           "model", "synth", "GeomtrackError"]


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module 'geomtrack' has no attribute {name!r}")
    module, attr = _LAZY[name]
    mod = importlib.import_module(f".{module}", __name__)
    value = mod if attr is None else getattr(mod, attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
