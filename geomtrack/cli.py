"""The ``geomtrack`` command: parse arguments, call the library, print.

No science lives here. Each verb has a ``_add_<verb>`` that declares its
arguments and a ``_run_<verb>`` that calls the library; user errors (a bad
scene, unreadable frames, ...) end with one line naming the culprit and exit
status 2. Every verb takes its output format from the extension
(:func:`geomtrack.atomic.output_format`) and creates missing output folders
the same way (:func:`geomtrack.atomic.ensure_parent`), before any long work.
"""

from __future__ import annotations

import argparse
import sys

import geomtrack.model as model


def positive_int(text):
    """argparse type of --workers: a whole number >= 1, checked before any work."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 1")
    return value


def workers_count(text):
    """argparse type of --workers of measure and demo: ``auto`` or a whole number >= 1.

    ``auto`` is resolved by :func:`geomtrack.run.resolve_workers` once the number
    of frames is known.
    """
    if text.strip().lower() == "auto":
        return "auto"
    try:
        return positive_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected auto or a whole number >= 1") \
            from None


def _user_errors():
    """Exception types that mean bad input, not a bug: reported without a traceback."""
    from .errors import GeomtrackError

    return (GeomtrackError,)


def scene_inputs(scene, path):
    """The files a scene reads: ``[(name, path)]`` for :func:`geomtrack.atomic.refuse_inputs`."""
    from pathlib import Path

    found = [("scene", path)]
    if scene.twist.angles_csv is not None:
        angles = Path(scene.twist.angles_csv)   # relative to the scene file, as it is read
        if not angles.is_absolute() and scene.path is not None:
            angles = Path(scene.path).parent / angles
        found.append(("twist.angles_csv", angles))
    if scene.torque_csv_path() is not None:
        found.append(("torque.csv", scene.torque_csv_path()))
    return found


def prepare_outputs(outputs, inputs, *, force, folder=()):
    """Every check on the outputs of a verb, before any work.

    Each output's folder is created (:func:`geomtrack.atomic.ensure_parent`); an
    output that is, contains or lies inside an input is refused, ``force`` or
    not (:func:`geomtrack.atomic.refuse_inputs`); then each is checked for
    writability with a probe file and, if it exists, for being replaceable
    (:func:`geomtrack.atomic.check_writable`).

    Parameters
    ----------
    outputs : list of (str, path-like or None)
        ``(option, path)``, sidecars included; None is skipped.
    inputs : list of (str, path-like or None)
    force : bool, keyword-only
    folder : collection of str, keyword-only
        The options whose output is a folder (a report).
    """
    from .atomic import check_writable, ensure_parent, refuse_inputs

    outputs = [(opt, p) for opt, p in outputs if p is not None]
    refuse_inputs(outputs, inputs)
    for opt, p in outputs:
        ensure_parent(p)
        check_writable(p, force=force, folder=opt in folder)


# --- model -----------------------------------------------------------------
def _add_model(sub):
    p = sub.add_parser(
        "model", help="the elasto-geometric model's curves for a scene",
        description="Evaluate the elasto-geometric model for a scene (a pair or a ring of "
                    "filament.count filaments; fixed clamp distance or, with clamps.load_N, "
                    "the sliding clamp under a load) from 0 to --to-deg and write every "
                    "column (mm, degrees, N mm, N, mJ; the clamp distance L_mm, the axial "
                    "force axial_force_N on the turned clamp and the contraction_mm of the "
                    "clamp distance under the load, 0 at fixed distance, the helices' radius "
                    "helix_radius_mm, and the energy's parts E_*_mJ, the load's E_load_mJ "
                    "among them, which add up to energy_mJ) to CSV or HDF5; or, with "
                    "--hysteresis, print the torque-control loop.")
    p.add_argument("scene", help="scene.toml")
    p.add_argument("--out", help="output file: .csv (with a .json sidecar of the "
                                 "provenance and units) or .h5/.hdf5; missing folders "
                                 "are created")
    p.add_argument("--to-deg", type=float, default=1800.0,
                   help="last twist angle, degrees (default 1800)")
    p.add_argument("--step-deg", type=float, default=None,
                   help="angle step, degrees (default 1; 5 with --fast, 0.25 with "
                        "--precise)")
    p.add_argument("--radius", choices=("consistent", "frozen"), default="consistent",
                   help="R = R0/sqrt(lambda) solved consistently (default) or frozen at "
                        "R0/sqrt(lambda0)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--fast", action="store_true",
                       help="the fast preset (geomtrack/presets.py, "
                            "docs/error_vs_runtime.md)")
    speed.add_argument("--precise", action="store_true", help="the precise preset")
    # the model's own list, so a term added there is on by default here too
    p.add_argument("--terms", default=",".join(model.TERMS),
                   help="energy terms, comma-separated (default all: "
                        + ", ".join(model.TERMS) + ")")
    p.add_argument("--bending-filaments", type=int, choices=(1, 2), default=2,
                   help="bending energy of both filaments (2, default) or one (1, the "
                        "paper's eq. Eb verbatim)")
    p.add_argument("--hysteresis", action="store_true",
                   help="print the hysteresis figures instead of writing curves")
    p.add_argument("--force", action="store_true", help="replace --out if it exists and geomtrack wrote it")
    p.set_defaults(run=_run_model)


def _run_model(args):
    import numpy as np

    from .atomic import output_format
    from .curves import hysteresis_summary, scene_curves, write_curves
    from .presets import model_preset
    from .scene import load_scene
    from .tables import sidecar_path

    scene = load_scene(args.scene)
    preset = model_preset("fast" if args.fast else "precise" if args.precise else "default")
    # an explicit --step-deg wins over the preset's
    step_deg = preset.step_deg if args.step_deg is None else args.step_deg
    opts = dict(radius=args.radius, terms=args.terms,
                bending_filaments=args.bending_filaments)
    if args.hysteresis:
        h = hysteresis_summary(scene.pair(), **opts, **scene.solve_options())
        print(f"theta_c_deg = {h['theta_c_deg']:.6f}")
        if not h["loop"]:
            print("no hysteresis loop: the torque rises monotonically with the twist")
            return 0
        for key in ("M_peak_Nmm", "theta_peak_deg", "M_min_Nmm", "theta_min_deg",
                    "theta_jump_up_deg", "theta_jump_down_deg", "area_mJ"):
            print(f"{key} = {h[key]:.6g}")
        return 0
    if args.out is None:
        print("geomtrack model: error: --out curve.csv|curve.h5 is required "
              "(or --hysteresis)", file=sys.stderr)
        return 2
    # a bad name, an input in the way, an unwritable folder fail before the model runs
    fmt = output_format(args.out, what="--out")
    outs = [("--out", args.out)] + ([("--out sidecar", sidecar_path(args.out))]
                                    if fmt == "csv" else [])
    prepare_outputs(outs, scene_inputs(scene, args.scene), force=args.force)
    curves = scene_curves(scene, to_deg=args.to_deg, step_deg=step_deg, **opts)
    path = write_curves(curves, args.out, force=args.force)
    print(f"theta_c_deg = {curves.meta['theta_c_deg']:.6f}")
    if scene.load_N is not None:     # (fixed-distance output as it always was)
        c = curves.columns
        print(f"load_N = {scene.load_N:.6g}: L_mm from {c['L_mm'][0]:.6g} to "
              f"{c['L_mm'][-1]:.6g}, axial_force_N = {c['axial_force_N'][-1]:.6g}, "
              f"contraction_mm up to {np.nanmax(c['contraction_mm']):.6g}")
    print(f"wrote {len(curves.columns['theta_deg'])} angles to {path}")
    return 0


# --- render ----------------------------------------------------------------
def _add_render(sub):
    p = sub.add_parser("render", help="render a synthetic experiment with ground truth",
                       description="Render every frame of a synthetic scene (its [render] "
                                   "section) with the ground truth, written frame by frame: "
                                   "a pair or a ring (filament.count), at fixed distance or "
                                   "in load mode (clamps.load_N: the sliding clamp moves to "
                                   "the model's L(theta) frame by frame; truth L_mm and "
                                   "contraction_mm).")
    p.add_argument("scene", help="scene.toml with a [render] section and twist.count")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="STACK.h5",
                       help="HDF5 stack: /frames and /truth")
    where.add_argument("--png-dir", metavar="DIR",
                       help="folder of PNG frames with truth.csv and truth.json")
    where.add_argument("--tiff", metavar="FILE.tif",
                       help="multi-page TIFF (.tif or .tiff) with FILE.tif.truth.csv and "
                            "FILE.tif.truth.json")
    p.add_argument("--torque", metavar="CSV",
                   help="also write a synthetic torque record (theta_deg,torque_Nmm) to "
                        "this .csv (with a .json sidecar)")
    p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="processes rendering in parallel (frames do not depend on it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_render)


def _run_render(args):
    from pathlib import Path

    from .scene import load_scene
    from .synth import (sequence_truth, torque_record, truth_paths, write_stack,
                        write_torque_csv)
    from .synth.stacks import STACK_FORMATS
    from .tables import sidecar_path

    from .atomic import CSV_ONLY, output_format

    scene = load_scene(args.scene)
    inputs = scene_inputs(scene, args.scene)
    # the format is the extension's, as for every verb (an input named as an
    # output is refused below, as such)
    def named(path):
        return path is not None and not any(
            Path(path).resolve() == Path(p).resolve() for _, p in inputs)

    if named(args.out):
        output_format(args.out, formats=STACK_FORMATS["h5"], what="--out")
    if named(args.tiff):              # TIFF pages, so only under a TIFF name
        output_format(args.tiff, formats=STACK_FORMATS["tiff"], what="--tiff")
    if named(args.torque):            # CSV text only, so only under a .csv name
        output_format(args.torque, formats=CSV_ONLY, what="--torque")
    # an input in the way, a foreign file, an unwritable folder fail before rendering;
    # missing folders are created
    outs = [("--out", args.out), ("--png-dir", args.png_dir), ("--tiff", args.tiff)]
    if args.tiff is not None:
        tcsv, tjson = truth_paths(args.tiff, "tiff")
        outs += [("--tiff truth", tcsv), ("--tiff truth sidecar", tjson)]
    outs.append(("--torque", args.torque))
    if args.torque is not None:
        outs.append(("--torque sidecar", sidecar_path(args.torque)))
    prepare_outputs(outs, inputs, force=args.force, folder={"--png-dir"})
    fmt, out = (("h5", args.out) if args.out else ("png", args.png_dir) if args.png_dir
                else ("tiff", args.tiff))
    truth = sequence_truth(scene)
    path = write_stack(scene, out, fmt=fmt, progress=not args.no_progress, force=args.force,
                       workers=args.workers)
    n = truth["frame"].size
    print(f"wrote {n} frames of {truth['height_px']}x{truth['width_px']} px to {path}")
    print(f"theta_c_deg = {truth['theta_c_deg']:.6g}")
    print(f"px_per_mm = {truth['px_per_mm']:.6g}")
    if "contraction_mm" in truth:        # load mode: the sliding clamp moves
        print(f"load_N = {scene.load_N:.6g}: L_mm from {truth['L_mm'][0]:.6g} to "
              f"{truth['L_mm'][-1]:.6g} (contraction up to "
              f"{float(max(truth['contraction_mm'])):.6g} mm)")
    if args.torque:
        write_torque_csv(args.torque, *torque_record(scene), force=args.force)
        print(f"wrote the torque record to {args.torque}")


# --- measure ---------------------------------------------------------------
def _add_measure(sub):
    from .exitstatus import EXIT_STATUS_HELP

    p = sub.add_parser(
        "measure", help="measure L_B, R and theta_c in a frame sequence",
        description="Measure every frame of a sequence (contact, L_B, R, pitch, helix ends) "
                    "and the contact angle theta_c of the whole run; write them to an HDF5 "
                    "file (and a CSV) with the scene, the calibration and the provenance.",
        epilog=EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", help="scene.toml")
    p.add_argument("frames", help="folder, glob, TIFF, video, or file.h5:/dataset")
    p.add_argument("--out", required=True, metavar="RESULT",
                   help="result file, format from the extension: .h5/.hdf5 (HDF5) or .csv "
                        "(plain table, with theta_c, the scale and the provenance in the "
                        "RESULT.json sidecar); missing folders are created")
    p.add_argument("--csv", metavar="RESULT.csv",
                   help="also write the per-frame table as CSV (with its .json sidecar)")
    p.add_argument("--workers", type=workers_count, default="auto", metavar="auto|N",
                   help="processes measuring frames, each reading its own (default auto: "
                        "one per usable CPU, at most one per 450 megapixels of frames, "
                        "1 below 900)")
    p.add_argument("--force", action="store_true", help="replace existing result files that geomtrack wrote")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar on standard error")
    p.add_argument("--annotate", metavar="DIR",
                   help="also write annotated PNGs of a few frames (first, last, near "
                        "theta_c, evenly spread; at most 8) to the folder DIR")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--fast", action="store_true",
                       help="the fast preset: downsample 2, every 4th row, grey levels of "
                            "frame 0 (geomtrack/presets.py, docs/error_vs_runtime.md)")
    speed.add_argument("--precise", action="store_true",
                       help="the precise preset: every row at full resolution")
    p.set_defaults(run=_run_measure)


def _run_measure(args):
    from .atomic import output_format
    from .presets import pipeline_preset
    from .results import check_writable, write_result
    from .exitstatus import run_status
    from .run import measure_sequence
    from .tables import sidecar_path
    from .scene import load_scene

    scene = load_scene(args.scene)
    scene.require_pair("measurement")     # refused before any output is prepared
    name = "fast" if args.fast else "precise" if args.precise else None
    # no flag: None, the documented defaults of MeasureOptions
    options = None if name is None else pipeline_preset(name).measure_options()
    # Refuse before a long run, not after it.
    output_format(args.out, what="--out")
    if args.csv is not None:
        output_format(args.csv, formats={".csv": "csv"}, what="--csv")
    outs = [("--out", args.out), ("--csv", args.csv)]
    outs += [(f"{opt} sidecar", sidecar_path(p)) for opt, p in outs
             if p is not None and str(p).lower().endswith(".csv")]
    outs.append(("--annotate", args.annotate))
    prepare_outputs(outs, scene_inputs(scene, args.scene) + [("frames", args.frames)],
                    force=args.force, folder={"--annotate"})
    check_writable(args.out, csv=args.csv, force=args.force)
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = measure_sequence(scene, args.frames, workers=args.workers,
                                  progress=not args.no_progress, options=options)
    for w in caught:  # the run's own warnings, one line each, not Python's file:line form
        if issubclass(w.category, UserWarning):
            print(f"geomtrack measure: warning: {w.message}", file=sys.stderr)
    write_result(result, args.out, csv=args.csv, force=args.force)
    status = run_status(result)
    print(f"frames: {result.provenance.get('frames', args.frames)}")
    print(f"measured: {status.n_ok} of {status.n_frames} frames ok")
    for line in status.lines():  # how many are not ok and why: the exit status's reason
        print(line)
    print("stages skipped: " + (", ".join(result.stages_skipped) or "none"))
    print(f"calibration: px_per_mm = {result.px_per_mm:.6g}")
    for key, value in result.calibration.items():
        if isinstance(value, (list, tuple)) and all(isinstance(v, float) for v in value):
            value = "[" + ", ".join(f"{v:.6g}" for v in value) + "]"
        print(f"  {key} = {value:.6g}" if isinstance(value, float) else f"  {key} = {value}")
    print(f"R_360_mm = {result.R_360_mm:.6g}")
    import numpy as np

    if result.camera_shift_px is not None:   # the camera followed by the fixed face
        s = result.camera_shift_px
        found = np.isfinite(s)
        print(f"camera: fixed clamp's face found in {int(found.sum())} of {s.size} frames"
              + (f", moved by at most {np.max(np.abs(s[found])):.2f} px along the rows"
                 if found.any() else ""))
    if result.contraction_mm is not None:    # load mode: the sliding clamp's face

        c, L = result.contraction_mm, result.L_mm
        found = np.isfinite(L)
        print(f"sliding clamp: face found in {int(found.sum())} of {L.size} frames"
              + (f", L_mm from {L[found][0]:.6g} to {L[found][-1]:.6g}, contraction_mm up "
                 f"to {np.nanmax(c):.6g}" if found.any() else ""))
    print(f"theta_c_deg = {result.theta_c_deg:.6g} +- {result.theta_c_err_deg:.2g} "
          f"({result.theta_c_method})")
    written = [args.out, args.csv] + [str(sidecar_path(p)) for p in (args.out, args.csv)
                                      if p and str(p).lower().endswith(".csv")]
    print("wrote " + ", ".join(str(p) for p in written if p))
    if args.annotate is not None:
        from .annotate import annotate_frames

        paths = annotate_frames(result, args.frames, args.annotate, force=args.force)
        print(f"annotated {len(paths)} frames in {args.annotate}: "
              + ", ".join(p.name for p in paths))
    return status.code


# --- annotate --------------------------------------------------------------
def _add_annotate(sub):
    p = sub.add_parser(
        "annotate", help="draw what was measured on frames: PNGs",
        description="Write PNGs of chosen frames with what was measured drawn on them: the "
                    "axis, the clamp faces (or their absence), the straight bands' edges, "
                    "the helix ends with their error bars, the R envelope and the status. "
                    "Default frames: first, last, near theta_c and evenly spread (8).")
    p.add_argument("result", help="result.h5 or result.csv (with its .json) written by "
                                  "geomtrack measure")
    p.add_argument("frames", help="the frames it was measured on: folder, glob, TIFF, "
                                  "video, or file.h5:/dataset")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder of the PNGs, frame_NNNNN.png (missing parent folders are "
                        "created)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--frames", dest="indices", metavar="LIST",
                       help="frame indices from 0, comma-separated (e.g. 0,40,120)")
    which.add_argument("--every", type=positive_int, metavar="K",
                       help="every K-th frame from frame 0")
    p.add_argument("--force", action="store_true",
                   help="replace an existing folder that geomtrack annotate wrote (its "
                        ".geomtrack-folder marker, nothing else in it)")
    p.set_defaults(run=_run_annotate)


def _run_annotate(args):
    from .annotate import annotate_frames, check_inputs, parse_frame_list
    from .tables import sidecar_path

    inputs = [("result", args.result), ("frames", args.frames)]
    if str(args.result).lower().endswith(".csv"):
        inputs.append(("result sidecar", sidecar_path(args.result)))
    # every input is checked (result, frames, indices) before the output is touched
    result = check_inputs(args.result, args.frames)
    indices = (None if args.indices is None
               else parse_frame_list(args.indices, n_frames=len(result)))
    prepare_outputs([("--out", args.out)], inputs, force=args.force, folder={"--out"})
    paths = annotate_frames(result, args.frames, args.out, indices=indices,
                            every=args.every, force=args.force)
    print(f"annotated {len(paths)} frames in {args.out}: " + ", ".join(p.name for p in paths))


# --- compare ---------------------------------------------------------------
def _add_compare(sub):
    p = sub.add_parser(
        "compare", help="compare a measurement with the model: report",
        description="Set a measurement (and a torque record) against the elasto-geometric "
                    "model of its scene, without fit parameters, and write a report folder: "
                    "report.md with figures, residuals.csv, per_frame.csv, summary.json.")
    p.add_argument("result", help="result.h5 or result.csv (with its .json) written by "
                                  "geomtrack measure")
    p.add_argument("scene", help="scene.toml")
    p.add_argument("--torque", metavar="CSV",
                   help="torque record (default: the scene's [torque] csv, if any): a text "
                        "table, comma, semicolon, tab or whitespace delimited, '#' comments; "
                        "the header names an angle column (theta, angle, twist) and a torque "
                        "column (torque, M) with their units (theta_deg, angle (rad), "
                        "torque [N*mm], M_Nm, torque (mN m)...); unit-less names are read in "
                        "deg and N mm, and no header as theta_deg,torque_Nmm, with a note")
    p.add_argument("--torque-columns", metavar="ANGLE,TORQUE",
                   help="the record's angle and torque columns, by header name or 1-based "
                        "position (e.g. 'pos,load' or '2,3')")
    p.add_argument("--torque-units", metavar="ANGLE,TORQUE",
                   help="the units of those columns, overriding the header: angle deg, rad "
                        "or turns; torque Nmm, Nm, mNm or Ncm (e.g. 'rad,Nm')")
    p.add_argument("--truth", metavar="STACK",
                   help="synthetic stack (HDF5 or folder) whose truth to compare with too")
    p.add_argument("--rods", metavar="CSV",
                   help="Cosserat-rod table written by geomtrack rods: overlaid on the "
                        "model's torque and L_B, model minus rods in the residual table")
    p.add_argument("--frames", metavar="FRAMES",
                   help="the frames the result was measured on (folder, glob, TIFF, video "
                        "or file.h5:/dataset): the report then shows six of them annotated "
                        "(annotated_frames.png)")
    p.add_argument("--out", required=True, metavar="REPORT_DIR",
                   help="report folder (missing parent folders are created)")
    p.add_argument("--force", action="store_true", help="replace an existing report folder that geomtrack wrote (its "
                        ".geomtrack-folder marker, nothing else in it)")
    p.set_defaults(run=_run_compare)


def _run_compare(args):
    from pathlib import Path

    from .comparison import compare
    from .report import write_report
    from .scene import SceneError, load_scene
    from .tables import sidecar_path

    out = Path(args.out)
    inputs = [("result", args.result), ("scene", args.scene), ("--torque", args.torque),
              ("--truth", args.truth), ("--rods", args.rods), ("--frames", args.frames)]
    if str(args.result).lower().endswith(".csv"):
        inputs.append(("result sidecar", sidecar_path(args.result)))
    try:  # the files the scene names are inputs too; a bad scene is compare's to report
        inputs += scene_inputs(load_scene(args.scene), args.scene)[1:]
    except (SceneError, OSError):
        pass
    prepare_outputs([("--out", out)], inputs, force=args.force, folder={"--out"})
    truth = None
    if args.truth is not None:
        from .comparison import CompareError
        from .errors import GeomtrackError
        from .synth import read_truth

        try:
            truth = read_truth(args.truth)
        except GeomtrackError as exc:  # bad input only: any other error is a bug to show
            raise CompareError(f"--truth {args.truth}: {exc}") from None
    cmp = compare(args.result, args.scene, torque=args.torque, truth=truth, rods=args.rods,
                  torque_columns=args.torque_columns, torque_units=args.torque_units)
    path = write_report(cmp, out, force=args.force, frames=args.frames)
    for w in cmp.warnings:
        print(f"geomtrack compare: warning: {w}", file=sys.stderr)
    s = cmp.summary
    print(f"theta_c_deg = {s['theta_c_measured_deg']:.3f} (model "
          f"{s['theta_c_model_consistent_deg']:.3f} consistent, "
          f"{s['theta_c_model_frozen_deg']:.3f} frozen radius)")
    for r in cmp.residuals:
        print(f"{r.quantity:>8} vs {r.reference:<26} RMS {r.rms:10.4g} {r.unit:<4} "
              f"max {r.max_abs:10.4g} {r.unit:<4} n = {r.n}")
    print(f"report: {path}")


# --- rods ------------------------------------------------------------------
def _add_rods(sub):
    p = sub.add_parser("rods", help="cross-check with a Cosserat-rod simulation (extra 'rods')",
                       description="Twist the scene's pair (or ring of [filament] count "
                                   "filaments) as clamped Cosserat rods (PyElastica) and "
                                   "write torque, axial force, contact length and smallest "
                                   "gap per degree of twist; in load mode ([clamps] load_N) "
                                   "the top clamp slides under the load and the table "
                                   "gains its distance L and the contraction.")
    p.add_argument("scene", help="scene.toml")
    p.add_argument("--turns", type=float, default=3.0, help="final twist, turns (3)")
    p.add_argument("--elements", type=int, default=100, help="elements per rod (100)")
    p.add_argument("--rate", type=float, default=5.0, metavar="RAD_PER_S",
                   help="twist rate after the ramp, rad/s (5)")
    p.add_argument("--dt", type=float, default=5e-6, metavar="S", help="time step, s (5e-6)")
    p.add_argument("--out", required=True,
                   help="rods.csv to write (a .csv name, with a .json sidecar)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists and geomtrack wrote it")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run_rods)


def _run_rods(args):
    from pathlib import Path

    from .rods import require_pyelastica, simulate, write_rods_csv
    from .scene import load_scene

    from .atomic import CSV_ONLY, output_format
    from .tables import sidecar_path

    out = Path(args.out)
    output_format(out, formats=CSV_ONLY, what="--out")   # a CSV table: only a .csv name
    scene = load_scene(args.scene)
    # the table's JSON sidecar is an output too: a foreign one is refused before
    # the long simulation, not after it
    prepare_outputs([("--out", out), ("--out sidecar", sidecar_path(out))],
                    scene_inputs(scene, args.scene), force=args.force)
    require_pyelastica()
    result = simulate(scene, turns=args.turns, elements=args.elements, rate=args.rate,
                      dt=args.dt, progress=not args.quiet)
    write_rods_csv(out, result, force=args.force)
    contact = (f"contact from {result.theta_c_deg:.0f} deg"
               if result.theta_c_deg == result.theta_c_deg else "no contact")
    slide = (f", L from {result.clamp_distance_mm[0]:.2f} to "
             f"{result.clamp_distance_mm[-1]:.2f} mm" if result.load_mode else "")
    print(f"wrote {out}: {result.theta_deg.size} rows, {contact}{slide}, "
          f"wall time {result.meta['wall_time_s']:.0f} s")


# --- demo ------------------------------------------------------------------
def _add_demo(sub):
    from .exitstatus import DEMO_EXIT_STATUS_HELP

    p = sub.add_parser(
        "demo", help="render, measure and compare the paper's set-up",
        description="The main job on the paper's set-up (R0 = 1.27 mm, L = 172 mm, "
                    "L/L0 = 1.14, W = 40 mm, mu = 1.43 MPa, five turns): render a synthetic "
                    "experiment and a torque record, measure the frames, compare with the "
                    "model and write a report.",
        epilog=DEMO_EXIT_STATUS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="geomtrack-demo",
                   help="output folder (default: ./geomtrack-demo; an earlier demo's "
                        "folder is replaced)")
    p.add_argument("--workers", type=workers_count, default="auto", metavar="auto|N",
                   help="processes for rendering and measuring (default auto: one per "
                        "usable CPU)")
    p.add_argument("--force", action="store_true",
                   help="accepted for compatibility: an earlier demo's folder is replaced "
                        "without it, and no other non-empty folder is ever replaced")
    p.add_argument("--keep-frames", action="store_true",
                   help="keep the rendered frames (stack.h5, about 200 MB)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=_run_demo)


def _run_demo(args):
    from .demo import run_demo

    summary = run_demo(args.out, workers=args.workers, progress=not args.quiet,
                       force=args.force, keep_frames=args.keep_frames)
    for line in summary.lines():
        print(line)
    return summary.exit_status


def build_parser():
    from . import __version__

    from .exitstatus import EXIT_STATUS_HELP

    parser = argparse.ArgumentParser(
        prog="geomtrack",
        description="Measure twisted elastic filament pairs in camera frames and "
                    "compare them with the elasto-geometric model.",
        epilog=EXIT_STATUS_HELP.replace("exit status:", "exit status of measure (and "
                                        "demo, which adds 5: see geomtrack demo --help):"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"geomtrack {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for add in (_add_demo, _add_model, _add_render, _add_measure, _add_annotate, _add_compare,
                _add_rods):
        add(sub)
    return parser


def main(argv=None):
    """Run the ``geomtrack`` command.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Returns
    -------
    status : int
        The exit status (:mod:`geomtrack.exitstatus`): 0, 3, 4 (and 5 for
        ``demo``) from the verb's result, 2 for a user error, 130 on Ctrl-C.
        A usage error exits with 2 from argparse itself (SystemExit).
    """
    from .exitstatus import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
    from .interrupt import install

    install()
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:  # ^C during the imports of the parser
        print("geomtrack: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    from .atomic import removed_if_failed

    try:
        with removed_if_failed():      # the output folders of a run that wrote nothing
            return args.run(args) or EXIT_OK
    except _user_errors() as exc:
        print(f"geomtrack {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"geomtrack {args.verb}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
