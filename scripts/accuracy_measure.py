"""Accuracy of the measurement on the synthetic fixtures, against their ground truth.

For every fixture (``fixtures/<name>/{scene.toml,stack.h5}``): find the view on
frame 0, measure every frame with :func:`geomtrack.measure.measure_frame`,
estimate theta_c and R_360 (:mod:`geomtrack.sequence`), and compare with the
truth stored in the stack (:func:`geomtrack.synth.read_truth`). With ``--extra``
it also renders, on the fly, the realism variants that no fixture covers (blur,
noise, inverted polarity, JPEG, 16 bit) on the paper's set-up.

Prints one table per fixture and a summary against the accuracy targets, and
writes ``docs/accuracy.md``.

Usage::

    python scripts/accuracy_measure.py [--fixtures DIR] [--only NAME ...] [--extra]
                                       [--out docs/accuracy.md]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geomtrack.frames import open_frames  # noqa: E402
from geomtrack.measure import MeasureError, MeasureOptions, measure_frame  # noqa: E402
from geomtrack.scene import load_scene  # noqa: E402
from geomtrack.sequence import estimate_theta_c, radius_at, theta_c_frames  # noqa: E402
from geomtrack.view import find_view  # noqa: E402

# The accuracy targets: (median |dL_B| mm, max |dL_B| mm, median |dR|/R, theta_c deg)
BASE = dict(LB_med=0.3, LB_max=1.0, R_med=0.01)
THETA_C = {1.0: 0.5, 30.0: 3.0}


def targets(name, scene):
    """The targets that apply to a fixture (twice the base ones under degraded realism)."""
    r = scene.render
    ppm = scene.true_px_per_mm
    if ppm is not None and ppm < 10:
        return dict(LB_med=1.0, LB_max=math.inf, R_med=0.03), "5 px/mm"
    degraded = r is not None and (
        r.camera == "perspective" or r.lighting == "front" or r.polarity == "bright"
        or r.jpeg_quality or r.bit_depth == 16 or abs(r.axis_tilt_deg) > 0
        or r.blur_px > 1.0 or (r.photons and r.photons < 4000))
    f = 2.0 if degraded else 1.0
    return ({k: v * f for k, v in BASE.items()},
            "degraded realism: twice the base" if degraded else "default realism")


def measure_stack(scene, frames, *, options):
    """Measure a sequence in this process; returns per-frame arrays and timings."""
    n = len(frames)
    theta = scene.angles_deg(n)
    if scene.clamps.load_N is not None:
        return _measure_load_stack(scene, frames, options=options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        view = find_view(frames[0], scene, options=options)
    rows = []
    t0 = time.perf_counter()
    for i in range(n):
        rows.append(measure_frame(frames[i], view, scene, theta[i], options=options))
    dt = (time.perf_counter() - t0) / max(n, 1)
    cols = {k: np.array([r[k] for r in rows]) for k in rows[0] if k != "stages"}
    cols["theta_deg"] = theta
    return cols, view, dt, [str(w.message) for w in caught]


def _measure_load_stack(scene, frames, *, options):
    """Load mode: each frame at its own tracked clamp distance, as ``geomtrack
    measure`` does it (the sliding clamp is tracked over the sequence first)."""
    import geomtrack
    from geomtrack.annotate import view_from_result

    n = len(frames)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        res = geomtrack.measure_sequence(scene, frames, options=options, workers=1,
                                         progress=False)
        dt = (time.perf_counter() - t0) / max(n, 1)
    cols = {k: np.asarray(getattr(res, k)) for k in ("contact", "L_B_mm", "L_B_err_mm", "R_mm",
                                                     "R_err_mm", "pitch_mm", "z_top_mm",
                                                     "z_bottom_mm", "status")}
    cols["theta_deg"] = np.asarray(res.theta_deg)
    view = view_from_result(res)
    return cols, view, dt, [str(w.message) for w in caught]


def _rms(a):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a * a))) if a.size else math.nan


def _pull_rms(measured, true, err):
    """RMS of (measured - truth) / reported error over the finite ones (NaN if none)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        p = (np.asarray(measured) - np.asarray(true)) / np.asarray(err)
    p = p[np.isfinite(p)]
    return float(np.sqrt(np.mean(p * p))) if p.size else math.nan


