"""How the measurement holds when the frames are not as the first frame left them.

The view (axis, clamp faces, scale, polarity, levels) is found once, on the
first frame. A real run of a few thousand frames is not that kind: the camera
sinks on its tripod or is knocked, a lamp on the mains flickers, the camera is
mounted turned or upside down, the axis is tilted in the frame. This takes
stored fixtures and alters their frames as such a run would (no re-rendering:
the same pixels, moved, scaled or turned), renders the paper's set-up with its
axis tilted by 15 degrees, and measures each with ``geomtrack.measure_sequence``
(no option) against the fixtures' truth.

Alterations (the first frame is left as it is unless said otherwise; a drift
grows linearly from 0 at the first frame to its full size at the last):

- ``sinks 6 px``: the camera moves 6 px down the rows over the run;
- ``moves 3, -8 px, rolls 0.3 deg``: 3 px across, 8 px up and a roll of 0.3
  degrees about the frame's centre over the run;
- ``flicker``: every frame's exposure scaled by 1 +- 25 % and offset by +- 3 %
  of full scale (uniform, seed 0), clipped to the frame's range;
- ``turned 5 deg``: every frame, the first included, rolled by 5 degrees (the
  border replicated);
- ``upside down``: every frame flipped top to bottom (the fixed clamp at the
  bottom, outside the scene's contract: what is seen is reported as such).

Usage::

    python scripts/robustness.py [--out docs/robustness.md]

Targets as for the fixtures: median |L_B error| <= 0.3 mm and max <= 1 mm
(frames in contact measured ``ok``), median |R error| <= 1 %, |theta_c error|
<= 0.5 deg at steps <= 2 deg, else <= max(1 deg, step / 4).
"""

from __future__ import annotations

import argparse
import collections
import datetime as _dt
import math
import sys
import time
import warnings
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import geomtrack  # noqa: E402
from geomtrack import synth  # noqa: E402
from geomtrack.frames import open_frames  # noqa: E402
from geomtrack.scene import load_scene  # noqa: E402
from validate_measure import TARGETS, theta_c_target  # noqa: E402

FIXTURES = ("paper_coarse", "front_lit", "front_bright", "load_short")


def _moved(a, k, n, *, dx=0.0, dy=0.0, roll=0.0, first=False):
    """Frame ``a`` (index k of n) moved by the share k / (n - 1) of a drift, or by
    all of it in every frame (``first``)."""
    s = 1.0 if first else k / max(n - 1, 1)
    if s == 0:
        return a
    h, w = a.shape[:2]
    m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), roll * s, 1.0)
    m[0, 2] += dx * s
    m[1, 2] += dy * s
    return cv2.warpAffine(a, m, (w, h), flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REPLICATE)


def _flicker(frames):
    rng = np.random.default_rng(0)
    out = [frames[0]]
    for a in frames[1:]:
        top = float(np.iinfo(a.dtype).max) if a.dtype.kind in "iu" else 1.0
        g, o = 1 + 0.25 * rng.uniform(-1, 1), 0.03 * top * rng.uniform(-1, 1)
        out.append(np.clip(a.astype(np.float64) * g + o, 0, top).astype(a.dtype))
    return out


ALTERATIONS = {
    "as stored": lambda f: f,
    "sinks 6 px": lambda f: [_moved(a, k, len(f), dy=6.0) for k, a in enumerate(f)],
    "moves 3, -8 px, rolls 0.3 deg": lambda f: [
        _moved(a, k, len(f), dx=3.0, dy=-8.0, roll=0.3) for k, a in enumerate(f)],
    "flicker": _flicker,
    "turned 5 deg": lambda f: [_moved(a, k, len(f), roll=5.0, first=True)
                               for k, a in enumerate(f)],
    "upside down": lambda f: [np.ascontiguousarray(a[::-1]) for a in f],
}

#: Rendered with the axis tilted: the paper's set-up at 8 px/mm, 25 frames in
#: 30-degree steps, back-lit and front-lit bright filaments on a mottled backdrop.
TILTED = {
    "paper, axis tilted 15 deg, back-lit": dict(),
    "paper, axis tilted 15 deg, front-lit bright": dict(
        render_lighting="front", render_polarity="bright", render_background="texture",
        render_texture_rms=0.08),
}


