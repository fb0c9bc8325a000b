"""Synthetic experiments: rendered twisted filament pairs with exact ground truth.

In the spirit of :mod:`trackpy.artificial`, this package draws camera frames of a
twisted pair whose geometry is known exactly, so that the measurement can be
checked against the truth it is supposed to recover.

Notation and frame of reference (lengths in mm, angles in degrees at the
interface, radians inside):

* The fixed clamp is the plane z = 0, the turned clamp the plane z = L, the twist
  axis is the z axis. At theta = 0 filament 1 is clamped at (x, y) = (+W/2, 0),
  filament 2 at (-W/2, 0). Filament 1 is held at polar angle 0 at the fixed clamp
  and theta at the turned clamp; filament 2 is filament 1 turned by pi about z.
* Before contact (theta < theta_c) the filaments are straight, clamp to clamp.
  After contact the middle is a double helix of radius R and axial length L_B over
  z in [L_T/2, L_T/2 + L_B] (L_T = L - L_B), along which the polar angle of
  filament 1 runs linearly from theta_c/2 to theta - theta_c/2; straight segments,
  tangent to the circle of radius R in the xy projection, join it to the clamps
  (eqs. (thetac), (LTs), (LBs) of the paper).
* The camera looks along +y. The fixed clamp is at the top of the image, z grows
  downwards, and the view is not mirrored: world +x points to the image's *left*
  (so at theta = 0 filament 1 is the left band). Pixel centres are at integer
  coordinates (column, row) = array indices.

The filaments are drawn as tubes of radius R by ray casting against a chain of
capsules (the set of points within R of a finely sampled polyline), with a
z-buffer for mutual occlusion and the true surface normal at the hit for shading.

Modules: :mod:`~geomtrack.synth.geometry` (centre lines, the shape of a sequence),
:mod:`~geomtrack.synth.camera` (the synthetic :class:`Camera`),
:mod:`~geomtrack.synth.raycast` (capsule chains, occlusion, anti-aliasing),
:mod:`~geomtrack.synth.optics` (shading, backdrop and objects, PSF, noise,
quantisation, JPEG), :mod:`~geomtrack.synth.render` (frames, segmentation,
sequences), :mod:`~geomtrack.synth.truth` (ground truth),
:mod:`~geomtrack.synth.stacks` (HDF5, PNG and TIFF stacks, parallel rendering),
:mod:`~geomtrack.synth.torque` (torque records) and
:mod:`~geomtrack.synth.fixtures` (the rendered fixture set: names, scenes, writer).
"""

from __future__ import annotations

from . import fixtures
from .camera import Camera
from .geometry import (FrameGeometry, RenderError, centerlines, frame_geometry,
                       sequence_geometry)
from .optics import AMBIENT, FRONT_LIGHT, SHININESS, SPECULAR, light_direction
from .render import label_frame, render_frame, render_sequence
from .stacks import FORMATS, StackError, read_truth, truth_paths, write_stack
from .torque import torque_record, write_torque_csv
from .truth import (FLAG_TRUTH_KEYS, FRAME_TRUTH_KEYS, LOAD_TRUTH_KEYS, RING_TRUTH_KEYS,
                    SEQUENCE_TRUTH_KEYS, frame_truth_keys, sequence_truth)

__all__ = ["RenderError", "FrameGeometry", "Camera", "FRAME_TRUTH_KEYS", "FLAG_TRUTH_KEYS",
           "SEQUENCE_TRUTH_KEYS", "LOAD_TRUTH_KEYS", "RING_TRUTH_KEYS", "frame_truth_keys",
           "FRONT_LIGHT", "AMBIENT", "SPECULAR", "SHININESS",
           "light_direction", "frame_geometry", "sequence_geometry", "centerlines",
           "render_frame", "label_frame", "render_sequence", "sequence_truth",
           "torque_record", "write_torque_csv", "StackError", "FORMATS", "write_stack",
           "read_truth", "truth_paths", "fixtures"]
