"""The ground truth of a synthetic sequence: names, per-frame values, the whole sequence."""

from __future__ import annotations

import numpy as np

from .camera import Camera, _check_scene
from .geometry import RenderError, sequence_geometry

__all__ = ["FRAME_TRUTH_KEYS", "FLAG_TRUTH_KEYS", "SEQUENCE_TRUTH_KEYS", "LOAD_TRUTH_KEYS",
           "RING_TRUTH_KEYS", "frame_truth_keys", "sequence_truth"]

#: Names of the per-frame truth values, in the order they are stored.
FRAME_TRUTH_KEYS = ("frame", "theta_deg", "contact", "L_B_mm", "R_mm", "z_top_mm",
                    "z_bottom_mm", "phase_deg", "lambda", "top_in_view", "bottom_in_view")
#: Names of the per-sequence truth values (attributes of ``/truth``).
SEQUENCE_TRUTH_KEYS = ("theta_c_deg", "px_per_mm", "axis_x_px", "axis_tilt_deg",
                       "z0_row_px", "zL_row_px", "camera", "distance_mm", "geometry",
                       "width_px", "height_px", "crop_z0_mm", "crop_z1_mm", "crop_x0_mm",
                       "crop_x1_mm", "objects")
#: Per-frame truth keys that are flags (stored as int8 0/1, like ``contact``).
FLAG_TRUTH_KEYS = ("contact", "top_in_view", "bottom_in_view")
#: Per-frame truth keys added in load mode (``[clamps] load_N``): the clamp distance
#: of the frame (the sliding clamp's face, mm from the fixed clamp's) and the
#: contraction, the untwisted distance under the load minus it (mm).
LOAD_TRUTH_KEYS = ("L_mm", "contraction_mm")
#: Per-frame truth key added for a ring of 3 to 6 filaments: the helix radius
#: r = R/sin(pi/n), mm (0 before contact).
RING_TRUTH_KEYS = ("helix_radius_mm",)


def frame_truth_keys(scene):
    """The per-frame truth keys of a scene, in the order they are stored:
    :data:`FRAME_TRUTH_KEYS`, then :data:`LOAD_TRUTH_KEYS` in load mode and
    :data:`RING_TRUTH_KEYS` for a ring (a pair at fixed distance: exactly
    FRAME_TRUTH_KEYS)."""
    keys = FRAME_TRUTH_KEYS
    if getattr(scene.clamps, "load_N", None) is not None:
        keys = keys + LOAD_TRUTH_KEYS
    if getattr(scene.filament, "count", 2) != 2:
        keys = keys + RING_TRUTH_KEYS
    return keys


def _in_view_truth(g, v):
    """``top_in_view``, ``bottom_in_view``: is each helix end's axis point in the image?

    Before contact both refer to the point where the helix will start, the middle
    z = L/2 of the axis.
    """
    zt, zb = (g.z_top_mm, g.z_bottom_mm) if g.contact else (g.L_mm / 2, g.L_mm / 2)
    return {"top_in_view": int(v.in_view(zt)), "bottom_in_view": int(v.in_view(zb))}


def _frame_truth(g, index, v, scene, tc_deg, used):
    out = g.truth(index)
    out.update(_in_view_truth(g, v))
    out.update(v.truth())
    out["theta_c_deg"] = float(tc_deg)
    out["geometry"] = used
    return out


def sequence_truth(scene):
    """The truth of the whole sequence, without rendering.

    Returns
    -------
    truth : dict
        Per-frame keys (:func:`frame_truth_keys`) map to (N,) arrays, one entry
        per angle of ``scene.angles_deg()``; sequence keys
        (:data:`SEQUENCE_TRUTH_KEYS`) map to scalars (or strings).
    """
    r = _check_scene(scene)
    try:
        angles = scene.angles_deg()
    except ValueError as exc:
        raise RenderError(f"cannot render the sequence: {exc}") from None
    frames, tc, used = sequence_geometry(scene, angles, geometry=r.geometry)
    v = Camera.from_scene(scene)
    rows = [{**g.truth(i), **_in_view_truth(g, v)} for i, g in enumerate(frames)]
    out = {k: np.array([row[k] for row in rows]) for k in frame_truth_keys(scene)}
    out["frame"] = out["frame"].astype(np.int64)
    for k in FLAG_TRUTH_KEYS:
        out[k] = out[k].astype(np.int8)
    out.update(v.truth())
    out["theta_c_deg"] = float(tc)
    out["geometry"] = used
    return out