def compare(name, scene, cols, view, truth, dt, warns):
    """Error figures of one sequence against its truth."""
    ok = cols["status"] == "ok"
    in_view = np.ones(ok.size, bool)
    if "top_in_view" in truth and "bottom_in_view" in truth:
        in_view = truth["top_in_view"].astype(bool) & truth["bottom_in_view"].astype(bool)
    out_status = cols["status"] == "helix end out of view"
    tc_true = bool(np.any(truth["contact"]))
    c_true = truth["contact"].astype(bool)
    c_meas = cols["contact"].astype(bool)
    both = ok & c_true
    dLB = np.abs(cols["L_B_mm"] - truth["L_B_mm"])[both]
    R_ok = both & np.isfinite(cols["R_mm"])
    dR = np.abs(cols["R_mm"] / truth["R_mm"] - 1)[R_ok]
    dzt = np.abs(cols["z_top_mm"] - truth["z_top_mm"])[both]
    with np.errstate(invalid="ignore"):
        cover = np.abs(cols["L_B_mm"] - truth["L_B_mm"])[both] <= 3 * cols["L_B_err_mm"][both]
    # the frames measure_sequence takes theta_c from (ok, or those doubted by the
    # view's check alone)
    use, note = theta_c_frames(cols["status"], view_doubt=(view.calibration or {}).get("suspect"))
    tc, tc_err, method = estimate_theta_c(cols["theta_deg"], c_meas & use,
                                          np.where(use, cols["L_B_mm"], np.nan),
                                          L_B_err_mm=cols["L_B_err_mm"], scene=scene,
                                          R_mm=np.where(use, cols["R_mm"], np.nan),
                                          R_err_mm=cols["R_err_mm"])
    method += note
    R360 = radius_at(cols["theta_deg"], np.where(ok, cols["R_mm"], np.nan))
    tr360 = radius_at(truth["theta_deg"], np.where(c_true, truth["R_mm"], np.nan))
    ppm_true = float(truth["px_per_mm"])
    steps = np.diff(cols["theta_deg"])
    return {
        "name": name, "frames": int(ok.size), "ok": int(ok.sum()),
        "contact_agree": int(np.sum((c_true == c_meas) & ok)),
        "in_contact": int(both.sum()),
        "LB_med": float(np.median(dLB)) if dLB.size else math.nan,
        "LB_max": float(np.max(dLB)) if dLB.size else math.nan,
        "zt_med": float(np.median(dzt)) if dzt.size else math.nan,
        "R_med": float(np.median(dR)) if dR.size else math.nan,
        "R_max": float(np.max(dR)) if dR.size else math.nan,
        "R_n": int(R_ok.sum()),
        "err_cover": float(np.mean(cover)) if cover.size else math.nan,
        "pull_LB": _pull_rms(cols["L_B_mm"][both], truth["L_B_mm"][both],
                             cols["L_B_err_mm"][both]),
        "R_px_rms": _rms((cols["R_mm"] - truth["R_mm"])[R_ok] * view.px_per_mm),
        "LB_px_rms": _rms((cols["L_B_mm"] - truth["L_B_mm"])[both] * view.px_per_mm),
        "pull_R": _pull_rms(cols["R_mm"][R_ok], truth["R_mm"][R_ok], cols["R_err_mm"][R_ok]),
        "theta_c": tc, "theta_c_err": tc_err, "theta_c_true": float(truth["theta_c_deg"]),
        "dtheta_c": abs(tc - float(truth["theta_c_deg"])) if tc_true else math.nan,
        "theta_c_method": method,
        "step": float(np.median(steps)) if steps.size else math.nan,
        "R360_rel": (R360 / tr360 - 1) if np.isfinite(tr360) else math.nan,
        "ppm": view.px_per_mm, "ppm_rel": view.px_per_mm / ppm_true - 1,
        "calibration": view.calibration.get("method", ""),
        "ms_per_frame": 1e3 * dt, "shape": tuple(view.image_shape), "warnings": warns,
        "failures": sorted(set(cols["status"][~ok].tolist())),
        "ends_in_view": int(in_view.sum()),
        "out_of_view_agree": int(np.sum(out_status == (~in_view & c_true))),
    }


