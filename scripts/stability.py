"""Numerical stability of the model on extreme set-ups, and the pipeline on hard frames.

Sweeps W/D0 from touching (W = D0/sqrt(lambda0): the stretched filaments touch
untwisted) and 1, 1 + 1e-12 up to 100; L/L0 from 1 and 1 + 1e-12 up to 3;
R0/L0 from 1e-5 to 0.2; twist up to 50 turns; the parameters and the angles given
as float64 and as float32. Each set-up is checked for

* ``finite``: every array of :func:`model.solve` finite (both radius modes);
* ``energy_monotone``: E(theta) non-decreasing (M >= 0 for theta >= 0);
* ``torque_sign``: no negative torque;
* ``continuity``: no jump in E, M or l_B other than the torque jump at theta_c
  (an interval whose change stays as large as its neighbours' change times 20
  after four bisections is a jump; a smooth change halves with each one);
* ``round_trip``: M -> theta -> M through :func:`model.invert_torque`: the
  angle is among the roots and every root gives back M;
* ``radius_modes``: the two radius modes agree exactly before contact and, where
  the extra stretch lambda/lambda0 - 1 stays below 10 %, within five times it after
  contact (their only difference is R = R0/sqrt(lambda) against R0/sqrt(lambda0));
  beyond that the difference is reported, not failed;
* ``float32``: the float32 input gives finite values within a relative
  1e-3 of the float64 run (float32 rounds the input by 6e-8 relative; the
  difference is amplified near touching, where theta_c ~ sqrt(gap)), or a clear
  ModelError.

An exception other than :class:`model.ModelError` is a crash, and a failure.

Load mode (``model.solve(pair, theta, load=F)``, :func:`sweep_load`): W from
touching (under the load) to 100 diameters, R0/L0 from 1e-5 to 0.2, loads from
1e-9 to 1e3 times mu pi R0^2, both radius modes, 50 turns; checked for finite
outputs, a potential that never falls, a non-negative torque, continuity and the
axial force equal to the load (:func:`geomtrack.stability.check_load_setup`).
Ring bundles of n = 3 to 6 (:func:`sweep_bundles`): W from the ring's touching
diameter to 100 times it, at fixed distance and under their pre-stretch tension
(:func:`geomtrack.stability.check_bundle_setup`). Ring bundles of n = 3 to 6 in
load mode (``model.solve(bundle, theta, load=F)``, :func:`sweep_bundle_load`): loads
from 1e-9 to 1e3 times mu pi R0^2 (and 10), W at 1.02 and 1.5 times the touching
diameter of the untwisted ring under the load and the paper's W = 40 mm, the paper's
slender R0/L0 = 0.0084, 0 to 6 turns; checked for finite outputs, the potential and
the torque, the axial force equal to the load, L(0) = L_u and, independently, the
fixed-distance bundle at the solution's L
(:func:`geomtrack.stability.check_bundle_load_setup`). Set-ups without a solution
(zero, negative, non-finite loads, overlapping filaments, n out of range, ...:
:func:`geomtrack.stability.refusals`) must raise a ModelError naming the culprit.

Then the pipeline on hard frames (:func:`hard_frames`): filaments touching the
image border, one out of view, very low contrast, saturation, frames out of
order, tilts up to and beyond what the pipeline supports; each must end with a
clear status or error, never an ``ok`` frame with a wrong number.

Usage::

    python scripts/stability.py [--quick] [--workers N] [--out docs/stability.md]
        [--parts pairs,load,bundles,bundle_load,refusals,frames]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geomtrack.stability import (F_NAT as F_NAT_N, BUNDLE_CHECKS, BUNDLE_L_OVER_L0,  # noqa: E402
                                 BUNDLE_LOAD_ANGLES, BUNDLE_LOAD_CHECKS,
                                 BUNDLE_LOAD_FACTORS, BUNDLE_LOAD_N, BUNDLE_LOAD_TURNS,
                                 BUNDLE_LOAD_W, BUNDLE_N, BUNDLE_R0_OVER_L0, BUNDLE_W,
                                 CHECKS, L_OVER_L0, LOAD_CHECKS, LOAD_FACTORS,
                                 LOAD_R0_OVER_L0, LOAD_W, PAPER_L0, PAPER_W, QUICK,
                                 R0_OVER_L0, W_OVER_D0, check_bundle_load_setup,
                                 check_bundle_setup, check_load_setup, check_setup,
                                 refusals)


def _one(args):
    kind = args[0]
    if kind == "load":
        _, w, r, f, turns, n = args
        return check_load_setup(w, r, f, turns=turns, n=n)
    if kind == "bundle":
        _, nf, w, l, r, turns, n = args
        return check_bundle_setup(nf, w, l, r, turns=turns, n=n)
    if kind == "bundle_load":
        _, nf, w, f, turns, n = args
        return check_bundle_load_setup(nf, w, f, turns=turns, n=n)
    _, w, l, r, turns, n, samples = args
    return check_setup(w, l, r, turns=turns, n=n, samples=samples)


def _run(jobs, *, workers, progress, label):
    rows = []
    if workers > 1:
        from multiprocessing import Pool

        with Pool(workers) as pool:
            for k, row in enumerate(pool.imap(_one, jobs)):
                rows.append(row)
                if progress:
                    print(f"\r{label} {k + 1}/{len(jobs)}", end="", file=sys.stderr,
                          flush=True)
    else:
        for k, job in enumerate(jobs):
            rows.append(_one(job))
            if progress:
                print(f"\r{label} {k + 1}/{len(jobs)}", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    return rows


#: Load-mode and bundle sweeps: 50 turns on LB_ANGLES uniform angles (plus the
#: points around theta_c and at small twist)
LB_TURNS, LB_ANGLES = 50, 80
QUICK_LOAD = dict(w=(1.0, 16.0), r=(1e-5, 1e-2), f=(1e-9, 1.0, 1e3))
QUICK_BUNDLE = dict(n=(3, 6), w=(1.0 + 1e-12, 100.0), l=(1.14,), r=(1e-2,))


def sweep_load(*, quick=False, progress=True, workers=1):
    """The load-mode set-ups: W over the untwisted diameter under the load, R0/L0,
    load over mu pi R0^2."""
    g = QUICK_LOAD if quick else dict(w=LOAD_W, r=LOAD_R0_OVER_L0, f=LOAD_FACTORS)
    jobs = [("load", w, r, f, LB_TURNS, LB_ANGLES)
            for w, r, f in itertools.product(g["w"], g["r"], g["f"])]
    return _run(jobs, workers=workers, progress=progress, label="load")


def sweep_bundles(*, quick=False, progress=True, workers=1):
    """The ring-bundle set-ups: n, W over the ring's touching diameter, L/L0, R0/L0."""
    g = QUICK_BUNDLE if quick else dict(n=BUNDLE_N, w=BUNDLE_W, l=BUNDLE_L_OVER_L0,
                                        r=BUNDLE_R0_OVER_L0)
    jobs = [("bundle", nf, w, l, r, LB_TURNS, LB_ANGLES)
            for nf, w, l, r in itertools.product(g["n"], g["w"], g["l"], g["r"])]
    return _run(jobs, workers=workers, progress=progress, label="bundles")


