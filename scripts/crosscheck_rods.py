#!/usr/bin/env python3
"""Cross-check the reduced elasto-geometric model against Cosserat rods (PyElastica).

Runs two clamped Cosserat rods (:func:`geomtrack.rods.simulate`) for three set-ups -
the paper's geometry (geomtrack/data/paper.toml), W close to D0, and W = 8 R0 on a
short pair - plus a convergence series on the paper's geometry (twist rate, elements,
time step, contact stiffness, damping), sets the model (``model.solve``, full and
twist + stretch only) beside them, and writes ``docs/crosscheck_rods.md`` with the
figures ``docs/img/rods_*.png``. Every number in the document is computed here.

The rod runs take minutes each: their tables are kept in ``--data`` (one CSV per run,
with its settings in the JSON sidecar) and reused when the settings match; ``--rerun``
forces new runs. Run it with ``nice -n 19`` on a shared machine.

Usage::

    nice -n 19 python scripts/crosscheck_rods.py            # full: ~20-40 CPU minutes
    nice -n 19 python scripts/crosscheck_rods.py --quick    # a few minutes, no doc
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import geomtrack.model as model  # noqa: E402
from geomtrack import load_scene  # noqa: E402
from geomtrack.rods import (RodSettings, axial_force_at_rest, read_rods_csv,  # noqa: E402
                            rod_geometry, simulate, write_rods_csv)

PAPER = ROOT / "geomtrack" / "data" / "paper.toml"


# --- set-ups -------------------------------------------------------------------
def scenes():
    """The three geometries, as scenes, with a one-line description each."""
    paper = load_scene(PAPER)
    R0 = paper.filament.radius_mm
    lam0 = paper.clamps.distance_mm / paper.filament.relaxed_length_mm
    near = paper.replace(clamps_separation_mm=2 * R0)
    L_short = 40.0
    short = paper.replace(clamps_separation_mm=8 * R0, clamps_distance_mm=L_short,
                          filament_relaxed_length_mm=L_short / lam0)
    return {
        "paper": (paper, f"the paper's set-up: R0 = {R0} mm, L = "
                         f"{paper.clamps.distance_mm:g} mm, L/L0 = {lam0:.3g}, W = "
                         f"{paper.clamps.separation_mm:g} mm"),
        "near": (near, f"W = D0 = 2 R0 = {2 * R0:.3g} mm (stretched diameter "
                       f"{2 * R0 / math.sqrt(lam0):.3g} mm), otherwise the paper's"),
        "short": (short, f"W = 8 R0 = {8 * R0:.4g} mm on a short pair, L = {L_short:g} mm, "
                         f"L/L0 = {lam0:.3g}"),
    }


BASE = dict(elements=100, rate=5.0, dt=5e-6, contact_stiffness=2e7, damping=200.0,
            turns=3.0)


def runs(quick):
    """(run name, scene name, settings) of every rod simulation."""
    if quick:
        q = dict(BASE, elements=40, turns=0.75)
        return [("quick", "paper", q), ("quick_rate", "paper", dict(q, rate=10.0))]
    # the convergence base is the paper run itself, up to 2 turns; longest runs first
    conv = dict(BASE, turns=2.0)
    return [
        ("conv_rate", "paper", dict(conv, rate=2.5)),
        ("conv_dt", "paper", dict(conv, dt=2.5e-6)),
        ("conv_elements", "paper", dict(conv, elements=200)),
        ("paper", "paper", BASE),
        ("near", "near", BASE),
        # at dt = 5e-6 s this one blew up at t = 2.99 s (2.4 turns): half the step
        ("short", "short", dict(BASE, elements=50, dt=2.5e-6)),
        ("conv_stiffness", "paper", dict(conv, contact_stiffness=4e7)),
        ("conv_damping", "paper", dict(conv, damping=100.0)),
        ("conv_elements50", "paper", dict(conv, elements=50)),
    ]


CONV_TURNS = 2.0


def truncated(res, theta_max_deg):
    """The rows of a rods table up to ``theta_max_deg``."""
    from geomtrack.rods import COLUMNS, RodsResult

    keep = res.theta_deg <= theta_max_deg + 1e-6
    return RodsResult(**{c: getattr(res, c)[keep] for c in COLUMNS},
                      meta=dict(res.meta, turns=theta_max_deg / 360))


def _matches(path, settings):
    """Whether the table at ``path`` was made with ``settings``."""
    if not path.exists():
        return False
    meta = read_rods_csv(path).meta
    full = RodSettings(**settings)
    for key, value in vars(full).items():
        if key not in meta or not math.isclose(float(meta[key]), float(value),
                                                rel_tol=1e-12):
            return False
    return True


def _run_one(job):
    from geomtrack.rods import RodsError

    name, scene, settings, path = job
    try:
        res = simulate(scene, progress=False, **settings)
    except RodsError as exc:
        return name, f"failed: {exc}"
    res.meta["run"] = name
    write_rods_csv(path, res, force=True)
    return name, f"{res.meta['wall_time_s']:.0f} s"


def run_all(data, quick, jobs, rerun):
    """Run (or reuse) every simulation; returns {run name: RodsResult}."""
    sc = scenes()
    todo = []
    for name, scene_name, settings in runs(quick):
        path = data / f"{name}.csv"
        if rerun or not _matches(path, settings):
            todo.append((name, sc[scene_name][0], settings, path))
    if todo:
        print(f"running {len(todo)} rod simulations on {jobs} processes: "
              + ", ".join(t[0] for t in todo), flush=True)
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for name, wall in pool.map(_run_one, todo):
                print(f"  {name}: {wall}", flush=True)
    return {name: read_rods_csv(data / f"{name}.csv") for name, _, _ in runs(quick)
            if (data / f"{name}.csv").exists()}


def quasi_static_limit(res, *, tol=0.1, max_penetration=0.05):
    """Twist (deg) up to which the run is a quasi-static hard contact: the bottom clamp
    exceeds the top one by the summed damping drag, within ``tol`` of the torque, and
    the penetration stays below ``max_penetration`` of the stretched radius. Past it
    (contact chatter, soft penalty) the clamp readings are not a static torque."""
    th = res.theta_deg
    R = float(res.meta["R0_mm"]) / math.sqrt(float(res.meta["L_mm"])
                                             / float(res.meta["L0_mm"]))
    bad = np.abs(res.torque_bottom_Nmm - res.torque_top_Nmm - res.drag_torque_Nmm) \
        > tol * np.abs(res.torque_top_Nmm)
    bad |= res.min_gap_mm < -max_penetration * R
    bad &= th > 20
    hit = np.flatnonzero(bad)
    return float(th[hit[0]]) if hit.size else float(th[-1])


# --- comparison ------------------------------------------------------------------
def model_curves(scene, theta_deg):
    """Full model and twist + stretch only at the rods' angles (torque N mm, L_B mm)."""
    pair = scene.pair()
    th = np.radians(theta_deg)
    full = model.solve(pair, th)
    one = model.solve(pair, th, bending_filaments=1)
    ts = model.solve(pair, th, terms=("twist", "stretch"))
    nc = model.solve(pair, th, terms=("twist", "stretch", "bend"))
    # twist term's share of the full model's torque, dE_t/dtheta along the solution
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.gradient(full.E_twist, th) / full.torque
    return {"full": (full.torque * 1e3, full.L_B * 1e3, math.degrees(full.theta_c)),
            "nc": (nc.torque * 1e3, nc.L_B * 1e3, math.degrees(nc.theta_c)),
            "twist_share": share,
            # full model with the rods' twist law (E_t / lambda^2), to first order:
            # the partial derivative of the change at the solution's state
            "rod_twist": (full.torque - (1 - full.stretch ** -2) * pair.mu * math.pi
                          * pair.R0 ** 2 * pair.L0 * (pair.R0 / pair.L0) ** 2 * th
                          / full.stretch) * 1e3,
            "one": (one.torque * 1e3, one.L_B * 1e3, math.degrees(one.theta_c)),
            "ts": (ts.torque * 1e3, ts.L_B * 1e3, math.degrees(ts.theta_c))}