def verdict(res, tg):
    """Pass/fail of each applicable target."""
    out = {}
    if tg.get("class") and res["in_contact"] == 0 and res["ok"] < res["frames"]:
        # no frame in contact measured 'ok': every target is missed, not vacuously met
        out["frames measured ok"] = (res["ok"], res["frames"], False)
    if np.isfinite(res["LB_med"]):
        out["median |dL_B|"] = (res["LB_med"], tg["LB_med"], res["LB_med"] <= tg["LB_med"])
    if np.isfinite(res["LB_max"]) and np.isfinite(tg["LB_max"]):
        out["max |dL_B|"] = (res["LB_max"], tg["LB_max"], res["LB_max"] <= tg["LB_max"])
    if np.isfinite(res["R_med"]):
        out["median |dR|/R"] = (res["R_med"], tg["R_med"], res["R_med"] <= tg["R_med"])
    lim = THETA_C.get(res["step"])
    if tg.get("class"):
        lim = class_theta_c_limit(res["step"])
        if np.isfinite(res["dtheta_c"]):
            out["|dtheta_c|"] = (res["dtheta_c"], lim, res["dtheta_c"] <= lim)
        elif res["in_contact"]:
            out["|dtheta_c|"] = (math.nan, lim, False)
        return out
    if lim is not None and np.isfinite(res["dtheta_c"]):
        f = tg["LB_med"] / BASE["LB_med"] if tg["LB_med"] <= 2 * BASE["LB_med"] else 1.0
        out["|dtheta_c|"] = (res["dtheta_c"], lim * f, res["dtheta_c"] <= lim * f)
    return out


def table(res, tg, label):
    lines = [f"### {res['name']}  ({label}; {res['frames']} frames of "
             f"{res['shape'][1]} x {res['shape'][0]} px, step {res['step']:g} deg)", "",
             "| quantity | value |", "|---|---|"]
    add = lambda k, v: lines.append(f"| {k} | {v} |")  # noqa: E731
    add("frames measured ok", f"{res['ok']} / {res['frames']}")
    add("contact flag agrees with truth", f"{res['contact_agree']} / {res['ok']}")
    add("frames in contact (truth)", res["in_contact"])
    add("median / max abs L_B error", f"{res['LB_med']:.4f} / {res['LB_max']:.4f} mm")
    add("median abs z_top error", f"{res['zt_med']:.4f} mm")
    add("median / max abs R error", f"{100 * res['R_med']:.3f} / {100 * res['R_max']:.3f} % "
                                    f"({res['R_n']} frames)")
    add("L_B error within 3 reported sigma", f"{100 * res['err_cover']:.0f} %")
    add("L_B error RMS px / R error RMS px", f"{res['LB_px_rms']:.4f} / {res['R_px_rms']:.4f}")
    add("pull RMS of L_B / of R (1 for honest error bars)",
        f"{res['pull_LB']:.2f} / {res['pull_R']:.2f}")
    add("frames with both helix ends in view (truth)", res["ends_in_view"])
    add("'helix end out of view' agrees with truth", f"{res['out_of_view_agree']} / "
                                                     f"{res['frames']}")
    add("theta_c measured / true", f"{res['theta_c']:.3f} +- {res['theta_c_err']:.3f} / "
                                  f"{res['theta_c_true']:.3f} deg")
    add("abs theta_c error", f"{res['dtheta_c']:.3f} deg")
    add("theta_c method", res["theta_c_method"])
    add("R_360 relative error", f"{100 * res['R360_rel']:.3f} %")
    add("px_per_mm used / relative error", f"{res['ppm']:.4f} / {100 * res['ppm_rel']:.3f} % "
                                           f"({res['calibration']})")
    add("measure_frame time", f"{res['ms_per_frame']:.0f} ms/frame")
    if res["warnings"]:
        add("warnings", "; ".join(res["warnings"]))
    if res["failures"]:
        add("failure reasons", "; ".join(res["failures"]))
    lines += ["", "| target | measured | limit | met |", "|---|---|---|---|"]
    for k, (v, lim, ok) in verdict(res, tg).items():
        fmt = (lambda x: f"{100 * x:.3f} %") if "R" in k else (lambda x: f"{x:.3f}")
        lines.append(f"| {k} | {fmt(v)} | {fmt(lim)} | {'yes' if ok else 'NO'} |")
    return "\n".join(lines) + "\n"


