"""Wrong-type arguments of the public entry points are TypeErrors naming the argument.

The project's rule (the model's style): an argument of the wrong type raises
``TypeError("<name> is a <type>: expected ...")``, never an AttributeError or a
ValueError from deep inside, nor the error kept for a bad value (MeasureError,
RenderError). A str where a Scene is expected is a type error; so are a str,
bytes, None or a bool where a number is expected. A bad frame is not an
argument of the wrong type: ``measure_frame`` reports it in its row.
"""

import warnings

import numpy as np
import pytest

from geomtrack import synth
from geomtrack.measure import measure_frame
from geomtrack.scene import scene_from_dict
from geomtrack.view import find_view

from conftest import short_pair_raw

#: Values that are not a number where a float is expected.
NOT_NUMBERS = ["a", b"1", None, True]
#: Values that are not a Scene (a scene's path or dictionary is not one either).
NOT_SCENES = ["scene.toml", None, {"clamps": {}}]


@pytest.fixture(scope="module")
def frame():
    """A small scene, its first frame and the view found on it."""
    sc = scene_from_dict(short_pair_raw(W=12.0, count=3, px_per_mm=10.0,
                                        render=dict(px_per_mm=10.0, blur_px=0.8, seed=3)))
    img, _ = synth.render_frame(sc, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(img, sc)
    return sc, img, view


@pytest.mark.parametrize("theta", NOT_NUMBERS, ids=repr)
def test_measure_frame_refuses_an_angle_that_is_not_a_number(frame, theta):
    sc, img, view = frame
    with pytest.raises(TypeError, match="^theta_deg is a "):
        measure_frame(img, view, sc, theta)


@pytest.mark.parametrize("scene", NOT_SCENES, ids=repr)
def test_measure_frame_refuses_a_scene_that_is_not_a_scene(frame, scene):
    _, img, view = frame
    with pytest.raises(TypeError, match="^scene is a "):
        measure_frame(img, view, scene, 0.0)


@pytest.mark.parametrize("view", ["view", None, {"px_per_mm": 10.0}], ids=repr)
def test_measure_frame_refuses_a_view_that_is_not_a_view(frame, view):
    sc, img, _ = frame
    with pytest.raises(TypeError, match="^view is a "):
        measure_frame(img, view, sc, 0.0)


@pytest.mark.parametrize("scene", NOT_SCENES, ids=repr)
def test_find_view_refuses_a_scene_that_is_not_a_scene(frame, scene):
    _, img, _ = frame
    with pytest.raises(TypeError, match="^scene is a "):
        find_view(img, scene)


@pytest.mark.parametrize("px_per_mm", ["10", b"10", True], ids=repr)
def test_find_view_refuses_a_scale_that_is_not_a_number(frame, px_per_mm):
    sc, img, _ = frame
    with pytest.raises(TypeError, match="^px_per_mm is a "):
        find_view(img, sc, px_per_mm=px_per_mm)


@pytest.mark.parametrize("render", [
    lambda scene: synth.render_frame(scene, 0.0),
    lambda scene: synth.label_frame(scene, 0.0),
    lambda scene: next(synth.render_sequence(scene)),
], ids=["render_frame", "label_frame", "render_sequence"])
@pytest.mark.parametrize("scene", NOT_SCENES, ids=repr)
def test_rendering_refuses_a_scene_that_is_not_a_scene(render, scene):
    with pytest.raises(TypeError, match="^scene is a "):
        render(scene)


@pytest.mark.parametrize("render", [synth.render_frame, synth.label_frame],
                         ids=["render_frame", "label_frame"])
@pytest.mark.parametrize("theta", NOT_NUMBERS, ids=repr)
def test_rendering_refuses_an_angle_that_is_not_a_number(frame, render, theta):
    sc, _, _ = frame
    with pytest.raises(TypeError, match="^theta_deg is a "):
        render(sc, theta)
