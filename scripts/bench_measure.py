#!/usr/bin/env python3
"""Speed of the measurement on 9.6-megapixel frames, against a naive baseline; memory; decoding.

What it measures, all in one run (so the ratios compare like with like):

1. **Measurement rate**: ``measure_frame`` on 8-bit 2528 x 3792 frames (9.6
   megapixels, portrait: the twist axis runs along the long side) already in
   memory, one process, the view found once beforehand as a run does. The
   frames are rendered with :mod:`geomtrack.synth` from the paper's set-up at
   20 px/mm (the 172 mm between the clamps fill 3440 of the 3792 rows), at a
   few twist angles before and after contact.
2. **Baseline rate**: the pipeline one would write first -- Otsu threshold
   (scikit-image), ``skimage.morphology.skeletonize``, then a per-row count
   of skeleton crossings; the bundle is the longest run of rows with one
   crossing. Same frames, same process.
3. **Peak memory** of ``measure_sequence`` streaming 50 and 500 frames from an
   HDF5 file, each in a fresh process: peak RSS (``ru_maxrss``) and the
   tracemalloc peak of Python/numpy allocations. It must not grow.
4. **Decoding cost** per frame, separately: PNG, TIFF, JPEG, HDF5.
5. **Workers**: whole ``measure_sequence`` runs (start-up, decoding and all)
   over a folder of PNG files and over HDF5 stacks (uncompressed, and gzip as
   :mod:`geomtrack.synth` writes them), with ``workers=1`` and ``workers=2``
   (this process and one worker process) in alternating rounds (1 2, 2 1,
   ...) in this one process after an untimed warm-up run; frames per second,
   the median and range of the rounds' ratios, the CPUs a run with one
   worker uses (its CPU time over its wall time: the reader thread decodes
   beside the measurement), a check that the rows are the same, and how long
   one worker process takes to start.

Prints a Markdown table (for the README) and the command line that made it.

The baseline needs scikit-image, which the package itself does not use:
``pip install '.[bench]'``.

Usage::

    python scripts/bench_measure.py            # full run (several minutes)
    python scripts/bench_measure.py --quick    # short run: fewer frames, smaller memory files
    python scripts/bench_measure.py --workers-only   # part 5 alone
    python scripts/bench_measure.py --workers-only --worker-frames 32 96 --worker-rounds 5
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing
import os
import sys
import tempfile
import time
from importlib.resources import files
from pathlib import Path

import numpy as np

# this checkout's geomtrack, not an installed copy (the workers inherit the path)
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WIDTH, HEIGHT, PX_PER_MM = 2528, 3792, 20.0


# --- frames ---------------------------------------------------------------------
def bench_scene(*, width=WIDTH, height=HEIGHT, px_per_mm=PX_PER_MM):
    from geomtrack.scene import load_scene

    scene = load_scene(files("geomtrack") / "data" / "paper.toml")
    return scene.replace(render_px_per_mm=px_per_mm, camera_px_per_mm=px_per_mm,
                         render_width_px=width, render_height_px=height,
                         render_supersample=1, render_bit_depth=8, render_channels=1,
                         render_jpeg_quality=0)


def render(scene, angles):
    from geomtrack.synth import render_frame

    frames, truths = [], []
    for k, theta in enumerate(angles):
        img, truth = render_frame(scene, float(theta), index=k)
        frames.append(img)
        truths.append(truth)
    return frames, truths


# --- the baseline ----------------------------------------------------------------
def baseline_measure(image, z0_row, zL_row, px_per_mm):
    """Otsu, skeletonize, per-row crossings: L_B (mm) as the longest one-crossing run.

    Parameters
    ----------
    image : (H, W) ndarray of uint8
    z0_row, zL_row : float
        Rows of the clamp planes (the baseline is given them: only its speed
        is compared, and the clamps would otherwise join the skeleton).
    px_per_mm : float

    Returns
    -------
    L_B_mm : float
    """
    from skimage.filters import threshold_otsu
    from skimage.morphology import skeletonize

    lo, hi = int(np.ceil(z0_row)) + 5, int(np.floor(zL_row)) - 5
    roi = image[lo:hi]
    t = threshold_otsu(roi)
    # backlit: the filaments are darker than the background
    mask = roi < t if roi.mean() > t else roi > t
    skel = skeletonize(mask)
    # crossings per row: rising edges of the skeleton along the row
    s = skel.astype(np.int8)
    crossings = (np.diff(s, axis=1, prepend=0) == 1).sum(axis=1)
    one = crossings == 1
    if not one.any():
        return 0.0
    # longest run of consecutive one-crossing rows
    edges = np.diff(np.r_[0, one.astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    longest = int((stops - starts).max())
    # the pre-contact crossing point of two straight filaments is ~1 diameter long
    return longest / px_per_mm


# --- memory, each size in a fresh process ----------------------------------------------
def _memory_child(spec, scene, queue):
    import resource
    import tracemalloc

    from geomtrack.run import measure_sequence

    tracemalloc.start()
    t = time.perf_counter()
    res = measure_sequence(scene, spec, progress=False)
    elapsed = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    queue.put({"n": len(res), "n_ok": int(res.ok.sum()), "traced_peak": peak,
               "rss_peak": rss, "seconds": elapsed})


def _replicate(i, n, k):
    """Frame i of n drawn from k rendered ones, each repeated in a run (replicates at
    one angle): the angle list never turns back, as a scene's must not."""
    return i * k // n


