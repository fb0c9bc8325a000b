"""The comparison report: PNG figures, residual tables and ``report.md``.

:func:`write_report` turns a :class:`geomtrack.comparison.Comparison` into a folder a
physicist reads::

    REPORT_DIR/
        report.md               everything below, in order, with the figures inline
        bundle_length.png       L_B/L versus theta: measured, model, closed form eq. (LB)
        radius.png              R/R_360 and R versus theta: measured, model eq. (R)
        torque.png, energy.png  with a torque record: measured against the model
        energy_components.png   the model's E_t, E_s, E_b, E_c and their fractions
        torque_control.png      theta versus prescribed M, branches and hysteresis loop
        rods.png                with a rods table: torque and L_B of the Cosserat rods
                                against the full model and twist + stretch only
        contraction.png         load mode only: the contraction of the clamp distance,
                                measured, model and twisted-string kinematics
        annotated_frames.png    with the frames: six of them with what was measured
                                drawn on them (geomtrack.annotate)
        residuals.csv           the residual table
        per_frame.csv           measured and modelled values frame by frame
        rods_vs_model.csv       with a rods table: rods and model row by row
        summary.json            the headline numbers and the provenance

The folder is built beside ``REPORT_DIR`` and renamed into place, so a reader never
sees half a report. Figures use matplotlib's object API on the Agg canvas (no pyplot,
no global state).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

import geomtrack.model as model

from .atomic import (OutputError, atomic_folder, check_writable, ensure_parent, mark_folder,
                     write_errors)
from .tables import table_text, to_json, write_table_to

__all__ = ["write_report", "residuals_csv", "residuals_markdown", "frames_sheet", "FIGURES",
           "RODS_FIGURE", "SHEET_FIGURE", "CONTRACTION_FIGURE", "THETA_C_STYLE"]

#: File names of the figures, in the order the report shows them.
FIGURES = ("bundle_length.png", "radius.png", "torque.png", "energy.png",
           "energy_components.png", "torque_control.png")
#: The figure drawn only with a rods table (``compare(..., rods=...)``), after FIGURES.
RODS_FIGURE = "rods.png"
#: The contact sheet of annotated frames, drawn only when the frames are given.
SHEET_FIGURE = "annotated_frames.png"
#: The contraction figure, drawn only in load mode (``[clamps] load_N``).
CONTRACTION_FIGURE = "contraction.png"

#: Colours of the energy terms, in the order of ``model.TERMS``.
_TERM_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple")
# strict: a term the model gains or loses stops the import here, not a figure later
_C = {"measured": "black", "model": "tab:blue", "closed": "tab:orange", "truth": "tab:green",
      "frozen": "tab:purple", **dict(zip(model.TERMS, _TERM_COLOURS, strict=True)),
      "total": "black", "rods": "tab:brown", "twist_stretch": "tab:red",
      "kinematic": "tab:orange"}

_RODS_LABEL = "Cosserat rods (PyElastica), top clamp"

_DPI = 120


# --------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------
_TABLE_COLUMNS = ("quantity", "reference", "unit", "rms", "mean", "max_abs",
                  "theta_min_deg", "theta_max_deg", "n", "note")


def residuals_csv(residuals):
    """The residual table as CSV text (header line, one row per :class:`Residual`).

    A plain table (:mod:`geomtrack.tables`): numbers with full precision
    (``repr``), NaN as ``nan``, no comma inside a text cell.
    """
    rows = [r.as_dict() for r in residuals]
    return table_text({k: [d[k] for d in rows] for k in _TABLE_COLUMNS}, na_rep="nan")


def _g(x, digits=3):
    """A number for a reader: ``digits`` significant figures, "n/a" for NaN/None."""
    if x is None:
        return "n/a"
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    if 1e-4 <= abs(x) < 1e5:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(x)))))
        return f"{x:.{decimals}f}"
    return f"{x:.{digits - 1}e}"


def residuals_markdown(residuals):
    """The residual table as a Markdown table (measured minus reference)."""
    lines = ["| quantity | against | unit | RMS | mean (bias) | max abs | theta range (deg) | n |",
             "|---|---|---|---:|---:|---:|---|---:|"]
    def deg(x):
        # a simulated clamp angle is a float sum: 1e-11 deg is 0 to a reader
        return _g(0.0 if abs(x) < 1e-6 else x, 4)

    for r in residuals:
        rng = ("n/a" if r.n == 0 else
               deg(r.theta_min_deg) if r.theta_min_deg == r.theta_max_deg else
               f"{deg(r.theta_min_deg)} to {deg(r.theta_max_deg)}")
        lines.append(f"| {r.quantity} | {r.reference} | {r.unit} | {_g(r.rms)} | "
                     f"{_g(r.mean)} | {_g(r.max_abs)} | {rng} | {r.n} |")
    return "\n".join(lines) + "\n"


def _per_frame_columns(cmp):
    m, mod = cmp.measured, cmp.model
    cols = {"frame": m["frame"], "theta_deg": m["theta_deg"], "status": m["status"],
            "contact_measured": m["contact"].astype(int),
            "contact_model": mod.contact.astype(int),
            "L_B_measured_mm": m["L_B_mm"], "L_B_err_mm": m["L_B_err_mm"],
            "L_B_model_mm": mod.L_B_mm}
    if "L_B_closed_mm" in mod.columns:        # a pair at fixed distance
        cols["L_B_closed_form_mm"] = mod.L_B_closed_mm
    cols.update({"R_measured_mm": m["R_mm"], "R_err_mm": m["R_err_mm"],
                 "R_model_mm": mod.R_mm})
    if cmp.truth is not None:
        cols.update({"contact_truth": cmp.truth["contact"].astype(int),
                     "L_B_truth_mm": cmp.truth["L_B_mm"], "R_truth_mm": cmp.truth["R_mm"]})
    con = cmp.contraction
    if con is not None:                       # load mode: the sliding clamp
        cols.update({"L_measured_mm": m["L_mm"], "L_model_mm": mod.L_mm,
                     "contraction_measured_mm": con["measured_mm"],
                     "contraction_model_mm": con["model_mm"],
                     "contraction_kinematic_mm": con["kinematic_mm"]})
        if "truth_mm" in con:
            cols["contraction_truth_mm"] = con["truth_mm"]
    return cols


def _rods_columns(rc):
    """Rods and model row by row (model on the rods' angles), lab units."""
    res = rc.result
    keep = np.isfinite(res.torque_Nmm)      # the rows model_residuals keeps
    return {"theta_deg": res.theta_deg[keep],
            "torque_rods_top_Nmm": res.torque_top_Nmm[keep],
            "torque_rods_bottom_Nmm": res.torque_bottom_Nmm[keep],
            "torque_model_full_Nmm": rc.series[("torque", "full")].predicted,
            "torque_model_twist_stretch_Nmm": rc.series[("torque", "twist+stretch")].predicted,
            "L_B_rods_mm": res.L_B_mm[keep],
            "L_B_model_full_mm": rc.series[("L_B", "full")].predicted,
            "L_B_model_twist_stretch_mm": rc.series[("L_B", "twist+stretch")].predicted,
            "min_gap_rods_mm": res.min_gap_mm[keep]}


# --------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------
def _figure(nrows=1, ncols=1, *, size=(7.0, 4.5), **kw):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _save(fig, path):
    # One layout and one rendering: Figure.savefig lays a constrained-layout
    # figure out in a dry-run draw and then draws it again; the canvas's own draw
    # lays it out and renders it once, and its pixels are written as savefig
    # writes them (the same PNG).
    from matplotlib.image import imsave

    fig.canvas.draw()
    imsave(path, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=_DPI)
    return fig


#: How the two theta_c lines are told apart: colour, line style and legend text.
THETA_C_STYLE = {"measured": {"color": "tab:red", "ls": "--", "lw": 1.3},
                 "model": {"color": "tab:blue", "ls": ":", "lw": 1.6}}


def _theta_c_lines(ax, cmp, *, label=True):
    tc = cmp.theta_c
    for key, value in (("measured", tc["measured_deg"]), ("model", tc["consistent_deg"])):
        if math.isfinite(value):
            text = f"theta_c {key} = {_g(value, 5)} deg" if label else None
            ax.axvline(value, zorder=1.5, label=text, **THETA_C_STYLE[key])


def _bundle_residual(cmp):
    """Measured minus model L_B (mm) where a residual row uses it, NaN elsewhere."""
    m = cmp.measured
    use = m["ok"] & (m["contact"] | cmp.model.contact)
    return np.where(use, m["L_B_mm"] - cmp.model.L_B_mm, np.nan)


def _fig_bundle_length(cmp, path):
    L = cmp.scene.clamps.distance_mm
    m, d = cmp.measured, cmp.dense
    # in load mode each frame's L is the model's at that twist (the clamp moves)
    Ld = L if cmp.contraction is None else d.L_mm
    if cmp.contraction is not None:
        L = cmp.model.L_mm
    fig, axes = _figure(2, 1, size=(7.0, 6.0), sharex=True,
                        gridspec_kw={"height_ratios": (3, 1)})
    ax, rax = axes[:, 0]
    # the model above the markers (zorder 3 > 2): where they agree, the line shows
    ax.plot(d.theta_deg, d.L_B_mm / Ld, color=_C["model"], lw=1.8, zorder=3,
            label="model, consistent radius (energy minimum)")
    if "L_B_closed_mm" in d.columns:
        ax.plot(d.theta_deg, d.L_B_closed_mm / Ld, color=_C["closed"], lw=1.5, ls="--",
                zorder=2.5, label="closed form eq. (LB), frozen radius")
    if cmp.truth is not None:
        # on top: it coincides with the model where the renderer drew the model
        ax.plot(m["theta_deg"], cmp.truth["L_B_mm"] / L, color=_C["truth"], lw=1.6, ls=":",
                zorder=4, label="synthetic truth")
    if cmp.rods is not None:
        r = cmp.rods.result
        # Only where the figure has the model: the rods' run may go further.
        sel = (r.theta_deg >= d.theta_deg[0]) & (r.theta_deg <= d.theta_deg[-1])
        if sel.any():
            ax.plot(r.theta_deg[sel], r.L_B_mm[sel] / L, color=_C["rods"], lw=1.4,
                    ls="-.", zorder=3, label="Cosserat rods (PyElastica)")
    ok = m["ok"]
    err_mm = np.where(np.isfinite(m["L_B_err_mm"]), m["L_B_err_mm"], 0)
    L = L[ok] if np.ndim(L) else L
    ax.errorbar(m["theta_deg"][ok], m["L_B_mm"][ok] / L, yerr=err_mm[ok] / L, fmt="o",
                ms=3.5, mfc="none", mec=_C["measured"], ecolor="0.5", elinewidth=0.8,
                zorder=2, label="measured")
    _theta_c_lines(ax, cmp)
    ax.set_ylabel("bundle length L_B / L (-)")
    ax.set_title("Helical bundle length")
    ax.set_ylim(bottom=0)
    # L_B rises to the upper right: the lower right corner stays free.
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)

    res = _bundle_residual(cmp)
    sel = np.isfinite(res)
    rax.axhline(0, color=_C["model"], lw=1, zorder=3, label="model (zero residual)")
    rax.errorbar(m["theta_deg"][sel], res[sel], yerr=err_mm[sel], fmt="o", ms=3, mfc="none",
                 mec=_C["measured"], ecolor="0.5", elinewidth=0.8, zorder=2,
                 label="measured - model")
    _theta_c_lines(rax, cmp, label=False)
    rax.set_xlabel("twist angle theta (deg)")
    rax.set_ylabel("residual (mm)")
    rax.legend(fontsize=8, loc="best")
    rax.grid(alpha=0.3)
    return _save(fig, path)


