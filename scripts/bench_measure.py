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
   in alternating order (1, 2, 2, 1) in this one process; frames per second,
   their ratio, and a check that the rows are the same.

Prints a Markdown table (for the README) and the command line that made it.

The baseline needs scikit-image, which the package itself does not use:
``pip install '.[bench]'``.

Usage::

    python scripts/bench_measure.py            # full run (several minutes)
    python scripts/bench_measure.py --quick    # short run: fewer frames, smaller memory files
    python scripts/bench_measure.py --workers-only   # part 5 alone
"""

from __future__ import annotations

import argparse
import dataclasses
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


def write_sources(frames, n, folder):
    """n frames (the rendered ones, each repeated) as a PNG folder and two HDF5 stacks.

    Returns
    -------
    sources : dict
        name -> frame spec for :func:`geomtrack.open_frames`.
    """
    import shutil

    import cv2
    import h5py

    folder = Path(folder)
    d = folder / "png"
    d.mkdir()
    encoded = []
    for k, img in enumerate(frames):  # each distinct frame encoded once, then copied
        path = folder / f"distinct_{k}.png"
        cv2.imwrite(str(path), img)
        encoded.append(path)
    for i in range(n):
        shutil.copyfile(encoded[_replicate(i, n, len(frames))], d / f"frame_{i:04d}.png")
    sources = {f"{n} PNG files": str(d)}
    for name, comp in (("HDF5 stack", None), ("HDF5 stack, gzip 6", "gzip")):
        path = folder / f"{'gzip' if comp else 'plain'}.h5"
        with h5py.File(path, "w") as f:
            ds = f.create_dataset("frames", (n, *frames[0].shape), dtype=frames[0].dtype,
                                  chunks=(1, *frames[0].shape), compression=comp,
                                  compression_opts=6 if comp else None)
            for i in range(n):
                ds[i] = frames[_replicate(i, n, len(frames))]
        sources[f"{n}-frame {name}"] = f"{path}:/frames"
    return sources


def worker_rates(frames, angles, n, folder, order=(1, 2, 2, 1)):
    """measure_sequence with 1 and 2 workers on each source: frames/s, ratio, same rows.

    Returns
    -------
    rates : dict
        source name -> {"rates": {workers: [frames/s per run]}, "same": bool,
        "by_workers": frames the workers measured in the last 2-worker run}.
    """
    from geomtrack.run import measure_sequence

    scene = _replicated_scene(frames, angles, n)
    out = {}
    for name, spec in write_sources(frames, n, folder).items():
        rates, rows, by_workers = {}, {}, None
        for workers in order:
            t = time.perf_counter()
            res = measure_sequence(scene, spec, workers=workers, progress=False)
            rates.setdefault(workers, []).append(n / (time.perf_counter() - t))
            rows.setdefault(workers, (tuple(res.status.tolist()), res.L_B_mm.tobytes(),
                                      res.R_mm.tobytes(), res.contact.tobytes()))
            if workers > 1:
                by_workers = res.provenance.get("frames_measured_by_workers")
        out[name] = {"rates": rates, "same": len(set(rows.values())) == 1,
                     "by_workers": by_workers}
        print(f"  {name}: " + ", ".join(f"workers {w}: {np.mean(r):.2f} frames/s"
                                        for w, r in rates.items()), file=sys.stderr)
    return out


def worker_table_rows(rates, n):
    """Markdown rows of :func:`worker_rates`."""
    lines = []
    for name, r in rates.items():
        one, two = np.mean(r["rates"][1]), np.mean(r["rates"][2])
        runs = len(r["rates"][1]) + len(r["rates"][2])
        same = "rows identical" if r["same"] else "ROWS DIFFER"
        lines.append(f"| measure_sequence, {name} (incl. start-up, decoding), workers 1 / 2 | "
                     f"{one:.1f} / {two:.1f} frames/s: **{two / one:.2f}x** (target >= 1.7; "
                     f"{runs} runs alternating, {r['by_workers']} of {n} frames measured by "
                     f"the workers; {same}) |")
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
    ap.add_argument("--worker-frames", type=int, default=None, metavar="N",
                    help="frames per source in part 5 (default 96; quick: 24)")
    args = ap.parse_args(argv)
    n_workers = args.worker_frames or (24 if args.quick else 96)
    if args.workers_only:
        return workers_main(args.quick, n_workers)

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
        wrates = worker_rates(frames, angles, n_workers, tmp)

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
    for line in worker_table_rows(wrates, n_workers):
        print(line)
    for name, sec in dec.items():
        print(f"| decode one frame to grey: {name} | {sec * 1e3:.0f} ms |")


def workers_main(quick, n):
    """Part 5 alone: render, write the sources, time 1 and 2 workers, print the rows."""
    angles = [0.0, 200.0, 600.0, 1500.0] if quick else [0.0, 90.0, 200.0, 400.0, 900.0,
                                                          1500.0]
    load = os.getloadavg()
    print(f"rendering {len(angles)} frames {WIDTH} x {HEIGHT} at {PX_PER_MM:g} px/mm ...",
          file=sys.stderr)
    frames, _ = render(bench_scene(), angles)
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
        print("whole runs with one and two workers ...", file=sys.stderr)
        rates = worker_rates(frames, angles, n, tmp)
    cmd = "python scripts/bench_measure.py --workers-only" + (" --quick" if quick else "")
    if n != (24 if quick else 96):
        cmd += f" --worker-frames {n}"
    print(f"\n<!-- printed by `{cmd}` -->")
    print(f"Frames {WIDTH} x {HEIGHT} px (9.6 Mpx), 8 bit, angles "
          f"{', '.join(f'{a:g}' for a in angles)} deg repeated; {os.cpu_count()} CPUs "
          f"({len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'} "
          f"usable), load average {load[0]:.1f} at the start, {os.getloadavg()[0]:.1f} at "
          "the end.\n")
    print("| quantity | value |")
    print("|---|---|")
    for line in worker_table_rows(rates, n):
        print(line)


if __name__ == "__main__":
    main()