def measure(scene, frames, truth):
    """One row of the table: the figures and the reasons frames are not ``ok``."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = geomtrack.measure_sequence(scene, frames, workers=1, progress=False)
        except geomtrack.GeomtrackError as exc:
            return dict(refused=str(exc), seconds=time.perf_counter() - t0)
    st = np.asarray(res.status).astype(str)
    contact = np.asarray(truth["contact"], bool)
    okc = contact & (st == "ok")
    dL = np.abs(res.L_B_mm - truth["L_B_mm"])[okc]
    dR = np.abs(res.R_mm / truth["R_mm"] - 1)[okc] * 100
    angles = scene.angles_deg(len(st))
    step = float(np.median(np.diff(angles))) if len(angles) > 1 else math.nan
    dth = abs(res.theta_c_deg - truth["theta_c_deg"])
    reasons = collections.Counter(s.split(";")[0][:70] for s in st if s != "ok")
    missed = []
    if not dL.size or np.median(dL) > TARGETS["LB_med_mm"]:
        missed.append("L_B median")
    if not dL.size or dL.max() > TARGETS["LB_max_mm"]:
        missed.append("L_B max")
    if not dR.size or np.median(dR) > TARGETS["R_med_pct"]:
        missed.append("R median")
    if not dth <= theta_c_target(step):
        missed.append("theta_c")
    return dict(n=len(st), ok=int((st == "ok").sum()),
                LB_med=float(np.median(dL)) if dL.size else math.nan,
                LB_max=float(dL.max()) if dL.size else math.nan,
                R_med=float(np.median(dR)) if dR.size else math.nan,
                dth=float(dth), target=theta_c_target(step), missed=missed,
                reasons=reasons.most_common(2), seconds=time.perf_counter() - t0)


def _fmt(x, spec):
    return "n/a" if not math.isfinite(x) else format(x, spec)


def row_text(case, how, r):
    if "refused" in r:
        return f"| {case} | {how} | refused: {r['refused'][:120]} | | | | | |"
    why = "; ".join(f"{k}: {v}" for k, v in r["reasons"]) or "-"
    return (f"| {case} | {how} | {r['ok']} of {r['n']} | {_fmt(r['LB_med'], '.3f')} / "
            f"{_fmt(r['LB_max'], '.3f')} | {_fmt(r['R_med'], '.2f')} | "
            f"{_fmt(r['dth'], '.2f')} ({r['target']:g}) | "
            f"{', '.join(r['missed']) or 'none'} | {why} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "robustness.md"))
    args = ap.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    rows = []
    for name in FIXTURES:
        d = ROOT / "fixtures" / name
        scene = load_scene(d / "scene.toml")
        src = open_frames(f"{d / 'stack.h5'}:/frames")
        frames = [src[i] for i in range(len(src))]
        truth = synth.read_truth(d / "stack.h5")
        for how, alter in ALTERATIONS.items():
            r = measure(scene, alter(frames), truth)
            rows.append(row_text(name, how, r))
            print(rows[-1], flush=True)
    base = load_scene(ROOT / "geomtrack" / "data" / "paper.toml")
    for how, extra in TILTED.items():
        sc = base.replace(render_px_per_mm=8.0, camera_px_per_mm=8.0, render_axis_tilt_deg=15.0,
                          twist_start_deg=0.0, twist_step_deg=30.0, twist_count=25, **extra)
        frames, recs = [], []
        for img, t in synth.render_sequence(sc):
            frames.append(img)
            recs.append(t)
        truth = {k: np.array([t[k] for t in recs]) for k in ("contact", "L_B_mm", "R_mm")}
        truth["theta_c_deg"] = float(recs[0]["theta_c_deg"])
        r = measure(sc, frames, truth)
        rows.append(row_text("paper (rendered)", how.split(", ", 1)[1], r))
        print(rows[-1], flush=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    when = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    head = ("| case | frames | ok | median / max \\|dL_B\\| mm | median \\|dR\\| % | "
            "\\|dtheta_c\\| deg (target) | targets missed | why not ok (most frequent) |\n"
            "|---|---|---|---|---|---|---|---|")
    doc = __doc__.split("Usage::")[0].strip()
    text = (f"# Robustness: frames that moved, flickered or turned\n\n"
            f"*`python scripts/robustness.py`, run {when}, {wall:.0f} s wall time "
            f"({cpu:.0f} s CPU).*\n\n"
            f"{doc}\n\nErrors over the frames in contact measured `ok`; a case that is "
            "refused measured nothing.\n\n## Summary\n\n" + head + "\n" + "\n".join(rows)
            + "\n\n## How to read it\n\n- The upside-down rows are outside the scene's "
            "contract (docs/scene_format.md): only the frames at multiples of 180 degrees, "
            "which look the same either way up, can be `ok`; the others say why they are "
            "not (front_bright's first frame, its lamp now below the pair, is suspect "
            "already: the given scale disagrees with the clamp separation it shows).\n"
            "- A flickering frame that the gain pushes past full scale on more than 5 % of "
            "its pixels is refused as saturated (its edges are clipped), rightly.\n"
            "- front_bright misses the R target as stored (its shaded edges' bias, "
            "docs/accuracy.md), and so with every alteration.\n")
    Path(args.out).write_text(text)
    print(f"wrote {args.out} ({wall:.0f} s)")


if __name__ == "__main__":
    main()