def _fig_contraction(cmp, path):
    """Load mode: the clamp distance's contraction against the model and the
    twisted-string kinematics, with the residual against the model below."""
    con = cmp.contraction
    m = cmp.measured
    fig, axes = _figure(2, 1, size=(7.0, 6.0), sharex=True,
                        gridspec_kw={"height_ratios": (3, 1)})
    ax, rax = axes[:, 0]
    ax.plot(con["dense_theta_deg"], con["dense_model_mm"], color=_C["model"], lw=1.8,
            zorder=3, label=f"model under load_N = {_g(con['load_N'], 4)} N")
    ax.plot(con["dense_theta_deg"], con["dense_kinematic_mm"], color=_C["kinematic"],
            lw=1.5, ls="--", zorder=2.5,
            label="twisted-string kinematics L = sqrt(L_s^2 - (theta r)^2)")
    if "truth_mm" in con:
        ax.plot(con["theta_deg"], con["truth_mm"], color=_C["truth"], lw=1.6, ls=":",
                zorder=4, label="synthetic truth")
    meas = np.isfinite(con["measured_mm"])
    if meas.any():
        ax.plot(con["theta_deg"][meas], con["measured_mm"][meas], "o", ms=3.5, mfc="none",
                mec=_C["measured"], zorder=2, label="measured")
    else:
        ax.text(0.5, 0.9, "the measurement has no contraction_mm column",
                transform=ax.transAxes, ha="center", fontsize=9)
    _theta_c_lines(ax, cmp)
    ax.set_ylabel("contraction L_u - L (mm)")
    ax.set_title("Contraction of the clamp distance under the load")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    rax.axhline(0, color=_C["model"], lw=1, zorder=3, label="model (zero residual)")
    if meas.any():
        rax.plot(con["theta_deg"][meas], (con["measured_mm"] - con["model_mm"])[meas], "o",
                 ms=3, mfc="none", mec=_C["measured"], zorder=2, label="measured - model")
    _theta_c_lines(rax, cmp, label=False)
    rax.set_xlabel("twist angle theta (deg)")
    rax.set_ylabel("residual (mm)")
    rax.legend(fontsize=8, loc="best")
    rax.grid(alpha=0.3)
    return _save(fig, path)