#: The appearance classes the measurement must handle with no option (each
#: rendered on the fly on the paper's set-up until fixtures of them exist):
#: (scene replacements, angles start, step, count).
CLASSES = {
    "front_bright": (dict(render_lighting="front", render_polarity="bright",
                          render_background="gradient", render_seed=31), 0.0, 120.0, 16),
    "front_colour": (dict(render_lighting="front", render_channels=3,
                          render_filament_rgb=(0.75, 0.32, 0.18),
                          render_background_rgb=(0.85, 0.86, 0.8), render_specular=0.35,
                          render_specular_exponent=120.0, render_light_azimuth_deg=20.0,
                          render_seed=32), 0.0, 120.0, 16),
    "clutter": (dict(render_lighting="front", render_polarity="bright",
                     render_background="texture", render_texture_on="backdrop",
                     render_texture_rms=0.08, render_texture_grain=0.02,
                     render_objects=("ruler", "cable", "label"), render_seed=33),
                0.0, 120.0, 16),
    "cropped": (dict(render_px_per_mm=40.0, camera_px_per_mm=40.0,
                     render_crop_z_mm=(60.0, 112.0), render_crop_x_mm=(-24.0, 24.0),
                     render_seed=34), 0.0, 120.0, 16),
    "near_touching_front": (dict(clamps_separation_mm=2.6, render_lighting="front",
                                 render_seed=35), 0.0, 30.0, 19),
    "near_touching_backlit": (dict(clamps_separation_mm=2.6, render_seed=36),
                              0.0, 30.0, 19),
    "front_perspective_tilt": (dict(render_lighting="front", render_camera="perspective",
                                    render_distance_mm=800.0, render_axis_tilt_deg=3.0,
                                    render_axis_offset_px=7.0, render_seed=37),
                               0.0, 120.0, 16),
}
#: The targets for the appearance classes (no doubling): theta_c within 0.5 deg at
#: steps <= 2 deg, within max(1 deg, step / 4) otherwise.
CLASS_TARGETS = dict(LB_med=0.3, LB_max=1.0, R_med=0.01)


def class_theta_c_limit(step):
    return 0.5 if step <= 2.0 else max(1.0, step / 4)


def class_variants(only=None):
    """The appearance classes of :data:`CLASSES`, rendered on the fly."""
    from geomtrack import synth

    base = load_scene(ROOT / "geomtrack" / "data" / "paper.toml")
    for name, (kw, start, step, count) in CLASSES.items():
        if only and name not in only:
            continue
        sc = base.replace(twist_start_deg=start, twist_step_deg=step, twist_count=count, **kw)
        imgs, rows = [], []
        for img, tr in synth.render_sequence(sc):
            imgs.append(img)
            rows.append(tr)
        keys = [k for k in rows[0] if np.ndim(rows[0][k]) == 0
                and isinstance(rows[0][k], (int, float, np.integer, np.floating, bool))]
        truth = {k: np.array([r[k] for r in rows]) for k in keys}
        for k in ("px_per_mm", "theta_c_deg"):
            truth[k] = rows[0][k]
        yield name, sc, imgs, truth


