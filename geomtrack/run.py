"""Measure a whole frame sequence: the run loop, its workers and its bookkeeping.

:func:`measure_sequence` is the library behind ``geomtrack measure``. In order:

1. open the frames lazily (:func:`geomtrack.frames.open_frames`);
2. check, before any work, that there are frames, that their number matches
   the scene (``twist.count`` / ``twist.angles_csv``) and that they all have
   the same size;
3. find the view (axis, clamps, scale) once, on frame 0
   (:func:`geomtrack.view.find_view`);
4. measure every frame (:func:`geomtrack.measure.measure_frame`), in this
   process or in a pool of worker processes; a frame that cannot be read or
   measured gets its reason in ``status`` and NaNs, and the run goes on;
5. estimate theta_c and R_360 from the frames measured ``ok``
   (:mod:`geomtrack.sequence`), and record provenance and skipped stages.

Memory stays bounded whatever the length of the sequence. In one process a
reader thread decodes frame i + 1 while frame i is measured (two frames held).
``workers=N`` is N measuring processes: this one and N - 1 worker processes.
Each worker process opens the source itself from its spec and reads the
frames it measures: the parent sends frame indices, not pixels (a video,
whose frames are decoded in order, and frames in memory are the exceptions:
the parent reads and sends them); the parent measures the frames it keeps
itself. At most two frames per worker process are in flight; rows come back
in frame order, and are the same, bit for bit, whatever the number of
workers. ``workers="auto"`` picks the number by the rule of
:mod:`geomtrack.workers`; workers never outlive the parent, even after
``kill -9`` (:func:`geomtrack.workers.die_with_parent`).

Colour frames are converted to grey before measurement with the BT.601 luma
weights (:meth:`geomtrack.frames.FrameSource.grey`), keeping their dtype.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import datetime as _dt
import inspect
import math
import multiprocessing
import os
import platform
import signal
import sys
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, TimeoutError
from concurrent.futures.process import BrokenProcessPool
import dataclasses
from dataclasses import asdict, dataclass, is_dataclass
from typing import Callable

import numpy as np

from .errors import GeomtrackError
from .frames import FrameError, open_frames, to_grey
from .frames import _grey_args
from .interrupt import check as check_interrupt
from .results import FLOAT_COLUMNS, MeasureResult
from .scene import Scene
from .measure import (ENDS_DISAGREE_MARK, SHADED_MIN_DIAMETER_PX, downsample_used,
                      ends_about, scale_systematic)
from .segment import MeasureError
from .sequence import theta_c_frames
from .view import SUSPECT_DIAMETER_SHARE, View
from .workers import die_with_parent, resolve_workers, unguarded_script

__all__ = ["measure_sequence", "MeasureResult", "Pipeline", "default_pipeline",
           "failed_row", "CALIBRATION_STAGE", "DEFAULT_STAGES"]

#: Name of the calibration pass (skipped when ``camera.px_per_mm`` is given).
CALIBRATION_STAGE = "calibration"
#: Per-frame stages assumed when the measurement module does not list its own
#: (``geomtrack.measure.STAGES``); used to report the stages a run skipped.
DEFAULT_STAGES = ("straight_fit", "helix_search")
#: Frames with both helix ends measured that must find the helix off L/2 (and be
#: most of them) before a mirrored end is doubted: one frame's doubt is its own.
MIRROR_MIN_OFF = 2
#: Twist angles with both helix ends measured needed to place the helix's middle,
#: and its errors by which the middle must lie off the clamps' middle for the ends
#: to be combined about it (:func:`_about_helix_centre`). On the appearance
#: sweep's renders every sequence whose offset was beyond 5 of its errors had a
#: smaller L_B error about the helix's middle (cases 13, 16, 25, 35, 36, 42, 60,
#: 65, 68); between 3 and 5 errors, two of four were worse.
HELIX_CENTRE_MIN_FRAMES, HELIX_CENTRE_SIGMAS = 3, 5.0
#: Median of a chi-square variable of one degree of freedom: the robust ratio of
#: the helix middles' scatter to their errors divides by it.
CHI2_1_MEDIAN = 0.4549

_ROW_FLOATS = tuple(c for c in FLOAT_COLUMNS if c != "theta_deg")


@dataclass(frozen=True)
class Pipeline:
    """The measurement functions a run calls; the default is geomtrack's own.

    Parameters
    ----------
    find_view : callable
        ``find_view(image, scene, *, px_per_mm=None, options=None) -> View``.
    measure_frame : callable
        ``measure_frame(image, view, scene, theta_deg, *, options) -> dict``.
        Must be picklable (a module-level function) for ``workers > 1``.
    estimate_theta_c : callable
        ``estimate_theta_c(theta_deg, contact, L_B_mm, *, L_B_err_mm, scene)``
        -> (theta_c_deg, theta_c_err_deg, method); given ``R_mm=`` too when
        its signature has that keyword.
    radius_at : callable
        ``radius_at(theta_deg, R_mm, at_deg=360.0)`` -> R_mm there.
    stages : tuple of str
        Every per-frame stage name ``measure_frame`` may report, for the list
        of stages a run skipped.
    default_options : callable or None
        Builds the default options (``MeasureOptions``) when none are given.
    """
    find_view: Callable
    measure_frame: Callable
    estimate_theta_c: Callable
    radius_at: Callable
    stages: tuple = DEFAULT_STAGES
    default_options: Callable | None = None


def default_pipeline():
    """geomtrack's measurement: :mod:`~geomtrack.view`, :mod:`~geomtrack.measure`,
    :mod:`~geomtrack.sequence`.

    Returns
    -------
    pipeline : Pipeline
    """
    from . import measure, sequence

    return Pipeline(find_view=_find_view, measure_frame=measure.measure_frame,
                    estimate_theta_c=sequence.estimate_theta_c,
                    radius_at=sequence.radius_at,
                    stages=tuple(getattr(measure, "STAGES", DEFAULT_STAGES)),
                    default_options=measure.MeasureOptions)


def _find_view(image, scene, *, px_per_mm=None, options=None):
    """:func:`geomtrack.view.find_view` with the view options held in the run's options.

    ``find_view`` takes a ``ViewOptions``; a run has one ``MeasureOptions``,
    whose ``view`` attribute (when it has one) is passed on, else the defaults.
    """
    from .view import ViewOptions, find_view

    view_options = options if isinstance(options, ViewOptions) else getattr(options, "view",
                                                                              None)
    return find_view(image, scene, px_per_mm=px_per_mm, options=view_options)


def failed_row(reason):
    """The row of a frame that could not be read or measured: NaNs and ``reason``.

    Parameters
    ----------
    reason : str

    Returns
    -------
    row : dict
        The keys of a ``measure_frame`` result.
    """
    row = {name: math.nan for name in _ROW_FLOATS}
    row.update(contact=False, status=str(reason), stages=(), camera_shift_px=math.nan)
    return row


def _clean_row(row):
    """Check a measure_frame result and keep its known keys; a bad one becomes a failure."""
    if not isinstance(row, dict):
        return failed_row(f"failed: measure_frame returned {type(row).__name__}, not a dict")
    missing = [k for k in ("contact", "L_B_mm", "R_mm", "status") if k not in row]
    if missing:
        return failed_row(f"failed: measure_frame returned no {missing[0]!r}")
    out = failed_row(str(row["status"]))
    for name in _ROW_FLOATS:
        value = row.get(name, math.nan)
        try:
            out[name] = float(value)
        except (TypeError, ValueError):
            return failed_row(f"failed: measure_frame returned {name} = {value!r}")
    out["contact"] = bool(row["contact"])
    out["stages"] = tuple(str(s) for s in row.get("stages", ()))
    # the straight bands' radius, for the first frame's check against the view,
    # and the camera's move (kept whatever the status: it is the camera's, not the
    # pair's)
    for name in ("R_band_mm", "camera_shift_px"):
        try:
            out[name] = float(row.get(name, math.nan))
        except (TypeError, ValueError):
            out[name] = math.nan
    out["bottom_mirrored"] = row.get("bottom_mirrored") is True
    try:
        ends = tuple(float(x) for x in row.get("ends", ()))
    except (TypeError, ValueError):
        ends = ()
    out["ends"] = ends if len(ends) == 4 else (math.nan,) * 4
    if (out["status"] != "ok" and not out["status"].startswith("suspect")
            and row.get("partial") is not True):
        # A frame that could not be measured carries no measurement, whatever came
        # back; a suspect one keeps its numbers beside the reason to doubt them,
        # and a partial one (a close-up's helix end out of view) what it shows.
        for name in _ROW_FLOATS:
            out[name] = math.nan
        out["ends"] = (math.nan,) * 4
    return out


def _measure_one(measure_frame, image, view, scene, theta, options):
    try:
        return _clean_row(measure_frame(image, view, scene, theta, options=options))
    except Exception as exc:  # noqa: BLE001 - one bad frame must not end the run
        return failed_row(f"failed: {type(exc).__name__}: {exc}")


# --- worker processes ---------------------------------------------------------------
_WORKER = {}
#: The parent measures frames too, as one of a run's ``workers`` processes
#: (:func:`_rows_parallel`); tests turn this off to have every frame measured
#: by a worker process.
_PARENT_MEASURES = True


def _init_worker(spec, scene, options, measure_frame, parent_pid):
    # A parent killed outright runs no clean-up: the worker must notice by itself.
    die_with_parent(parent_pid)
    # Ctrl-C is the parent's to handle (one line, exit status 130): a worker
    # ignores it rather than print its own traceback. It was spawned with SIGINT
    # blocked (_sigint_deferred), so a ^C during its start-up is pending: ignoring
    # it discards that too, and only then is it unblocked.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # Each process opens the frame source itself (from its spec), so frames
    # are never pickled through the parent; one OpenCV thread per process
    # since the processes already share the cores.
    import cv2

    cv2.setNumThreads(1)
    _WORKER.update(spec=spec, source=None, scene=scene, options=options,
                   measure_frame=measure_frame)


def _ready():
    """A task that does nothing: submitted once per worker, it starts the processes."""
    return os.getpid(), None


def _work(index, theta, view_key, view, image=None):
    """Measure frame ``index``: (this worker's pid, the row)."""
    # The view (a few hundred bytes) comes with every frame: the workers start
    # while the parent is still finding it on frame 0. The first copy of a run's
    # view is kept and used for every frame, as in one process: a fresh copy per
    # frame would redo its first-use work every time (three times slower).
    w = _WORKER
    if w.get("view_key") != view_key:
        w["view_key"], w["view"] = view_key, view
    view = w["view"]
    if image is None:
        try:
            if w["source"] is None:
                w["source"] = open_frames(w["spec"])
            image = w["source"].grey(index, **_read_args(view, w["source"]))
        except FrameError as exc:
            return os.getpid(), failed_row(f"unreadable: {exc}")
    return os.getpid(), _measure_one(w["measure_frame"], image, view, w["scene"], theta,
                                     w["options"])


def _grey_conversion(view):
    """The provenance's words for how the frames were made grey."""
    g = _grey_args(view)
    what = ("BT.601 luma 0.299 R + 0.587 G + 0.114 B" if g["channel"] == "luma" else
            f"the {g['channel']} channel alone (the luma of the first frame showed no pair)")
    how = (getattr(view, "calibration", None) or {}).get("tone", g["tone"])
    how = f"camera.tone = '{g['tone']}'" if how == g["tone"] else how
    if g["tone"] == "srgb":
        return (what + ", of the light: every channel decoded from sRGB first "
                f"({how}), float32")
    return what + f", native dtype ({how}: values taken as light)"


def _read_args(view, source):
    """How the readers convert frames: as the view measures them, except that a
    grey sRGB frame keeps its integer levels. measure_frame decodes only the
    region it measures (a whole 9.6-megapixel frame decoded to float32 is four
    times its bytes in every frame held), and checks the levels for clipping,
    which it does not on floats."""
    g = _grey_args(view)
    if g["tone"] != "linear" and len(getattr(source, "shape", ())) == 2:
        g = dict(g, tone="linear")
    return g


def _read_grey(source, i, grey_args):
    try:
        return source.grey(i, **grey_args), None
    except FrameError as exc:
        return None, f"unreadable: {exc}"


def _rows_serial(source, angles, view, scene, options, measure_frame, bar, first, *,
                 per_frame=None):
    # One reader thread decodes frame i + 1 while frame i is measured: OpenCV
    # and h5py release the GIL while decoding, so reading is almost free next
    # to the measurement, and only two frames are ever held. The source is
    # only ever touched by the reader thread (VideoCapture is not thread-safe).
    n = len(angles)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="geomtrack-read") as reader:
        nxt = _Done((first, None))  # frame 0, decoded already for the view
        del first
        for i, theta in enumerate(angles):
            image, reason = nxt.result()
            nxt = (reader.submit(_read_grey, source, i + 1, _read_args(view, source))
                   if i + 1 < n else None)
            if reason is not None:
                row = failed_row(reason)
            else:
                v_i, s_i = (view, scene) if per_frame is None else per_frame(i, image)
                row = (failed_row(s_i) if v_i is None
                       else _measure_one(measure_frame, image, v_i, s_i, float(theta), options))
            del image
            bar.update(1)
            yield row