def _md_contraction(cmp):
    con, s = cmp.contraction, cmp.summary
    return ["## Contraction (load mode)", "",
            f"The sliding clamp is free under a constant load of {_g(con['load_N'], 4)} N: "
            f"its distance starts at L_u = {_g(con['L_s_mm'], 6)} mm (the untwisted "
            "filaments under the load) and shortens as they twist. The contraction "
            "L_u - L(theta), measured, against the model (`model.solve(..., load=)`) and "
            f"against the twisted-string kinematic formula: {con['formula']} (no "
            "stretch, no thinning, no straight segments; with the clamps W apart the "
            "straight filaments shorten by the chord instead, before they touch). At "
            f"the last frame: model {_g(s['contraction_final_model_mm'], 4)} mm, "
            f"kinematics {_g(s['contraction_final_kinematic_mm'], 4)} mm, measured "
            f"{_g(s['contraction_final_measured_mm'], 4)} mm; RMS residual vs model "
            f"{_g(s['contraction_rms_vs_model_mm'])} mm, vs kinematics "
            f"{_g(s['contraction_rms_vs_kinematic_mm'])} mm.", "",
            f"![contraction versus theta]({CONTRACTION_FIGURE})", ""]


def _radius_errors(cmp, sel):
    """The radius error bars (mm): the measurement's own R_err_mm, and their pull RMS
    against the truth when there is one (1 when the bars are calibrated)."""
    m = cmp.measured
    err = m["R_err_mm"]
    has = sel & np.isfinite(err) & (err > 0)
    pull = float("nan")
    if cmp.truth is not None:
        t = cmp.truth
        use = has & t["contact"] & np.isfinite(t["R_mm"])
        if use.any():
            pull = float(np.sqrt(np.mean(((m["R_mm"][use] - t["R_mm"][use])
                                          / err[use]) ** 2)))
    return err, has, pull


def _bars_in_view(ax, y, e):
    """Widen the y limits to the whole of every error bar (y +- e): the limits
    the other lines set cut the largest bars off."""
    ok = np.isfinite(y) & np.isfinite(e)
    if not ok.any():
        return
    lo, hi = ax.get_ylim()
    lo, hi = min(lo, float(np.min(y[ok] - e[ok]))), max(hi, float(np.max(y[ok] + e[ok])))
    pad = 0.03 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)


def _fig_radius(cmp, path):
    m, d = cmp.measured, cmp.dense
    r360m, r360 = cmp.R_360["measured_mm"], cmp.R_360["model_mm"]
    sel = m["ok"] & m["contact"] & np.isfinite(m["R_mm"])
    err, has, pull = _radius_errors(cmp, sel)
    bars = "1 sigma bars of the measurement"
    if math.isfinite(pull):
        bars += f", pull RMS vs truth {_g(pull)}"
    fig, axes = _figure(1, 2, size=(10.0, 5.6))
    a, b = axes[0]
    after = d.contact
    a.plot(d.theta_deg[after], d.R_mm[after] / r360, color=_C["model"], lw=1.8, zorder=3,
           label="model R0/sqrt(lambda) / R_360 (model)")
    if cmp.truth is not None and math.isfinite(r360m):
        t = cmp.truth
        tsel = t["contact"] & np.isfinite(t["R_mm"])
        a.plot(m["theta_deg"][tsel], t["R_mm"][tsel] / r360, color=_C["truth"], ls=":",
               lw=1.6, zorder=4, label="synthetic truth / R_360 (model)")

    def points(ax, scale, label):
        # frames without an error estimate get no bar, not a bar of zero length
        ax.errorbar(m["theta_deg"][has], m["R_mm"][has] / scale, yerr=err[has] / scale,
                    fmt="o", ms=3.5, mfc="none", mec=_C["measured"], ecolor="0.5",
                    elinewidth=0.8, zorder=2, label=f"{label}\n({bars})")
        none = sel & ~has
        if none.any():
            ax.plot(m["theta_deg"][none], m["R_mm"][none] / scale, "x", ms=4,
                    color=_C["measured"], zorder=2, label=f"{label}, no error estimate")

    if math.isfinite(r360m) and r360m > 0:
        # R_360's own error scales every point alike: it is not in the bars
        points(a, r360m, "measured R / R_360 (measured)")
    else:
        a.text(0.5, 0.5, "no measured R_360:\nthe sequence does not reach 360 deg in contact",
               transform=a.transAxes, ha="center", va="center", fontsize=9)
    a.axvline(360, color="0.6", lw=0.8, ls="--", label="theta = 360 deg (normalisation)")
    a.set_xlabel("twist angle theta (deg)")
    a.set_ylabel("R / R_360 (-)")
    a.set_title("Bundle radius, normalised at one turn")
    _bars_in_view(a, m["R_mm"][has] / r360m, err[has] / r360m)
    # below the panel: the labels are long, and inside they covered the points
    a.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    a.grid(alpha=0.3)

    b.plot(d.theta_deg, d.R_mm, color=_C["model"], lw=1.8, zorder=3,
           label="model R0/sqrt(lambda), eq. (R)")
    if cmp.truth is not None:
        t = cmp.truth
        tsel = t["contact"] & np.isfinite(t["R_mm"])
        b.plot(m["theta_deg"][tsel], t["R_mm"][tsel], color=_C["truth"], ls=":", lw=1.6,
               zorder=4, label="synthetic truth")
    points(b, 1.0, "measured helix radius")
    b.axhline(cmp.scene.filament.radius_mm, color="0.5", ls="--", lw=0.8,
              label="relaxed radius R0")
    _theta_c_lines(b, cmp)
    b.set_xlabel("twist angle theta (deg)")
    b.set_ylabel("radius R (mm)")
    b.set_title("Bundle radius")
    _bars_in_view(b, m["R_mm"][has], err[has])
    b.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    b.grid(alpha=0.3)
    return _save(fig, path)


