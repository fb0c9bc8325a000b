"""The one base class of every error that geomtrack raises on purpose.

A :class:`GeomtrackError` means bad input or a run that cannot go on (a scene
key out of range, an unreadable frame source, an output that would overwrite
an input), never a bug: the command line reports it in one line, without a
traceback. Each module's error derives from it and from :class:`ValueError`,
so code written against the older ``ValueError`` contract still catches it;
the two file errors of the writers derive from it and from the built-in file
error they are (:class:`OutputExistsError`, :class:`OutputFolderNotFoundError`).
"""

import numbers

__all__ = ["GeomtrackError", "OutputExistsError", "OutputFolderNotFoundError",
           "wrong_type", "check_real"]


class GeomtrackError(Exception):
    """Base class of every error raised by geomtrack and geomtrack.model."""


class OutputExistsError(GeomtrackError, FileExistsError):
    """An output that exists (without ``force``), that appeared while it was being
    written, or that two outputs of one call share."""


class OutputFolderNotFoundError(GeomtrackError, FileNotFoundError):
    """The folder an output was to be written into does not exist."""


def wrong_type(name, value, expected):
    """The TypeError for an argument of the wrong type, naming it and what was expected.

    A wrong type is a programming mistake, not bad input: a TypeError, never a
    :class:`GeomtrackError` (which the command line reports as the user's).
    """
    return TypeError(f"{name} is a {type(value).__name__}: expected {expected}")


def check_real(name, value, expected="a number"):
    """``value`` if it is a real number (an int, a float, a numpy scalar or a 0-d
    array of them), else :func:`wrong_type`: a str, bytes, None or a bool is refused."""
    import numpy as np

    if isinstance(value, (bool, np.bool_)):
        raise wrong_type(name, value, expected)
    if isinstance(value, numbers.Real):
        return value
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return value
    raise wrong_type(name, value, expected)
