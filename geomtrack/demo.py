"""The main job on the paper's set-up: render, measure, compare, report.

``geomtrack demo`` runs the whole chain a user runs on their own frames, on a
synthetic experiment whose truth is known, so a newcomer sees every stage work
and how close the measurement comes to the truth and to the model.

The demo holds its own measurement to stated accuracy targets against the
truth (:func:`demo_targets`) and says in its exit status whether it met them
(:attr:`DemoSummary.exit_status`; the codes are :mod:`geomtrack.exitstatus`'s).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path

import numpy as np

from .atomic import (OutputError, atomic_folder, check_folder_writable, clean_stale,
                     ensure_parent, folder_is_ours, mark_folder, refuse_inputs)
from .errors import OutputExistsError
from .exitstatus import EXIT_DEMO_INACCURATE, EXIT_NOTHING_IN_CONTACT, EXIT_OK, run_status
from .scene import load_scene
from .workers import resolve_workers, usable_cpus

__all__ = ["DemoSummary", "DemoTargets", "demo_scene", "demo_targets", "run_demo"]

#: The marker of the demo's folders before they listed their files.
_OLD_MARKER = ".geomtrack-demo"
#: Everything the demo may write in its folder (the folder marker aside).
_NAMES = ("torque.csv", "torque.json", "result.h5", "result.csv", "result.json", "report", "stack.h5")


def demo_scene():
    """The embedded default scene: the paper's set-up with realistic optics.

    Returns
    -------
    scene : Scene
        R0 = 1.27 mm, L = 172 mm, L/L0 = 1.14, W = 40 mm, mu = 1.43 MPa, five
        turns (``geomtrack/data/paper.toml``).
    """
    return load_scene(files("geomtrack") / "data" / "paper.toml")


def _decimals(err):
    """Decimal places that give ``err`` two significant figures (at least two)."""
    if not (math.isfinite(err) and err > 0):
        return 2
    # from the rounded error: 0.0996 is 0.10, not 0.100
    return max(2, 1 - math.floor(math.log10(float(f"{err:.2g}"))))


def _value_err(value, err):
    """``value +- err`` with the error to two significant figures and the value to
    the same decimal place: a 0.003-degree error is not "0.00"."""
    d = _decimals(err)
    return f"{value:.{d}f} +- {err:.{d}f}"


@dataclass(frozen=True)
class DemoTargets:
    """The accuracy the demo's measurement must reach against its rendered truth.

    Attributes
    ----------
    L_B_median_mm, L_B_max_mm : float
        Median and largest |L_B error| over the frames in contact, mm (the
        largest is not held to at coarse scales: ``inf``).
    R_median_pct : float
        Median |R error| over the frames in contact, per cent.
    theta_c_deg : float
        |theta_c error|, degrees.
    basis : str
        Which rule gave them.
    """
    L_B_median_mm: float
    L_B_max_mm: float
    R_median_pct: float
    theta_c_deg: float
    basis: str

    def describe(self):
        """The targets as one line of text."""
        lb_max = "" if math.isinf(self.L_B_max_mm) else f", max <= {self.L_B_max_mm:g} mm"
        return (f"median |L_B error| <= {self.L_B_median_mm:g} mm{lb_max}, median |R error| "
                f"<= {self.R_median_pct:g} %, |theta_c error| <= {self.theta_c_deg:g} deg "
                f"({self.basis})")


#: Below this scale (px/mm) the coarse targets apply.
COARSE_PX_PER_MM = 10.0


def demo_targets(scene):
    """The demo's accuracy targets for a scene: the project's targets for the measurement.

    At >= 10 px/mm: median |L_B error| <= 0.3 mm, max <= 1 mm, median |R error|
    <= 1 %; coarser: median |L_B error| <= 1 mm and |R error| <= 3 %. theta_c
    within max(0.5, step/10) degrees (0.5 deg at 1-degree steps, 3 deg at
    30-degree steps), the step being the median step of the scene's angles.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    targets : DemoTargets
    """
    angles = np.asarray(scene.angles_deg(), dtype=float)
    step = float(np.median(np.diff(angles))) if angles.size > 1 else 1.0
    theta_c = max(0.5, abs(step) / 10.0)
    ppm = scene.true_px_per_mm
    if ppm is not None and ppm < COARSE_PX_PER_MM:
        return DemoTargets(1.0, math.inf, 3.0, theta_c,
                           f"below {COARSE_PX_PER_MM:g} px/mm, {step:g}-degree steps")
    return DemoTargets(0.3, 1.0, 1.0, theta_c, f"{step:g}-degree steps")


def _missed(summary_values, targets):
    """The targets missed: a tuple of 'quantity measured > limit' strings (NaN misses)."""
    L_B, R, dtheta = summary_values
    checks = [("median |L_B error|", L_B[0], targets.L_B_median_mm, "mm"),
              ("max |L_B error|", L_B[1], targets.L_B_max_mm, "mm"),
              ("median |R error|", R[0], targets.R_median_pct, "%"),
              ("|theta_c error|", dtheta, targets.theta_c_deg, "deg")]
    out = []
    for name, value, limit, unit in checks:
        if not value <= limit:  # NaN (nothing to judge it on) misses too
            out.append(f"{name} {value:.3g} {unit} > {limit:g} {unit}"
                       if np.isfinite(value) else f"{name} not measured")
    return tuple(out)


@dataclass(frozen=True)
class DemoSummary:
    """What the demo found, in lab units (mm, degrees, N mm)."""
    out_dir: Path
    report: Path
    theta_c_measured_deg: float
    theta_c_measured_err_deg: float
    theta_c_model_deg: float
    theta_c_model_frozen_deg: float
    theta_c_truth_deg: float
    L_B_err_truth_mm: tuple  # (median |error|, max |error|)
    R_err_truth_pct: tuple
    L_B_err_model_mm: tuple
    R_err_model_pct: tuple
    M_peak_Nmm: float
    theta_peak_deg: float
    M_min_Nmm: float
    theta_min_deg: float
    n_frames: int
    n_ok: int
    stages_skipped: tuple = field(default=())
    #: The targets the measurement was held to, those it missed, and the exit
    #: status: 4 (nothing in contact measured, or no theta_c), else 5 (a target
    #: missed), else 3 (some frame not ok), else 0.
    targets: DemoTargets | None = None
    missed: tuple = field(default=())
    exit_status: int = EXIT_OK
    #: What the exit status's 3 or 4 means here ('not ok: ...' lines).
    status_lines: tuple = field(default=())

    def lines(self):
        """The summary as printable lines."""
        def pair(v, fmt):
            return f"median {v[0]:{fmt}}, max {v[1]:{fmt}}"
        if self.targets is None:
            verdict = []
        elif self.missed:
            verdict = [f"accuracy targets: MISSED: {'; '.join(self.missed)} "
                       f"(targets: {self.targets.describe()})"]
        else:
            verdict = [f"accuracy targets: met ({self.targets.describe()})"]
        d = _decimals(self.theta_c_measured_err_deg)     # every theta_c to those places
        return [
            f"frames measured: {self.n_ok} of {self.n_frames} ok",
            *self.status_lines,
            "theta_c measured  = "
            f"{_value_err(self.theta_c_measured_deg, self.theta_c_measured_err_deg)} deg",
            f"theta_c model     = {self.theta_c_model_deg:.{d}f} deg (consistent radius), "
            f"{self.theta_c_model_frozen_deg:.{d}f} deg (frozen radius)",
            f"theta_c truth     = {self.theta_c_truth_deg:.{d}f} deg",
            f"|L_B error| vs truth: {pair(self.L_B_err_truth_mm, '.3f')} mm;"
            f" vs model: {pair(self.L_B_err_model_mm, '.3f')} mm",
            f"|R error|   vs truth: {pair(self.R_err_truth_pct, '.2f')} %;"
            f" vs model: {pair(self.R_err_model_pct, '.2f')} %",
            f"model torque: peak {self.M_peak_Nmm:.2f} N mm at {self.theta_peak_deg:.1f} deg, "
            f"minimum after contact {self.M_min_Nmm:.2f} N mm at {self.theta_min_deg:.1f} deg",
            *verdict,
            f"report: {self.report}",
        ]


def _prepare(out_dir, scene):
    """Check the demo's folder before any work; (the folder, whether it is replaced).

    Nothing is deleted or created here but missing parents: the folder is written
    whole in a temporary sibling and renamed into place (:func:`run_demo`).
    """
    out = Path(out_dir)
    refuse_inputs([("--out", out)], [("scene", getattr(scene, "path", None))])
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputExistsError(f"{out} exists and is not a folder")
        clean_stale(out)
        names = {e.name for e in os.scandir(out)}
        old_demo = _OLD_MARKER in names and names <= set(_NAMES) | {_OLD_MARKER}
        why = folder_is_ours(out, "demo")
        if names and not old_demo and why is not None:
            raise OutputError(f"{out} exists and is not replaced, even with --force: {why}; "
                              "choose another --out, or remove it yourself")
        check_folder_writable(out.absolute().parent, what=out)
        return out, True
    check_folder_writable(ensure_parent(out).absolute().parent, what=out)
    return out, False


def _relocate(value, tmp, out):
    """``value`` with the temporary folder's name replaced by the final one in every
    string (dicts, lists and tuples walked): what the files record names the folder
    the user asked for, as if it had been written there directly."""
    if isinstance(value, str):
        return value.replace(str(tmp), str(out))
    if isinstance(value, dict):
        return {k: _relocate(v, tmp, out) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_relocate(v, tmp, out) for v in value)
    return value


def _abs_stats(err):
    err = np.abs(np.asarray(err, dtype=float))
    err = err[np.isfinite(err)]
    if err.size == 0:
        return (math.nan, math.nan)
    return (float(np.median(err)), float(np.max(err)))


def _render_measure_compare(tmp, out, scene, *, workers, progress, keep_frames):
    """Render, measure, compare and report into the folder ``tmp`` (which becomes
    ``out``); (result, truth, comparison), their recorded paths naming ``out``."""
    from . import comparison as _compare
    from . import report as _report
    from . import synth as _stack
    from . import synth as _synth
    from .results import write_result
    from .run import measure_sequence

    stack_path = tmp / "stack.h5"
    # rendering a frame costs far more than a worker's start: one per CPU
    n_frames = len(scene.angles_deg())
    render_workers = min(usable_cpus(), n_frames) if isinstance(workers, str) else workers
    _stack.write_stack(scene, stack_path, fmt="h5", progress=progress,
                       workers=max(1, render_workers))
    truth = _stack.read_truth(stack_path)

    torque_scene = scene.replace(twist_step_deg=1.0, twist_start_deg=0.0,
                                 twist_count=int(round(scene.angles_deg()[-1])) + 1)
    theta_t, torque_t = _synth.torque_record(torque_scene, seed=scene.render.seed)
    torque_path = tmp / "torque.csv"
    _synth.write_torque_csv(torque_path, theta_t, torque_t)

    result = measure_sequence(scene, f"{stack_path}:/frames", workers=workers,
                              progress=progress)
    result = replace(result, provenance=_relocate(result.provenance, tmp, out))
    write_result(result, tmp / "result.h5", csv=tmp / "result.csv", force=True)

    try:
        comparison = _compare.compare(result, scene, torque=torque_path, truth=truth)
        comparison = replace(
            comparison, provenance=_relocate(comparison.provenance, tmp, out),
            torque=replace(comparison.torque,
                           source=_relocate(comparison.torque.source, tmp, out)))
        # the frames are still there: the report gets its sheet of annotated frames
        _report.write_report(comparison, tmp / "report", force=True,
                             frames=f"{stack_path}:/frames")
    finally:
        if not keep_frames:
            stack_path.unlink()
    return result, truth, comparison


def run_demo(out_dir="geomtrack-demo", *, scene=None, workers="auto", progress=True,
             force=False, keep_frames=False, targets=None):
    """Render the paper's set-up, measure it, compare it with the model, write the report.

    Parameters
    ----------
    out_dir : path-like
        Folder for ``torque.csv`` (synthetic torque record), ``result.h5`` /
        ``result.csv`` and its sidecar ``result.json`` (the measurement),
        ``report/`` (the comparison) and,
        with ``keep_frames``, ``stack.h5`` (frames and truth). An empty folder
        or one written by an earlier demo (its marker ``.geomtrack-folder``
        and nothing but the files above) is replaced; any other folder is
        refused (OutputError), ``force`` or not. The folder is written whole
        in a temporary sibling and renamed into place
        (:func:`geomtrack.atomic.atomic_folder`): an error or Ctrl-C leaves the
        earlier folder, or none, as it was.
    scene : Scene, optional
        Defaults to :func:`demo_scene`.
    workers : int or "auto"
        Processes for rendering and measuring; ``"auto"`` (default): one per
        usable CPU to render, and :func:`geomtrack.workers.resolve_workers`'s
        rule to measure.
    progress : bool
        Progress bars on standard error.
    force : bool
        Accepted for compatibility: it replaces nothing more (a folder that is
        not an earlier demo's is never deleted).
    keep_frames : bool
        Keep the rendered frames (about 200 MB for the default scene); without
        it they are deleted once measured, the truth being kept in the report.
    targets : DemoTargets, optional
        The accuracy the measurement is held to; default :func:`demo_targets`
        of the scene.

    Returns
    -------
    summary : DemoSummary
        With the targets of :func:`demo_targets`, those missed, and the exit
        status for ``geomtrack demo``.
    """
    resolve_workers(workers, n_frames=1, frame_pixels=1)  # before the folder is touched
    scene = demo_scene() if scene is None else scene
    out, existing = _prepare(out_dir, scene)
    # everything is written in a temporary sibling renamed to ``out`` at the end: a
    # crash or ^C leaves the earlier folder (or none) as it was, never half a demo
    with atomic_folder(out, force=existing) as tmp:
        mark_folder(tmp, "demo", _NAMES)
        result, truth, comparison = _render_measure_compare(
            tmp, out, scene, workers=workers, progress=progress, keep_frames=keep_frames)
    report_md = out / "report" / "report.md"

    # the model at the measured angles and its torque-control figures: the comparison's
    mod, ctl, tc = comparison.model, comparison.control, comparison.theta_c
    contact = np.asarray(result.contact, dtype=bool) & np.asarray(truth["contact"], dtype=bool)
    L_B = np.asarray(result.L_B_mm, dtype=float)
    R = np.asarray(result.R_mm, dtype=float)
    status = np.asarray(result.status).astype(str)

    L_B_err = _abs_stats((L_B - truth["L_B_mm"])[contact])
    R_err = _abs_stats((100 * (R / truth["R_mm"] - 1))[contact])
    targets = demo_targets(scene) if targets is None else targets
    missed = _missed((L_B_err, R_err, abs(float(result.theta_c_deg)
                                          - float(truth["theta_c_deg"]))), targets)
    measured = run_status(result)
    code = measured.code
    if missed and code != EXIT_NOTHING_IN_CONTACT:
        code = EXIT_DEMO_INACCURATE

    return DemoSummary(
        out_dir=out,
        report=Path(report_md),
        theta_c_measured_deg=float(result.theta_c_deg),
        theta_c_measured_err_deg=float(result.theta_c_err_deg),
        theta_c_model_deg=float(tc["consistent_deg"]),
        theta_c_model_frozen_deg=float(tc["frozen_deg"]),
        theta_c_truth_deg=float(truth["theta_c_deg"]),
        L_B_err_truth_mm=L_B_err,
        R_err_truth_pct=R_err,
        L_B_err_model_mm=_abs_stats((L_B - mod.L_B_mm)[contact]),
        R_err_model_pct=_abs_stats((100 * (R / mod.R_mm - 1))[contact]),
        M_peak_Nmm=float(ctl.M_peak_Nmm),
        theta_peak_deg=float(ctl.theta_peak_deg),
        M_min_Nmm=float(ctl.M_min_Nmm),
        theta_min_deg=float(ctl.theta_min_deg),
        n_frames=int(status.size),
        n_ok=int(np.sum(status == "ok")),
        stages_skipped=tuple(result.stages_skipped),
        targets=targets,
        missed=missed,
        exit_status=code,
        status_lines=tuple(measured.lines()),
    )