def _fig_torque(cmp, path):
    tq = cmp.torque
    fig, axes = _figure(2, 1, size=(7.0, 5.5), sharex=True,
                        gridspec_kw={"height_ratios": (3, 1)})
    a, b = axes[:, 0]
    a.plot(tq.theta_deg, tq.torque_Nmm, ".", ms=2.5, color="0.45", label="measured record")
    a.plot(tq.theta_deg, tq.model_torque_Nmm, color=_C["model"], lw=1.6,
           label="model dE_tot/dtheta, consistent radius")
    if cmp.rods is not None:
        r = cmp.rods.result
        sel = (r.theta_deg >= tq.theta_deg[0]) & (r.theta_deg <= tq.theta_deg[-1])
        if sel.any():
            a.plot(r.theta_deg[sel], r.torque_Nmm[sel], color=_C["rods"], lw=1.4, ls="-.",
                   label=_RODS_LABEL)
    _theta_c_lines(a, cmp)
    a.set_ylabel("torque M (N mm)")
    a.set_title("Torque under prescribed twist")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(tq.theta_deg, tq.torque_Nmm - tq.model_torque_Nmm, ".", ms=2, color="0.3",
           label="measured - model")
    b.axhline(0, color=_C["model"], lw=1)
    b.set_xlabel("twist angle theta (deg)")
    b.set_ylabel("residual (N mm)")
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    return _save(fig, path)


def _fig_energy(cmp, path):
    tq = cmp.torque
    fig, axes = _figure(2, 1, size=(7.0, 5.5), sharex=True,
                        gridspec_kw={"height_ratios": (3, 1)})
    a, b = axes[:, 0]
    a.plot(tq.theta_deg, tq.energy_mJ, color="0.45", lw=2.5,
           label="measured: trapezoid sum of M dtheta")
    a.plot(tq.theta_deg, tq.model_energy_mJ, color=_C["model"], lw=1.4, ls="--",
           label="model E_tot, eq. (Etot)")
    _theta_c_lines(a, cmp)
    a.set_ylabel("stored energy E (mJ)")
    a.set_title("Stored elastic energy")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    b.plot(tq.theta_deg, tq.energy_mJ - tq.model_energy_mJ, color="0.3", lw=1,
           label="measured - model")
    b.axhline(0, color=_C["model"], lw=1)
    b.set_xlabel("twist angle theta (deg)")
    b.set_ylabel("residual (mJ)")
    b.legend(fontsize=8)
    b.grid(alpha=0.3)
    return _save(fig, path)


def _fig_energy_components(cmp, path):
    d = cmp.dense
    fig, axes = _figure(1, 2, size=(11.0, 4.3))
    a, b = axes[0]
    for name, eq in zip(model.TERMS, ("Et", "Es", "Eb", "Ec")):
        a.plot(d.theta_deg, getattr(d, f"E_{name}_mJ"), color=_C[name], lw=1.5,
               label=f"{name}, eq. ({eq})")
    a.plot(d.theta_deg, d.energy_mJ, color=_C["total"], lw=2, ls="--",
           label="total E_tot, eq. (Etot)")
    # every line is in the legend, the model's contact angle too; grey here, where
    # the model's blue is the twist energy's
    tc_label = f"theta_c model = {_g(d.theta_c_deg, 5)} deg"
    tc_style = {**THETA_C_STYLE["model"], "color": "0.35"}
    for ax in (a, b):
        if math.isfinite(d.theta_c_deg):
            ax.axvline(d.theta_c_deg, zorder=1.5, label=tc_label, **tc_style)
    a.set_xlabel("twist angle theta (deg)")
    a.set_ylabel("energy (mJ)")
    a.set_title("Model energy components")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    frac = d.fractions()
    floor = 1e-7
    for name in model.TERMS:
        f = frac[name]
        b.plot(d.theta_deg, np.where(f > floor, f, np.nan), color=_C[name], lw=1.5,
               label=f"E_{name[0]} / E_tot" if name != "contact" else "E_c / E_tot")
    b.set_yscale("log")
    b.set_ylim(floor, 1.5)
    b.set_xlabel("twist angle theta (deg)")
    b.set_ylabel("fraction of E_tot (-), log scale")
    b.set_title("Energy fractions")
    b.legend(fontsize=8, loc="lower right")
    b.grid(alpha=0.3)
    return _save(fig, path)


def _fig_rods(cmp, path):
    rc = cmp.rods
    res = rc.result
    fig, axes = _figure(2, 2, size=(11.0, 6.5), sharex=True,
                        gridspec_kw={"height_ratios": (3, 1)})
    models = (("full", _C["model"], "-", "model, full (twist, stretch, bend, contact)"),
              ("twist+stretch", _C["twist_stretch"], "--", "model, twist + stretch only"))
    panels = (("torque", "torque M (N mm)", "N mm", "Torque: model against the rods"),
              ("L_B", "contact length L_B (mm)", "mm", "Bundle (contact) length"))
    for col, (q, ylabel, unit, title) in enumerate(panels):
        a, b = axes[0, col], axes[1, col]
        first = rc.series[(q, "full")]
        a.plot(first.theta_deg, first.rods, color=_C["rods"], lw=2.4,
               label=_RODS_LABEL if q == "torque" else "Cosserat rods (PyElastica)")
        if q == "torque" and np.isfinite(res.torque_bottom_Nmm).any():
            # the bottom clamp also carries the damping drag: shown, not compared
            a.plot(res.theta_deg, res.torque_bottom_Nmm, color=_C["rods"], lw=0.8,
                   alpha=0.5, label="rods, bottom clamp (includes damping drag)")
        for name, color, ls, label in models:
            r = rc.series[(q, name)]
            a.plot(r.theta_deg, r.predicted, color=color, lw=1.5, ls=ls, label=label)
            b.plot(r.theta_deg, r.predicted - r.rods, color=color, lw=1.2, ls=ls,
                   label=("full" if name == "full" else "twist + stretch") + " model - rods")
        for value, label, style in ((rc.theta_c_deg, "theta_c rods (first touch)", ":"),
                                    (cmp.model.theta_c_deg, "theta_c model", "-.")):
            if math.isfinite(value):
                a.axvline(value, ls=style, lw=0.9, color="0.4", label=label)
        a.set_ylabel(ylabel)
        a.set_title(title)
        a.legend(fontsize=8, loc="upper left" if q == "L_B" else "best")
        a.grid(alpha=0.3)
        b.axhline(0, color=_C["rods"], lw=1)
        b.set_xlabel("twist angle theta (deg)")
        b.set_ylabel(f"model - rods ({unit})")
        b.legend(fontsize=8)
        b.grid(alpha=0.3)
    return _save(fig, path)