def at(theta, y, deg):
    return float(np.interp(deg, theta, y))


def peak(theta, M, upto):
    m = theta <= upto
    i = int(np.argmax(M[m]))
    return float(M[m][i]), float(theta[m][i])


def summarize(res, scene):
    """Every figure the document quotes for one run."""
    th = res.theta_deg
    M = res.torque_Nmm
    mod = model_curves(scene, th)
    Mf, LBf, thc_f = mod["full"]
    Mt, LBt, thc_t = mod["ts"]
    M1, LB1, _ = mod["one"]
    tw = mod["twist_share"]
    Mrt = mod["rod_twist"]
    Mn, LBn, _ = mod["nc"]
    thc_r = res.theta_c_deg
    geo = rod_geometry(scene, elements=int(res.meta.get("elements", 100)))
    f_cos, f_neo = axial_force_at_rest(geo)
    # bending boundary layer at the clamps, which the model's straight chords lack:
    # ell = sqrt(B / T), B = E pi R^4 / 4 at the stretched radius, T the tension per rod
    R = geo.radius / math.sqrt(geo.stretch)
    ell = math.sqrt(geo.youngs_modulus * math.pi * R ** 4 / 4 / (f_cos / 2))
    out = {"theta": th, "M": M, "Mf": Mf, "Mt": Mt, "M1": M1, "Mn": Mn, "LB": res.L_B_mm,
           "LBf": LBf, "LBt": LBt, "LB1": LB1, "LBn": LBn, "ell": ell * 1e3, "L": geo.distance * 1e3,
           "lam0": geo.stretch, "tw360": at(th, tw, 360.0),
           "thc_r": thc_r, "thc_f": thc_f, "thc_t": thc_t,
           "F0": float(res.axial_force_N[0]), "F0_cos": f_cos, "F0_neo": f_neo,
           "clamp_diff": float(np.max(np.abs(res.torque_top_Nmm - res.torque_bottom_Nmm))),
           "clamp_diff_rel": float(np.max(np.abs(res.torque_top_Nmm - res.torque_bottom_Nmm)
                                          / np.maximum(np.abs(M), 1e-12)
                                          * (th > 20))),
           "min_gap": float(np.min(res.min_gap_mm)),
           "balance": float(np.nanmax(np.abs(res.torque_bottom_Nmm - res.torque_top_Nmm
                                             - res.drag_torque_Nmm)[th > 10]))
           if np.isfinite(res.drag_torque_Nmm).any() else math.nan,
           "drag": float(np.nanmedian(res.drag_torque_Nmm[th > 10])),
           "R": geo.radius * 1e3 / math.sqrt(geo.stretch),
           "ke_ratio": float(np.max(res.kinetic_energy_mJ[th > 30])
                             / np.median(res.kinetic_energy_mJ[th > 30])),
           "wall": res.meta.get("wall_time_s"), "res": res}
    # energy from the torque record, trapezoid rule (mJ = N mm * rad)
    out["E_r"] = float(np.trapezoid(M, np.radians(th)))
    out["E_f"] = float(np.trapezoid(Mf, np.radians(th)))
    out["E_t"] = float(np.trapezoid(Mt, np.radians(th)))
    out["E_1"] = float(np.trapezoid(M1, np.radians(th)))
    out["E_n"] = float(np.trapezoid(Mn, np.radians(th)))
    a = th > max(thc_r, thc_f) + 20 if math.isfinite(thc_r) else th < 0
    for key, lb in (("f", LBf), ("t", LBt), ("1", LB1), ("n", LBn)):
        d = lb[a] - res.L_B_mm[a]
        out[f"lb_rms_{key}"] = float(np.sqrt(np.mean(d ** 2))) if d.size else math.nan
    before = th < min(thc_r, thc_f) - 5 if math.isfinite(thc_r) else th > 0
    after = th > max(thc_r, thc_f) + 20 if math.isfinite(thc_r) else th < 0
    before &= th > 5
    for key, mm in (("f", Mf), ("t", Mt), ("1", M1), ("n", Mn), ("rt", Mrt)):
        rel = (mm - M) / np.maximum(np.abs(M), 1e-12)
        out[f"rel_before_{key}"] = float(np.sqrt(np.mean(rel[before] ** 2))) \
            if before.any() else math.nan
        out[f"rel_after_{key}"] = float(np.sqrt(np.mean(rel[after] ** 2))) \
            if after.any() else math.nan
        out[f"maxrel_after_{key}"] = float(np.max(np.abs(rel[after]))) \
            if after.any() else math.nan
    return out