def sweep_bundle_load(*, quick=False, progress=True, workers=1):
    """Ring bundles of n = 3 to 6 in load mode: n, W over the touching diameter of
    the untwisted ring under the load (or the paper's 40 mm), load over mu pi R0^2.
    The quick sweep is the same (about 20 s)."""
    jobs = [("bundle_load", nf, w, f, BUNDLE_LOAD_TURNS, BUNDLE_LOAD_ANGLES)
            for nf, w, f in itertools.product(BUNDLE_LOAD_N, BUNDLE_LOAD_W,
                                              BUNDLE_LOAD_FACTORS)]
    return _run(jobs, workers=workers, progress=progress, label="bundle load")


def sweep(*, quick=False, progress=True, workers=1):
    """Every set-up of the sweep; the quick one is a subset of the full one."""
    if quick:
        grid = itertools.product(QUICK["w"], QUICK["l"], QUICK["r"])
        turns, n, samples = 50, 300, 2
    else:
        grid = itertools.product(W_OVER_D0, L_OVER_L0, R0_OVER_L0)
        turns, n, samples = 50, 600, 2
    jobs = [("pair", w, l, r, turns, n, samples) for w, l, r in grid]
    rows = _run(jobs, workers=workers, progress=progress, label="pairs")
    return rows, turns, n


#: What earlier runs of this sweep found, and what was done (kept with the script so
#: that the regenerated report says it).
HISTORY = """\
The first full run (model at commit 9da8375) flagged 30 of 140 set-ups:

1. **Spurious root of the consistent-radius fixed point** (11 set-ups: W/D0 = 1 or
   1 + 1e-12 with L/L0 = 1, 1 + 1e-12 or 1.01 and R0/L0 = 0.01 or 0.2; W/D0 = 1.02,
   L/L0 = 1, R0/L0 = 0.2). Just after contact, Newton's method in
   `model.kinematics._solve_s` landed on a root of the fixed point with
   theta < theta_c(s), where Dq < 0 enters only through Dq^2: lambda = 1.145 instead
   of 1 + 3e-13 at 1.001 theta_c (W/D0 = L/L0 = 1 + 1e-12, R0/L0 = 0.2), so E jumped
   by 8e-3 J, fell again, and M went negative (-0.026 N m). **Fixed** in
   `model/kinematics.py`: when the pair starts apart (g0 > 0) the root is bracketed
   by s <= W sin(theta/2), which is theta >= theta_c(s), where the helix exists.
   Regression test: `tests/test_stability.py::test_fixed_point_stays_on_the_branch_of_lambda0_near_touching`
   and the sweep's corners in the same file.
2. **The contact jump a hair away from theta_c** (19 set-ups, jumps of 1e-12 to
   1e-3 N m inside intervals of 1e-9 rad next to theta_c): `solve` flags contact
   from its theta_c while each angle's helix uses theta_c(s) of its own fixed
   point; the two differ by rounding, so the documented torque jump can sit a few
   1e-9 (relative) to one side. Not a model failure: the check now excuses jumps
   within 1e-8 relative of theta_c.
3. **float32 input of a touching pair** (W = D0/sqrt(L/L0)): rounding W to float32
   can put it below the stretched diameter; `FilamentPair` then raises a clear
   ModelError naming W and the diameter (listed under "Clear errors" below).
   Everywhere else float32 input agrees with float64 in energy to 4e-6 relative or
   better (typically 2e-7, the float32 rounding of the inputs; most where the
   filaments nearly touch, since theta_c ~ sqrt(gap) amplifies that rounding).
"""



