"""Benchmark the renderer: seconds per frame for a few sizes and options.

Each case renders the paper's set-up (geomtrack/data/paper.toml) at the twist
angles 0, 360, 1080 and 1800 degrees and reports the median time per frame (with
and without solving the model for that angle), the megapixels, and the ratio of the
drawing time to a baseline measured in the same process (drawing one standard
normal per pixel of the same image with numpy), so that a loaded machine can be
told from a slow renderer.

Usage::

    python scripts/bench_render.py [--repeat 3] [--only TEXT]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from importlib.resources import files
from pathlib import Path

import numpy as np

# This tree's geomtrack, not an installed one.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _baseline(h, w, repeat):
    rng = np.random.default_rng(0)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        rng.standard_normal((h, w))
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None):
    from geomtrack import synth
    from geomtrack.scene import load_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", metavar="TEXT", help="only the cases whose label contains TEXT")
    args = ap.parse_args(argv)

    paper = load_scene(files("geomtrack") / "data" / "paper.toml")
    # The scale at which the paper's frame is one megapixel.
    v = synth.Camera.from_scene(paper)
    ppm_1mp = paper.true_px_per_mm * math.sqrt(1e6 / (v.width_px * v.height_px))
    one = paper.replace(render_px_per_mm=ppm_1mp)
    cases = [
        ("1 MP, backlit, supersample 3 (default)", one),
        ("1 MP, supersample 1", one.replace(render_supersample=1)),
        ("1 MP, supersample 6", one.replace(render_supersample=6)),
        ("1 MP, front lit", one.replace(render_lighting="front")),
        ("1 MP, perspective 800 mm + tilt 3 deg", one.replace(
            render_camera="perspective", render_distance_mm=800.0, render_axis_tilt_deg=3.0)),
        ("1 MP, noise + JPEG q=80", one.replace(render_photons=500.0, render_jpeg_quality=80)),
        ("1 MP, 16 bit, 3 channels", one.replace(render_bit_depth=16, render_channels=3)),
        ("1 MP, front lit, colour albedo", one.replace(
            render_lighting="front", render_channels=3, render_filament_rgb=(0.55, 0.08, 0.06),
            render_background_rgb=(0.93, 0.91, 0.86))),
        ("1 MP+, texture on backdrop + objects", one.replace(
            render_lighting="front", render_background="texture", render_texture_rms=0.1,
            render_texture_on="backdrop", render_objects=("ruler", "cable", "label"))),
        ("close-up crop, 40 mm at 25 px/mm", paper.replace(
            render_px_per_mm=25.0, render_crop_z_mm=(66.0, 106.0),
            render_crop_x_mm=(-12.0, 12.0))),
        ("paper at 15 px/mm", paper),
        ("paper at 5 px/mm", paper.replace(render_px_per_mm=5.0)),
    ]
    angles = (0.0, 360.0, 1080.0, 1800.0)
    synth.render_frame(one, 1080.0)  # imports and caches out of the timing
    print("s/frame: render_frame(scene, theta) with model.solve for the one angle;")
    print("drawn: the same frame with L_B and R given (what render_sequence does per frame,")
    print("after one vectorised model.solve for the whole sequence).")
    print(f"{'case':42s} {'size':>11s} {'MP':>5s} {'s/frame':>8s} {'drawn':>7s} "
          f"{'drawn/MP':>8s} {'x baseline':>10s}")
    for label, sc in cases:
        if args.only and args.only not in label:
            continue
        vw = synth.Camera.from_scene(sc)
        h, w = vw.height_px, vw.width_px
        geo = synth.sequence_geometry(sc, angles)[0]
        per, drawn = [], []
        for _ in range(args.repeat):
            for th, g in zip(angles, geo):
                t = time.perf_counter()
                synth.render_frame(sc, th)
                t1 = time.perf_counter()
                synth.render_frame(sc, th, L_B_mm=g.L_B_mm, R_mm=g.R_mm)
                t2 = time.perf_counter()
                per.append(t1 - t)
                drawn.append(t2 - t1)
        med, dmed = statistics.median(per), statistics.median(drawn)
        base = _baseline(h, w, args.repeat)
        mp = h * w / 1e6
        print(f"{label:42s} {h:5d}x{w:<5d} {mp:5.2f} {med:8.3f} {dmed:7.3f} {dmed / mp:8.3f} "
              f"{dmed / base:10.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
