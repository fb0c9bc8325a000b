"""Draw ``docs/img/render_examples.png``: a few rendered frames of synthetic experiments.

Top row: the paper's set-up (geomtrack/data/paper.toml) at five twist angles, with
the true helix ends marked. Middle row: one frame under each of several optics
(front lighting, inverted polarity, perspective with tilt, strong noise and blur,
JPEG, 5 px/mm). Bottom row: appearances of a lab camera (bright glossy filaments
on a dark backdrop, colour albedo, a textured backdrop with a ruler, a cable and a
label, a low lamp from the right, a cropped close-up, nearly touching filaments).

Usage::

    python scripts/render_examples.py [--out docs/img/render_examples.png]
"""

from __future__ import annotations

import argparse
import sys
from importlib.resources import files
from pathlib import Path

# This tree's geomtrack, not an installed one.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np


def _grey(img):
    img = np.asarray(img, dtype=float)
    if img.ndim == 3:
        img = img @ np.array([0.299, 0.587, 0.114])
    return img


def main(argv=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from geomtrack import synth
    from geomtrack.scene import load_scene

    root = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(root / "docs" / "img" / "render_examples.png"))
    args = ap.parse_args(argv)

    paper = load_scene(files("geomtrack") / "data" / "paper.toml")
    angles = (0.0, 150.0, 360.0, 1080.0, 1800.0)
    variants = [
        ("front lit", dict(render_lighting="front", render_background="gradient")),
        ("polarity bright", dict(render_polarity="bright", render_background="vignetting")),
        ("pinhole 300 mm, tilt 3 deg", dict(render_camera="perspective",
                                               render_distance_mm=300.0,
                                               render_axis_tilt_deg=3.0)),
        ("noise + blur", dict(render_photons=300.0, render_read_noise=0.01,
                              render_blur_px=2.5)),
        ("JPEG q=30", dict(render_jpeg_quality=30, render_background="texture")),
        ("5 px/mm", dict(render_px_per_mm=5.0, render_blur_px=0.6)),
    ]
    looks = [
        ("bright, glossy", dict(render_lighting="front", render_polarity="bright",
                                render_contrast=0.85, render_specular=0.35,
                                render_specular_exponent=60.0)),
        ("colour albedo", dict(render_lighting="front", render_channels=3,
                               render_filament_rgb=(0.55, 0.08, 0.06),
                               render_background_rgb=(0.93, 0.91, 0.86),
                               render_specular=0.03)),
        ("texture + objects", dict(render_lighting="front", render_background="texture",
                                   render_texture_rms=0.1, render_texture_on="backdrop",
                                   render_objects=("ruler", "cable", "label"))),
        ("lamp right, 25 deg", dict(render_lighting="front", render_light_azimuth_deg=90.0,
                                    render_light_elevation_deg=25.0)),
        ("crop z 66-106 mm", dict(render_crop_z_mm=(66.0, 106.0),
                                  render_crop_x_mm=(-12.0, 12.0), render_px_per_mm=25.0)),
        ("W = 1.08 D", dict(clamps=paper.clamps.__class__(
            separation_mm=1.08 * 2 * paper.filament.radius_mm
            / (paper.clamps.distance_mm / paper.filament.relaxed_length_mm) ** 0.5,
            distance_mm=paper.clamps.distance_mm), render_lighting="front")),
    ]
    fig, axes = plt.subplots(3, max(len(angles), len(variants), len(looks)), figsize=(13, 16),
                             gridspec_kw={"hspace": 0.12, "wspace": 0.05})
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, theta in zip(axes[0], angles):
        img, t = synth.render_frame(paper, theta)
        ax.imshow(_grey(img), cmap="gray", vmin=0, vmax=255, interpolation="antialiased")
        if t["contact"]:
            for z in (t["z_top_mm"], t["z_bottom_mm"]):
                row = t["z0_row_px"] + z * t["px_per_mm"]
                ax.axhline(row, color="tab:red", lw=0.6, ls="--")
        ax.set_title(f"theta = {theta:g} deg\nL_B = {t['L_B_mm']:.1f} mm", fontsize=9)
    for ax, (label, over) in zip(axes[1], variants):
        sc = paper.replace(**over)
        img, t = synth.render_frame(sc, 1080.0, index=1)
        g = _grey(img)
        top = 255.0 if img.dtype == np.uint8 else 65535.0
        # The middle of the pair, where the helix is.
        h = g.shape[0]
        ax.imshow(g[int(0.3 * h):int(0.7 * h)], cmap="gray", vmin=0, vmax=top,
                  interpolation="antialiased")
        ax.set_title(label, fontsize=9)
    for ax, (label, over) in zip(axes[2], looks):
        sc = paper.replace(**over)
        theta = 120.0 if label.startswith("W =") else 1080.0
        img, t = synth.render_frame(sc, theta, index=1)
        h = img.shape[0]
        # The middle of the pair, or the whole close-up.
        part = img if np.isfinite(t["crop_z0_mm"]) else img[int(0.3 * h):int(0.7 * h)]
        if img.ndim == 3:
            ax.imshow(part, interpolation="antialiased")
        else:
            ax.imshow(part, cmap="gray", vmin=0, vmax=255, interpolation="antialiased")
        ax.set_title(f"{label}\ntheta = {theta:g} deg", fontsize=9)
    fig.suptitle("geomtrack.synth: the paper's set-up rendered (top: whole frames, true helix "
                 "ends dashed; middle: middle of the frame at theta = 1080 deg under other "
                 "optics; bottom: other appearances)", fontsize=10)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
