"""Error against run time of the model's and the pipeline's settings, the presets and their costs.

Model (the paper's set-up, 0 to 5 turns): every combination of angle step,
radius mode and closed form instead of the full model. Error of the energy,
torque and l_B against a refined dense evaluation (the consistent model at
0.05 degree steps, itself checked at 40 angles against a brute-force minimisation
over a 20001-point l_B grid refined by golden section, with the torque checked
against a central difference of that minimum), the coarse curve interpolated
linearly onto the reference angles: what a user sees between the angles asked
for. Run time: the median of repeated evaluations in this process.

Pipeline: :class:`geomtrack.measure.MeasureOptions` settings (downsample,
subpixel, row_step, levels) on the fixtures ``paper_coarse`` (L_B and R against
the truth) and ``fine_contact`` (theta_c). Run time: the median over frames of the
time of one :func:`geomtrack.measure.measure_frame` call.

Writes ``docs/error_vs_runtime.md`` and ``docs/img/error_vs_runtime.png``; the
default and the presets of :mod:`geomtrack.presets` are marked.

Usage::

    python scripts/error_vs_runtime.py [--quick] [--out docs/error_vs_runtime.md]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import geomtrack.model as model  # noqa: E402
from geomtrack import presets  # noqa: E402

FIX = ROOT / "fixtures"
PAPER = dict(R0=1.27e-3, L0=0.172 / 1.14, L=0.172, W=0.040, mu=1.43e6)
TURNS = 5


# --- model -------------------------------------------------------------------
def reference(pair, *, step_deg=0.05):
    """The dense consistent-radius evaluation all model settings are compared with.

    Returns
    -------
    theta : (N,) ndarray, rad
    E, M, l_B : (N,) ndarrays, J, N m, 1
    """
    th = np.radians(np.arange(0.0, 360.0 * TURNS + step_deg / 2, step_deg))
    s = model.solve(pair, th)
    return th, s.energy, s.torque, s.l_B


def _brute_energy(pair, th, *, n=20001):
    """min over l_B of E(th, l_B): dense grid then golden section, J (after contact)."""
    from scipy.optimize import minimize_scalar

    lb = np.linspace(0.0, 1.0, n)
    E = model.energy_at(pair, np.full(n, th), lb)
    k = int(np.argmin(E))
    a, b = lb[max(k - 1, 0)], lb[min(k + 1, n - 1)]
    res = minimize_scalar(lambda x: float(model.energy_at(pair, np.array([th]),
                                                          np.array([x]))[0]),
                          bounds=(a, b), method="bounded",
                          options={"xatol": 1e-13 * max(b, 1e-300)})
    return min(float(res.fun), float(E[k]))


def check_reference(pair, *, n_angles=40):
    """Largest relative deviation of the reference from a brute-force evaluation.

    Returns
    -------
    dE, dM : float
        max |E_ref - E_bf| / E_bf and max |M_ref - M_fd| / M_fd over angles after
        contact, M_fd the central difference (h = 1e-4 rad) of the brute-force
        minimum.
    """
    thc = model.theta_c(pair)
    th = np.linspace(thc + 0.05, TURNS * 2 * math.pi, n_angles)
    sol = model.solve(pair, th)
    dE = dM = 0.0
    h = 1e-4
    for i, t in enumerate(th):
        Eb = _brute_energy(pair, t)
        Mfd = (_brute_energy(pair, t + h) - _brute_energy(pair, t - h)) / (2 * h)
        dE = max(dE, abs(sol.energy[i] - Eb) / Eb)
        dM = max(dM, abs(sol.torque[i] - Mfd) / Mfd)
    return dE, dM


def model_settings(quick):
    steps = (10.0, 2.0, 1.0, 0.25) if quick else (10.0, 5.0, 2.0, 1.0, 0.5, 0.25, 0.1)
    out = []
    for st in steps:
        for radius in ("consistent", "frozen"):
            out.append(presets.ModelPreset(f"{radius} {st:g} deg", step_deg=st,
                                           radius=radius))
    for tol in ((1e-4,) if quick else (1e-2, 1e-4, 1e-8)):
        out.append(presets.ModelPreset(f"consistent 1 deg, tol {tol:g}", step_deg=1.0,
                                       tol=tol))
    for st in ((1.0,) if quick else (1.0, 0.1)):
        out.append(presets.ModelPreset(f"closed form {st:g} deg", step_deg=st,
                                       closed_form=True))
    return out


def _median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def model_errors(pair, ref, setting, *, repeats):
    """Error figures and median run time of one model setting."""
    th_r, E_r, M_r, lb_r = ref
    th = np.radians(np.arange(0.0, 360.0 * TURNS + setting.step_deg / 2, setting.step_deg))
    E, M, lb = presets.model_curve(pair, th, preset=setting)
    t = _median_time(lambda: presets.model_curve(pair, th, preset=setting), repeats)
    thc = model.theta_c(pair)
    # the torque and l_B jump at theta_c: the cell that straddles it is left out of
    # their errors (reported apart as the contact angle's resolution)
    j = np.searchsorted(th, thc)
    lo, hi = th[max(j - 1, 0)], th[min(j, th.size - 1)]
    away = (th_r < lo) | (th_r > hi)
    Ei, Mi, li = (np.interp(th_r, th, y) for y in (E, M, lb))
    return {
        "name": setting.name, "step": setting.step_deg, "radius": setting.radius,
        "tol": setting.tol,
        "closed_form": setting.closed_form, "n": th.size, "seconds": t,
        "E": float(np.max(np.abs(Ei - E_r)) / np.max(np.abs(E_r))),
        "M": float(np.max(np.abs(Mi - M_r)[away]) / np.max(np.abs(M_r))),
        "l_B": float(np.max(np.abs(li - lb_r)[away])),
    }


def _model_preset_rows():
    """(label, ModelPreset) of the default and the named presets."""
    return [(n, presets.model_preset(n)) for n in presets.PRESETS]


# --- pipeline ----------------------------------------------------------------
def pipeline_settings(quick):
    base = [("default", {}), ("downsample 2", {"downsample": 2}),
            ("downsample 4", {"downsample": 4}), ("no subpixel", {"subpixel": False}),
            ("row_step 1", {"row_step": 1}), ("row_step 4", {"row_step": 4}),
            ("row_step 8", {"row_step": 8}), ("row_step 16", {"row_step": 16}),
            ("levels view", {"levels": "view"}),
            ("downsample 2, row_step 8", {"downsample": 2, "row_step": 8})]
    if quick:
        base = [b for b in base if b[0] in ("default", "downsample 4", "row_step 8")]
    for n in ("fast", "precise"):
        base.append((f"preset {n}", dict(presets.pipeline_preset(n).options)))
    return base


def _load(name):
    from geomtrack.frames import open_frames
    from geomtrack.scene import load_scene
    from geomtrack.synth import read_truth

    d = FIX / name
    return (load_scene(d / "scene.toml"), open_frames(f"{d / 'stack.h5'}:/frames"),
            read_truth(d / "stack.h5"))


def measure_fixture(scene, frames, truth, options, *, every=1):
    """Measure (every ``every``-th frame of) a fixture; per-frame times and errors."""
    from geomtrack.measure import measure_frame
    from geomtrack.sequence import estimate_theta_c
    from geomtrack.view import find_view

    n = len(frames)
    idx = np.arange(0, n, every)
    theta = scene.angles_deg(n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        view = find_view(frames[0], scene, options=options.view)
        rows, ts, tr = [], [], []
        for i in idx:
            t0 = time.perf_counter()
            img = frames[int(i)]
            tr.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            rows.append(measure_frame(img, view, scene, theta[i], options=options))
            ts.append(time.perf_counter() - t0)
    col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
    ok = col("status") == "ok"
    c_true = truth["contact"][idx].astype(bool)
    both = ok & c_true
    dLB = np.abs(col("L_B_mm") - truth["L_B_mm"][idx])[both]
    Rm = col("R_mm")
    R_ok = both & np.isfinite(Rm)
    dR = np.abs(Rm / truth["R_mm"][idx] - 1)[R_ok]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tc, _, _ = estimate_theta_c(theta[idx], col("contact").astype(bool) & ok,
                                    np.where(ok, col("L_B_mm"), np.nan),
                                    L_B_err_mm=col("L_B_err_mm"), scene=scene,
                                    R_mm=np.where(ok, Rm, np.nan))
    return {"ms": 1e3 * statistics.median(ts), "read_ms": 1e3 * statistics.median(tr),
            "ok": int(ok.sum()), "n": int(idx.size),
            "LB": float(np.median(dLB)) if dLB.size else math.nan,
            "R": float(np.median(dR)) if dR.size else math.nan,
            "theta_c": abs(tc - float(truth["theta_c_deg"]))}


def pipeline_errors(quick, progress=True):
    from geomtrack.measure import MeasureOptions

    coarse = _load("paper_coarse")
    fine = _load("fine_contact")
    out = []
    for name, kw in pipeline_settings(quick):
        opt = MeasureOptions(**kw)
        a = measure_fixture(*coarse, opt, every=3 if quick else 1)
        b = measure_fixture(*fine, opt, every=1)
        out.append({"name": name, "options": kw, "ms": a["ms"], "ms_fine": b["ms"],
                    "read_ms": a["read_ms"],
                    "LB": a["LB"], "R": a["R"], "theta_c": b["theta_c"],
                    "ok": f"{a['ok'] + b['ok']}/{a['n'] + b['n']}"})
        if progress:
            print(f"  pipeline {name}: {a['ms']:.0f} ms/frame", file=sys.stderr, flush=True)
    return out


# --- report ------------------------------------------------------------------
def plot(mrows, prows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    ax = axes[0]
    for key, mk, lab in (("E", "o", "energy / max E"), ("M", "s", "torque / max M"),
                         ("l_B", "^", "l_B (absolute)")):
        for radius, cf, ls in (("consistent", False, "-"), ("frozen", False, "--"),
                               ("consistent", True, ":")):
            # the step sweep at the default tolerance (the tol sweep is in the table)
            rs = [r for r in mrows if r["radius"] == radius and r["closed_form"] == cf
                  and (cf or r["tol"] == 1e-14)]
            if not rs:
                continue
            rs.sort(key=lambda r: r["seconds"])
            tag = "closed form" if cf else radius
            ax.loglog([1e3 * r["seconds"] for r in rs],
                      [max(r[key], 1e-17) for r in rs], ls, marker=mk,
                      label=f"{lab}, {tag}", ms=4)
    for r in mrows:
        if r.get("preset"):
            ax.annotate(r["preset"], (1e3 * r["seconds"], max(r["E"], 1e-17)),
                        xytext=(4, 6), textcoords="offset points", fontsize=8,
                        color="crimson", weight="bold")
            ax.plot(1e3 * r["seconds"], max(r["E"], 1e-17), "*", ms=12, color="crimson")
    ax.set_xlabel("run time, ms (median, 5 turns)")
    ax.set_ylabel("max error against the dense reference")
    ax.set_title("model (paper's set-up)")
    ax.legend(fontsize=6, ncol=1)
    ax = axes[1]
    for key, mk, lab in (("LB", "o", "median |dL_B|, mm"), ("R", "s", "median |dR|/R"),
                         ("theta_c", "^", "|d theta_c|, deg")):
        ax.loglog([r["ms"] for r in prows], [max(r[key], 1e-6) for r in prows], mk,
                  label=lab)
    for r in prows:
        if r["name"] not in ("default", "preset fast", "preset precise"):
            ax.annotate(r["name"], (r["ms"], max(r["LB"], 1e-6)), xytext=(3, -9),
                        textcoords="offset points", fontsize=6, color="0.35")
    for r in prows:
        if r["name"] in ("default", "preset fast", "preset precise"):
            up = {"default": 6, "preset fast": 6, "preset precise": 16}[r["name"]]
            ax.annotate(r["name"].replace("preset ", ""), (r["ms"], max(r["LB"], 1e-6)),
                        xytext=(4, up), textcoords="offset points", fontsize=8,
                        color="crimson", weight="bold")
            ax.plot(r["ms"], max(r["LB"], 1e-6), "*", ms=12, color="crimson")
    ax.set_xlabel("run time per frame, ms (median over frames)")
    ax.set_ylabel("error against fixture truth")
    ax.set_title("pipeline (fixtures paper_coarse, fine_contact); labels at dL_B")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(mrows, prows, refcheck, *, quick, seconds, img):
    L = ["# Error against run time", "",
         f"Generated by `python scripts/error_vs_runtime.py{' --quick' if quick else ''}` "
         f"in {seconds:.0f} s on a shared 2-core machine (times are medians in one "
         "process: compare them with each other, not across machines; on this shared "
         "machine they vary by tens of per cent from run to run). "
         f"Presets: `geomtrack/presets.py`; the figure is `{img}`.", "",
         f"![error against run time]({img})", "",
         "## Model", "",
         "The paper's set-up (R0 = 1.27 mm, L = 172 mm, L/L0 = 1.14, W = 40 mm), 0 to 5 "
         "turns. Reference: the consistent-radius model at 0.05 degree steps. Its own "
         "error, against a brute-force minimisation over l_B (20001-point grid, golden "
         "section) at 40 angles after contact: energy "
         f"{refcheck[0]:.2g} relative, torque {refcheck[1]:.2g} relative (against a "
         "central difference of the brute-force minimum, h = 1e-4 rad, whose own error "
         "is ~1e-8). Errors: the curve interpolated linearly onto the reference angles; "
         "energy and torque over their maxima, l_B absolute; the cell holding theta_c "
         "(where M and l_B jump) is left out of the torque and l_B errors. "
         "`tol` is `model.solve`'s relative tolerance of l_B (default 1e-14).", "",
         "| setting | angles | run time (ms) | energy | torque | l_B | preset |",
         "|---|---|---|---|---|---|---|"]
    for r in mrows:
        L.append(f"| {r['name']} | {r['n']} | {1e3 * r['seconds']:.1f} | {r['E']:.2g} | "
                 f"{r['M']:.2g} | {r['l_B']:.2g} | {r.get('preset', '')} |")
    L += ["", "Reading it: the angle step dominates the error of the full model (linear "
          "interpolation, error ~ step^2); a looser `tol` saves only a part of the time "
          "(the bracketing grid, not the secant, dominates) and costs torque accuracy "
          "first order in it; the frozen radius is a modelling choice, not a "
          "numerical error, and it sets a floor of a few per cent on the paper's set-up "
          "that no step removes; the Hookean closed forms are cheapest and furthest off "
          "outside their small-strain regime.", "",
          "## Pipeline", "",
          "Fixture `paper_coarse` (61 frames, 30 degree steps, 2832 x 752 px) for L_B and "
          "R, `fine_contact` (22 frames, 1 degree steps through theta_c) for theta_c. "
          "Run time: median time of one `measure_frame` call on paper_coarse"
          + (" (every third frame in --quick)" if quick else "") + "; reading and decoding "
          "a frame from the HDF5 stack, which no option changes, takes a further "
          f"{statistics.median([r['read_ms'] for r in prows]):.0f} ms (median). "
          "Workers (processes) "
          "divide the wall time of a run by up to their number and change no error; they "
          "are not on the curve.", "",
          "| setting | options | ms/frame (paper_coarse) | ms/frame (fine_contact) | "
          "median abs dL_B (mm) | median abs dR/R | abs d theta_c (deg) | frames ok |",
          "|---|---|---|---|---|---|---|---|"]
    for r in prows:
        opts = ", ".join(f"{k}={v}" for k, v in r["options"].items()) or "(defaults)"
        L.append(f"| {r['name']} | {opts} | {r['ms']:.0f} | {r['ms_fine']:.0f} | "
                 f"{r['LB']:.4f} | {r['R']:.2e} | {r['theta_c']:.4f} | {r['ok']} |")
    L += ["", "Reading it: `row_step` and `downsample` are the knobs that buy time (the "
          "analysis is per row); `subpixel=False` loses accuracy and saves nothing; "
          "`levels=view` changes little. The default row step is px_per_mm // 10 "
          "(every row below 20 px/mm), so at these fixtures' 15 px/mm `precise` equals "
          "the default; it differs at higher resolution."]
    over = [r["name"] for r in prows if not (r["LB"] <= 0.3 and r["R"] <= 0.01)]
    L[-1] += (" Outside the accuracy targets (median 0.3 mm in L_B, 1 % in R): "
              + ", ".join(f"`{n}`" for n in over) + "." if over else
              " Every setting stays inside the accuracy targets (median 0.3 mm in L_B, 1 % "
              "in R).")
    L += ["", "## Presets", "",
          "`geomtrack model --fast` / `--precise` and `geomtrack measure --fast` / "
          "`--precise` select them (an explicit `--step-deg` wins); no flag is the "
          "default. In Python: `geomtrack.presets.model_preset(name)`, "
          "`pipeline_preset(name).measure_options()`.", "",
          "| preset | model | pipeline |", "|---|---|---|"]
    for n in presets.PRESETS:
        m = presets.model_preset(n)
        p = presets.pipeline_preset(n)
        mtxt = ("closed form" if m.closed_form else f"radius {m.radius}, tol {m.tol:g}") \
            + f", step {m.step_deg:g} deg"
        ptxt = ", ".join(f"{k}={v}" for k, v in p.options.items()) or "MeasureOptions()"
        L.append(f"| {n} | {mtxt} | {ptxt}, workers {p.workers} |")
    return "\n".join(L) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer settings (under two minutes)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "error_vs_runtime.md"))
    ap.add_argument("--img", default=None, help="PNG path (default docs/img/...)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out = Path(args.out)
    img = Path(args.img) if args.img else out.parent / "img" / "error_vs_runtime.png"
    pair = model.FilamentPair(**PAPER)
    ref = reference(pair)
    refcheck = check_reference(pair, n_angles=8 if args.quick else 40)
    repeats = 3 if args.quick else 7
    mrows = [model_errors(pair, ref, s, repeats=repeats) for s in model_settings(args.quick)]
    for name, p in _model_preset_rows():
        hit = [r for r in mrows if r["step"] == p.step_deg and r["radius"] == p.radius
               and r["closed_form"] == p.closed_form and r["tol"] == p.tol]
        if hit:
            hit[0]["preset"] = name
        else:
            r = model_errors(pair, ref, p, repeats=repeats)
            r["name"], r["preset"] = f"preset {name}", name
            mrows.append(r)
    print("model done", file=sys.stderr, flush=True)
    prows = pipeline_errors(args.quick)
    try:
        rel = img.relative_to(out.parent)
    except ValueError:
        rel = img
    plot(mrows, prows, img)
    text = report(mrows, prows, refcheck, quick=args.quick,
                  seconds=time.perf_counter() - t0, img=str(rel))
    out.write_text(text)
    print(f"wrote {out} and {img}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