def _runs(mask):
    """(start, stop) index pairs of the runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(int)))
    return list(zip(edges[::2], edges[1::2]))


def _fig_torque_control(cmp, path):
    c = cmp.control
    fig, ax = _figure(size=(7.0, 5.0))
    ax = ax[0, 0]
    th, m = c.theta_deg, c.torque_Nmm
    first = True
    for i, j in _runs(c.stable):
        ax.plot(m[i:j], th[i:j], color="black", lw=1.8,
                label="stable branches (dM/dtheta > 0)" if first else None)
        first = False
    first = True
    for i, j in _runs(~c.stable):
        # Join each unstable run to its stable neighbours so the curve is unbroken.
        i, j = max(i - 1, 0), min(j + 1, th.size)
        ax.plot(m[i:j], th[i:j], color="black", lw=1.4, ls="--",
                label="unstable branch (dM/dtheta < 0)" if first else None)
        first = False
    if c.has_loop:
        pt, pm = c.loop_polygon()
        if pt.size:
            ax.fill(pm, pt, color="0.6", alpha=0.35, lw=0,
                    label=f"hysteresis loop: {_g(c.area_mJ)} mJ per cycle")
        ax.axvline(c.M_peak_Nmm, color="tab:red", lw=0.8, ls=":",
                   label=f"M_peak = {_g(c.M_peak_Nmm)} N mm")
        ax.axvline(c.M_min_Nmm, color="tab:blue", lw=0.8, ls=":",
                   label=f"M_min = {_g(c.M_min_Nmm)} N mm")
        arrow = {"arrowstyle": "-|>", "lw": 1.4, "mutation_scale": 12}
        if np.isfinite(c.theta_jump_up_deg):
            ax.annotate("", xy=(c.M_peak_Nmm, c.theta_jump_up_deg),
                        xytext=(c.M_peak_Nmm, c.theta_peak_deg),
                        arrowprops={**arrow, "color": "tab:red"})
            ax.plot([], [], color="tab:red", lw=1.4,
                    label="jump up as M rises past M_peak")
        if np.isfinite(c.theta_jump_down_deg):
            ax.annotate("", xy=(c.M_min_Nmm, c.theta_jump_down_deg),
                        xytext=(c.M_min_Nmm, c.theta_min_deg),
                        arrowprops={**arrow, "color": "tab:blue"})
            ax.plot([], [], color="tab:blue", lw=1.4,
                    label="jump down as M falls past M_min")
    else:
        ax.text(0.97, 0.05, "no torque peak before contact:\nno hysteresis loop",
                transform=ax.transAxes, fontsize=9, ha="right")
    ax.set_xlabel("prescribed torque M (N mm)")
    ax.set_ylabel("twist angle theta (deg)")
    ax.set_title("Torque-controlled twist (model, consistent radius)")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    return _save(fig, path)


# --------------------------------------------------------------------------
# report.md
# --------------------------------------------------------------------------
def _md_summary(cmp):
    s = cmp.summary
    rows = [("frames measured ok", f"{s['n_ok']} of {s['n_frames']}"),
            ("theta_c measured", f"{_g(s['theta_c_measured_deg'], 5)} +- "
                                 f"{_g(s['theta_c_measured_err_deg'], 2)} deg"),
            ("theta_c model (consistent / frozen radius)",
             f"{_g(s['theta_c_model_consistent_deg'], 5)} / "
             f"{_g(s['theta_c_model_frozen_deg'], 5)} deg"),
            ("theta_c measured - model (consistent / frozen)",
             f"{_g(s['theta_c_diff_consistent_deg'])} / {_g(s['theta_c_diff_frozen_deg'])} deg")]
    if "theta_c_truth_deg" in s:
        rows.append(("theta_c truth; measured - truth",
                     f"{_g(s['theta_c_truth_deg'], 5)} deg; "
                     f"{_g(s['theta_c_diff_truth_deg'])} deg"))
    if cmp.model.columns.get("L_B_closed_mm") is not None:
        rows.append(("L_B RMS residual vs model / vs closed form eq. (LB)",
                     f"{_g(s['L_B_rms_vs_model_mm'])} / "
                     f"{_g(s['L_B_rms_vs_closed_form_mm'])} mm"))
    else:       # load mode, or a ring: eq. (LB) is a pair's at fixed distance
        rows.append(("L_B RMS residual vs model", f"{_g(s['L_B_rms_vs_model_mm'])} mm"))
    if "contraction_rms_vs_model_mm" in s:
        rows.append(("contraction RMS residual vs model / vs twisted-string kinematics",
                     f"{_g(s['contraction_rms_vs_model_mm'])} / "
                     f"{_g(s['contraction_rms_vs_kinematic_mm'])} mm"))
    rows.append(("R RMS residual vs model", f"{_g(s['R_rms_vs_model_mm'])} mm"))
    if "L_B_rms_vs_truth_mm" in s:
        rows.append(("L_B / R RMS residual vs truth",
                     f"{_g(s['L_B_rms_vs_truth_mm'])} / {_g(s['R_rms_vs_truth_mm'])} mm"))
    rows += [("R_360 measured / model", f"{_g(s['R_360_measured_mm'], 4)} / "
                                        f"{_g(s['R_360_model_mm'], 4)} mm"),
             ("frames where measured and model contact agree",
              f"{_g(100 * s['contact_agreement'], 4)} %")]
    if s["has_loop"]:
        rows += [("model torque peak", f"{_g(s['M_peak_model_Nmm'], 4)} N mm at "
                                       f"{_g(s['theta_peak_model_deg'], 4)} deg"),
                 ("model torque minimum after contact",
                  f"{_g(s['M_min_model_Nmm'], 4)} N mm at {_g(s['theta_min_model_deg'], 5)} deg"),
                 ("model torque just before contact (then the bend and contact terms "
                  "make it jump up)", f"{_g(s['M_before_contact_model_Nmm'], 4)} N mm"),
                 ("hysteresis loop area (torque control)", f"{_g(s['hysteresis_area_mJ'])} mJ")]
    else:
        rows.append(("model torque profile", "monotonic: no peak, no hysteresis"))
    if "torque_rms_Nmm" in s:
        if "M_peak_measured_Nmm" in s:
            rows.append(("measured torque peak (raw sample)",
                         f"{_g(s['M_peak_measured_Nmm'], 4)} N mm at "
                         f"{_g(s['theta_peak_measured_deg'], 4)} deg"))
        if "M_min_measured_Nmm" in s:
            rows.append(("measured torque minimum (raw sample)",
                         f"{_g(s['M_min_measured_Nmm'], 4)} N mm at "
                         f"{_g(s['theta_min_measured_deg'], 4)} deg"))
        rows += [("torque RMS residual", f"{_g(s['torque_rms_Nmm'])} N mm"),
                 ("energy at the end: measured / model",
                  f"{_g(s['energy_final_measured_mJ'], 4)} / "
                  f"{_g(s['energy_final_model_mJ'], 4)} mJ"),
                 ("energy RMS residual", f"{_g(s['energy_rms_mJ'])} mJ")]
    if "theta_c_rods_deg" in s:
        rows += [("Cosserat rods: first touch / model theta_c",
                  f"{_g(s['theta_c_rods_deg'], 5)} / "
                  f"{_g(s['theta_c_model_consistent_deg'], 5)} deg"),
                 ("torque RMS (max), model - rods: full / twist + stretch",
                  f"{_g(s['rods_torque_rms_full'])} ({_g(s['rods_torque_max_full'])}) / "
                  f"{_g(s['rods_torque_rms_twist_stretch'])} "
                  f"({_g(s['rods_torque_max_twist_stretch'])}) N mm"),
                 ("L_B RMS (max), model - rods: full / twist + stretch",
                  f"{_g(s['rods_L_B_rms_full'])} ({_g(s['rods_L_B_max_full'])}) / "
                  f"{_g(s['rods_L_B_rms_twist_stretch'])} "
                  f"({_g(s['rods_L_B_max_twist_stretch'])}) mm")]
    out = ["| | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(out) + "\n"


def _md_theta_c(cmp):
    tc = cmp.theta_c
    rows = [("measured", tc["measured_deg"], tc.get("method") or "", float("nan")),
            ("model, consistent radius", tc["consistent_deg"],
             "W cos(theta_c/2) = 2 R0/sqrt(lambda(theta_c)), eq. (thetac) with eq. (lambda1)",
             tc["measured_deg"] - tc["consistent_deg"]),
            ("model, frozen radius", tc["frozen_deg"],
             "W cos(theta_c/2) = 2 R0/sqrt(lambda0)", tc["measured_deg"] - tc["frozen_deg"])]
    if "truth_deg" in tc:
        rows.append(("synthetic truth", tc["truth_deg"], "as rendered",
                     tc["measured_deg"] - tc["truth_deg"]))
    lines = ["| theta_c from | value (deg) | how | measured - this (deg) |",
             "|---|---:|---|---:|"]
    for name, v, how, diff in rows:
        lines.append(f"| {name} | {_g(v, 5)} | {how} | {_g(diff)} |")
    lines.append("")
    lines.append(f"Measurement uncertainty: +- {_g(tc['measured_err_deg'], 2)} deg. "
                 f"The two radius modes differ by "
                 f"{_g(tc['consistent_deg'] - tc['frozen_deg'])} deg.")
    return "\n".join(lines) + "\n"


def _md_how(cmp):
    p = cmp.provenance
    sc = cmp.scene
    mdl = p["model"]
    meas = p["measurement"]
    bf = mdl["bending_filaments"]
    bend = ("both filaments (twice the paper's eq. (Eb), which counts one)" if bf == 2 else
            "one filament, the paper's eq. (Eb) verbatim")
    if sc.clamps.load_N is None:
        clamp = (f"L = {_g(sc.clamps.distance_mm, 5)} mm (L/L0 = "
                 f"{_g(sc.clamps.distance_mm / sc.filament.relaxed_length_mm, 4)}), ")
    else:
        clamp = (f"a load of {_g(sc.clamps.load_N, 4)} N on the free sliding clamp (L_u = "
                 f"{_g(sc.clamps.distance_mm, 6)} mm untwisted, L_u/L0 = "
                 f"{_g(sc.clamps.distance_mm / sc.filament.relaxed_length_mm, 4)}), ")
    if sc.filament.count != 2:
        clamp += f"{sc.filament.count} filaments on a ring, "
    lines = [
        f"- geomtrack {p['geomtrack_version']}, report written {p['date']}.",
        "- No fit parameter: the model knows only the scene, "
        f"R0 = {_g(sc.filament.radius_mm, 4)} mm, L0 = {_g(sc.filament.relaxed_length_mm, 5)} mm, "
        + clamp +
        f"W = {_g(sc.clamps.separation_mm, 4)} mm (W/D0 = "
        f"{_g(sc.clamps.separation_mm / (2 * sc.filament.radius_mm), 3)}), "
        f"mu = {_g(sc.filament.shear_modulus_MPa, 3)} MPa"
        + (f" (scene file {p['scene_path']})." if p.get("scene_path") else "."),
        f"- Model: `model.solve`, radius mode **{mdl['radius']}** (R = R0/sqrt(lambda) with "
        "the lambda being solved for, eq. (R)); theta_c also in the frozen mode "
        "(R = R0/sqrt(lambda0)); energy terms "
        + ", ".join(mdl["terms"])
        + f"; bending energy of {bend}, bending_filaments = {bf}. "
        "L_B minimises E_tot at each theta; the torque is dE_tot/dtheta.",
        (f"- Closed form: {mdl['closed_form']} (the paper's Hookean-section result, which "
         "leaves out bend and contact)." if "closed_form" in mdl else
         "- Closed form eq. (LB): not drawn (it is a pair's at fixed distance)."),
        f"- Measurement: theta_c by {meas.get('theta_c_method') or 'n/a'}; scale "
        f"{_g(meas.get('px_per_mm'), 5)} px/mm; stages skipped: "
        + (", ".join(map(str, meas["stages_skipped"])) or "none") + ".",
    ]
    mp = meas.get("provenance") or {}
    for key in ("geomtrack_version", "frames", "date", "options"):
        if key in mp:
            lines.append(f"  - measurement {key}: `{_short(mp[key])}`")
    cal = meas.get("calibration") or {}
    if cal:
        lines.append(f"  - calibration: `{_short(cal)}`")
    if cmp.torque is not None:
        tq = cmp.torque
        off = (f"; the record starts at {_g(tq.theta_deg[0], 4)} deg, so the model's "
               f"E_tot there ({_g(tq.energy_offset_mJ)} mJ) is added"
               if tq.energy_offset_mJ else "")
        lines.append(f"- Torque record: {tq.source} ({tq.theta_deg.size} samples, "
                     f"{_g(tq.theta_deg[0], 4)} to {_g(tq.theta_deg[-1], 4)} deg). Measured "
                     "energy: cumulative trapezoid of M dtheta (`model.energy_from_torque`)"
                     + off + ".")
    if cmp.truth is not None:
        lines.append("- Synthetic truth given: rows 'against synthetic truth' compare the "
                     "measurement with what was rendered.")
    if cmp.rods is not None:
        th = cmp.rods.result.theta_deg
        lines.append(f"- Cosserat rods: {cmp.rods.source} ({th.size} rows, "
                     f"{_g(round(th[0], 3), 4)} to {_g(th[-1], 4)} deg); how they were run "
                     "is under 'Cosserat rods' below.")
    return "\n".join(lines) + "\n"


def _md_rods(cmp):
    rc = cmp.rods
    return ["## Cosserat rods", "",
            rc.how, "",
            "The model is solved on the rods' own angles (consistent radius, both "
            "filaments bending, `geomtrack.rods.model_residuals`): the full model and "
            "twist + stretch only (`terms=(\"twist\", \"stretch\")`). The differences "
            "below are **model minus rods**; the torque rows use every row of the rods "
            "table and, separately, the rows where both are in contact; the L_B rows the "
            "rows where either has contact. Every row of the table is used: a run "
            "past its quasi-static range (contact chatter; see "
            "`scripts/crosscheck_rods.py`) should be cut before it is compared. Row by "
            "row in [rods_vs_model.csv](rods_vs_model.csv).", "",
            f"![torque and L_B: model against the Cosserat rods]({RODS_FIGURE})", "",
            residuals_markdown(rc.residuals)]


def _short(value, limit=300):
    text = value if isinstance(value, str) else to_json(value, sort_keys=False)
    return text if len(text) <= limit else text[:limit] + " ..."


def _markdown(cmp, figures, sheet=None):
    s = cmp.summary
    sc = cmp.scene
    title = ("scene" if sc.path is None else
             sc.path.name if sc.path.name != "scene.toml" or not sc.path.parent.name else
             f"{sc.path.parent.name}/{sc.path.name}")
    md = [f"# Measured against modelled: {title}", "",
          "Twisted pair of elastic filaments, measured frame by frame and set against the "
          "elasto-geometric model of Chopin, Biswas & Kudrolli (PRE 109, 025003, 2024), "
          "without fit parameters. Residuals are measured minus reference"
          + ("; the rows against the Cosserat rods are model minus rods." if cmp.rods
             is not None else "."), "",
          *([f"**Warning:** {w}." for w in cmp.warnings] + [""] if cmp.warnings else []),
          "## Summary", "", _md_summary(cmp),
          "## How this was obtained", "", _md_how(cmp),
          "## Contact angle", "", _md_theta_c(cmp),
          "## Bundle length", "",
          "Measured L_B/L (circles, with the measurement's error bars) against the full "
          "model (consistent radius, solid)"
          + (" and the closed form eq. (LB) (dashed)" if "L_B_closed_mm" in cmp.model.columns
             else "") + "."
          + (" L is each frame's clamp distance in the model (the clamp moves under the "
             "load)." if cmp.contraction is not None else "")
          + " Vertical lines: theta_c measured and modelled.", "",
          "![L_B/L versus theta](bundle_length.png)", "",
          *(_md_contraction(cmp) if cmp.contraction is not None else []),
          "## Bundle radius", "",
          "Left: measured R/R_360 (each normalised at theta = 360 deg, the measurement by "
          f"its own R_360 = {_g(cmp.R_360['measured_mm'], 4)} mm, the model by its R_360 = "
          f"{_g(cmp.R_360['model_mm'], 4)} mm) against R0/sqrt(lambda) from the model, "
          "eq. (R). Right: the radius in mm.", "",
          "![R/R_360 versus theta](radius.png)", ""]
    md += ["## Annotated frames", ""]
    if sheet is None:
        sheet = "the frames were not given"
    if isinstance(sheet, str):
        md += [f"No contact sheet of annotated frames: {sheet}.", ""]
    else:
        md += ["Six frames with what was measured drawn on them (geomtrack.annotate): the "
               "axis (blue), the clamp faces (orange), the straight bands' edges (green), "
               "the helix ends with their error bars (magenta) and the R envelope "
               "(yellow), in the geometry the measured numbers imply; the status in the "
               "corner. " + "; ".join(f"frame {i}: {role}" for i, role in sheet[1]) + ".",
               "", f"![annotated frames]({SHEET_FIGURE})", ""]
    md += ["## Torque and stored energy", ""]
    if cmp.torque is not None:
        md += [f"Torque RMS residual {_g(s['torque_rms_Nmm'])} N mm; energy RMS residual "
               f"{_g(s['energy_rms_mJ'])} mJ over the record.", "",
               "![torque versus theta](torque.png)", "",
               "![energy versus theta](energy.png)", ""]
    else:
        md += ["No torque record was given (`--torque torque.csv`, or `[torque] csv` in "
               "the scene): only the model's torque is shown below.", ""]
    if cmp.rods is not None:
        md += _md_rods(cmp)
    md += ["## Model energy components", "",
           "The model's energy split into twist eq. (Et), stretch eq. (Es), bend eq. (Eb) "
           "and contact eq. (Ec), on the measured range of theta, and each as a fraction of "
           "E_tot (log scale, so the small contact term shows).", "",
           "![energy components](energy_components.png)", "",
           "## Torque control", ""]
    c = cmp.control
    if c.has_loop:
        md += [f"Under a prescribed torque the model's profile is multi-valued between "
               f"M_min = {_g(c.M_min_Nmm, 4)} N mm (theta = {_g(c.theta_min_deg, 4)} deg) "
               f"and M_peak = {_g(c.M_peak_Nmm, 4)} N mm (theta = {_g(c.theta_peak_deg, 4)} "
               f"deg). Increasing the torque past M_peak, theta jumps to "
               f"{_g(c.theta_jump_up_deg, 4)} deg; decreasing it past M_min, theta jumps "
               f"back to {_g(c.theta_jump_down_deg, 4)} deg. One quasi-static cycle "
               f"dissipates the loop's area, {_g(c.area_mJ)} mJ. The curve is the model's, "
               f"drawn from 0 to {_g(c.theta_deg[-1], 4)} deg so that it covers the loop, "
               "whatever range was measured.", ""]
    else:
        md += ["The model's torque increases monotonically with theta: a prescribed "
               "torque gives one twist angle, with no hysteresis.", ""]
    md += ["![theta versus prescribed torque](torque_control.png)", "",
           "## Residuals", "",
           "Measured minus reference; also in [residuals.csv](residuals.csv), frame by "
           "frame in [per_frame.csv](per_frame.csv).", "",
           residuals_markdown(cmp.residuals)]
    notes = [f"- {r.quantity} against {r.reference}: {r.note}." for r in cmp.residuals
             if r.note]
    md += ["Points used:", ""] + list(dict.fromkeys(notes)) + [""]
    missing = [f for f in FIGURES if f not in figures]
    if missing:
        md += [f"Figures not drawn (no data for them): {', '.join(missing)}.", ""]
    return "\n".join(md)


# --------------------------------------------------------------------------
# The report folder
# --------------------------------------------------------------------------
def _build(cmp, folder, sheet=None):
    folder = Path(folder)
    figures = []
    draw = [("bundle_length.png", _fig_bundle_length), ("radius.png", _fig_radius)]
    if cmp.torque is not None:
        draw += [("torque.png", _fig_torque), ("energy.png", _fig_energy)]
    draw += [("energy_components.png", _fig_energy_components),
             ("torque_control.png", _fig_torque_control)]
    if cmp.contraction is not None:
        draw.append((CONTRACTION_FIGURE, _fig_contraction))
    if cmp.rods is not None:
        draw.append((RODS_FIGURE, _fig_rods))
        write_table_to(folder / "rods_vs_model.csv", _rods_columns(cmp.rods), na_rep="nan")
    for name, fn in draw:
        fn(cmp, folder / name)
        figures.append(name)
    if sheet is not None and not isinstance(sheet, str):
        import cv2

        if not cv2.imwrite(str(folder / SHEET_FIGURE), cv2.cvtColor(sheet[0],
                                                                    cv2.COLOR_RGB2BGR)):
            raise OutputError(f"could not write {folder / SHEET_FIGURE} (cv2.imwrite failed)")
    (folder / "residuals.csv").write_text(residuals_csv(cmp.residuals), encoding="utf-8")
    write_table_to(folder / "per_frame.csv", _per_frame_columns(cmp), na_rep="nan")
    (folder / "summary.json").write_text(to_json(
        {"summary": cmp.summary, "theta_c": cmp.theta_c, "R_360": cmp.R_360,
         "residuals": [r.as_dict() for r in cmp.residuals],
         "provenance": cmp.provenance, "warnings": list(cmp.warnings)},
        indent=2, sort_keys=False) + "\n", encoding="utf-8")
    (folder / "report.md").write_text(_markdown(cmp, figures, sheet), encoding="utf-8")
    # the marker lists what the report wrote: --force replaces nothing else
    mark_folder(folder, "report", [p.name for p in folder.iterdir()])


def frames_sheet(comparison, frames):
    """The report's contact sheet: six annotated frames and what each shows.

    Before contact, near theta_c, the last frame, the worst L_B residual and
    evenly spread ones (:func:`geomtrack.annotate.sheet_frames`), drawn by
    :func:`geomtrack.annotate.annotate` from the measurement's view and rows.

    Parameters
    ----------
    comparison : geomtrack.comparison.Comparison
    frames : anything :func:`geomtrack.frames.open_frames` takes
        The frames the measurement was made on.

    Returns
    -------
    sheet : (H, W, 3) ndarray of uint8
    picks : list of (int, str)
        The frames shown and why.

    Raises
    ------
    geomtrack.annotate.AnnotateError
        The measurement holds no view, or the frames are not as many, or not of
        the size, of those it was made on.
    geomtrack.frames.FrameError
        The frames cannot be read.
    """
    from types import SimpleNamespace

    from .annotate import (AnnotateError, annotate, contact_sheet, sheet_frames,
                           view_from_result)
    from .frames import FrameError, open_frames

    meas = comparison.provenance.get("measurement", {})
    view = view_from_result(SimpleNamespace(view=meas.get("view"),
                                            calibration=meas.get("calibration")))
    m = comparison.measured
    n = m["theta_deg"].size
    source = open_frames(frames)
    if len(source) != n:
        raise AnnotateError(f"{source.describe()} holds {len(source)} frames but the "
                            f"measurement has {n}: expected the frames it was made on")
    if tuple(source.shape[:2]) != tuple(view.image_shape):
        raise AnnotateError(f"{source.describe()}: frames of {source.shape[1]} x "
                            f"{source.shape[0]} px, but the measurement was made on frames "
                            f"of {view.image_shape[1]} x {view.image_shape[0]} px")
    picks = sheet_frames(m["theta_deg"], m["contact"], m["ok"],
                         comparison.theta_c["measured_deg"], _bundle_residual(comparison))
    tiles, captions = [], []
    for i, role in picks:
        try:
            image = source[i]
        except FrameError as exc:
            raise AnnotateError(f"frame {i} cannot be read: {exc}") from None
        row = {k: (v[i].item() if isinstance(v[i], np.generic) else v[i])
               for k, v in m.items()}
        tiles.append(annotate(image, row, view, comparison.scene))
        captions.append(f"frame {i}, theta {m['theta_deg'][i]:.1f} deg\n{role}")
    tall = view.image_shape[0] > 1.5 * view.image_shape[1]
    return contact_sheet(tiles, captions, columns=6 if tall else 3), picks


def write_report(comparison, out_dir, *, force=False, frames=None):
    """Write the comparison report folder: figures, tables and ``report.md``.

    Parameters
    ----------
    comparison : geomtrack.comparison.Comparison
    out_dir : path-like
        The report folder. It is built in a temporary folder beside it and renamed
        into place (:func:`geomtrack.atomic.atomic_folder`), so it is either
        complete or absent. Missing parent folders are created.
    force : bool
        Replace an existing ``out_dir`` that is an earlier report: one holding
        the marker ``.geomtrack-folder`` and only the files that report wrote
        (anything else, and any other folder, is refused: OutputError). Without
        it an existing one is an error.
    frames : anything :func:`geomtrack.frames.open_frames` takes, optional
        The frames the measurement was made on: the report then shows a contact
        sheet of six annotated frames (:func:`frames_sheet`). Without them the
        report says there is none.

    Returns
    -------
    path : pathlib.Path
        ``out_dir / "report.md"``.

    Raises
    ------
    FileExistsError
        ``out_dir`` exists and ``force`` is false (nothing is written then).
    geomtrack.atomic.OutputError
        ``out_dir`` is a file, is not a report folder of geomtrack, its parent
        is not writable, or the disk filled up (the old report is then kept).
    TypeError
        ``comparison`` is not a Comparison, or ``out_dir`` not a path.
    geomtrack.annotate.AnnotateError, geomtrack.frames.FrameError
        ``frames`` are not those of the measurement, or cannot be read (nothing
        is written then).
    """
    from .comparison import Comparison

    if not isinstance(comparison, Comparison):
        raise TypeError(f"write_report needs a Comparison, not {type(comparison).__name__}")
    if not isinstance(out_dir, (str, os.PathLike)):
        raise TypeError(f"out_dir is a {type(out_dir).__name__}: expected a str or path")
    out = Path(out_dir)
    # the frames are read and drawn before anything is written
    sheet = ("the frames were not given (`geomtrack compare ... --frames FRAMES`, or "
             "`write_report(..., frames=...)`)" if frames is None
             else frames_sheet(comparison, frames))
    ensure_parent(out)
    check_writable(out, force=force, folder=True)
    with write_errors(out), atomic_folder(out, force=force) as tmp:
        _build(comparison, tmp, sheet)
    return out / "report.md"