#: What the first runs of the load-mode and bundle scans found, and what was done.
LOAD_HISTORY = """\
The first runs of this scan (model at commit e199fdf) found, and `model/load.py` now
does:

1. **A root search that stopped on the wrong side** (fat filaments after many turns
   under a tension: R0/L0 = 0.01, W/D_u = 16, 0.74 mu pi R0^2, 260 rad): the axial
   force falls with L far below the root, the secant pointed down and, clipped to
   the known lower end, stopped there as converged: L = 1.02 L0 with the axial force
   -1.56 times the load, behind a ModelWarning, instead of the root at 1.873 L0.
   **Fixed**: where F < load the step now expands upwards. Regression test:
   `tests/test_stability.py::test_load_mode_after_many_turns_finds_the_root_above_a_falling_force`.
2. **A bracket end from a loose evaluation**: the first evaluation of each angle takes
   l_B to 1e-6 only, which at loads of 1e-9 mu pi R0^2 gives the force's sign wrong
   (-633 instead of +382 times the load); taken as a bracket end it trapped the
   iteration. **Fixed**: only evaluations at the full tolerance bound the root.
3. **Distances shorter than the filaments allow** (pairs and rings of 3 touching
   untwisted under their own pre-stretch tension, theta_c = 0, at 1e-9 to 1e-6 rad
   of twist): the iteration stepped below L_u, where R0/sqrt(lambda) > W/2 and the
   fixed point holds R at W/2: axial forces 1e29 to 1e54 times the load, torques of
   +-3.5e30 N m, NaN over a ring of 3. **Fixed**: such a distance counts as below
   any load. Regression test:
   `tests/test_stability.py::test_touching_under_load_small_twist_balances_the_load`.
4. **Results far off the load behind a warning**: wherever the iteration does not
   converge, `solve` returned the last iterate with a ModelWarning, with forces up to
   1e16 times the load off and torques of the wrong sign. **Now** an angle off by
   more than 1e-3 of the load (plus what rounding L to 8 ulps costs at the
   filaments' stiffness) is a ModelError naming the angle, the force and L; smaller
   misses still warn. The frozen radius refuses any unbalanced angle (after fix 1
   it had wandered to L = 100 L0, 2e5 times the load off, where before the
   contraction check refused it). Those set-ups are listed as refused below: a
   clear error, not a result.

Not fixed (the run below lists each): loads of 1e-9 to 1e-3 mu pi R0^2 on
touching, fat (R0/L0 = 0.2) or far-apart filaments, where the iteration does not
balance the load to 1e-3 at some angle, are now refused with a ModelError (25 of
the 75 set-ups in the consistent radius, every one at such a load); misses between
1e-9 (plus rounding) and 1e-3 of the load remain a ModelWarning (force_balance);
at 1e3 mu pi R0^2 on slender filaments (L0 = 127 m, L_u = 63.5 km) the potential
holds load * L ~ 5e8 J against elastic energies of 1e-9 J, so E and the held
stretch's torque are at rounding (a falling E, a torque of -1.2e-8 N m at theta_c);
and small l_B jumps (1e-5) of touching fat pairs near 1e-4 rad are not explained.
For rings, the bundles' load mode misses the load by up to 4e-5 relative (behind a
ModelWarning) for fat filaments, and the contact torque jump of nearly touching fat
rings (n = 4 to 6) lands 1e-9 outside the 1e-8 window the check excuses.

The `force_balance` tolerance is 1e-9 of the load plus the force that rounding L to
8 ulps costs at the filaments' stiffness 2 pi R0^2 mu (1 + 2/lambda^3)/L0: at a load
of 1e-9 mu pi R0^2 that term is about 1e-6 of the load, and no double-precision L
does better.
"""

