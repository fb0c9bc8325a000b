"""Measure random front-lit appearances of the paper's pair and report the errors.

The fixtures fix one appearance each; this draws many, to show where the
measurement stops working rather than where it was made to work. Each case
renders the paper scene (``geomtrack/data/paper.toml``) front-lit with a
randomly drawn scale, filament polarity, lamp direction, ambient share,
Blinn-Phong highlight, blur, contrast and backdrop (flat, gradient, vignetting
or a texture), and from case 28 on the lamp's soft shadow on a backdrop a few
mm behind the pair (distance, penumbra and depth drawn too), twisted from 0 to 390 degrees in 30-degree steps, measures it
with ``geomtrack.measure_sequence`` (no option) and compares with the render's
truth. The draws come from fixed seeds, so every run measures the same cases.
Cases 0 to 13 were looked at while the edge model was changed (the bright
filaments' fixes of 2026-12-17 came from them); 14 to 27 were first run after
those changes (case 20 then showed a refusal that was a bug, since fixed).
Cases 28 to 41 (cast shadows) were added and looked at while the edge against
a shadow's penumbra was changed (2026-12-17, later). Cases 42 to 49 (a lamp
within 10 degrees of the camera's axis, its shadow a halo behind the pair, and
the camera's tone drawn: linear, or left out and written through the sRGB
curve) were added on 2026-12-17 (the next session) and not tuned on. Cases 50
to 59 (the appearances drawn as for cases 28 to 41, the twist axis tilted by up
to 10 degrees either way and off the image's centre by up to 40 px) were added
on 2026-12-18, after a tilt of one degree was seen to move case 11's R from 0.2
to 1.6 %; their first run found two confidently wrong, 57 and 59, which (with
case 38) were then looked at while the clamp faces were held to the clamp
distance and a shadow's own runs were dropped (2026-12-18, later). Cases 60 to
69 (as 50 to 59, with dark and bright filaments in turn, and the camera and the
frame's contents drawn too: colour albedos, JPEG quality, photon noise, a ruler,
a cable or a label in the margins, and half of them through a pinhole lens 200
to 500 mm away) were added on 2026-12-18 (the next session) and first run
unchanged. Since
then the whole sweep has been compared between versions: the limb search's
grid and a bright filament's window (2026-12-17, last) were chosen on variants
of the front_bright fixture and then run on all 50 cases (a window from the
limb for the dark filaments too, worse on the dark cases, was not kept). The
helix ends' middle and its scatter (2026-12-18, the session after) were built on
the end fits of all 70 cases, and cases 16, 25, 36, 42 and 60 were looked at
while they were. Clamp faces read where the bands end, and a band's runs at its
own level (2026-12-18, the next session), came from cases 29 and 25.

Usage::

    python scripts/appearance_sweep.py [--cases 60] [--out docs/appearance_sweep.md]

Targets as for the fixtures' appearance classes: median |L_B error| <= 0.3 mm,
max <= 1 mm (frames in contact measured ``ok``), median |R error| <= 1 %,
|theta_c error| <= max(1 deg, step / 4) = 7.5 deg at these 30-degree steps.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import geomtrack  # noqa: E402
from geomtrack import synth  # noqa: E402
from geomtrack.errors import GeomtrackError  # noqa: E402
from geomtrack.scene import load_scene  # noqa: E402

__all__ = ["draw", "measure_case", "main"]

STEP_DEG, COUNT = 30.0, 14
#: The first case drawn with a cast shadow (the earlier cases' draws are kept).
FIRST_SHADOW_CASE = 28
#: The first case lit by a lamp near the camera's axis (a ring light: the shadow
#: right behind the filaments, a halo beside both limbs), its camera's tone drawn too.
FIRST_RING_CASE = 42
#: The first case whose axis is tilted and off centre (the appearance drawn as for
#: the shadow cases before the ring lights).
FIRST_FRAMING_CASE = 50
#: The first case whose camera and frame contents are drawn too: colour albedos,
#: JPEG compression, photon noise, objects in the margins and a pinhole lens.
FIRST_CAMERA_CASE = 60
#: Cases run by default.
CASES = 70
TARGETS = dict(LB_med=0.3, LB_max=1.0, R_med=1.0, theta_c=max(1.0, STEP_DEG / 4))
#: Where an honest error bar's pull RMS lies over a case's frames (issue 11).
PULL_BAND = (0.7, 1.5)


def draw(k):
    """The scene replacements of case ``k`` (a fixed seed per case)."""
    rng = np.random.default_rng(1000 + k)
    ppm = float(rng.choice([5.0, 6.0, 8.0, 10.0]))
    # camera_tone linear: the cases before the ring lights were drawn before the
    # renderer wrote 8-bit frames through the sRGB curve by default, and keep
    # their frames
    kw = dict(render_px_per_mm=ppm, camera_px_per_mm=ppm, camera_tone="linear",
                render_seed=int(500 + k),
                render_lighting="front", render_polarity=str(rng.choice(["dark", "bright"])),
                render_light_azimuth_deg=float(rng.uniform(-60, 60)),
                render_light_elevation_deg=float(rng.uniform(10, 70)),
                render_ambient=float(rng.uniform(0.05, 0.4)),
                render_specular=float(rng.choice([0.0, 0.1, 0.3, 0.6])),
                render_specular_exponent=float(rng.choice([10.0, 40.0, 120.0])),
                render_blur_px=float(rng.uniform(0.5, 1.8)),
                render_contrast=float(rng.uniform(0.5, 0.9)),
                render_background=str(rng.choice(["flat", "gradient", "vignetting", "texture"])),
                render_texture_rms=float(rng.choice([0.01, 0.03, 0.06])),
                render_texture_on="backdrop",
                twist_start_deg=0.0, twist_step_deg=STEP_DEG, twist_count=COUNT,
                **(_shadow(k) if k >= FIRST_SHADOW_CASE else {}))
    if FIRST_RING_CASE <= k < FIRST_FRAMING_CASE:
        kw.update(_ring(k))
    if k >= FIRST_FRAMING_CASE:
        kw.update(_framing(k))
    if k >= FIRST_CAMERA_CASE:
        kw.update(_camera(k))
    return kw


def _camera(k):
    # a stream of its own: dark and bright filaments in turn (half each), colour
    # albedos of that polarity (a dark or bright filament on a backdrop of another
    # hue), JPEG compression, the photon noise, things in the margins, and a
    # pinhole camera 200 to 500 mm from the axis
    rng = np.random.default_rng(9000 + k)
    polarity = "dark" if k % 2 == 0 else "bright"
    lo, hi = rng.uniform(0.08, 0.35, 3), rng.uniform(0.55, 0.95, 3)
    fil, bg = (lo, hi) if polarity == "dark" else (hi, lo)
    objects = [o for o in ("ruler", "cable", "label") if rng.random() < 0.5]
    kw = dict(render_polarity=polarity, render_channels=3,
              render_filament_rgb=tuple(float(v) for v in fil),
              render_background_rgb=tuple(float(v) for v in bg),
              render_jpeg_quality=int(rng.choice([0, 95, 85, 70])),
              render_photons=float(rng.choice([1000.0, 4000.0, 20000.0])),
              render_objects=tuple(objects))
    if rng.random() < 0.5:
        kw.update(render_camera="perspective",
                  render_distance_mm=float(rng.uniform(200.0, 500.0)))
    return kw


def _framing(k):
    # a stream of its own: the axis tilted in the image plane and off centre
    rng = np.random.default_rng(7000 + k)
    return dict(render_axis_tilt_deg=float(rng.uniform(-10.0, 10.0)),
                render_axis_offset_px=float(rng.uniform(-40.0, 40.0)))


def _ring(k):
    # a stream of its own: the lamp within 10 degrees of the camera's axis, the
    # shadow behind the pair a halo of 1 to 6 mm, and the camera's tone (left
    # out: these 8-bit frames are written through the sRGB curve)
    rng = np.random.default_rng(5000 + k)
    return dict(render_light_elevation_deg=float(rng.uniform(80, 90)),
                render_shadow_distance_mm=float(rng.uniform(2.0, 8.0)),
                render_shadow_softness_mm=float(rng.uniform(1.0, 6.0)),
                render_shadow_strength=float(rng.uniform(0.2, 0.6)),
                camera_tone=str(rng.choice(["linear", "auto"])))


def _shadow(k):
    # a stream of its own, so that the other draws of a case do not depend on it
    rng = np.random.default_rng(3000 + k)
    return dict(render_shadow_distance_mm=float(rng.uniform(1.0, 8.0)),
                render_shadow_softness_mm=float(rng.uniform(0.3, 1.5)),
                render_shadow_strength=float(rng.uniform(0.2, 0.6)))


def measure_case(base, k):
    """Render and measure case ``k``; a dict of its set-up and errors."""
    kw = draw(k)
    sc = base.replace(**kw)
    imgs, rows = [], []
    for img, tr in synth.render_sequence(sc):
        imgs.append(img)
        rows.append(tr)
    truth = {q: np.array([r[q] for r in rows]) for q in ("L_B_mm", "R_mm", "contact")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = geomtrack.measure_sequence(sc, imgs, progress=False)
        except GeomtrackError as exc:
            return dict(k=k, setup=kw, ok=0, n=len(imgs), shaded=None, LB_med=math.nan,
                        LB_max=math.nan, R_med=math.nan, theta_c=math.nan,
                        pulls={"L_B_mm": [], "R_mm": []},
                        disagreement=math.nan, others=[f"refused: {exc}"])
    status = np.array(res.status)
    ok = status == "ok"
    m = ok & truth["contact"].astype(bool) & np.isfinite(res.L_B_mm)
    dL = np.abs(res.L_B_mm - truth["L_B_mm"])[m]
    dR = (100 * np.abs(res.R_mm - truth["R_mm"]) / truth["R_mm"])[m]
    dR = dR[np.isfinite(dR)]
    tc = rows[0]["theta_c_deg"]
    others = sorted({s.split(":")[0] + (": " + s.split(":")[1].split(" by ")[0].strip()
                                        if ":" in s else "") for s in status if s != "ok"})
    # pulls: (measured - truth) / reported error, over the same frames
    with np.errstate(invalid="ignore", divide="ignore"):
        pull = {q: ((getattr(res, q) - truth[q]) / getattr(res, q.replace("_mm", "_err_mm")))[m]
                for q in ("L_B_mm", "R_mm")}
    pull = {q: p[np.isfinite(p)] for q, p in pull.items()}
    return dict(k=k, setup=kw, ok=int(ok.sum()), n=int(ok.size),
                shaded=bool(res.view.get("shaded")),
                LB_med=float(np.median(dL)) if dL.size else math.nan,
                LB_max=float(np.max(dL)) if dL.size else math.nan,
                R_med=float(np.median(dR)) if dR.size else math.nan,
                pulls={q: p.tolist() for q, p in pull.items()},
                theta_c=float(abs(res.theta_c_deg - tc)),
                disagreement=100 * float(res.calibration.get("disagreement", math.nan)),
                others=others)


def missed(row):
    """The targets a case misses (a case with fewer than 90 % of frames ok misses all)."""
    if row["ok"] < 0.9 * row["n"]:
        return ["frames ok < 90%"]
    return [k for k, lim in TARGETS.items() if not row[k] <= lim]


def table(rows):
    lines = ["| case | px/mm | filaments | lamp az / el deg | ambient | highlight | blur px "
             "| backdrop | shadow mm / mm / depth | tone | tilt deg / offset px | camera "
             "| frames ok | median / max \\|dL_B\\| mm "
             "| median \\|dR\\| % | \\|dtheta_c\\| deg | diameter check % | pull RMS L_B / R "
             "| misses |",
             "|" + "---|" * 19]
    for r in rows:
        s = r["setup"]
        bg = s["render_background"] + (f" {s['render_texture_rms']:g}"
                                       if s["render_background"] == "texture" else "")
        sh = ("none" if "render_shadow_distance_mm" not in s else
              f"{s['render_shadow_distance_mm']:.1f} / {s['render_shadow_softness_mm']:.1f} / "
              f"{s['render_shadow_strength']:.2f}")
        lines.append(
            f"| {r['k']} | {s['render_px_per_mm']:g} | {s['render_polarity']} "
            f"| {s['render_light_azimuth_deg']:.0f} / {s['render_light_elevation_deg']:.0f} "
            f"| {s['render_ambient']:.2f} | {s['render_specular']:g} / "
            f"{s['render_specular_exponent']:g} | {s['render_blur_px']:.2f} | {bg} | {sh} "
            f"| {'srgb (not stated)' if s['camera_tone'] == 'auto' else s['camera_tone']} "
            f"| {s.get('render_axis_tilt_deg', 0.0):.1f} / {s.get('render_axis_offset_px', 0.0):.0f} "
            f"| {_camera_text(s)} "
            f"| {r['ok']} of {r['n']} | {r['LB_med']:.3f} / {r['LB_max']:.3f} "
            f"| {r['R_med']:.2f} | {r['theta_c']:.2f} | {r['disagreement']:+.1f} "
            f"| {_rms(r['pulls']['L_B_mm']):.2f} / {_rms(r['pulls']['R_mm']):.2f} "
            f"| {', '.join(missed(r)) or 'none'} |")
    return "\n".join(lines)


def _camera_text(s):
    """The camera column: grey frames as before, or the colour case's draws."""
    if s.get("render_channels", 1) != 3:
        return "grey"
    parts = ["colour " + "/".join(f"{v:.2f}" for v in s["render_filament_rgb"]) + " on "
             + "/".join(f"{v:.2f}" for v in s["render_background_rgb"])]
    q = s.get("render_jpeg_quality", 0)
    parts.append(f"JPEG {q}" if q else "no JPEG")
    parts.append(f"{s['render_photons']:g} e-")
    if s.get("render_objects"):
        parts.append("+".join(s["render_objects"]))
    if s.get("render_camera") == "perspective":
        parts.append(f"pinhole {s['render_distance_mm']:.0f} mm")
    return ", ".join(parts)