# --- figures ---------------------------------------------------------------------
def figure(s, title, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = s["res"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    th = s["theta"]
    a1.plot(th, res.torque_bottom_Nmm, color="0.65", lw=0.8,
            label="rods, bottom clamp (with the damping drag)")
    a1.plot(th, s["M"], "k", lw=1.6, label="rods, top clamp (quasi-static)")
    a1.plot(th, s["Mf"], "C0", lw=1.3, label="model, full")
    a1.plot(th, s["M1"], "C2:", lw=1.3, label="model, full, E_b of one filament")
    a1.plot(th, s["Mn"], "C3-.", lw=1.1, label="model, no contact term")
    a1.plot(th, s["Mt"], "C1--", lw=1.3, label="model, twist + stretch")
    a1.set_ylabel("torque M (N mm)")
    a1.legend(fontsize=8)
    a1.set_title(title, fontsize=10)
    a2.plot(th, s["LB"], "k", lw=1.6, label="rods")
    a2.plot(th, s["LBf"], "C0", lw=1.3, label="model, full")
    a2.plot(th, s["LB1"], "C2:", lw=1.3, label="model, full, E_b of one filament")
    a2.plot(th, s["LBn"], "C3-.", lw=1.1, label="model, no contact term")
    a2.plot(th, s["LBt"], "C1--", lw=1.3, label="model, twist + stretch")
    a2.set_ylabel("contact length L_B (mm)")
    a2.set_xlabel("twist theta (deg)")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def convergence_figure(conv, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = conv["conv_base"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, s in conv.items():
        if name == "conv_base":
            continue
        th = base["theta"]
        M = np.interp(th, s["theta"], s["M"])
        LB = np.interp(th, s["theta"], s["LB"])
        a1.plot(th, M - base["M"], lw=1, label=LABELS[name])
        a2.plot(th, LB - base["LB"], lw=1, label=LABELS[name])
    a1.set_ylabel("M - M(base) (N mm)")
    a2.set_ylabel("L_B - L_B(base) (mm)")
    a2.set_xlabel("twist theta (deg)")
    a1.set_title("convergence, paper's geometry: change against the base run", fontsize=10)
    a1.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


LABELS = {"conv_base": "base", "conv_rate": "rate / 2", "conv_elements": "elements x 2",
          "conv_elements50": "elements / 2", "conv_dt": "dt / 2",
          "conv_stiffness": "contact stiffness x 2", "conv_damping": "damping / 2"}


# --- document --------------------------------------------------------------------
def f3(x):
    return f"{x:.3g}"


def pct(x):
    return f"{100 * x:.1f} %"


def setup_table(summaries, results, descr):
    rows = ["| set-up | elements | rate (rad/s) | dt (s) | wall time (s) | "
            "quasi-static up to (deg) |", "|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        m = results[name].meta
        rows.append(f"| {name}: {descr[name]} | {m['elements']} | {m['rate']} | {m['dt']} | "
                    f"{m['wall_time_s']} | {s['limit']:.0f} |")
    return "\n".join(rows)


def comparison_table(s, checkpoints):
    rows = ["| quantity | rods | model, full | model, full, E_b of one filament | "
            "model, no contact term | model, twist + stretch |", "|---|---|---|---|---|---|"]
    th = s["theta"]
    Mp, thp = peak(th, s["M"], s["thc_r"] if math.isfinite(s["thc_r"]) else th[-1])
    Mpf, thpf = peak(th, s["Mf"], s["thc_f"])
    Mpt, thpt = peak(th, s["Mt"], s["thc_t"])
    rows.append(f"| peak torque before contact (N mm) | {Mp:.3f} at {thp:.0f} deg | "
                f"{Mpf:.3f} at {thpf:.0f} deg | same | same | {Mpt:.3f} at {thpt:.0f} deg |")
    rows.append(f"| contact angle theta_c (deg) | {s['thc_r']:.1f} | {s['thc_f']:.1f} | "
                f"same | same | {s['thc_t']:.1f} |")
    for d in checkpoints:
        if d > th[-1]:
            continue
        rows.append(f"| torque at {d} deg (N mm) | {at(th, s['M'], d):.3f} | "
                    f"{at(th, s['Mf'], d):.3f} | {at(th, s['M1'], d):.3f} | "
                    f"{at(th, s['Mn'], d):.3f} | {at(th, s['Mt'], d):.3f} |")
    for d in checkpoints:
        if d > th[-1]:
            continue
        rows.append(f"| L_B at {d} deg (mm) | {at(th, s['LB'], d):.2f} | "
                    f"{at(th, s['LBf'], d):.2f} | {at(th, s['LB1'], d):.2f} | "
                    f"{at(th, s['LBn'], d):.2f} | {at(th, s['LBt'], d):.2f} |")
    rows.append(f"| energy, sum of M dtheta to {th[-1]:.0f} deg (mJ) | {s['E_r']:.3f} | "
                f"{s['E_f']:.3f} | {s['E_1']:.3f} | {s['E_n']:.3f} | {s['E_t']:.3f} |")
    rows.append(f"| RMS relative torque difference to the rods, 5 deg to theta_c - 5 deg | - | "
                f"{pct(s['rel_before_f'])} | same | same | {pct(s['rel_before_t'])} |")
    rows.append(f"| RMS (max) relative torque difference, from theta_c + 20 deg | - | "
                f"{pct(s['rel_after_f'])} ({pct(s['maxrel_after_f'])}) | "
                f"{pct(s['rel_after_1'])} ({pct(s['maxrel_after_1'])}) | "
                f"{pct(s['rel_after_n'])} ({pct(s['maxrel_after_n'])}) | "
                f"{pct(s['rel_after_t'])} ({pct(s['maxrel_after_t'])}) |")
    rows.append(f"| the same, full model with the rods' twist law (E_t / lambda^2, first "
                f"order): before contact / after contact | - | {pct(s['rel_before_rt'])} / "
                f"{pct(s['rel_after_rt'])} | | | |")
    rows.append(f"| RMS L_B difference to the rods, from theta_c + 20 deg (mm) | - | "
                f"{s['lb_rms_f']:.2f} | {s['lb_rms_1']:.2f} | {s['lb_rms_n']:.2f} | "
                f"{s['lb_rms_t']:.2f} |")
    return "\n".join(rows)


def checks_table(summaries):
    rows = ["| run | axial force at theta = 0: rods / Cosserat law / neo-Hookean (N) | "
            "max bottom - top clamp torque (N mm) | median drag torque (N mm) | "
            "max abs(bottom - top - drag) after 10 deg (N mm) | "
            "smallest gap (mm; R = stretched radius) | "
            "max / median kinetic energy after 30 deg |", "|---|---|---|---|---|---|---|"]
    for name, s in summaries.items():
        rows.append(f"| {name} | {s['F0']:.5f} / {s['F0_cos']:.5f} / {s['F0_neo']:.5f} | "
                    f"{s['clamp_diff']:.3f} | {s['drag']:.3f} | {s['balance']:.3f} | "
                    f"{s['min_gap']:.4f} ({pct(-s['min_gap'] / s['R'])}"
                    f" of R) | {s['ke_ratio']:.2f} |")
    return "\n".join(rows)


def convergence_table(conv, results):
    base = conv["conv_base"]
    th = base["theta"]
    Mp, thp = peak(th, base["M"], base["thc_r"])
    pts = (360, 540, 720)
    head = ("| run | elements | rate (rad/s) | dt (s) | contact stiffness (N/m^2) | "
            "damping (1/s) | peak M (N mm) | theta_c (deg) | "
            + " | ".join(f"M at {d} deg" for d in pts) + " | "
            + " | ".join(f"L_B at {d} deg" for d in pts)
            + " | max abs dM over 30-720 deg (% of peak) |")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    worst = {}
    for name, s in conv.items():
        m = results[name].meta
        Mpk, _ = peak(s["theta"], s["M"], s["thc_r"])
        Ms = [at(s["theta"], s["M"], d) for d in pts]
        Ls = [at(s["theta"], s["LB"], d) for d in pts]
        if name == "conv_base":
            dM = "-"
        else:
            grid = th[(th >= 30) & (th <= 720)]
            diff = np.interp(grid, s["theta"], s["M"]) - np.interp(grid, th, base["M"])
            change = float(np.max(np.abs(diff)) / Mp)
            dM = pct(change)
            # the coarser run shows the trend; the base's uncertainty is from refinements
            if name != "conv_elements50":
                worst[name] = change
        rows.append(f"| {LABELS[name]} | {m['elements']} | {m['rate']} | {m['dt']} | "
                    f"{m['contact_stiffness']:g} | {m['damping']} | {Mpk:.3f} | "
                    f"{s['thc_r']:.1f} | " + " | ".join(f"{v:.3f}" for v in Ms) + " | "
                    + " | ".join(f"{v:.2f}" for v in Ls) + f" | {dM} |")
    return "\n".join(rows), worst


def rate_table(conv):
    """Top, bottom and mean clamp torque at two rates, each extrapolated to rate 0."""
    b, h = conv["conv_base"], conv["conv_rate"]
    rb, rh = b["res"], h["res"]
    r1, r2 = rb.meta["rate"], rh.meta["rate"]
    rows = ["| twist (deg) | estimator | rate " + f"{r1:g} | rate {r2:g} | change | "
            "linear extrapolation to rate 0 |", "|---|---|---|---|---|---|"]
    for d in (94, 360, 720):
        for label, col in (("top clamp", "torque_top_Nmm"), ("bottom clamp",
                                                             "torque_bottom_Nmm"),
                           ("mean of the clamps", None)):
            def val(res):
                y = (0.5 * (res.torque_top_Nmm + res.torque_bottom_Nmm) if col is None
                     else getattr(res, col))
                return at(res.theta_deg, y, d)
            v1, v2 = val(rb), val(rh)
            v0 = v2 - (v1 - v2) * r2 / (r1 - r2)
            rows.append(f"| {d} | {label} | {v1:.3f} | {v2:.3f} | {pct(v2 / v1 - 1)} | "
                        f"{v0:.3f} |")
    return "\n".join(rows)


def write_doc(path, summaries, results, conv, descr, command):
    img = path.parent / "img"
    img.mkdir(parents=True, exist_ok=True)
    for name, s in summaries.items():
        figure(s, f"{name}: {descr[name]}", img / f"rods_{name}.png")
    convergence_figure(conv, img / "rods_convergence.png")
    ctab, worst = convergence_table(conv, results)
    p = summaries["paper"]
    n = summaries["near"]
    sh = summaries["short"]
    pkr, thr = peak(p["theta"], p["M"], p["thc_r"])
    pkf, thf = peak(p["theta"], p["Mf"], p["thc_f"])
    pkt, tht = peak(p["theta"], p["Mt"], p["thc_t"])
    import importlib.metadata as md
    lines = [
        "# Cross-check: the reduced model against Cosserat rods (PyElastica)",
        "",
        f"Written by `{command}` (PyElastica {md.version('pyelastica')}, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}). Every number below comes "
        "from the runs of that script; the tables of the runs (one CSV per run, settings in "
        "its JSON sidecar) are in its `--data` folder, `out/crosscheck_rods/` by default, and "
        "are reused when the settings match. Wall times below were taken on a shared "
        "2-core machine under load, so they are upper bounds.",
        "",
        "## What is simulated",
        "",
        "Two Cosserat rods (`geomtrack.rods.simulate`, the same as `geomtrack rods "
        "SCENE.toml`), relaxed length L0, radius R0, E = 3 mu, G = mu, density 1100 kg/m^3, "
        "stretched to the clamp distance L and clamped at both ends (first/last node and "
        "element). The bottom clamp turns about the axis with a cubic ramp (0.05 s) to a "
        "constant rate. Uniform velocity damping, PyElastica's Laplace filter of order 5, "
        "frictionless node-to-segment penalty contact (damping 0.1 of critical). Torque "
        "and axial force are the clamp reactions; **the rod torque plotted and compared is "
        "that of the fixed top clamp**: the damping drags the rotating rods, so the bottom "
        "clamp reads the drag torque on top of it (the difference is listed below beside "
        "the drag summed independently from the rods' velocities), and the top clamp is "
        "the estimator that does not depend on the twist rate (table in the convergence "
        "section). L_B is "
        "the axial length of the region where the surface gap is at most 0, each end "
        "placed where the filaments part tangentially (sqrt(gap) extrapolated to zero "
        "from the first two nodes outside); the model's L_B is its bundle length.",
        "",
        "The model is `model.solve` (consistent radius): full (twist, stretch, bend of both "
        "filaments, contact), full with the paper's one-filament eq. (Eb) "
        "(`bending_filaments=1`), without the contact term (`terms=('twist', 'stretch', "
        "'bend')`) and twist + stretch only.",
        "",
        setup_table(summaries, results, descr),
        "",
        "A run is used up to the twist where it stops being quasi-static: where the "
        "bottom clamp's excess over the top one departs from the independently summed "
        "damping drag by more than 10 % of the torque, or where the penetration exceeds "
        "5 % of the radius (contact chatter, and the penalty no longer a hard contact; "
        "for the short pair at dt = 5e-6 s the same chatter blew the run up at 2.4 turns, "
        "so it was run at 2.5e-6 s). The rows past that are left out of every figure and "
        "table.",
        "",
        "## The paper's geometry",
        "",
        "![paper](img/rods_paper.png)",
        "",
        comparison_table(p, (360, 720, 1050)),
        "",
        "## W close to D0",
        "",
        "![near](img/rods_near.png)",
        "",
        comparison_table(n, (360, 720, 1050)),
        "",
        "## W = 8 R0, short pair",
        "",
        "![short](img/rods_short.png)",
        "",
        comparison_table(sh, (360, 720, 1050)),
        "",
        "## Checks of the rod runs",
        "",
        checks_table({**summaries, **{LABELS[k]: v for k, v in conv.items()
                                      if k != "conv_base"}}),
        "",
        "The rods' axial force follows PyElastica's linear stretch law N = E A0 "
        "(lambda - 1)/lambda, not the neo-Hookean mu A0 (lambda - lambda^-2) of eq. "
        "(sig_N) that the model uses: that difference "
        f"({pct(p['F0_neo'] / p['F0_cos'] - 1)} at L/L0 = "
        f"{results['paper'].meta['L_mm'] / results['paper'].meta['L0_mm']:.3g}) is a "
        "difference of material law, not of mechanics, and it enters the torque through "
        "the tension.",
        "",
        "## Convergence (paper's geometry, to 2 turns)",
        "",
        "Each run changes one setting of the base run.",
        "",
        ctab,
        "",
        "![convergence](img/rods_convergence.png)",
        "",
        "The damping drags the rotating rods, so the clamp torques depend on the twist "
        "rate; the fixed top clamp is the estimator that does not:",
        "",
        rate_table(conv),
        "",
        "## Where the reduced model agrees, and where it does not",
        "",
    ]
    tol = max(0.02, 2 * max(worst.values())) if worst else 0.02
    lines += verdict(p, n, sh, worst, (pkr, thr, pkf, thf, pkt, tht), tol)
    path.write_text("\n".join(lines) + "\n")
    return path


MODEL_NAMES = {"f": "full model", "1": "full model with E_b of one filament",
               "n": "model without the contact term", "t": "twist + stretch model"}


def _closest(s):
    keys = [k for k in ("f", "1", "n", "t") if math.isfinite(s[f"rel_after_{k}"])]
    return min(keys, key=lambda k: s[f"rel_after_{k}"]) if keys else None


def verdict(p, n, sh, worst, peaks, tol):
    """Plain statements, every figure computed; ``tol`` is the agreement threshold."""
    pkr, thr, pkf, thf, pkt, tht = peaks
    big = max(worst.values()) if worst else math.nan
    worst_name = max(worst, key=worst.get) if worst else "-"

    def agrees(x):
        return "agrees" if x <= tol else "does not agree"

    out = [
        f"Threshold used below: the model *agrees* where its RMS relative torque difference "
        f"to the rods is at most {pct(tol)}, twice the rods' own numerical uncertainty "
        f"(largest change between 30 and 720 deg when one setting is refined: {pct(big)} "
        f"of the peak torque, for {LABELS.get(worst_name, worst_name)}) or 2 %, whichever "
        "is larger. L_B of the rods moves in steps of one element (the contact region "
        "grows node by node): its resolution is L/n, "
        f"{p['L'] / p['res'].meta['elements']:.2f} mm for the paper's geometry and "
        f"{sh['L'] / sh['res'].meta['elements']:.2f} mm for the short pair, and L_B "
        "differences of that size are not significant.",
        "",
    ]
    for name, s in (("Paper's geometry", p), ("W = D0", n), ("W = 8 R0, short pair", sh)):
        best = _closest(s)
        lines = [f"- **{name}.**"]
        if math.isfinite(s["rel_before_f"]):
            lines.append(f"Before contact the model {agrees(s['rel_before_f'])} with the rods "
                         f"(RMS {pct(s['rel_before_f'])}).")
        if math.isfinite(s["thc_r"]):
            lines.append(f"Contact begins at {s['thc_r']:.1f} deg in the rods and "
                         f"{s['thc_f']:.1f} deg in the model.")
        if best is not None:
            lines.append(
                f"After contact (from theta_c + 20 deg) the full model "
                f"{agrees(s['rel_after_f'])} (RMS {pct(s['rel_after_f'])}, at most "
                f"{pct(s['maxrel_after_f'])}), with the paper's one-filament E_b "
                f"{pct(s['rel_after_1'])}, without the contact term "
                f"{pct(s['rel_after_n'])}, twist + stretch only "
                f"{agrees(s['rel_after_t'])} (RMS {pct(s['rel_after_t'])}); the closest is "
                f"the {MODEL_NAMES[best]}. L_B: RMS difference {s['lb_rms_f']:.2f} mm "
                f"(full), {s['lb_rms_1']:.2f} mm (one-filament E_b), {s['lb_rms_n']:.2f} mm "
                f"(no contact term), {s['lb_rms_t']:.2f} mm (twist + stretch).")
        if math.isfinite(s["rel_after_rt"]):
            lines.append(f"Given the rods' twist law (E_t / lambda^2, first order) the full "
                         f"model is off by {pct(s['rel_before_rt'])} RMS before contact and "
                         f"{pct(s['rel_after_rt'])} after.")
        out.append(" ".join(lines))
    out += [
        "",
        f"- Paper's geometry, peak: rods {pkr:.2f} N mm at {thr:.0f} deg, model "
        f"{pkf:.2f} N mm at {thf:.0f} deg ({pct(pkf / pkr - 1)} off).",
        "",
        "What the rods have and the model does not, before contact, with its size from "
        "these runs:",
        "",
        f"- clamped ends: the directors are held along the axis, so each filament bends in a "
        f"boundary layer of length sqrt(B/T) = {p['ell']:.2f} mm at each clamp "
        f"({pct(2 * p['ell'] / p['L'])} of L for the paper's geometry, "
        f"{pct(2 * sh['ell'] / sh['L'])} for the short pair), where the model has straight "
        "chords meeting the clamps at a point. This layer is also what the element count "
        "has to resolve (see elements / 2 and x 2 in the convergence table);",
        f"- the stretch law: PyElastica's N = E A0 (lambda - 1)/lambda gives a tension "
        f"{pct(p['F0_cos'] / p['F0_neo'] - 1)} off the neo-Hookean one at the paper's "
        "pre-stretch, and the before-contact torque is mostly tension times lever arm.",
        "",
        "After contact the rods cannot test the model's contact term (eq. Ec): a Cosserat "
        "rod has a rigid cross-section, and the penalty contact stores almost no energy "
        "(doubling its stiffness changes little, see the convergence table), whereas eq. "
        "(Ec) is the energy of the filaments' lateral compression in the bundle. The fair "
        "comparison for the rods is therefore the model without the contact term; the "
        "distance between that and the full model is the part of the model's torque that "
        "only an experiment (or a 3-D continuum simulation) can check.",
        "",
        "The twist law differs, by a factor that follows from the definitions (derived, "
        "not fitted): the rods' couple is G J0 kappa / e^3 with kappa the twist per relaxed "
        "length, a torque mu pi R0^4 theta / (2 lambda^3 L0) per filament (a linear rod "
        "with the thinned cross-section). The neo-Hookean torsion of a stretched "
        "incompressible cylinder is lambda^2 times more, mu pi R0^4 theta / (2 lambda L0): "
        "the first invariant gains (r tau)^2 with r = R/sqrt(lambda) and tau = theta/L0 the "
        "twist per relaxed length, which is eq. (Et). So here it is the rods that are off, "
        f"by 1/lambda^2 = {1 / p['lam0'] ** 2:.3g} at the paper's pre-stretch, in the twist "
        "part of the torque. That part (dE_t/dtheta over M, full model) is "
        f"{pct(p['tw360'])} of the torque at 360 deg for the paper's geometry, "
        f"{pct(n['tw360'])} for W = D0 and {pct(sh['tw360'])} for the short pair: where it "
        "is large, this factor alone puts the rods below the model.",
        "",
        "The bending law differs too, by a factor that follows from the two definitions "
        "(derived, not fitted): PyElastica's bending stiffness is E pi R^4 / 4 at the "
        "stretched radius R = R0/sqrt(lambda), i.e. B0/lambda^2 with B0 = (3/4) mu pi "
        "R0^4, over the current arc length L_Bs; eq. (Eb) takes B0 over the relaxed "
        "length L_Bs/lambda. Per unit of (kappa R)^2 the model's bending energy is "
        f"therefore lambda (= {p['lam0']:.3g} at the paper's pre-stretch, more with twist) "
        "times the rods'. Which of the two describes a neo-Hookean filament under tension "
        "is a question for the model, not for this cross-check.",
    ]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="two short, coarse runs of the paper's geometry; prints a summary, "
                         "writes no document")
    ap.add_argument("--data", type=Path, default=None,
                    help="folder for the rod tables (default out/crosscheck_rods[_quick])")
    ap.add_argument("--doc", type=Path, default=ROOT / "docs" / "crosscheck_rods.md")
    ap.add_argument("--jobs", type=int, default=2, help="simulations run in parallel")
    ap.add_argument("--rerun", action="store_true", help="ignore the stored tables")
    args = ap.parse_args(argv)
    data = args.data or ROOT / "out" / ("crosscheck_rods_quick" if args.quick
                                        else "crosscheck_rods")
    data.mkdir(parents=True, exist_ok=True)
    results = run_all(data, args.quick, args.jobs, args.rerun)
    sc = scenes()
    scene_of = {name: sc[scene_name][0] for name, scene_name, _ in runs(args.quick)}
    if args.quick:
        for name, res in results.items():
            s = summarize(res, scene_of[name])
            Mp, thp = peak(s["theta"], s["M"], s["thc_r"])
            Mpf, thpf = peak(s["theta"], s["Mf"], s["thc_f"])
            print(f"{name}: rate {res.meta['rate']} rad/s, {res.meta['elements']} elements: "
                  f"peak {Mp:.3f} N mm at {thp:.0f} deg (model {Mpf:.3f} at {thpf:.0f}); "
                  f"theta_c {s['thc_r']:.1f} deg (model {s['thc_f']:.1f}); RMS rel. diff. "
                  f"before contact {pct(s['rel_before_f'])}; clamps differ by at most "
                  f"{s['clamp_diff']:.3f} N mm; axial force at 0: {s['F0']:.5f} N (law "
                  f"{s['F0_cos']:.5f} N); wall {res.meta['wall_time_s']} s")
        return 0
    descr = {k: v[1] for k, v in sc.items()}
    limits = {}
    for k in ("paper", "near", "short"):
        limits[k] = quasi_static_limit(results[k])
        if limits[k] < results[k].theta_deg[-1]:
            results[k] = truncated(results[k], limits[k] - 1)
    summaries = {k: summarize(results[k], scene_of[k]) for k in ("paper", "near", "short")}
    for k in summaries:
        summaries[k]["limit"] = limits[k]
    results["conv_base"] = truncated(results["paper"], 360 * CONV_TURNS)
    scene_of["conv_base"] = scene_of["paper"]
    conv = {k: summarize(results[k], scene_of[k]) for k in LABELS if k in results}
    command = "nice -n 19 python scripts/crosscheck_rods.py"
    path = write_doc(args.doc, summaries, results, conv, descr, command)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
