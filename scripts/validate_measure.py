"""Run the measurement on the independent validation frames and report its errors.

Renders every case of :mod:`geomtrack.validation_frames` in memory (nothing is
stored), measures it with ``geomtrack.measure_sequence(scene, frames,
progress=False)`` on a scene written to a temporary folder, compares with the
ground truth, prints a Markdown table and writes ``docs/validation.md``.

A case the pipeline refuses (an exception from ``measure_sequence``) is
recorded with its message; the run goes on.

Usage::

    python scripts/validate_measure.py [--quick] [--only NAME ...] [--out docs/validation.md]

``--quick`` renders 2 + 2 frames around theta_c, frame 0 and one far angle per
case and does not write the document unless ``--out`` is given.
"""

from __future__ import annotations

import argparse
import collections
import datetime as _dt
import math
import sys
import tempfile
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import geomtrack  # noqa: E402
from geomtrack.errors import GeomtrackError  # noqa: E402
from geomtrack.scene import load_scene  # noqa: E402

from geomtrack import validation_frames as vf  # noqa: E402

__all__ = ["TARGETS", "FRAMES_OK", "theta_c_target", "evaluate", "table", "main"]

#: The targets the pipeline is held to.
TARGETS = {"LB_med_mm": 0.3, "LB_max_mm": 1.0, "R_med_pct": 1.0}
#: Fraction of frames that must be ``ok`` (or rightly say ``helix end out of
#: view``, where the truth has an end outside the frame) for the error targets to
#: count as met.
FRAMES_OK = 0.9


def theta_c_target(step_deg):
    """|theta_c error| allowed, degrees: 0.5 at steps <= 2 deg, else max(1, step/4)."""
    return 0.5 if step_deg <= 2.0 else max(1.0, step_deg / 4.0)