def memory_run(frames, angles, n, folder):
    """Write n frames (the rendered ones, each repeated) to HDF5 and measure them in a new process."""
    import h5py

    from geomtrack.scene import Twist

    path = Path(folder) / f"mem_{n}.h5"
    with h5py.File(path, "w") as f:
        ds = f.create_dataset("frames", (n, *frames[0].shape), dtype=frames[0].dtype,
                              chunks=(1, *frames[0].shape))
        for i in range(n):
            ds[i] = frames[_replicate(i, n, len(frames))]
    theta = tuple(float(angles[_replicate(i, n, len(angles))]) for i in range(n))
    scene = bench_scene(width=frames[0].shape[1], height=frames[0].shape[0])
    scene = scene.replace(twist=dataclasses.replace(
        Twist(), start_deg=0.0, step_deg=None, angles_csv="(bench)", angles_from_csv=theta))
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_memory_child, args=(f"{path}:/frames", scene, q))
    p.start()
    out = q.get()
    p.join()
    path.unlink()
    return out


# --- whole runs from files, one and two workers -----------------------------------------
def _replicated_scene(frames, angles, n):
    from geomtrack.scene import Twist

    theta = tuple(float(angles[_replicate(i, n, len(angles))]) for i in range(n))
    scene = bench_scene(width=frames[0].shape[1], height=frames[0].shape[0])
    return scene.replace(twist=dataclasses.replace(
        Twist(), step_deg=None, angles_csv="(bench)", angles_from_csv=theta))


def write_sources(frames, n, folder, kinds=("png", "h5", "gzip")):
    """n frames (the rendered ones, each repeated) as a PNG folder and two HDF5 stacks
    (those of ``kinds``).

    Returns
    -------
    sources : dict
        name -> frame spec for :func:`geomtrack.open_frames`.
    """
    import shutil

    import cv2
    import h5py

    folder = Path(folder) / f"n{n}"
    folder.mkdir()
    sources = {}
    if "png" in kinds:
        d = folder / "png"
        d.mkdir()
        encoded = []
        for k, img in enumerate(frames):  # each distinct frame encoded once, then copied
            path = folder / f"distinct_{k}.png"
            cv2.imwrite(str(path), img)
            encoded.append(path)
        for i in range(n):
            shutil.copyfile(encoded[_replicate(i, n, len(frames))], d / f"frame_{i:04d}.png")
        sources[f"{n} PNG files"] = str(d)
    for name, comp in (("HDF5 stack", None), ("HDF5 stack, gzip 6", "gzip")):
        if ("gzip" if comp else "h5") not in kinds:
            continue
        path = folder / f"{'gzip' if comp else 'plain'}.h5"
        with h5py.File(path, "w") as f:
            ds = f.create_dataset("frames", (n, *frames[0].shape), dtype=frames[0].dtype,
                                  chunks=(1, *frames[0].shape), compression=comp,
                                  compression_opts=6 if comp else None)
            for i in range(n):
                ds[i] = frames[_replicate(i, n, len(frames))]
        sources[f"{n}-frame {name}"] = f"{path}:/frames"
    return sources