class _Pool:
    """The worker processes of a run, started as soon as their number is known.

    Parameters
    ----------
    workers : int
    spec : str, tuple of str or None
        :attr:`geomtrack.frames.FrameSource.worker_spec`; None: frames are sent.
    scene, options, measure_frame
        What every frame is measured with (sent once, to each worker).

    Notes
    -----
    Spawned processes (safe with threads, h5py and OpenCV) each need about
    two seconds of CPU (imports, first-use caches) before their first frame.
    Forked ones would need almost none, but are not safe: once this process
    has used OpenCV's thread pool, ``cv2.setNumThreads`` in a forked child
    hangs (seen with OpenCV's pthreads pool, still stuck after 10 s; the
    pool's threads are not forked with the process), and any library lock
    another thread holds at the fork stays held in the child. The workers are
    started here, one no-op task each, so that their start overlaps the
    parent's own work (decoding frame 0, finding the view, and measuring
    frames: :func:`_rows_parallel`). Leaving the ``with`` block ends the
    pool: after an error or ^C every worker is terminated; after a run,
    workers still starting are left to end by themselves rather than waited
    for.
    """

    def __init__(self, workers, spec, scene, options, measure_frame):
        self.workers = workers
        self.spec = spec
        self.up = set()  # pids of the workers that have answered
        ctx = multiprocessing.get_context("spawn")
        self._ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                       initializer=_init_worker,
                                       initargs=(spec, scene, options, measure_frame,
                                                 os.getpid()))
        # each submit finds no idle worker and starts one
        try:
            self._ready = [self.submit(0, _ready) for _ in range(workers)]
        except BaseException:  # ^C while they start: do not leave them behind
            self.__exit__(KeyboardInterrupt)
            raise

    def submit(self, first, fn, *args):
        """Submit ``fn(*args)``; ``first`` is the earliest frame still in flight."""
        try:
            # a worker spawned now inherits SIGINT blocked, so a Ctrl-C while it
            # starts (before _init_worker runs) prints no traceback from it either
            with _sigint_deferred():
                return self._ex.submit(fn, *args)
        except BrokenProcessPool as exc:
            raise _died(first) from exc

    def n_up(self, first):
        """How many workers have answered (a no-op or a frame); raises if one died."""
        for fut in [f for f in self._ready if f.done()]:
            self._ready.remove(fut)
            self.result(fut, first)
        return len(self.up)

    def wait_up(self, timeout):
        """Wait up to ``timeout`` seconds for a worker that has not answered yet."""
        if self._ready:
            concurrent.futures.wait(self._ready, timeout=timeout,
                                    return_when=concurrent.futures.FIRST_COMPLETED)

    def result(self, fut, i):
        """The row of a frame's future (waiting for it), noting which worker answered."""
        try:
            pid, row = fut.result()
        except BrokenProcessPool as exc:
            raise _died(i) from exc
        self.up.add(pid)
        return row

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is not None:
            # after an error or ^C nothing more is wanted of any worker. All or
            # none: a worker killed while it waits for work holds the queue's lock,
            # and a survivor would wait for that lock for ever.
            for proc in list((getattr(self._ex, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    proc.terminate()
            self._ex.shutdown(wait=True, cancel_futures=True)
        else:
            # every frame is in; workers still starting end by themselves once
            # started (each then reads its stop signal): not waited for here
            self._ex.shutdown(wait=len(self.up) == self.workers, cancel_futures=True)


def _died(i):
    return RuntimeError(f"a worker process died while measuring frame {i} or a frame "
                        "after it (out of memory? a crash in a library?); run with "
                        "workers=1 to see the frame's own error")


def _rows_parallel(pool, source, angles, view, scene, options, measure_frame, bar, stats):
    """Rows in frame order, measured here and by the pool's worker processes.

    This process is one of the run's measuring processes: it keeps every
    worker that is up fed (two frames in flight per worker, so that a worker
    finishing one frame has the next one waiting) and measures the next frame
    itself whenever they are, reading it itself (no pixels are sent); while
    the workers start, it measures every frame. Were it only to hand out
    frames, a run of ``workers`` processes would have ``workers + 1`` busy on
    ``workers`` CPUs while the workers start (each needs seconds of CPU to
    import), and one more start-up to pay. A row does not depend on who
    measured it: the same function on the same pixels with the same view.
    ``stats["by_workers"]`` counts the frames the workers measured.
    """
    n = len(angles)
    view_key = f"{os.getpid()}-{id(view)}-{time.monotonic_ns()}"  # this run's view
    slots = collections.deque()  # (frame index, _Done or future), in frame order
    nxt = 0  # the next frame not yet given to anyone
    stats["by_workers"] = 0

    def ready(slot):
        return isinstance(slot[1], _Done) or slot[1].done()

    def pop():
        i, fut = slots.popleft()
        row = fut.result() if isinstance(fut, _Done) else pool.result(fut, i)
        bar.update(1)
        return row

    while slots or nxt < n:
        while slots and ready(slots[0]):
            yield pop()
        if not slots and nxt == n:
            break
        first = slots[0][0] if slots else nxt
        up = pool.n_up(first)
        in_flight = sum(1 for _, f in slots if not isinstance(f, _Done))
        if nxt < n and up and in_flight < 2 * up:
            theta = float(angles[nxt])
            if pool.spec is None:  # a video or frames in memory: they have to be sent
                image, reason = _read_grey(source, nxt, _read_args(view, source))
                fut = (_Done(failed_row(reason)) if reason is not None
                       else pool.submit(first, _work, nxt, theta, view_key, view, image))
                del image  # pickled into the call queue already
            else:
                fut = pool.submit(first, _work, nxt, theta, view_key, view)
            if not isinstance(fut, _Done):
                stats["by_workers"] += 1
            slots.append((nxt, fut))
            nxt += 1
        elif nxt < n and _PARENT_MEASURES:
            # the workers are fed (or still starting): measure the next frame here
            image, reason = _read_grey(source, nxt, _read_args(view, source))
            row = (failed_row(reason) if reason is not None else
                   _measure_one(measure_frame, image, view, scene, float(angles[nxt]),
                                options))
            del image
            slots.append((nxt, _Done(row)))
            nxt += 1
        elif slots:
            i, fut = slots[0]
            if isinstance(fut, _Done):  # pragma: no cover - popped above
                continue
            try:
                fut.result(timeout=0.2)  # then look again: a worker may have come up
            except TimeoutError:
                pass
            except BrokenProcessPool as exc:
                raise _died(i) from exc
        else:  # nothing in flight, nothing measured here: wait for a worker to come up
            pool.wait_up(0.2)


@contextlib.contextmanager
def _sigint_deferred():
    """Hold a Ctrl-C back until the block is over (in processes it spawns, for good).

    SIGINT is blocked in this thread, so processes spawned in the block start
    with it blocked (:func:`_init_worker` then ignores and unblocks it). Another
    thread (a BLAS pool's) may still receive it, and Python would then raise
    KeyboardInterrupt here, half-way through spawning a worker (which then
    prints a traceback of its own); so for the block the Python-level handler
    only notes it, and the KeyboardInterrupt is raised once the block is over:
    deferred, never lost. Where signal masks do not exist, SIGINT is ignored
    for the block instead.
    """
    if threading.current_thread() is not threading.main_thread():
        yield      # only the main thread may set handlers (and raises KeyboardInterrupt)
        return
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)
        return
    caught = []
    handler = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(frame))
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        signal.signal(signal.SIGINT, handler)
    if caught and callable(handler):
        handler(signal.SIGINT, caught[0])  # Python's default: raise KeyboardInterrupt


class _Done:
    """A finished future holding a row (a frame the parent could not read)."""

    def __init__(self, row):
        self._row = row

    def result(self):
        return self._row


# --- the run ---------------------------------------------------------------------
def _options_dict(options):
    if options is None:
        return None
    if is_dataclass(options):
        return {"type": type(options).__name__, **asdict(options)}
    if hasattr(options, "to_dict"):
        return {"type": type(options).__name__, **options.to_dict()}
    return {"repr": repr(options)}


def _versions():
    import cv2

    from . import __version__

    return {"geomtrack": __version__, "python": platform.python_version(),
            "numpy": np.__version__, "opencv": cv2.__version__}


def measure_sequence(scene, frames, *, workers=1, progress=True, options=None,
                     pipeline=None):
    """Measure every frame of a sequence and the contact angle of the whole run.

    Parameters
    ----------
    scene : geomtrack.scene.Scene
        The experiment; ``scene.angles_deg(len(frames))`` gives each frame's
        twist angle, ``scene.camera.px_per_mm`` the scale when known.
    frames : FrameSource, str, path-like or ndarray
        Anything :func:`geomtrack.frames.open_frames` takes.
    workers : int or "auto", keyword-only
        Processes measuring frames: this one and ``workers - 1`` worker
        processes; 1 measures in this process alone. ``"auto"``: one per
        usable CPU, at most one per 450 megapixels of frames
        (:data:`~geomtrack.workers.PIXELS_PER_WORKER`), 1 if that leaves
        fewer than two (:func:`geomtrack.workers.resolve_workers`). The rows
        do not depend on it.
    progress : bool, keyword-only
        Show a tqdm progress bar on standard error.
    options : MeasureOptions, optional, keyword-only
        Accuracy and speed knobs of the per-frame measurement; None means the
        documented defaults of :class:`geomtrack.measure.MeasureOptions`.
    pipeline : Pipeline, optional, keyword-only
        The measurement functions; None means geomtrack's own
        (:func:`default_pipeline`). For tests and alternative measurements.

    Returns
    -------
    result : MeasureResult
        One row per frame in frame order, the sequence values (theta_c, R_360,
        px_per_mm), calibration, stages skipped and provenance.

    Raises
    ------
    FrameError
        No frames, frames of different sizes, or frame 0 unreadable.
    geomtrack.scene.SceneError
        The number of frames does not match ``twist.count`` / ``twist.angles_csv``;
        the scene has ``filament.count`` other than 2 (measurement is for pairs).
    MeasureError
        The view (axis, clamps, scale) cannot be found on frame 0.
    geomtrack.workers.WorkersError
        ``workers`` is neither ``"auto"`` nor a whole number >= 1.
    TypeError
        ``scene`` is not a Scene, or ``frames`` none of the types
        :func:`~geomtrack.frames.open_frames` takes.
    RuntimeError
        A worker process died (a crash or out of memory), naming the frame.

    Notes
    -----
    Every check that can fail for the whole run happens before the first
    frame is measured.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene is a {type(scene).__name__}: expected a geomtrack.Scene "
                        "(from geomtrack.load_scene)")
    scene.require_pair("measurement")     # a ring is modelled and rendered, not measured
    requested = workers
    resolve_workers(workers, n_frames=1, frame_pixels=1)  # refused before any work
    if pipeline is None:
        pipeline = default_pipeline()
    if options is None and pipeline.default_options is not None:
        options = pipeline.default_options()

    source = open_frames(frames)
    n = len(source)
    if n == 0:  # pragma: no cover - open_frames refuses empty sources already
        raise FrameError(f"{source.describe()}: no frames")
    angles = np.asarray(scene.angles_deg(n), dtype=float)
    source.check_shapes()
    px_per_mm = scene.camera.px_per_mm
    workers = resolve_workers(requested, n_frames=n,
                              frame_pixels=int(np.prod(source.shape[:2])))
    if scene.clamps.load_N is not None:
        # each frame is measured at its own tracked clamp distance, found near
        # the previous frame's: in this process, in order
        workers = 1
    script = unguarded_script() if workers > 1 else None
    if script is not None:
        warnings.warn_explicit(
            f"measure_sequence(workers={workers}) was called at the top level of "
            f"{os.path.basename(script[0])}: worker processes import that script again "
            "and would run it before measuring, so the frames are measured in this "
            "process alone; call it under `if __name__ == \"__main__\":` to use workers",
            UserWarning, script[0], script[1])
        workers = 1

    from tqdm.auto import tqdm

    with contextlib.ExitStack() as stack:
        # this process measures too: workers - 1 others, started now to import
        # while this one finds the view
        pool = None if workers == 1 else stack.enter_context(
            _Pool(workers - 1, source.worker_spec, scene, options, pipeline.measure_frame))
        bar = stack.enter_context(tqdm(total=n, desc="geomtrack measure", unit="frame",
                                       disable=not progress, file=sys.stderr,
                                       dynamic_ncols=True))
        bar.set_postfix_str("finding the view on frame 0")
        # in colour: the view picks the channel the pair stands out in
        first = source[0]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            view = pipeline.find_view(first, scene, px_per_mm=px_per_mm, options=options)
        first = to_grey(first, **_read_args(view, source))
        # kept for the provenance, and passed on to the caller
        view_warnings = [str(w.message) for w in caught]
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        asked = getattr(options, "downsample", 1)
        used = downsample_used(view, asked) if isinstance(view, View) else asked
        if used != asked:
            view_warnings.append(
                f"downsample = {asked} asked, {used} used: the shaded filaments are "
                f"{view.diameter_px:.1f} px across, and the limb model needs at least "
                f"{SHADED_MIN_DIAMETER_PX:g} px across one")
            warnings.warn(view_warnings[-1], UserWarning, stacklevel=2)
        # load mode: the sliding clamp moves; its face is tracked frame by frame,
        # and every frame is measured at its own clamp distance
        clamp = None if scene.clamps.load_N is None else _SlidingClamp(view, scene, n)
        bar.set_postfix_str("")
        stats = {}
        if pool is None:
            rows = _rows_serial(source, angles, view, scene, options,
                                pipeline.measure_frame, bar, first,
                                per_frame=None if clamp is None else clamp.at)
        else:
            rows = _rows_parallel(pool, source, angles, view, scene, options,
                                  pipeline.measure_frame, bar, stats)
        del first
        cols = {name: np.full(n, np.nan) for name in _ROW_FLOATS}
        shift = np.full(n, np.nan)
        contact = np.zeros(n, dtype=bool)
        status = np.empty(n, dtype=object)
        stages = np.empty(n, dtype=object)
        mirrored = np.zeros(n, dtype=bool)
        ends = np.full((n, 4), np.nan)
        stage_counts = collections.Counter()
        # closing: on an error or ^C the worker pool is shut down now, not
        # whenever the traceback that holds the generator is freed
        band0 = math.nan
        with contextlib.closing(rows):
            for i, row in enumerate(rows):
                check_interrupt()    # a Ctrl-C that a garbage collector's callback swallowed
                if i == 0:
                    band0 = float(row.get("R_band_mm", math.nan))
                for name in _ROW_FLOATS:
                    cols[name][i] = row[name]
                shift[i] = row.get("camera_shift_px", math.nan)
                contact[i] = row["contact"]
                status[i] = row["status"]
                mirrored[i] = row.get("bottom_mirrored") is True
                ends[i] = row.get("ends", (math.nan,) * 4)
                stages[i] = "+".join(row["stages"])
                stage_counts.update(row["stages"])


    view_doubt = (getattr(view, "calibration", None) or {}).get("suspect")
    # (the frames' own doubts first: the bands' doubt below is every ok frame's)
    centre = None
    if clamp is None and getattr(view, "clamps_visible", False):
        status, cols, centre = _about_helix_centre(
            status, contact, ends, cols, angles, L=scene.clamps.distance_mm,
            scale=scale_systematic(view), view_doubt=view_doubt)
    band_share, band_doubt = _bands_against_view(view, band0)
    if band_doubt:
        status = np.array([band_doubt if s == "ok" else s for s in status], dtype=object)
        view_doubt = view_doubt or band_doubt
    status, centring_doubt = _mirrors_against_centring(status, mirrored, contact)
    ok = status == "ok"
    # suspect frames carry numbers too, and are often exactly the misplaced ones
    measured = ok | np.char.startswith(status.astype(str), "suspect")
    # (where the view itself is in doubt, a wrong scale say, every frame is
    # suspect for that reason, and their L_B out of order would blame the angles)
    order_warnings = ([centre["note"]] if centre and "note" in centre else []) + (
        [] if view_doubt else _order_warnings(angles, contact, cols, measured))
    for text in order_warnings:
        # a UserWarning: the run's own, which `geomtrack measure` prints
        warnings.warn(text, UserWarning, stacklevel=2)
    use, note = theta_c_frames(status, view_doubt=view_doubt)
    theta_c, theta_c_err, method = _theta_c(pipeline, angles, contact, cols, use, scene)
    method += note
    R_360 = _radius_at(pipeline, angles, cols["R_mm"], ok & contact)

    calibration = dict(getattr(view, "calibration", None) or {})
    if math.isfinite(band_share):
        calibration["bands_vs_view"] = band_share
    if band_doubt:
        calibration["suspect_bands"] = band_doubt
    if centring_doubt:
        calibration["suspect_mirrored_ends"] = centring_doubt
    if centre:
        calibration["helix_ends"] = {k: v for k, v in centre.items() if k != "note"}
    view_px = getattr(view, "px_per_mm", px_per_mm)
    known = (CALIBRATION_STAGE,) + tuple(pipeline.stages)
    ran = set(stage_counts)
    if px_per_mm is None:
        ran.add(CALIBRATION_STAGE)
    skipped = [s for s in known if s not in ran]

    versions = _versions()
    provenance = {
        "geomtrack_version": versions["geomtrack"],
        "versions": versions,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "scene": scene.to_dict(),
        "scene_path": None if scene.path is None else str(scene.path),
        "frames": source.describe(),
        "frames_spec": source.spec if isinstance(source.spec, str) else None,
        "n_frames": n,
        "n_ok": int(ok.sum()),
        "options": _options_dict(options),
        "downsample_used": int(used),
        "workers": workers,
        "workers_requested": requested if isinstance(requested, str) else int(requested),
        "frames_measured_by_workers": int(stats.get("by_workers", 0)),
        "calibration": calibration,
        "stages_skipped": skipped,
        "stages_run": dict(stage_counts),
        "warnings": view_warnings + order_warnings,
        "grey_conversion": _grey_conversion(view),
    }
    # the camera's move, where the fixed clamp's face was followed (in load mode
    # the sliding clamp's tracking follows it, and measures each frame at the
    # moved rows itself)
    if not math.isfinite(getattr(view, "fixed_face_ref_px", math.nan)):
        shift = None
    elif clamp is not None and clamp.tracked:
        shift = clamp.shifts
    if clamp is not None:       # (a fixed-distance provenance is as it was)
        clamp = clamp.result(angles)
        provenance["sliding_clamp"] = clamp[2]
    return MeasureResult(
        frame=np.arange(n), theta_deg=angles, contact=contact, **cols,
        status=status.astype(str), stages=stages.astype(str),
        theta_c_deg=theta_c, theta_c_err_deg=theta_c_err, theta_c_method=method,
        px_per_mm=float(view_px) if view_px is not None else math.nan,
        R_360_mm=R_360, calibration=calibration, stages_skipped=tuple(skipped),
        provenance=provenance, view=_view_dict(view), camera_shift_px=shift,
        **({} if clamp is None else {"L_mm": clamp[0], "contraction_mm": clamp[1]}))


def _about_helix_centre(status, contact, ends, cols, angles, *, L, scale, view_doubt=None):
    """Every frame's helix ends combined again about the helix's own middle where
    the frames put it off the clamps' middle, and judged against how much more
    the frames' middles scatter than their errors say: (status, cols, the record
    of it or None).

    Parameters
    ----------
    status : (n,) array of str
    contact : (n,) bool array
    ends : (n, 4) array of float
        Each frame's two end fits (measure_frame's ``ends``; NaN where none).
    angles : (n,) array of float
        The frames' twist angles, degrees.
    cols : dict of (n,) float arrays
        The frames' columns; ``L_B_mm``, ``L_B_err_mm``, ``z_top_mm`` and
        ``z_bottom_mm`` are replaced (in copies) where the ends are combined again.
    L : float
        Clamp distance, mm.
    scale : float
        The relative systematic of a length from the image's scale
        (:func:`geomtrack.measure.scale_systematic`), added to L_B's error as
        measure_frame adds it.
    view_doubt : str, optional
        The view's doubt, which measure_frame puts first in every frame's status.

    Notes
    -----
    The set-up is symmetric, so the helix is centred between the clamps, whose
    middle is found from their faces. Each frame that measures both ends
    measures where the helix's middle is; over such frames at at least
    :data:`HELIX_CENTRE_MIN_FRAMES` angles (frames at one angle count once)
    their median is the offset of the helix's middle, with a variance from their
    spread (or their own errors, where larger) and the median's efficiency.
    Where it exceeds :data:`HELIX_CENTRE_SIGMAS` of its error and one frame's
    own error of its middle, the helix's middle replaces the clamps': a clamp
    face found at its own cast shadow moves every z by half its error, and ends
    biased alike at both junctions move the helix's middle without moving L_B. An L_B of two ends
    kept apart does not depend on the middle; an end mirrored from the other
    does, and carries the offset's variance.

    The frames' middles scatter about the one used by their ends' errors, and
    by more where something moves both ends of a frame alike, a little
    differently from frame to frame (a face, a shading), or those errors are
    short of the ends': the variance they have beyond their errors
    (:func:`_excess_variance`) is each frame's middle's, added to the offset's
    where the ends are combined and their disagreement judged, so that a frame
    whose ends disagree no more than the others' do is not doubted for it. An
    L_B of two ends apart does not get it; one that rests on the middle (a
    mirrored end, a blend of unequal weights, the more precise of two ends that
    disagree) does. Scaling both ends' errors by the scatter instead (the Birge
    ratio) put the sweep's L_B pull RMS at 0.47 with 41 of 47 cases below 0.7
    (0.54 and 38 this way; 0.74 and 36 with the middle moved and no scatter);
    judging the blend against the scatter too gave 0.79 and three cases above
    1.5.
    """
    st = np.asarray(status).astype(str)
    e = np.asarray(ends, dtype=float).reshape(-1, 4)
    contact = np.asarray(contact, bool)
    # a frame doubted for another reason of its own (its top bands miss the
    # fixed clamp: upside down?) places no middle
    own_doubt_only = (st == "ok") | _ends_doubted(st)
    if view_doubt:
        own_doubt_only |= st == view_doubt
    both = contact & np.isfinite(e).all(axis=1) & own_doubt_only
    # frames at one angle are one measurement repeated (a camera that holds
    # still): one middle per angle, or their count would shrink the offset's error
    theta, group = np.unique(np.round(np.asarray(angles, float)[both], 9), return_inverse=True)
    if theta.size < HELIX_CENTRE_MIN_FRAMES:
        return status, cols, None
    n_g = np.bincount(group)
    d = np.bincount(group, 0.5 * (e[both, 0] + e[both, 2]) - L / 2) / n_g
    own = np.bincount(group, 0.25 * (e[both, 1] ** 2 + e[both, 3] ** 2)) / n_g
    c = float(np.median(d))
    spread2 = (1.4826 * float(np.median(np.abs(d - c)))) ** 2
    var_c = 0.5 * math.pi * max(spread2, float(np.median(own))) / theta.size
    # (and by more than one frame's own error of it: less moves no frame's ends
    # by their error)
    moved = abs(c) > max(HELIX_CENTRE_SIGMAS * math.sqrt(var_c), math.sqrt(np.median(own)))
    if not moved:
        c, var_c = 0.0, 0.0
    jitter = _excess_variance(d - c, own)
    if not moved and jitter == 0.0:
        return status, cols, None
    cols = {k: np.array(v, copy=True) for k, v in cols.items()}
    status = np.array(status, dtype=object)
    for i in np.flatnonzero(contact & np.isfinite(e[:, :2]).all(axis=1)):
        zt, zb, LB, var, own_status = ends_about(e[i], L, centre_mm=c,
                                                 centre_var=var_c + jitter)
        if not (LB > 0 and math.isfinite(var)):
            # (its numbers stay those about the clamps' middle, doubted)
            status[i] = _with_own_centring(
                str(status[i]), f"suspect: about the helix's middle its ends leave no helix "
                f"(L_B {LB:.2f} mm)", view_doubt)
            continue
        cols["L_B_mm"][i] = LB
        cols["L_B_err_mm"][i] = math.hypot(math.sqrt(var), scale * LB)
        cols["z_top_mm"][i], cols["z_bottom_mm"][i] = zt, zb
        status[i] = _with_own_centring(str(status[i]), own_status, view_doubt)
    record = {"offset_mm": c, "offset_err_mm": math.sqrt(var_c), "moved": bool(moved),
              "middle_scatter_mm": math.sqrt(jitter), "frames_with_both_ends": int(both.sum()),
              "angles_with_both_ends": int(theta.size)}
    if moved:
        record["note"] = (f"{int(both.sum())} frames with both helix ends measured put the "
                          f"helix's middle {c:+.2f} +- {math.sqrt(var_c):.2f} mm from the "
                          "clamps' middle (a clamp face found off its place, at its "
                          "shadow?): every frame's ends are combined about the helix's own")
    return status, cols, record


def _excess_variance(r, var):
    """The variance t >= 0 that residuals ``r`` have beyond their own variances
    ``var``, robustly: the median of r^2 / (var + t) is that of a chi-square
    variable of one degree of freedom (:data:`CHI2_1_MEDIAN`); 0 where they
    scatter no more than their variances say."""
    r2 = np.asarray(r, float) ** 2
    var = np.asarray(var, float)
    if not np.median(r2 / var) > CHI2_1_MEDIAN:
        return 0.0
    lo, hi = 0.0, float(np.max(r2)) / CHI2_1_MEDIAN
    for _ in range(60):
        t = 0.5 * (lo + hi)
        lo, hi = (t, hi) if np.median(r2 / (var + t)) > CHI2_1_MEDIAN else (lo, t)
    return 0.5 * (lo + hi)


def _ends_doubted(status):
    """(n,) bool: which statuses doubt the frame's helix ends (after another doubt
    too: "suspect: <doubt>; the helix ends disagree ...")."""
    return np.char.find(np.asarray(status).astype(str), ENDS_DISAGREE_MARK) >= 0


def _with_own_centring(status, own, view_doubt=None):
    """A frame's status with its own centring doubt replaced by ``own`` ("ok" or a
    doubt), the view's doubt before it kept (as measure_frame puts it first), and
    a frame doubted for another reason of its own left as it is."""
    if ENDS_DISAGREE_MARK in status:
        head = status[:status.find(ENDS_DISAGREE_MARK)].rstrip("; ")
    elif status == "ok" or (view_doubt and status == view_doubt):
        head = "" if status == "ok" else status
    else:
        return status
    if head in ("", "suspect:"):
        return own
    return head if own == "ok" else f"{head}; {own[len('suspect: '):]}"


def _mirrors_against_centring(status, mirrored, contact):
    """The frames' status with every ``ok`` frame in contact whose bottom end is
    the top end's mirror about L/2 (``mirrored``: measure_frame's
    ``bottom_mirrored``) made suspect, where most frames with both ends measured,
    and at least :data:`MIRROR_MIN_OFF` of them, put the helix off L/2; and that
    status (or None).

    The model's helix is centred between the clamps, and a mirrored end rests on
    that alone: where the frames that measure both ends refute it (a clamp face
    found at its cast shadow shifts every z), a frame that cannot test it would
    carry the same shift unseen, with the error bar of one end.
    """
    st = np.asarray(status).astype(str)
    both = contact & ~mirrored
    off = both & _ends_doubted(st)
    if not (2 * int(off.sum()) > int(both.sum()) and int(off.sum()) >= MIRROR_MIN_OFF):
        return status, None
    doubt = (f"suspect: the bottom end is the top end's mirror about L/2, but "
             f"{int(off.sum())} of {int(both.sum())} frames with both ends measured put "
             "the helix off L/2 (is a clamp face found the clamp's?)")
    lone = contact & mirrored & (st == "ok")
    return np.array([doubt if m else s for s, m in zip(status, lone)], dtype=object), doubt


def _bands_against_view(view, R_band_mm):
    """The first frame's straight bands (``R_band_mm``, measure's limb fits, per
    block, in its own normalised region) against the view's diameter (its own
    fits of the same edges, on the first frame): (their relative difference,
    the status for every frame otherwise ``ok`` where it exceeds the share the
    diameter check allows, else None). Two fits of one set of edges that
    disagree that much say the edge model does not describe them, whichever is
    nearer the truth (on the validation's tilted_ruler: the view 3.3 % narrow,
    the bands 3.3 % wide, the helix 7-9 % wide); on every fixture they agree
    within 3 %."""
    d_view = float(getattr(view, "diameter_px", math.nan) or math.nan)
    ppm = float(getattr(view, "px_per_mm", math.nan) or math.nan)
    share = 2 * R_band_mm * ppm / d_view - 1 if d_view > 0 else math.nan
    if not (math.isfinite(share) and abs(share) > SUSPECT_DIAMETER_SHARE):
        return share, None
    return share, (f"suspect: the first frame's straight bands are {abs(100 * share):.0f} % "
                   f"{'wider' if share > 0 else 'narrower'} than the view's fit of the same "
                   "edges (the edge model does not describe them)")


class _SlidingClamp:
    """Load mode: the sliding clamp's face tracked frame by frame as the frames are
    measured (:mod:`geomtrack.clamp_track`), each frame then measured at its own
    clamp distance; :meth:`result` gives (L_mm, contraction_mm, provenance).

    Without visible clamps there is no face to track: every frame is measured at
    the untwisted distance, both columns are NaN and the provenance says why.
    """

    def __init__(self, view, scene, n):
        self.view, self.scene = view, scene
        self.tracked = bool(getattr(view, "clamps_visible", False))
        self.rows = np.full(n, np.nan)
        # the camera's move found in each frame (px; NaN where the fixed clamp's
        # face was not found, and the first frame's rows were kept)
        self.shifts = np.full(n, np.nan)
        self.guess = float(view.zL_row_px)

    def at(self, i, image):
        """(view, scene) to measure frame ``i`` with, or (None, the reason)."""
        if not self.tracked:
            return self.view, self.scene
        from .clamp_track import face_row_in, held_at
        from .view import camera_move

        # the camera's own move since the first frame (the fixed face's), found
        # whether or not the sliding face is
        found = camera_move(image, self.view, self.scene)
        self.shifts[i] = found
        shift = found if math.isfinite(found) else 0.0
        row = face_row_in(image, self.view, self.scene, self.guess)
        if not math.isfinite(row):
            return None, "the sliding clamp's face was not found"
        self.guess = row
        t = math.radians(self.view.axis_tilt_deg)
        # the sliding face's row in the first frame's rows: where it meets the first
        # frame's axis, a picture moved by shift moved it by shift / (1 + tan^2 t)
        # (view.camera_move)
        row = row - shift / (1.0 + math.tan(t) ** 2)
        self.rows[i] = row
        L = (row - self.view.z0_row_px) / math.cos(t) / self.view.px_per_mm
        # the frame as a pair held at its tracked distance, the view's sliding
        # face where it was found (in the first frame's rows), then moved with the
        # camera, here, once (a NaN reference: the measurement does not look for
        # the face again)
        view = dataclasses.replace(self.view.with_turned_face(row).moved(shift),
                                   fixed_face_ref_px=math.nan)
        try:
            return view, held_at(self.scene, L)
        except GeomtrackError as exc:
            return None, f"the tracked clamp distance {L:.3f} mm: {exc}"

    def result(self, angles):
        if not self.tracked:
            nan = np.full(len(angles), np.nan)
            return nan, nan.copy(), {
                "tracked": False, "reason": "the clamps are not visible: the sliding "
                "clamp's face cannot be tracked; every frame measured at the untwisted "
                "clamp distance"}
        from .clamp_track import clamp_track_from_rows

        tr = clamp_track_from_rows(self.rows, self.view, self.scene, angles)
        return tr.L_mm, tr.contraction_mm, {
            "tracked": True, "L_ref_mm": tr.L_ref_mm, "reference": tr.reference,
            "n_found": int(np.isfinite(tr.L_mm).sum()),
            "how": "the sliding clamp's face near the previous frame's, with the view's "
                   "face model (geomtrack.clamp_track); L from the fixed clamp's face; "
                   "each frame measured at its tracked clamp distance"}


def _view_dict(view):
    """The view's fields as plain JSON values, for the result file (empty if unknown).

    Its calibration is left out: the result stores it already.
    """
    if not is_dataclass(view):
        return {}
    out = {}
    for key, value in asdict(view).items():
        if key == "calibration":
            continue
        if isinstance(value, (tuple, list)):
            value = [v.item() if isinstance(v, np.generic) else v for v in value]
        elif isinstance(value, np.generic):
            value = value.item()
        out[key] = value
    return out


#: A fall of L_B between frames larger than this (mm), beyond two combined
#: standard deviations, is reported (:func:`_order_warnings`).
ORDER_FLOOR_MM = 0.5


def _order_warnings(angles, contact, cols, ok):
    """Frames whose L_B falls as theta grows: frames out of order or wrong angles.

    After contact the model's bundle grows with the twist (l_B increases with
    theta), so a fall of L_B from one measured frame to the next in theta, larger
    than two combined standard deviations plus :data:`ORDER_FLOOR_MM`, means the
    frames are not at the angles the scene gives them (a frame shown at the wrong
    angle is measured with the wrong geometry, which also inflates its error: two,
    not three, standard deviations). Returns one message per run (naming the first
    such pair and the count), or none.
    """
    # frames without contact count as L_B = 0: losing the helix is a fall too
    m = ok & np.isfinite(cols["L_B_mm"])
    idx = np.flatnonzero(m)
    if idx.size < 2:
        return []
    idx = idx[np.argsort(angles[idx], kind="stable")]
    L = cols["L_B_mm"][idx]
    e = np.nan_to_num(cols["L_B_err_mm"][idx], nan=0.0)
    drop = L[:-1] - L[1:]
    bad = np.flatnonzero(drop > 2.0 * np.hypot(e[:-1], e[1:]) + ORDER_FLOOR_MM)
    if not bad.size:
        return []
    k = bad[0]
    i, j = idx[k], idx[k + 1]
    return [f"L_B falls from {L[k]:.2f} mm (frame {i}, theta {angles[i]:g} deg) to "
            f"{L[k + 1]:.2f} mm (frame {j}, theta {angles[j]:g} deg), and at "
            f"{bad.size} such step(s) in all: the bundle can only grow with the twist, "
            "so frames are out of order or their angles are wrong"]


def _theta_c(pipeline, angles, contact, cols, ok, scene):
    if not ok.any():
        return math.nan, math.nan, "none: no frame was measured"
    kwargs = {"L_B_err_mm": cols["L_B_err_mm"][ok], "scene": scene}
    if _accepts(pipeline.estimate_theta_c, "R_mm"):
        # the measured radius gives theta_c via eq. (thetac): alone when the steps
        # are coarse, weighted with the onset fit otherwise
        kwargs["R_mm"] = cols["R_mm"][ok]
        if _accepts(pipeline.estimate_theta_c, "R_err_mm"):
            kwargs["R_err_mm"] = cols["R_err_mm"][ok]
    try:
        tc, err, method = pipeline.estimate_theta_c(angles[ok], contact[ok],
                                                    cols["L_B_mm"][ok], **kwargs)
    except MeasureError as exc:  # the sequence does not show the onset
        return math.nan, math.nan, f"none: {exc}"
    return float(tc), float(err), str(method)


def _accepts(fn, name):
    try:
        return name in inspect.signature(fn).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        return False


def _radius_at(pipeline, angles, R_mm, mask):
    if not mask.any():
        return math.nan
    try:
        return float(pipeline.radius_at(angles[mask], R_mm[mask], at_deg=360.0))
    except MeasureError:  # no radius near 360 degrees
        return math.nan