def _rms(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else math.nan


def _med(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else math.nan


def _max(x):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else math.nan


def _short(status):
    """A status without its numbers, for counting: 'failed: no helix (3.2 px)' -> 'failed: no helix'."""
    s = str(status).split("(")[0].strip()
    return s if len(s) <= 90 else s[:87] + "..."


def _errors(res, truth, use, both):
    """L_B and R errors (and pulls) over the frames ``use``; L_B where both ends are in view."""
    sel_L = use & both & np.isfinite(res.L_B_mm)
    dL = res.L_B_mm[sel_L] - truth["L_B_mm"][sel_L]
    sel_R = use & truth["contact"] & np.isfinite(res.R_mm)
    dR = res.R_mm[sel_R] - truth["R_mm"][sel_R]
    with np.errstate(divide="ignore", invalid="ignore"):
        pull_L = dL / res.L_B_err_mm[sel_L]
        pull_R = dR / res.R_err_mm[sel_R]
    return dict(n_L=int(sel_L.sum()), n_R=int(sel_R.sum()),
                LB_med=_med(np.abs(dL)), LB_max=_max(np.abs(dL)),
                R_med_pct=_med(100 * np.abs(dR) / truth["R_mm"][sel_R]),
                pull_L=_rms(pull_L), pull_R=_rms(pull_R))


def evaluate(case, *, quick=False, state_tone=False):
    """Render, measure and compare one case; a dict of figures (NaN where undefined)."""
    t0 = time.perf_counter()
    frames, (truth, seq) = vf.render_case(case, quick=quick)
    t_render = time.perf_counter() - t0
    n = len(truth["theta_deg"])
    row = {"case": case.name, "n": n, "step": case.step_deg, "render_s": t_render,
           "theta_c_true": seq["theta_c_deg"], "refused": None}
    with tempfile.TemporaryDirectory(prefix=f"validation_{case.name}_") as tmp:
        scene = load_scene(vf.write_scene(case, tmp, quick=quick, state_tone=state_tone))
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = geomtrack.measure_sequence(scene, frames, progress=False)
        except GeomtrackError as exc:
            row["refused"] = f"{type(exc).__name__}: {exc}"
        except Exception as exc:  # a crash is a finding too, not the end of the run
            row["refused"] = (f"crash {type(exc).__name__}: {exc} @ "
                              + traceback.extract_tb(exc.__traceback__)[-1].name)
        row["measure_s"] = time.perf_counter() - t1
    if row["refused"] is not None:
        row.update(ok=0, out_right=0, statuses={"refused": n})
        return row
    status = np.asarray(res.status).astype(str)
    ok = status == "ok"
    suspect = np.char.startswith(status, "suspect")
    contact_t = truth["contact"]
    both = contact_t & truth["top_in_view"] & truth["bottom_in_view"]
    row.update(_errors(res, truth, ok, both))
    row["with_suspect"] = _errors(res, truth, ok | suspect, both)
    row["with_suspect"]["n_frames"] = int((ok | suspect).sum())
    row.update(
        ok=int(ok.sum()),
        # "helix end out of view" is the right answer where an end truly is
        out_right=int(np.sum((status == "helix end out of view") & contact_t
                             & ~(truth["top_in_view"] & truth["bottom_in_view"]))),
        n_L_possible=int(both.sum()), n_contact=int(contact_t.sum()),
        theta_c=float(res.theta_c_deg), theta_c_err=float(res.theta_c_err_deg),
        dtheta_c=abs(float(res.theta_c_deg) - seq["theta_c_deg"]),
        contact_wrong=int(np.sum(ok & (np.asarray(res.contact, bool) != contact_t))),
        px_per_mm=float(res.px_per_mm), px_true=seq["px_per_mm"],
        statuses=dict(collections.Counter(_short(s) for s in status)))
    return row


def _f(x, fmt):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def targets_met(r):
    """Which targets a case meets: a list of 'name' strings failed ('-' if none can be judged)."""
    if r["refused"] is not None:
        return "refused"
    fails = []
    checks = [("L_B median", r["LB_med"], TARGETS["LB_med_mm"]),
              ("L_B max", r["LB_max"], TARGETS["LB_max_mm"]),
              ("R median", r["R_med_pct"], TARGETS["R_med_pct"]),
              ("theta_c", r["dtheta_c"], theta_c_target(r["step"]))]
    for name, value, limit in checks:
        if not (math.isfinite(value) and value <= limit):
            fails.append(name)
    # not one of the accuracy targets, but errors over a few frames say little
    if r["ok"] + r["out_right"] < FRAMES_OK * r["n"]:
        fails.append(f"frames ok < {FRAMES_OK:.0%}")
    return "all" if not fails else "fails " + ", ".join(fails)


def table(rows):
    """The Markdown table of the results."""
    head = ("| case | frames ok | median \\|dL_B\\| mm | max \\|dL_B\\| mm | median \\|dR\\| % "
            "| \\|dtheta_c\\| deg (target) | sigma theta_c deg | pull RMS L_B | pull RMS R "
            "| contact wrong | px/mm used (true) | targets |")
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        if r["refused"] is not None:
            lines.append(f"| {r['case']} | 0 of {r['n']} | refused: "
                         f"{r['refused'][:160].replace('|', '/')} |" + " |" * 9 + " refused |")
            continue
        lines.append(
            f"| {r['case']} | {r['ok']} of {r['n']}"
            + (f" (+{r['out_right']} rightly out of view)" if r["out_right"] else "") + " "
            f"| {_f(r['LB_med'], '{:.3f}')} ({r['n_L']} of {r['n_L_possible']}) "
            f"| {_f(r['LB_max'], '{:.3f}')} "
            f"| {_f(r['R_med_pct'], '{:.2f}')} ({r['n_R']} of {r['n_contact']}) "
            f"| {_f(r['dtheta_c'], '{:.2f}')} ({theta_c_target(r['step']):g}) "
            f"| {_f(r['theta_c_err'], '{:.2f}')} "
            f"| {_f(r['pull_L'], '{:.2f}')} | {_f(r['pull_R'], '{:.2f}')} "
            f"| {r['contact_wrong']} "
            f"| {_f(r['px_per_mm'], '{:.3f}')} ({r['px_true']:g}) | {targets_met(r)} |")
    return "\n".join(lines)


def suspect_table(rows):
    """The same errors over the frames marked ``ok`` or ``suspect`` (both carry numbers)."""
    lines = ["| case | frames ok or suspect | median \\|dL_B\\| mm | max \\|dL_B\\| mm "
             "| median \\|dR\\| % | pull RMS L_B | pull RMS R |", "|" + "---|" * 7]
    for r in rows:
        if r["refused"] is not None:
            continue
        w = r["with_suspect"]
        lines.append(f"| {r['case']} | {w['n_frames']} of {r['n']} "
                     f"| {_f(w['LB_med'], '{:.3f}')} ({w['n_L']} of {r['n_L_possible']}) "
                     f"| {_f(w['LB_max'], '{:.3f}')} "
                     f"| {_f(w['R_med_pct'], '{:.2f}')} ({w['n_R']} of {r['n_contact']}) "
                     f"| {_f(w['pull_L'], '{:.2f}')} | {_f(w['pull_R'], '{:.2f}')} |")
    return "\n".join(lines)


def status_table(rows):
    lines = ["| case | status counts |", "|---|---|"]
    for r in rows:
        counts = ", ".join(f"{k.replace('|', '/')}: {v}" for k, v in
                           sorted(r["statuses"].items(), key=lambda kv: -kv[1]))
        lines.append(f"| {r['case']} | {counts} |")
    return "\n".join(lines)


def cases_section(quick):
    out = []
    for c in vf.CASES.values():
        fr, seq = vf.sequence_truth(c, quick=quick)
        angles = ", ".join(f"{a:g}" for a in fr["theta_deg"])
        out.append(
            f"* **{c.name}** ({seq['width_px']} x {seq['height_px']} px, "
            f"{c.px_per_mm:g} px/mm{'' if c.give_scale else ', scale not given'}; "
            f"R0 {c.R0_mm:g} mm, L {c.L_mm:g} mm, L/L0 {c.L_mm / c.L0_mm:.3g}, "
            f"W {c.W_mm:g} mm, theta_c {seq['theta_c_deg']:.2f} deg, step "
            f"{c.step_deg:g} deg). {c.description} Angles: {angles}.")
    return "\n".join(out)


DIFFERENCES = """\
The generator (`geomtrack/validation_frames.py`) shares no appearance code with
`geomtrack.synth`. It takes L_B, R and lambda from `geomtrack.model.solve` and
theta_c from `geomtrack.model.theta_c`, and builds the centre lines itself from
the paper's kinematics (a tangent straight segment from each clamp to the helix,
which starts theta_c(R)/2 past the clamp's polar angle; checked against
`geomtrack.synth.centerlines` in `tests/test_validation_frames.py`). Then:

| | `geomtrack.synth` | validation frames |
|---|---|---|
| tubes | ray-capsule intersection, n-rooks supersampling of edge pixels | distance of each sample to the projected centre-line polyline (k-d tree + exact segment distance), analytic edge coverage on a 2 x 2 sub-pixel grid, coverage compositing in depth order, normal rebuilt from the nearest centre-line point and its tangent |
| perspective | exact rays from a pinhole | each centre-line point projected by the pinhole, local radius R d/(d + y) |
| shading | backlit silhouette, or Lambert + Blinn-Phong from one lamp | Oren-Nayar rough diffuse or half-Lambert, area lamps (5 point lamps over a disc each), coloured lamps, a rim lamp from behind, Ward specular, Schlick-Fresnel sheen; a light box with dim front fill |
| backdrop | flat, linear gradient, cos^4 vignetting, faint mottling | paper with fibres, woven fabric, light box, bright gradient, black card; the soft offset shadow of the objects; clutter: ruler with ticks and numbers, wires, screw heads, tape, printed text, a spare piece of the same cord |
| clamps | boxes of the filaments' grey level | shaded blocks (the turned one shows its two faces), of another colour than the cords |
| optics | one Gaussian PSF | disc (defocus) or core + halo Gaussians, lateral chromatic shift, radial (barrel) distortion, vignetting about an off-centre point |
| sensor | Poisson + Gaussian read noise, 8/16 bit, grey or RGB with gains | RGGB Bayer mosaic and OpenCV demosaic or a mono sensor; shot, read, row and fixed-pattern (gain and offset) noise; 12-bit ADC; sRGB tone curve or linear 16 bit; JPEG 4:2:0 |
| framing | whole pair, optional tilt, offset | also the middle only (clamps out of view, helix ends leaving the frame) |

Ground truth per frame: theta, contact, L_B, R, the helix ends' z, whether each
end is in view (the axis point at that z at least 1.5 mm inside the frame), and
per case theta_c (`model.theta_c`, consistent radius) and the true px_per_mm (in
the plane through the axis, at the image centre; the distorted case's local
scale departs from it by up to 0.25 % at the corners).
"""


_TONE_NOTE = {
    False: "The scenes say nothing of the camera's tone curve (`camera.tone` left out: "
           "8-bit frames taken as sRGB, 16-bit ones as linear), as a user who does not "
           "know it would write them; every 8-bit case is written through the sRGB curve "
           "(the 16-bit one is linear). `--state-tone` states it: docs/validation_tone.md.",
    True: "The scenes state how each camera wrote its frames (`camera.tone`: sRGB for "
          "every 8-bit case, linear for the 16-bit one), as a user who knows the camera "
          "would; without it: docs/validation.md.",
}


def document(rows, quick, command, wall, cpu, state_tone=False):
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return f"""# Validation on independent frames

*`{command}`, run {date}, {wall:.0f} s wall time ({cpu:.0f} s CPU; the 2-core
machine was shared with other work).*

The measurement (`geomtrack.measure_sequence`) on frames from a generator that
is not the project's renderer: lighting, backdrops, clutter, optics, sensors and
framing the pipeline was not developed on. It is a test set: do not tune the
measurement on these frames, or they stop telling how it does on frames it has
never seen. Targets: median |L_B error| <= {TARGETS['LB_med_mm']} mm and max <=
{TARGETS['LB_max_mm']} mm (over frames in contact with both helix ends in view),
median |R error| <= {TARGETS['R_med_pct']} % (frames in contact), |theta_c error|
<= 0.5 deg at steps <= 2 deg, else <= max(1 deg, step/4).

{_TONE_NOTE[state_tone]}

## Results

Columns: frames with status `ok`; L_B errors over `ok` frames in contact with
both ends in view (how many of how many possible); R errors over `ok` frames in
contact; theta_c's error and the pipeline's reported sigma; pull RMS =
RMS of (measured - truth)/(reported uncertainty) (1 for honest error bars);
`contact wrong` counts `ok` frames whose contact flag disagrees with the truth.
`targets` lists the targets missed; besides the four above, a case whose
frames are less than {FRAMES_OK:.0%} `ok` is marked as failing that too (errors
over a few frames say little).

{table(rows)}

The same errors over the frames marked `ok` or `suspect` (a suspect frame
carries numbers too; the targets are judged on `ok` frames only):

{suspect_table(rows)}

Status counts (numbers in parentheses removed):

{status_table(rows)}

## The cases

{cases_section(quick)}

## How the frames differ from `geomtrack.synth`

{DIFFERENCES}
## Reproduce

`python scripts/validate_measure.py` (all cases, writes this file),
`python scripts/validate_measure.py --quick` (fewer frames, prints only),
`python scripts/validation_frames.py --png /tmp/validation_png` (one PNG per case).
"""


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames per case")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these cases")
    p.add_argument("--state-tone", action="store_true",
                   help="the scenes state the camera's tone curve (camera.tone), as a user "
                        "who knows the camera would; default: left out")
    p.add_argument("--out", default=None,
                   help="Markdown output (default docs/validation.md, none with --quick)")
    args = p.parse_args(argv)
    names = args.only or list(vf.CASES)
    unknown = [n for n in names if n not in vf.CASES]
    if unknown:
        p.error(f"unknown case(s) {unknown}; known: {', '.join(vf.CASES)}")
    t0 = time.perf_counter()
    c0 = time.process_time()
    rows = []
    for name in names:
        r = evaluate(vf.CASES[name], quick=args.quick, state_tone=args.state_tone)
        rows.append(r)
        print(f"{name}: {r['ok']} of {r['n']} ok, render {r['render_s']:.1f} s, "
              f"measure {r['measure_s']:.1f} s"
              + (f", refused: {r['refused'][:200]}" if r["refused"] else ""), file=sys.stderr)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    print(table(rows))
    print()
    print(suspect_table(rows))
    print()
    print(status_table(rows))
    out = args.out
    if out is None and not args.quick and not args.only:
        out = str(ROOT / "docs" / ("validation_tone.md" if args.state_tone else "validation.md"))
    if out:
        command = ("python scripts/validate_measure.py" + (" --quick" if args.quick else "")
                   + (" --state-tone" if args.state_tone else ""))
        if args.only:
            command += " --only " + " ".join(args.only)
        Path(out).write_text(document(rows, args.quick, command, wall, cpu,
                                      state_tone=args.state_tone))
    print(f"\n{wall:.0f} s wall, {cpu:.0f} s CPU" + (f"; wrote {out}" if out else ""),
          file=sys.stderr)


if __name__ == "__main__":
    main()