def extra_variants():
    """Realism variants no fixture covers, rendered on the fly (paper set-up)."""
    from geomtrack import synth

    base = load_scene(ROOT / "geomtrack" / "data" / "paper.toml")
    base = base.replace(twist_start_deg=0.0, twist_step_deg=180.0, twist_count=10)
    variants = {
        "extra_blur": dict(render_blur_px=2.0, render_seed=21),
        "extra_noise": dict(render_photons=300.0, render_read_noise=0.01, render_seed=22),
        "extra_bright": dict(render_polarity="bright", render_background="vignetting",
                             render_seed=23),
        "extra_jpeg": dict(render_jpeg_quality=75, render_seed=24),
        "extra_16bit": dict(render_bit_depth=16, render_channels=3, render_seed=25),
        # back-lit filaments a few blur sigmas across (6.7 px, blur 1.6 px with the
        # smoothing): levels and edges from fitted blurred bars
        "extra_thin": dict(filament_radius_mm=0.6, render_px_per_mm=6.0, camera_px_per_mm=6.0,
                           render_blur_px=1.2, render_seed=26),
    }
    for name, kw in variants.items():
        sc = base.replace(**kw)
        imgs, rows = [], []
        for img, tr in synth.render_sequence(sc):
            imgs.append(img)
            rows.append(tr)
        truth = {k: np.array([r[k] for r in rows]) for k in synth.FRAME_TRUTH_KEYS}
        for k in ("px_per_mm", "theta_c_deg"):
            truth[k] = rows[0][k]
        yield name, sc, imgs, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fixtures", default=str(ROOT / "fixtures"))
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--extra", action="store_true",
                    help="also render and measure the blur/noise/polarity/JPEG/16-bit/thin variants")
    ap.add_argument("--classes", nargs="*", default=None,
                    help="also render and measure the appearance classes (front_bright, "
                         "front_colour, clutter, cropped, near_touching_front, "
                         "near_touching_backlit, front_perspective_tilt); none named: all")
    ap.add_argument("--out", default=str(ROOT / "docs" / "accuracy.md"))
    ap.add_argument("--downsample", type=int, default=1)
    args = ap.parse_args(argv)
    from geomtrack.synth import read_truth

    options = MeasureOptions(downsample=args.downsample)
    results = []
    sections = []
    refused = []
    fx = Path(args.fixtures)
    names = sorted(p.name for p in fx.iterdir() if (p / "stack.h5").exists()) if fx.exists() else []
    if args.only:
        names = [n for n in names if n in args.only]
    jobs = [(n, None) for n in names]
    for name, _ in jobs:
        d = fx / name
        scene = load_scene(d / "scene.toml")
        frames = open_frames(f"{d / 'stack.h5'}:/frames")
        truth = read_truth(d / "stack.h5")
        try:
            cols, view, dt, warns = measure_stack(scene, frames, options=options)
        except MeasureError as exc:
            # the view itself was refused: a row that says so, every target missed
            msg = f"### {name}\n\nfind_view refused the first frame: {exc}\n"
            print(msg, flush=True)
            sections.append(msg)
            refused.append((name, str(exc)))
            continue
        res = compare(name, scene, cols, view, truth, dt, warns)
        if name in CLASSES:
            # an appearance class: the class targets, whatever the scale
            tg, label = dict(CLASS_TARGETS, **{"class": True}), "appearance class"
        else:
            tg, label = targets(name, scene)
        sec = table(res, tg, label)
        print(sec, flush=True)
        sections.append(sec)
        results.append((res, tg))
    if args.extra:
        for name, scene, imgs, truth in extra_variants():
            cols, view, dt, warns = measure_stack(scene, imgs, options=options)
            res = compare(name, scene, cols, view, truth, dt, warns)
            tg, label = targets(name, scene)
            sec = table(res, tg, label)
            print(sec, flush=True)
            sections.append(sec)
            results.append((res, tg))
    if args.classes is not None:
        for name, scene, imgs, truth in class_variants(args.classes):
            cols, view, dt, warns = measure_stack(scene, imgs, options=options)
            res = compare(name, scene, cols, view, truth, dt, warns)
            tg = dict(CLASS_TARGETS, **{"class": True})
            sec = table(res, tg, "appearance class, class targets")
            print(sec, flush=True)
            sections.append(sec)
            results.append((res, tg))
    summary = ["| fixture | median dL_B mm | max dL_B mm | median dR % | dtheta_c deg | "
               "pull RMS L_B | pull RMS R | dtheta_c / sigma | targets met |",
               "|---|---|---|---|---|---|---|---|---|"]
    for name, why in refused:
        summary.append(f"| {name} | - | - | - | - | - | - | - | NOT all: view refused "
                       f"({why[:60]}) |")
    for res, tg in results:
        v = verdict(res, tg)
        missed = [k for k, (*_, ok) in v.items() if not ok]
        met = "all" if not missed else "NOT all: " + ", ".join(missed)
        with np.errstate(invalid="ignore", divide="ignore"):
            tpull = res["dtheta_c"] / res["theta_c_err"]
        summary.append(f"| {res['name']} | {res['LB_med']:.4f} | {res['LB_max']:.4f} | "
                       f"{100 * res['R_med']:.3f} | {res['dtheta_c']:.3f} | "
                       f"{res['pull_LB']:.2f} | {res['pull_R']:.2f} | {tpull:.2f} | {met} |")
    head = ("# Measurement accuracy on the synthetic fixtures\n\n"
            "Written by `python scripts/accuracy_measure.py"
            + (" --extra" if args.extra else "")
            + (" --classes" if args.classes is not None else "") + "` "
            f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}); errors are measured "
            "against the ground truth stored with each stack. Targets: at >= 15 "
            "px/mm and default realism, median |L_B error| <= 0.3 mm, max <= 1 mm, median "
            "|R error| <= 1 %, |theta_c error| <= 0.5 deg with 1-degree steps and <= 3 deg "
            "with 30-degree steps; twice those under degraded realism (blur, noise, tilt, "
            "perspective, front lighting, inverted polarity, JPEG, 16 bit); at 5 px/mm "
            "median |L_B error| <= 1 mm and |R error| <= 3 %. theta_c targets apply only "
            "to sequences with 1- or 30-degree steps. The appearance classes (rendered on "
            "the fly, `--classes`) are held to the targets for real-camera appearances, not doubled: median "
            "|L_B error| <= 0.3 mm and max <= 1 mm over the frames measured 'ok' (a "
            "frame whose helix end is out of view is not: it must say so), median |R "
            "error| <= 1 %, |theta_c error| <= 0.5 deg at steps <= 2 deg and <= max(1 "
            "deg, step/4) otherwise.\n\n## Summary\n\n")
    text = head + "\n".join(summary) + "\n\n## Per fixture\n\n" + "\n".join(sections)
    print("\n".join(summary))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
