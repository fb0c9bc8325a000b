"""Draw ``docs/img/render_examples.png``: a few rendered frames of synthetic experiments.

Top row: the paper's set-up (geomtrack/data/paper.toml) at five twist angles, with
the true helix ends marked. Bottom row: one frame under each of several optics
(front lighting, inverted polarity, perspective with tilt, strong noise and blur,
JPEG, 5 px/mm).

Usage::

    python scripts/render_examples.py [--out docs/img/render_examples.png]
"""

from __future__ import annotations

import argparse
import sys
from importlib.resources import files
from pathlib import Path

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
    fig, axes = plt.subplots(2, max(len(angles), len(variants)), figsize=(13, 11),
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
    fig.suptitle("geomtrack.synth: the paper's set-up rendered (top: whole frames, true helix "
                 "ends dashed; bottom: middle of the frame at theta = 1080 deg under other optics)",
                 fontsize=10)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
