"""The one base class of every error that geomtrack raises on purpose.

A :class:`GeomtrackError` means bad input or a run that cannot go on (a scene
key out of range, an unreadable frame source, an output that would overwrite
an input), never a bug: the command line reports it in one line, without a
traceback. Each module's error derives from it and from :class:`ValueError`,
so code written against the older ``ValueError`` contract still catches it;
the two file errors of the writers derive from it and from the built-in file
error they are (:class:`OutputExistsError`, :class:`OutputFolderNotFoundError`).
"""

__all__ = ["GeomtrackError", "OutputExistsError", "OutputFolderNotFoundError"]


class GeomtrackError(Exception):
    """Base class of every error raised by geomtrack and geomtrack.model."""


class OutputExistsError(GeomtrackError, FileExistsError):
    """An output that exists (without ``force``), that appeared while it was being
    written, or that two outputs of one call share."""


class OutputFolderNotFoundError(GeomtrackError, FileNotFoundError):
    """The folder an output was to be written into does not exist."""