def _rms(p):
    p = np.asarray(p, float)
    return float(np.sqrt(np.mean(p * p))) if p.size else math.nan


def calibration(rows):
    """The error bars' pulls over the cases measured (>= 90 % of frames ok, at least
    three pulls): pooled over their frames, and how many cases have a pull RMS
    within 0.7 to 1.5."""
    sel = [r for r in rows if r["ok"] >= 0.9 * r["n"]]
    out = []
    for q, what in (("L_B_mm", "L_B"), ("R_mm", "R")):
        sel_q = [r for r in sel if len(r["pulls"][q]) >= 3]
        per = [_rms(r["pulls"][q]) for r in sel_q]
        allp = np.concatenate([np.asarray(r["pulls"][q], float) for r in sel_q]
                              or [np.empty(0)])
        if not allp.size:
            continue
        inside = sum(PULL_BAND[0] <= v <= PULL_BAND[1] for v in per)
        low = sum(v < PULL_BAND[0] for v in per)
        out.append(f"* {what}'s error bars over the {len(per)} cases measured: pull RMS "
                   "((measured - truth) / reported error; 1 for honest error bars) "
                   f"{_rms(allp):.2f} over their {allp.size} frames in contact "
                   f"(|pull| > 2 on {100 * np.mean(np.abs(allp) > 2):.1f} %, > 3 on "
                   f"{100 * np.mean(np.abs(allp) > 3):.1f} %); {inside} cases with a pull RMS "
                   f"within {PULL_BAND[0]} to {PULL_BAND[1]}, {low} below, "
                   f"{len(per) - inside - low} above.")
    return "\n".join(out)


