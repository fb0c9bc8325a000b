"""Ctrl-C that is not lost.

Python raises KeyboardInterrupt wherever the main thread is when SIGINT
arrives. Inside a weak reference's callback run by the garbage collector (h5py
keeps its objects in a ``WeakValueDictionary``) the exception is printed as
"Exception ignored in ..." and dropped, and the work goes on: ``geomtrack
render`` interrupted 3 s into an 80-frame HDF5 stack wrote all 80 frames and
exited 0. The command line's handler (:func:`install`) remembers the signal
as well as raising, and the loops over frames call :func:`check`, which raises
again where the first one was swallowed. Without the handler (geomtrack used as
a library) :func:`check` does nothing.
"""

from __future__ import annotations

import signal
import sys
import threading

__all__ = ["install", "check"]

_seen = threading.Event()


def _on_sigint(signum, frame):
    _seen.set()
    raise KeyboardInterrupt


def _unraisable(hook):
    def quiet(unraisable):
        # the swallowed Ctrl-C is raised again by check(): not a traceback too
        if not (_seen.is_set() and issubclass(unraisable.exc_type, KeyboardInterrupt)):
            hook(unraisable)
    quiet.wrapped = hook
    return quiet


def install():
    """Handle SIGINT in this process: raise KeyboardInterrupt and remember it
    (and print no "Exception ignored" traceback for one that was swallowed).

    Only from the main thread (Python delivers signals there), and only where
    SIGINT has Python's own handler: a shell starts a background job with it
    ignored, and it stays so.
    """
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        _seen.clear()
        signal.signal(signal.SIGINT, _on_sigint)
        if not hasattr(sys.unraisablehook, "wrapped"):
            sys.unraisablehook = _unraisable(sys.unraisablehook)


def check():
    """Raise KeyboardInterrupt if SIGINT arrived since :func:`install`."""
    if _seen.is_set():
        raise KeyboardInterrupt