# --- the pipeline on hard frames -------------------------------------------------
def _small_scene(n=200, step=10.0, **render):
    from geomtrack.scene import scene_from_dict

    r = dict(px_per_mm=10.0, blur_px=0.8, seed=3)
    r.update(render)
    return scene_from_dict({
        "filament": {"radius_mm": 1.27, "relaxed_length_mm": 70.0, "shear_modulus_MPa": 1.43},
        "clamps": {"separation_mm": 12.0, "distance_mm": 80.0},
        "twist": {"start_deg": 0.0, "step_deg": step, "count": n},
        # tone stated: the cases (the saturation gains' clipped shares among
        # them) were made on frames written as light
        "camera": {"px_per_mm": 10.0, "tone": "linear"}, "render": r})


def _saturate(gain):
    def f(a):
        return np.clip(a.astype(float) * gain, 0, np.iinfo(a.dtype).max).astype(a.dtype)
    return f


def _paint_half(a):
    a = a.copy()
    a[:, : a.shape[1] // 2] = np.median(a)
    return a


def hard_frame_cases():
    """(name, scene, perturb of every frame, perturb of later frames only) per case."""
    sc = _small_scene()
    return [
        ("filaments touching the image border (130 px wide)", _small_scene(width_px=130),
         None, None),
        ("a filament half outside the image", _small_scene(axis_offset_px=50,
                                                           width_px=200), None, None),
        ("one filament out of view", _small_scene(axis_offset_px=85, width_px=200),
         None, None),
        ("one filament painted out of later frames", sc, None, _paint_half),
        ("very low contrast (0.03)", _small_scene(contrast=0.03), None, None),
        ("very low contrast (0.01)", _small_scene(contrast=0.01), None, None),
        ("saturation, gain 1.2 (0.7 % clipped)", sc, _saturate(1.2), None),
        ("saturation, gain 1.5 (74 % clipped)", sc, _saturate(1.5), None),
        ("saturation, gain 2.5", sc, _saturate(2.5), None),
        ("tilt 20 degrees", _small_scene(axis_tilt_deg=20.0), None, None),
        ("tilt 45 degrees (the renderer's limit)", _small_scene(axis_tilt_deg=45.0),
         None, None),
        ("axis across the image (frame turned by 90 degrees)", sc,
         lambda a: np.ascontiguousarray(np.rot90(a)), None),
    ]


def hard_frames(*, thetas=(0.0, 300.0, 700.0)):
    """Outcome of the pipeline on each hard case: error, statuses, errors of ok frames."""
    import warnings

    from geomtrack import synth
    from geomtrack.measure import MeasureError, measure_frame
    from geomtrack.run import measure_sequence
    from geomtrack.view import find_view

    out = []
    for name, sc, every, later in hard_frame_cases():
        img0, _ = synth.render_frame(sc, 0.0)
        if every:
            img0 = every(img0)
        row = {"case": name, "outcome": "", "silent_wrong": False}
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                view = find_view(img0, sc)
        except MeasureError as exc:
            row["outcome"] = f"MeasureError: {exc}"
            out.append(row)
            continue
        parts = [f"view warning: {w.message}" for w in caught]
        for i, th in enumerate(thetas):
            img, t = synth.render_frame(sc, th, index=i + 1)
            img = every(img) if every else (later(img) if later else img)
            r = measure_frame(img, view, sc, th)
            if r["status"] == "ok":
                dL = abs(r["L_B_mm"] - t["L_B_mm"])
                dR = abs(r["R_mm"] / t["R_mm"] - 1) if t["contact"] else 0.0
                wrong = (bool(r["contact"]) != bool(t["contact"]) or dL > 0.3
                         or (np.isfinite(dR) and dR > 0.01))
                row["silent_wrong"] |= wrong
                parts.append(f"{th:g} deg ok, dL_B {dL:.3f} mm, dR/R "
                             f"{100 * dR:.2f} %" + (" **WRONG**" if wrong else ""))
            else:
                parts.append(f"{th:g} deg: {r['status']}")
        row["outcome"] = "; ".join(parts)
        out.append(row)
    # frames out of order, through a whole run
    sc = _small_scene(n=8, step=100.0)
    frames = np.stack([synth.render_frame(sc, t, index=i)[0]
                       for i, t in enumerate(sc.angles_deg(8))])
    truth = synth.sequence_truth(sc)
    for name, order in (("frames out of order (two swapped)", [0, 1, 2, 5, 4, 3, 6, 7]),
                        ("frames in reverse order", [0, 7, 6, 5, 4, 3, 2, 1])):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = measure_sequence(sc, frames[np.array(order)], progress=False)
        said = [str(w.message) for w in caught if "out of order" in str(w.message)]
        wrong = (res.status == "ok") & (np.abs(res.L_B_mm - truth["L_B_mm"]) > 0.3)
        out.append({"case": name, "silent_wrong": bool(wrong.any() and not said),
                    "outcome": f"{int(wrong.sum())} frames off the truth; run warning: "
                               + (said[0] if said else "none")})
    return out


def _fmt(v):
    if isinstance(v, str):
        return v
    if v == 1.0 + 1e-12:
        return "1 + 1e-12"
    return f"{v:g}"


def _g(v):
    return "" if not np.isfinite(v) else f"{v:.2g}"


def report(rows, *, turns, n, quick, seconds, hard=(), load_rows=(), bundle_rows=(),
           refused=(), bundle_load_rows=(), bundle_load_seconds=0.0,
           command="python scripts/stability.py", date=""):
    parts = ", ".join(p for p, on in (("pairs at fixed distance", rows),
                                       ("load mode", load_rows),
                                       ("ring bundles", bundle_rows),
                                       ("ring bundles in load mode", bundle_load_rows),
                                       ("set-ups without a solution", refused),
                                       ("the pipeline on hard frames", hard)) if on)
    lines = ["# Numerical stability of the model on extreme set-ups", "",
             f"Generated by `{command}` on {date} in {seconds:.0f} s of wall time "
             "(2 shared cores); sections: " + parts + ".", ""]
    if rows:
        lines += [f"Pairs at fixed distance: {len(rows)} set-ups; R0 = 1.27 mm, mu = 1.43 "
                  f"MPa; 0 to {turns} turns on {n} uniform angles plus 81 around theta_c "
                  "and at small twist; both radius modes. "
                  "The checks are described in the script's docstring. W/D0 = `touching` "
                  "is W = D0/sqrt(L/L0): the stretched filaments touch untwisted.", ""]
    failing = [r for r in rows if r["error"].startswith("CRASH")
               or any(r["fail"].values())]
    errors = [r for r in rows if r["error"].startswith("ModelError")]
    lines += ["## Summary", "", "| check | set-ups failing |", "|---|---|"]
    for c in CHECKS:
        lines.append(f"| {c} | {sum(bool(r['fail'][c]) for r in rows)} / {len(rows)} |")
    lines.append(f"| crash (exception other than ModelError) | "
                 f"{sum(r['error'].startswith('CRASH') for r in rows)} |")
    lines.append(f"| clear ModelError (set-up refused) | {len(errors)} |")
    f32e = [r for r in rows if r.get("f32_error")]
    lines.append(f"| float32 input refused with a ModelError | {len(f32e)} |")
    lines += ["", "Worst figures over all set-ups:", ""]
    for key, label in (("trip_theta", "round trip: angle error over its tolerance "
                                      "(1e-11 rad + 1e-9 theta)"),
                       ("trip_M", "round trip: torque error over its tolerance "
                                  "(1e-9 M + 1e-11 rad |dM/dtheta|)"),
                       ("radius_diff", "frozen vs consistent energy after contact, "
                                       "over max E"),
                       ("f32_diff", "float32 vs float64 input, energy, relative")):
        v = np.array([r[key] for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        lines.append(f"- {label}: {np.max(v):.3g}" if v.size else f"- {label}: n/a")
    lines += ["", "## Found and done", "", HISTORY, "## Failures found by this run", ""]
    if not failing:
        lines.append("None.")
    for r in failing:
        lines.append(f"- W/D0 = {_fmt(r['w'])}, L/L0 = {_fmt(r['l'])}, "
                     f"R0/L0 = {_fmt(r['r'])}: " + " ".join(
                         f"**{c}**: {m}" for c, m in r["fail"].items() if m)
                     + (f" {r['error']}" if r["error"] else ""))
    if errors or f32e:
        lines += ["", "## Clear errors", ""]
        for r in errors:
            lines.append(f"- W/D0 = {_fmt(r['w'])}, L/L0 = {_fmt(r['l'])}, "
                         f"R0/L0 = {_fmt(r['r'])}: {r['error']}")
        for r in f32e:
            lines.append(f"- float32 input, W/D0 = {_fmt(r['w'])}, L/L0 = {_fmt(r['l'])}, "
                         f"R0/L0 = {_fmt(r['r'])}: ModelError: {r['f32_error']}")
    if hard:
        lines += ["", "## The pipeline on hard frames", "",
                  "Rendered with `geomtrack.synth` (80 mm pair at 10 px/mm, frames at 0, 300 "
                  "and 700 degrees), or rendered and perturbed; the same cases are the tests "
                  "of `tests/test_hard_frames.py`. A case fails when a frame reports `ok` "
                  "with L_B off by more than 0.3 mm or R by more than 1 %, or the run says "
                  "nothing. Found and done: saturated frames were `ok` with R 1.5 % (gain "
                  "1.5) to 5 % (gain 2.5) low: `measure` now gives them the status "
                  "`saturated: ...` when more than 5 % of the pixels are clipped; frames out "
                  "of order were measured silently (L_B 29.2 mm for a frame whose truth is "
                  "17.0 mm; reversed frames gave theta_c = 100 instead of 157 degrees): "
                  "`run` now warns when L_B falls as theta grows.", "",
                  "| case | outcome | silent wrong number |", "|---|---|---|"]
        for h in hard:
            lines.append(f"| {h['case']} | {h['outcome'].replace('|', '/')} | "
                         f"{'**yes**' if h['silent_wrong'] else 'no'} |")
    if load_rows:
        lines += _load_section(load_rows)
    if bundle_rows:
        lines += _bundle_section(bundle_rows)
    if bundle_load_rows:
        lines += bundle_load_section(bundle_load_rows, seconds=bundle_load_seconds,
                                     command=command, date=date)
    if refused:
        lines += ["", "## Set-ups without a solution: a clear ModelError", "",
                  "Each must raise a ModelError whose message names the culprit (the "
                  "string in the second column).", "",
                  "| set-up | culprit named | outcome |", "|---|---|---|"]
        for c in refused:
            lines.append(f"| {c['case']} | `{c['culprit']}` {'yes' if c['ok'] else '**no**'} "
                         f"| {c['error'].replace('|', '/')} |")
    lines += ["", "## Every set-up", "",
              "| W/D0 | L/L0 | R0/L0 | theta_c (rad) | radius modes: dE / max E "
              "(extra stretch) | round trip theta / M (x tol) | float32 | failed | s |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        failed = _failed(r)
        tc = "" if not np.isfinite(r["theta_c"]) else f"{r['theta_c']:.6g}"
        f32 = "refused" if r.get("f32_error") else _g(r["f32_diff"])
        lines.append(f"| {_fmt(r['w'])} | {_fmt(r['l'])} | {_fmt(r['r'])} | {tc} | "
                     f"{_g(r['radius_diff'])} ({_g(r.get('extra_stretch', math.nan))}) | "
                     f"{_g(r['trip_theta'])} / {_g(r['trip_M'])} "
                     f"| {f32} | {failed} | {r['seconds']:.1f} |")
    return "\n".join(lines) + "\n"


def _tc(r):
    return "" if not np.isfinite(r["theta_c"]) else f"{r['theta_c']:.6g}"


def _summary(rows, checks):
    out = ["| check | set-ups failing |", "|---|---|"]
    for c in checks:
        out.append(f"| {c} | {sum(bool(r['fail'][c]) for r in rows)} / {len(rows)} |")
    out.append(f"| crash (exception other than ModelError) | "
               f"{sum(r['error'].startswith('CRASH') for r in rows)} |")
    return out


def _load_section(rows):
    lines = ["", "## Load mode", "",
             f"`model.solve(pair, theta, load=F)` on {len(rows)} set-ups: W over the "
             "untwisted diameter under the load D0/sqrt(lambda_u) (1: touching "
             "untwisted), R0/L0, F over mu pi R0^2 = "
             f"{F_NAT_N:.4g} N (the paper's pre-stretch tension is 0.74 of it); 0 to "
             f"{LB_TURNS} turns on {LB_ANGLES} uniform angles plus 81 around theta_c and "
             "at small twist; both radius modes. Checks: every output finite (L, axial "
             "force, contraction, E_load included), the potential never falls, the "
             "torque never negative, no jump (as for pairs), the axial force equal to the "
             "load to 1e-9 at every angle not held at contact (`force_balance`; a "
             "ModelWarning saying otherwise counts as a failure: flagged, not silent). "
             "A radius mode refused with a ModelError is listed, not failed.", "",
             "### Found and done", "", LOAD_HISTORY, "### This run", ""]
    lines += _summary(rows, LOAD_CHECKS)
    lines += ["", "| W/D_u | R0/L0 | F/(mu pi R0^2) | theta_c (rad) | L/L0 min, max | "
              "worst F - load over its tolerance | refused (ModelError) | failed | s |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        failed = _failed(r)
        lo, hi = r["L_range"]
        fz = ", ".join(r["refused"]) or "-"
        lines.append(f"| {_fmt(r['w'])} | {_fmt(r['r'])} | {_fmt(r['f'])} | "
                     f"{_tc(r)} | "
                     f"{_g(lo)}, {_g(hi)} | {_g(r['miss'])} | {fz} | {failed} | "
                     f"{r['seconds']:.1f} |")
    lines += _failures(rows, lambda r: f"W/D_u = {_fmt(r['w'])}, R0/L0 = {_fmt(r['r'])}, "
                                      f"F = {_fmt(r['f'])} mu pi R0^2")
    ref = [(r, m, e) for r in rows for m, e in r["refused"].items()]
    if ref:
        lines += ["", "Radius modes refused (ModelError):", ""]
        for r, m, e in ref:
            lines.append(f"- W/D_u = {_fmt(r['w'])}, R0/L0 = {_fmt(r['r'])}, F = "
                         f"{_fmt(r['f'])} mu pi R0^2, {m}: {e[:200]}")
    return lines


def _failed(r):
    """The table cell naming a set-up's failed checks."""
    return ", ".join(c for c, m in r["fail"].items() if m) or ("error" if r["error"] else "-")


def _failures(rows, where):
    """The "Failures:" list of the rows that failed, each named by ``where(row)``."""
    bad = [r for r in rows if any(r["fail"].values()) or r["error"]]
    if not bad:
        return []
    return ["", "Failures:", ""] + [
        f"- {where(r)}: " + " ".join(f"**{c}**: {m[:300]}" for c, m in r["fail"].items() if m)
        + (f" {r['error'][:300]}" if r["error"] else "") for r in bad]


def _bundle_section(rows):
    lines = ["", "## Ring bundles, n = 3 to 6", "",
             f"`model.FilamentBundle` on {len(rows)} set-ups: n, W over the ring's "
             "touching diameter D0/(sin(pi/n) sqrt(L/L0)) (1: neighbours touch "
             "untwisted), L/L0, R0/L0; 0 to "
             f"{LB_TURNS} turns on {LB_ANGLES} uniform angles plus the points around "
             "theta_c; both radius modes at fixed distance (the pair's checks, and the "
             "helices' radius R/sin(pi/n)), and the consistent radius under the bundle's "
             "own pre-stretch tension n pi R0^2 mu (lambda0 - lambda0^-2) (`load_mode`: "
             "finite, force balance to 1e-9 plus the rounding of L, torque >= 0, "
             "L(0) = L).", ""]
    lines += _summary(rows, BUNDLE_CHECKS)
    lines += ["", "| n | W/W_touch | L/L0 | R0/L0 | theta_c (rad) | radius modes: dE / max E "
              "(extra stretch) | load mode: worst F - load over its tolerance | failed | s |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        failed = _failed(r)
        tc = "" if not np.isfinite(r["theta_c"]) else f"{r['theta_c']:.6g}"
        lines.append(f"| {r['n']} | {_fmt(r['w'])} | {_fmt(r['l'])} | {_fmt(r['r'])} | {tc} | "
                     f"{_g(r['radius_diff'])} ({_g(r['extra_stretch'])}) | {_g(r['miss'])} | "
                     f"{failed} | {r['seconds']:.1f} |")
    lines += _failures(rows, lambda r: f"n = {r['n']}, W/W_touch = {_fmt(r['w'])}, "
                                      f"L/L0 = {_fmt(r['l'])}, R0/L0 = {_fmt(r['r'])}")
    return lines


def bundle_load_section(rows, *, seconds, command="", date=""):
    """The report's section on ring bundles in load mode (its own heading, run time
    and command, so that it can stand inside a report made by another run)."""
    lines = ["", "## Ring bundles in load mode, n = 3 to 6", "",
             f"`model.solve(bundle, theta, load=F)` (consistent radius) on {len(rows)} "
             f"set-ups, in {seconds:.0f} s of wall time"
             + (f" (`{command}`, {date})" if command else "") + ": R0 = 1.27 mm, mu = "
             f"1.43 MPa, the paper's L0 = {PAPER_L0 * 1e3:.4g} mm (R0/L0 = "
             f"{1.27e-3 / PAPER_L0:.2g}); W over the touching diameter of the untwisted "
             "ring under the load, 2 R0/(sin(pi/n) sqrt(lambda_u)) (neighbours 2 R apart "
             f"on the circle), or `paper`: W = {PAPER_W * 1e3:g} mm; 0.99: the untwisted "
             "ring would overlap under the load, no solution (`refusal`: a ModelError "
             "naming W is required); F over mu pi R0^2 = "
             f"{F_NAT_N:.4g} N. Angles: 0 to {BUNDLE_LOAD_TURNS} turns on "
             f"{BUNDLE_LOAD_ANGLES} uniform angles, 1e-6 rad and theta_c (1 -+ 1e-3). "
             "Checks: every output finite (energy, torque, l_B, L, axial_force, "
             "contraction, E_load, stretch, R, helix_radius), the potential never falls, "
             "the torque never negative, the axial force the load to 1e-9 plus the "
             "rounding of L (`force_balance`), L(0) = L_u (`untwisted`), and the "
             "fixed-distance bundle at the solution's L (at the largest angle not held "
             "where such a bundle is valid: L >= L0, neighbours apart untwisted) giving "
             "back the load (1e-9 plus the rounding of L) and the torque (1e-9) "
             "(`fixed_distance`; at W/W_touch = 1.02 and F = 1 the rings of 4 to 6 "
             "contract below the distance where they would touch untwisted: checked at "
             "a smaller angle). A ModelError where a solution exists is a failure.",
             "",
             "The contraction L_u - L is not required to be >= 0: the twist energy "
             "mu V q0^2/(2 lambda) falls with the stretch, so under large loads the "
             "twisted ring ends longer than the untwisted one (c_min < 0: the "
             "fixed-distance ring at L_u twisted pulls on its clamps less than the load). "
             "Under small loads the geometric shortening wins and L falls below L0.", ""]
    lines += _summary(rows, BUNDLE_LOAD_CHECKS)
    refused = sum(r["error"].startswith("ModelError") and not r["fail"]["refusal"]
                  for r in rows)
    lines.append(f"| clear ModelError (set-up without a solution refused) | {refused} |")
    lines += ["", "| n | W/W_touch | F/(mu pi R0^2) | theta_c (rad) | L/L0 min, max | "
              "min contraction / L0 | worst \\|F/load - 1\\| (x tolerance) | "
              "ModelWarning | failed | s |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lo, hi = r["L_range"]
        warned = "yes" if r["warned"] else "-"
        failed = ", ".join(c for c, m in r["fail"].items() if m) or (
            "- (ModelError)" if r["error"] else "-")
        if r["error"] and not any(r["fail"].values()):
            lines.append(f"| {r['n']} | {_fmt(r['w'])} | {_fmt(r['f'])} | refused | | | | "
                         f"| {failed} | {r['seconds']:.2f} |")
            continue
        lines.append(f"| {r['n']} | {_fmt(r['w'])} | {_fmt(r['f'])} | {_tc(r)} | "
                     f"{_g(lo)}, {_g(hi)} | {_g(r['c_min'])} | {_g(r['miss'])} "
                     f"({_g(r['excess'])}) | {warned} | {failed} | "
                     f"{r['seconds']:.2f} |")
    bad = [r for r in rows if any(r["fail"].values())]
    def where(r):
        return f"n = {r['n']}, W/W_touch = {_fmt(r['w'])}, F = {_fmt(r['f'])} mu pi R0^2"

    if bad:
        lines += ["", "Failures:", ""] + [
            f"- {where(r)}: " + " ".join(f"**{c}**: {m[:300]}" for c, m in r["fail"].items()
                                         if m) + (f" {r['error'][:300]}" if r["error"] else "")
            for r in bad]
    ref = [r for r in rows if r["error"] and not any(r["fail"].values())]
    if ref:
        lines += ["", "Set-ups refused with a ModelError (its message):", ""]
        lines += [f"- {where(r)}: {r['error'][:400]}" for r in ref]
    said = [r for r in rows if r["warned"]]
    if said:
        lines += ["", "ModelWarnings (the first of each set-up):", ""]
        lines += [f"- n = {r['n']}, W/W_touch = {_fmt(r['w'])}, F = {_fmt(r['f'])} "
                  f"mu pi R0^2: {r['warned'][:300]}" for r in said]
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a subset (under two minutes)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "stability.md"))
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--parts", default="pairs,load,bundles,bundle_load,refusals,frames",
                    help="comma-separated: pairs, load, bundles, bundle_load, refusals, "
                         "frames (default all)")
    args = ap.parse_args(argv)
    given = list(argv if argv is not None else sys.argv[1:])
    # the command line the report names, without --out and its value
    shown = [a for i, a in enumerate(given) if not a.startswith("--out")
             and not (i and given[i - 1] == "--out")]
    t0 = time.perf_counter()
    parts = set(args.parts.split(","))
    rows, turns, n = sweep(quick=args.quick, workers=args.workers) if "pairs" in parts \
        else ([], 50, 600)
    load_rows = sweep_load(quick=args.quick, workers=args.workers) if "load" in parts else []
    bundle_rows = sweep_bundles(quick=args.quick, workers=args.workers) \
        if "bundles" in parts else []
    t1 = time.perf_counter()
    bundle_load_rows = sweep_bundle_load(quick=args.quick, workers=args.workers) \
        if "bundle_load" in parts else []
    bundle_load_seconds = time.perf_counter() - t1
    refused = refusals() if "refusals" in parts else []
    hard = hard_frames() if "frames" in parts else []
    text = report(rows, turns=turns, n=n, quick=args.quick,
                  seconds=time.perf_counter() - t0, hard=hard, load_rows=load_rows,
                  bundle_rows=bundle_rows, refused=refused,
                  bundle_load_rows=bundle_load_rows,
                  bundle_load_seconds=bundle_load_seconds,
                  command="python scripts/stability.py"
                  + "".join(f" {a}" for a in shown),
                  date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    Path(args.out).write_text(text)
    bad = sum(r["error"].startswith("CRASH") or any(r["fail"].values())
              for r in list(rows) + list(load_rows) + list(bundle_rows)
              + list(bundle_load_rows))
    silent = sum(h["silent_wrong"] for h in hard)
    print(f"{len(rows)} pair, {len(load_rows)} load-mode, {len(bundle_rows)} bundle, "
          f"{len(bundle_load_rows)} bundle load-mode set-ups, "
          f"{bad} with a failure; {sum(not c['ok'] for c in refused)} of {len(refused)} "
          f"refusals unclear; {len(hard)} hard-frame cases, "
          f"{silent} with a silent wrong number; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