def summary(rows):
    out = []
    groups = [(f"{pol} filaments", [r for r in rows if r["setup"]["render_polarity"] == pol
                                    and r["k"] < FIRST_RING_CASE]) for pol in ("dark", "bright")]
    groups.append((f"ring light (cases {FIRST_RING_CASE} to {FIRST_FRAMING_CASE - 1}, "
                   "either polarity)",
                   [r for r in rows if FIRST_RING_CASE <= r["k"] < FIRST_FRAMING_CASE]))
    groups.append((f"tilted, off-centre axis (cases {FIRST_FRAMING_CASE} to "
                   f"{FIRST_CAMERA_CASE - 1}, either polarity)",
                   [r for r in rows if FIRST_FRAMING_CASE <= r["k"] < FIRST_CAMERA_CASE]))
    groups.append((f"colour, JPEG, noise, objects, pinhole lens, with a tilted axis (cases "
                   f"{FIRST_CAMERA_CASE} on, either polarity)",
                   [r for r in rows if r["k"] >= FIRST_CAMERA_CASE]))
    for what, sel in groups:
        if not sel:
            continue
        meets = sum(not missed(r) for r in sel)
        okf = sum(r["ok"] >= 0.9 * r["n"] for r in sel)
        R_only = sum(missed(r) == ["R_med"] for r in sel)
        out.append(f"* {what}: {len(sel)} cases; {okf} with >= 90 % of frames `ok`; "
                   f"{meets} meeting every target; {R_only} missing the R target alone.")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=CASES, help="number of cases (seeds 0 on)")
    p.add_argument("--out", default=str(ROOT / "docs" / "appearance_sweep.md"),
                   help="Markdown output ('' for none)")
    args = p.parse_args(argv)
    if args.cases < 1:
        p.error(f"--cases {args.cases}: expected at least 1 case")
    base = load_scene(ROOT / "geomtrack" / "data" / "paper.toml")
    t0, c0 = time.perf_counter(), time.process_time()
    rows = []
    for k in range(args.cases):
        rows.append(measure_case(base, k))
        r = rows[-1]
        print(f"case {k}: {r['ok']}/{r['n']} ok, misses: {', '.join(missed(r)) or 'none'}",
              flush=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    doc = "\n".join([
        "# Random front-lit appearances",
        "",
        f"*`python scripts/appearance_sweep.py --cases {args.cases}`, run {stamp}, "
        f"{wall:.0f} s wall time ({cpu:.0f} s CPU).*",
        "",
        __doc__.split("\n\n", 1)[1].split("Usage::")[0].strip(),
        "",
        "Targets: " + __doc__.split("Targets as for")[1].strip().split(":", 1)[1].strip(),
        "A case with fewer than 90 % of its frames `ok` misses every target. The "
        "diameter check is the first frame's apparent diameter against the stretched "
        "one (beyond 5 % every frame is `suspect`).",
        "",
        "## Summary",
        "",
        summary(rows),
        calibration(rows),
        "",
        "## Cases",
        "",
        table(rows),
        "",
    ])
    print()
    print(summary(rows))
    print(calibration(rows))
    if args.out:
        Path(args.out).write_text(doc)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
