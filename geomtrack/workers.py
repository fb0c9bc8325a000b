"""How many processes measure a run, and workers that never outlive their parent.

``workers`` counts the processes that measure frames: the run's own process
and ``workers - 1`` worker processes (:func:`geomtrack.run.measure_sequence`).
``workers="auto"`` (the default of ``geomtrack measure`` and ``geomtrack
demo``) resolves to one per usable CPU, but at most one per
:data:`PIXELS_PER_WORKER` pixels of frames in the sequence (frames x height x
width), and 1 (no worker process) when that leaves fewer than two.

The reasons, measured on this project's 2-core machine with 9.6-megapixel
frames (``scripts/bench_measure.py``, rounds run while the CPUs were
otherwise idle): a worker process needs about two seconds of CPU before it
measures (spawning Python, the imports of NumPy, SciPy, OpenCV and
geomtrack, its first frame's first-use work), and one process alone already
uses 1.4 (HDF5 stack) to 1.6 (PNG files) CPUs, its reader thread decoding
the next frame while one is measured. So a second process gains little: 2
processes measured 0.94 times the frames per second of 1 over 32 frames of
an HDF5 stack and 1.31 times over 96, and 1.03 times over 96 PNG files (the
break-even: about 37 such frames from HDF5, 85 from PNG files). More
processes than CPUs would only compete for them, and each holds its own
frames and buffers (a few hundred megabytes for such frames). Hence one
process per 450 megapixels at most: 2 from 900 megapixels, 94 frames of 9.6
megapixels, where 2 were never measured slower than 1. The usable CPUs are
those this process may run on (``os.sched_getaffinity``, else
``os.cpu_count()``).

A worker ends when its parent does, even after ``kill -9`` of the parent
(which runs no clean-up): on Linux the kernel sends it SIGKILL when the
parent dies (``prctl(PR_SET_PDEATHSIG)``); elsewhere a thread in the worker
polls its parent's process id. With the workers gone, multiprocessing's
resource tracker sees its pipe close and exits too.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

from .errors import GeomtrackError

__all__ = ["PIXELS_PER_WORKER", "WorkersError", "usable_cpus", "resolve_workers",
           "die_with_parent", "unguarded_script"]

#: One measuring process for every this many pixels of frames at most
#: (``workers="auto"``): 450 megapixels, 47 frames of 9.6 megapixels.
PIXELS_PER_WORKER = 450_000_000

class WorkersError(GeomtrackError, ValueError):
    """A worker count that is neither ``"auto"`` nor a whole number >= 1."""


#: linux/prctl.h
_PR_SET_PDEATHSIG = 1
#: How often the fallback thread looks for its parent, seconds.
_POLL_S = 0.5


def usable_cpus():
    """The number of CPUs this process may run on (at least 1).

    Returns
    -------
    n : int
        ``len(os.sched_getaffinity(0))`` where it exists (a container or
        ``taskset`` may allow fewer than the machine has), else
        ``os.cpu_count()``.
    """
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return max(1, int(n))


def resolve_workers(workers, *, n_frames, frame_pixels, cpus=None):
    """The number of processes that measure a run (the run's own included).

    Parameters
    ----------
    workers : int or "auto"
        A whole number >= 1 is returned as is; ``"auto"`` follows the rule of
        the module's description.
    n_frames : int, keyword-only
        Frames in the sequence.
    frame_pixels : int, keyword-only
        Pixels in one frame (height x width).
    cpus : int, optional, keyword-only
        Usable CPUs; default :func:`usable_cpus`.

    Returns
    -------
    workers : int
        >= 1; 1 means measure in this process alone, N that it starts N - 1
        worker processes.

    Raises
    ------
    WorkersError
        ``workers`` is neither ``"auto"`` nor a whole number >= 1 (a
        :class:`~geomtrack.errors.GeomtrackError` and a ValueError).
    """
    if isinstance(workers, str) and workers.strip().lower() == "auto":
        cpus = usable_cpus() if cpus is None else int(cpus)
        n = min(cpus, int(n_frames) * int(frame_pixels) // PIXELS_PER_WORKER)
        return n if n >= 2 else 1
    if isinstance(workers, bool) or not _is_int(workers) or workers < 1:
        raise WorkersError(f"workers = {workers!r}: expected \"auto\" or a whole number >= 1")
    return int(workers)


def _is_int(value):
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a dependency
        return isinstance(value, int)
    return isinstance(value, (int, np.integer))


def _prctl_pdeathsig(sig):
    """Ask the kernel to send ``sig`` to this process when its parent dies; True if armed."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _poll_parent(parent_pid):
    while True:
        time.sleep(_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)


def die_with_parent(parent_pid):
    """Make this (worker) process end as soon as process ``parent_pid`` ends.

    Parameters
    ----------
    parent_pid : int
        The parent's ``os.getpid()``, taken in the parent (a worker whose
        parent is already gone sees another ``os.getppid()``).

    Returns
    -------
    how : str
        ``"prctl"`` (the kernel's parent-death signal) or ``"poll"`` (a daemon
        thread that checks ``os.getppid()`` every 0.5 s).

    Notes
    -----
    The parent-death signal is SIGKILL: a worker holds nothing that needs
    cleaning (it only reads frames), and a library's own SIGTERM handler could
    otherwise keep it alive.
    """
    how = "prctl" if _prctl_pdeathsig(signal.SIGKILL) else "poll"
    if os.getppid() != parent_pid:
        # the parent died before the signal was armed: nobody would send it
        os._exit(1)
    if how == "poll":
        threading.Thread(target=_poll_parent, args=(parent_pid,), daemon=True,
                         name="geomtrack-parent-watch").start()
    return how


def unguarded_script():
    """Where a script's top-level code, outside ``if __name__ == "__main__":``,
    calls: (path, line), or None. A worker process is started by importing the
    main module again ("spawn"): such a call would start a run of its own there,
    and the worker die in multiprocessing's bootstrapping error, which the parent
    sees only as a dead worker ("out of memory? a crash in a library?")."""
    import ast

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if path is None or getattr(main, "__spec__", None) is not None:
        return None          # interactive, -c, or python -m
    frame = sys._getframe(1)     # (from the caller up)
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is vars(main)):
        frame = frame.f_back
    if frame is None:
        return None
    line = frame.f_lineno
    try:
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), filename=path)
    except (OSError, SyntaxError, ValueError):
        return None
    for node in tree.body:
        if (isinstance(node, ast.If) and node.lineno <= line <= node.end_lineno
                and "__name__" in ast.unparse(node.test)
                and "__main__" in ast.unparse(node.test)):
            return None      # the guard: a spawned worker's __name__ is "__mp_main__"
    return path, line