def _busy_cpu_s():
    """CPU seconds the whole machine has spent busy (all processes), or None."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def wait_quiet(*, busy_below=0.2, seconds=1.0, timeout=300.0):
    """Wait until other jobs use fewer than ``busy_below`` CPUs over ``seconds``.

    Returns the CPUs they used over the last such look (None without /proc).
    """
    deadline = time.monotonic() + timeout
    while True:
        b0, t0 = _busy_cpu_s(), time.monotonic()
        if b0 is None:
            return None
        time.sleep(seconds)
        busy = (_busy_cpu_s() - b0) / (time.monotonic() - t0)
        if busy < busy_below or time.monotonic() > deadline:
            return busy


def _timed_run(scene, spec, workers):
    """One measure_sequence run.

    Returns
    -------
    wall, cpu, cpu_children, others : float
        Seconds: wall time, this process's CPU, its reaped children's CPU (the
        workers are reaped when the run ends), and the CPU that other processes
        used meanwhile (the machine's busy time minus the first two; NaN
        without /proc).
    res : MeasureResult
    """
    from geomtrack.run import measure_sequence

    t0, c0, b0 = time.perf_counter(), os.times(), _busy_cpu_s()
    res = measure_sequence(scene, spec, workers=workers, progress=False)
    t1, c1, b1 = time.perf_counter(), os.times(), _busy_cpu_s()
    cpu = c1.user + c1.system - c0.user - c0.system
    cpu_children = (c1.children_user + c1.children_system - c0.children_user
                    - c0.children_system)
    others = math.nan if b0 is None else max(0.0, b1 - b0 - cpu - cpu_children)
    return t1 - t0, cpu, cpu_children, others, res


def worker_rates(frames, angles, n, folder, *, repeats=3, many=2,
                 kinds=("png", "h5", "gzip"), quiet=False):
    """measure_sequence with 1 and ``many`` workers on each source, interleaved.

    Each round is a run with one worker and one with ``many``, in alternating
    order (1 2, 2 1, 1 2, ...), after one untimed run that warms this process's
    caches: another job on the machine slows a round's two runs alike, so the
    ratio taken round by round is steadier than either rate. With ``quiet``,
    each round waits until other jobs leave the CPUs idle (:func:`wait_quiet`).

    Returns
    -------
    rates : dict
        source name -> {"runs": {workers: [(wall s, CPU s here, CPU s in workers,
        CPU s of other jobs meanwhile)]},
        "ratios": [per round], "same": bool, "by_workers": frames the workers
        measured in each run with ``many``}.
    """
    from geomtrack.run import measure_sequence

    scene = _replicated_scene(frames, angles, n)
    out = {}
    for name, spec in write_sources(frames, n, folder, kinds).items():
        measure_sequence(scene, spec, workers=1, progress=False)  # warm-up, untimed
        runs, rows, by_workers, ratios = {1: [], many: []}, {}, [], []
        for r in range(repeats):
            walls = {}
            if quiet:
                wait_quiet()
            for workers in ((1, many) if r % 2 == 0 else (many, 1)):
                wall, cpu, cpu_children, others, res = _timed_run(scene, spec, workers)
                runs[workers].append((wall, cpu, cpu_children, others))
                walls[workers] = wall
                rows.setdefault(workers, (tuple(res.status.tolist()), res.L_B_mm.tobytes(),
                                          res.R_mm.tobytes(), res.contact.tobytes(),
                                          res.R_err_mm.tobytes(), res.L_B_err_mm.tobytes()))
                if workers > 1:
                    by_workers.append(res.provenance.get("frames_measured_by_workers"))
            ratios.append(walls[1] / walls[many])
        out[name] = {"runs": runs, "ratios": ratios, "same": len(set(rows.values())) == 1,
                     "by_workers": by_workers, "many": many}
        print(f"  {name}: workers 1 / {many}: " + ", ".join(f"{x:.2f}" for x in ratios)
              + f" times the frames per second (load {os.getloadavg()[0]:.1f})",
              file=sys.stderr)
    return out


def worker_startup(frames, angles, folder, repeats=3):
    """How long one worker process takes to start: spawn, imports, its first frame.

    Returns
    -------
    startup : dict
        "up_s": wall s until it answered a no-op (median), "first_s": then wall s
        for its first frame, "cpu_s": its CPU s over both (from the reaped
        process), "frame_cpu_s": CPU s of one frame measured in this process.
    """
    import cv2

    from geomtrack.run import _Pool, _work, default_pipeline

    scene = _replicated_scene(frames, angles, 8)
    path = Path(folder) / "startup.png"
    cv2.imwrite(str(path), frames[len(frames) // 2])
    spec = (str(path),)
    pipe = default_pipeline()
    options = pipe.default_options()
    view = pipe.find_view(frames[0], scene, px_per_mm=scene.camera.px_per_mm, options=options)
    theta = float(angles[len(angles) // 2])
    c0 = os.times()
    for _ in range(3):
        pipe.measure_frame(frames[len(frames) // 2], view, scene, theta, options=options)
    c1 = os.times()
    frame_cpu = (c1.user + c1.system - c0.user - c0.system) / 3
    up, first, cpu = [], [], []
    for _ in range(repeats):
        c0, t0 = os.times(), time.perf_counter()
        with _Pool(1, spec, scene, options, pipe.measure_frame) as pool:
            while not pool.n_up(0):
                pool.wait_up(0.01)
            t1 = time.perf_counter()
            pool.result(pool.submit(0, _work, 0, theta, "startup", view), 0)
            t2 = time.perf_counter()
        c1 = os.times()
        up.append(t1 - t0)
        first.append(t2 - t1)
        cpu.append(c1.children_user + c1.children_system - c0.children_user
                   - c0.children_system)
    return {"up_s": float(np.median(up)), "first_s": float(np.median(first)),
            "cpu_s": float(np.median(cpu)), "frame_cpu_s": frame_cpu}


def worker_table_rows(rates, n, startup=None):
    """Markdown rows of :func:`worker_rates` (and :func:`worker_startup`)."""
    lines = []
    for name, r in rates.items():
        many = r["many"]
        one = [n / run[0] for run in r["runs"][1]]
        two = [n / run[0] for run in r["runs"][many]]
        # CPU per wall second of a run with one worker: above 1, the reader thread
        # decoding beside the measurement already uses a second CPU
        cores = [(run[1] + run[2]) / run[0] for run in r["runs"][1]]
        ratio = np.median(r["ratios"])
        same = "rows identical" if r["same"] else "ROWS DIFFER"
        walls = [run[0] for w in r["runs"] for run in r["runs"][w]]
        others = sum(run[3] for w in r["runs"] for run in r["runs"][w]) / sum(walls)
        lines.append(
            f"| measure_sequence, {name} (incl. start-up, decoding), workers 1 / {many} | "
            f"{np.median(one):.1f} / {np.median(two):.1f} frames/s: **{ratio:.2f}x** "
            f"(median of {len(r['ratios'])} alternating rounds, range "
            f"{min(r['ratios']):.2f}-{max(r['ratios']):.2f}; target >= 1.7; workers 1 uses "
            f"{np.median(cores):.2f} CPUs; {int(np.median(r['by_workers']))} of {n} frames "
            f"measured by the worker processes; other jobs used {others:.2f} CPUs "
            f"meanwhile; {same}) |")
    if startup is not None:
        lines.append(
            f"| a worker process's start-up (spawn, imports, view, first frame) | "
            f"{startup['up_s']:.1f} s to answer + {startup['first_s']:.2f} s for its first "
            f"frame, {startup['cpu_s']:.1f} s of CPU in all (one frame measured in a warm "
            f"process: {startup['frame_cpu_s'] * 1e3:.0f} ms of CPU) |")
    return lines


# --- decoding ----------------------------------------------------------------------
def decode_costs(frame, folder, repeats):
    import cv2
    import h5py

    from geomtrack.frames import open_frames

    folder = Path(folder)
    cv2.imwrite(str(folder / "f.png"), frame)
    cv2.imwrite(str(folder / "f.tif"), frame)  # OpenCV's default: LZW
    cv2.imwrite(str(folder / "f.jpg"), frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(folder / "u.tif"), frame,
                [cv2.IMWRITE_TIFF_COMPRESSION, cv2.IMWRITE_TIFF_COMPRESSION_NONE])
    with h5py.File(folder / "f.h5", "w") as f:
        f.create_dataset("frames", data=frame[None], chunks=(1, *frame.shape))
        # geomtrack.synth's stack layout: gzip level 6
        f.create_dataset("gzip", data=frame[None], chunks=(1, *frame.shape),
                         compression="gzip", compression_opts=6)
    specs = {"PNG": folder / "f.png", "TIFF (LZW, OpenCV)": folder / "f.tif",
             "TIFF (uncompressed, tifffile)": folder / "u.tif",
             "JPEG (q 95)": folder / "f.jpg", "HDF5": f"{folder / 'f.h5'}:/frames",
             "HDF5 (gzip 6)": f"{folder / 'f.h5'}:/gzip"}
    out = {}
    for name, spec in specs.items():
        src = open_frames(spec)
        src.grey(0)
        t = time.perf_counter()
        for _ in range(repeats):
            src.grey(0)
        out[name] = (time.perf_counter() - t) / repeats
        src.close()
    return out


# --- main ---------------------------------------------------------------------------
def _interleaved_rates(fn_a, images_a, fn_b, images_b, min_seconds):
    """Frames per second of two pipelines, timed in alternating rounds.

    Other jobs on the machine slow both alike when their rounds alternate, so
    the ratio of the two rates is steadier than either rate.
    """
    fn_a(images_a[0])  # warm-up (imports, caches)
    fn_b(images_b[0])
    ta = tb = 0.0
    na = nb = 0
    while True:
        t = time.perf_counter()
        for img in images_a:
            fn_a(img)
        ta += time.perf_counter() - t
        na += len(images_a)
        t = time.perf_counter()
        for img in images_b:
            fn_b(img)
        tb += time.perf_counter() - t
        nb += len(images_b)
        if ta + tb >= min_seconds:
            return na / ta, na, nb / tb, nb


def _max(errors):
    return float(np.max(errors)) if errors else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short run")
    ap.add_argument("--memory-frames", type=int, nargs=2, default=None, metavar=("N1", "N2"),
                    help="frame counts of the memory test (default 50 500; quick: 20 80)")
    ap.add_argument("--workers-only", action="store_true",
                    help="only the runs with one and two workers (part 5)")
    ap.add_argument("--worker-frames", type=int, nargs="+", default=None, metavar="N",
                    help="frames per source in part 5 (default 96; quick: 24); several "
                         "numbers: each in turn")
    ap.add_argument("--worker-rounds", type=int, default=3, metavar="R",
                    help="alternating rounds (a run with 1 worker and one with 2) per "
                         "source in part 5 (default 3)")
    ap.add_argument("--worker-sources", default="png,h5,gzip", metavar="LIST",
                    help="sources of part 5, of png, h5, gzip (default all three)")
    ap.add_argument("--worker-quiet", action="store_true",
                    help="part 5: start each round once other jobs leave the CPUs idle "
                         "(waits up to 5 minutes a round)")
    args = ap.parse_args(argv)
    counts = args.worker_frames or [24 if args.quick else 96]
    kinds = tuple(k.strip() for k in args.worker_sources.split(","))
    if args.workers_only:
        return workers_main(args.quick, counts, args.worker_rounds, kinds, args.worker_quiet)
    n_workers = counts[0]

    import cv2

    from geomtrack.measure import measure_frame
    from geomtrack.run import default_pipeline

    quick = args.quick
    load = os.getloadavg()
    angles = [0.0, 200.0, 600.0, 1500.0] if quick else [0.0, 90.0, 200.0, 400.0, 900.0,
                                                          1500.0]
    scene = bench_scene()
    print(f"rendering {len(angles)} frames {WIDTH} x {HEIGHT} at {PX_PER_MM:g} px/mm ...",
          file=sys.stderr)
    frames, truths = render(scene, angles)
    assert frames[0].dtype == np.uint8 and frames[0].size == WIDTH * HEIGHT

    pipe = default_pipeline()
    options = pipe.default_options() if pipe.default_options else None
    t = time.perf_counter()
    view = pipe.find_view(frames[0], scene, px_per_mm=scene.camera.px_per_mm, options=options)
    t_view = time.perf_counter() - t

    rows = {}

    def ours(img, _theta={id(f): a for f, a in zip(frames, angles)}):
        rows[id(img)] = measure_frame(img, view, scene, _theta[id(img)], options=options)

    base_rows = {}

    def base(img):
        tr = truths[[id(f) for f in frames].index(id(img))]
        base_rows[id(img)] = baseline_measure(img, tr["z0_row_px"], tr["zL_row_px"],
                                              tr["px_per_mm"])

    base_imgs = frames[1::2] if quick else frames
    rate, n_ours, base_rate, n_base = _interleaved_rates(ours, frames, base, base_imgs,
                                                         5.0 if quick else 30.0)
    truth_LB = {id(f): tr["L_B_mm"] for f, tr in zip(frames, truths)}
    # L_B errors on the frames in contact (before contact both report ~0)
    in_contact = {id(f) for f, tr in zip(frames, truths) if tr["contact"]}
    err_ours = [abs(rows[id(f)]["L_B_mm"] - truth_LB[id(f)]) for f in frames
                if id(f) in in_contact]
    err_base = [abs(base_rows[id(f)] - truth_LB[id(f)]) for f in base_imgs
                if id(f) in in_contact]

    # The speed knob of MeasureOptions: the same frames analysed at half resolution.
    fast = None
    if options is not None and hasattr(options, "downsample"):
        opt2 = dataclasses.replace(options, downsample=2)
        rows2 = {}

        def ours2(img, _theta={id(f): a for f, a in zip(frames, angles)}):
            rows2[id(img)] = measure_frame(img, view, scene, _theta[id(img)], options=opt2)

        rate2, n2_ours, base_rate2, _ = _interleaved_rates(ours2, frames, base, base_imgs[:1],
                                                           5.0 if quick else 15.0)
        err2 = [abs(rows2[id(f)]["L_B_mm"] - truth_LB[id(f)]) for f in frames
                if id(f) in in_contact]
        fast = (rate2, n2_ours, rate2 / base_rate2, err2)

    n1, n2 = args.memory_frames or ((20, 80) if quick else (50, 500))
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
        print(f"memory: streaming {n1} and {n2} frames from HDF5 ...", file=sys.stderr)
        mem = {n: memory_run(frames, angles, n, tmp) for n in (n1, n2)}
        dec = decode_costs(frames[len(frames) // 2], tmp, 3 if quick else 10)
        print("whole runs with one and two workers ...", file=sys.stderr)
        wrates = worker_rates(frames, angles, n_workers, tmp, repeats=args.worker_rounds,
                              kinds=kinds, quiet=args.worker_quiet)
        startup = worker_startup(frames, angles, tmp)

    mb = 1024 ** 2
    cmd = "python scripts/bench_measure.py" + (" --quick" if quick else "")
    print(f"\n<!-- printed by `{cmd}` -->")
    print(f"Frames {WIDTH} x {HEIGHT} px (9.6 Mpx), 8 bit, paper's set-up at "
          f"{PX_PER_MM:g} px/mm, angles {', '.join(f'{a:g}' for a in angles)} deg; one process, "
          f"OpenCV threads {cv2.getNumThreads()}, {os.cpu_count()} CPUs, load average "
          f"{load[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at the end (other jobs "
          "share the CPUs: rates are lower bounds; the ratio, timed in alternating "
          "rounds, is steadier).\n")
    print("| quantity | value |")
    print("|---|---|")
    print(f"| find_view, once per sequence | {t_view * 1e3:.0f} ms |")
    print(f"| measure_frame, frames in memory | **{rate:.1f} frames/s** "
          f"({1e3 / rate:.0f} ms/frame, {n_ours} frames; target >= 10) |")
    print(f"| baseline (Otsu + skeletonize + row analysis) | {base_rate:.2f} frames/s "
          f"({1e3 / base_rate:.0f} ms/frame, {n_base} frames) |")
    print(f"| speed-up over the baseline | **{rate / base_rate:.0f}x** (target >= 20x) |")
    print(f"| max abs L_B error in contact, measure_frame / baseline | "
          f"{_max(err_ours):.3f} mm ({len(err_ours)} frames) / {_max(err_base):.2f} mm "
          f"({len(err_base)} frames) |")
    if fast is not None:
        rate2, n2_ours, ratio2, err2 = fast
        print(f"| measure_frame with downsample = 2 | {rate2:.1f} frames/s "
              f"({1e3 / rate2:.0f} ms/frame, {n2_ours} frames), {ratio2:.0f}x the baseline, "
              f"max abs L_B error in contact {_max(err2):.3f} mm |")
    for n in (n1, n2):
        m = mem[n]
        print(f"| measure_sequence, {n} frames from HDF5: peak RSS / traced peak | "
              f"{m['rss_peak'] / mb:.0f} MB / {m['traced_peak'] / mb:.0f} MB "
              f"({m['n_ok']} of {m['n']} frames ok) |")
    growth = (mem[n2]["rss_peak"] - mem[n1]["rss_peak"]) / mb
    print(f"| peak RSS growth from {n1} to {n2} frames | {growth:+.0f} MB "
          f"(one frame is {frames[0].nbytes / mb:.1f} MB) |")
    for line in worker_table_rows(wrates, n_workers, startup):
        print(line)
    for name, sec in dec.items():
        print(f"| decode one frame to grey: {name} | {sec * 1e3:.0f} ms |")


def workers_main(quick, counts, rounds=3, kinds=("png", "h5", "gzip"), quiet=False):
    """Part 5 alone: render, write the sources, time 1 and 2 workers, print the rows."""
    angles = [0.0, 200.0, 600.0, 1500.0] if quick else [0.0, 90.0, 200.0, 400.0, 900.0,
                                                          1500.0]
    load = os.getloadavg()
    print(f"rendering {len(angles)} frames {WIDTH} x {HEIGHT} at {PX_PER_MM:g} px/mm ...",
          file=sys.stderr)
    frames, _ = render(bench_scene(), angles)
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
        startup = worker_startup(frames, angles, tmp)
        print("whole runs with one and two workers ...", file=sys.stderr)
        rates = {n: worker_rates(frames, angles, n, tmp, repeats=rounds, kinds=kinds,
                                 quiet=quiet)
                 for n in counts}
    cmd = "python scripts/bench_measure.py --workers-only" + (" --quick" if quick else "")
    if counts != [24 if quick else 96]:
        cmd += " --worker-frames " + " ".join(str(n) for n in counts)
    if rounds != 3:
        cmd += f" --worker-rounds {rounds}"
    if kinds != ("png", "h5", "gzip"):
        cmd += " --worker-sources " + ",".join(kinds)
    if quiet:
        cmd += " --worker-quiet"
    print(f"\n<!-- printed by `{cmd}` -->")
    print(f"Frames {WIDTH} x {HEIGHT} px (9.6 Mpx), 8 bit, angles "
          f"{', '.join(f'{a:g}' for a in angles)} deg repeated; {os.cpu_count()} CPUs "
          f"({len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'} "
          f"usable), load average {load[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at "
          "the end.\n")
    print("| quantity | value |")
    print("|---|---|")
    for k, n in enumerate(counts):
        for line in worker_table_rows(rates[n], n, startup if k == len(counts) - 1 else None):
            print(line)


if __name__ == "__main__":
    main()
