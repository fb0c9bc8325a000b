"""Write output files and folders so that they are never seen half-written.

Every writer of the package (results, model curves, rod tables, report and
frame folders) writes to a temporary file or folder beside the target and
moves it into place with one rename at the end, so a crash or a full disk
leaves either the old output or none, never a torn one; without ``force`` an
existing output is refused, also one that appeared while it was being written.

The file writers themselves create no folder: a missing folder is an error
naming it. Every command-line verb calls :func:`ensure_parent` on each output
before any work, so all verbs create missing output folders the same way (and
:func:`geomtrack.report.write_report`, which builds a whole folder, calls it
too).
:func:`output_format` picks a file's format from its extension, the one
convention for every output.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import ExitStack, contextmanager
from pathlib import Path

from .errors import GeomtrackError

__all__ = ["OutputError", "refuse_existing", "commit", "atomic_path", "atomic_paths",
           "atomic_folder", "ensure_parent", "output_format", "FORMATS"]

#: Output format by file extension (lower case, with the dot): the one convention.
FORMATS = {".h5": "h5", ".hdf5": "h5", ".csv": "csv"}


class OutputError(GeomtrackError, ValueError):
    """An output path that cannot be written: wrong extension, folder not creatable."""


def refuse_existing(path, *, force):
    """Raise FileExistsError naming ``path`` if it exists and ``force`` is false."""
    path = Path(path)
    if not force and (path.exists() or path.is_symlink()):
        raise FileExistsError(f"{path} exists: use --force (force=True) to overwrite it")


def commit(tmp, path, *, force):
    """Move the finished temporary file ``tmp`` to ``path``.

    With ``force`` an existing file is replaced (``os.replace``, atomic);
    without it a hard link is made, which fails rather than replace a file
    that appeared in the meantime.
    """
    path = Path(path)
    if force:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise FileExistsError(f"{path} exists: use --force (force=True) to overwrite it") \
            from None
    except OSError:  # a file system without hard links
        refuse_existing(path, force=False)
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextmanager
def atomic_path(path, *, force=False, move=True):
    """A temporary path beside ``path``, moved into place when the block succeeds.

    Parameters
    ----------
    path : path-like
        The file to write; its folder must exist.
    force : bool
        Replace an existing file; without it an existing file is refused
        before anything is written.
    move : bool
        Move the file into place when the block ends. ``False`` leaves that to
        the caller (:func:`commit`), for outputs that must all be complete
        before any of them replaces its old version.

    Yields
    ------
    tmp : str
        Write the whole file there. On an exception it is removed and ``path``
        is left as it was.
    """
    path = Path(path)
    refuse_existing(path, force=force)
    folder = path.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"folder {folder} of {path} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        yield tmp
        if move:
            commit(tmp, path, force=force)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


@contextmanager
def atomic_paths(paths, *, force=False):
    """Temporary paths beside several files, all moved into place together.

    Every existing target is refused (without ``force``) before anything is
    written, and none is moved until the block has written them all, so a
    failure leaves every old file as it was (a table and its JSON sidecar, an
    HDF5 result and its CSV).

    Parameters
    ----------
    paths : sequence of path-like
        The files to write, all distinct; their folders must exist.
    force : bool
        Replace existing files.

    Yields
    ------
    tmps : list of str
        One temporary path per target, in the order of ``paths``.
    """
    paths = [Path(p) for p in paths]
    seen = {}
    for p in paths:
        key = os.path.abspath(p)
        if key in seen:
            raise OutputError(f"two outputs are the same file {p}")
        seen[key] = p
    for p in paths:
        refuse_existing(p, force=force)
    with ExitStack() as stack:
        tmps = [stack.enter_context(atomic_path(p, force=force, move=False)) for p in paths]
        yield tmps
        for tmp, p in zip(tmps, paths):
            commit(tmp, p, force=force)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_folder(path, *, force=False):
    """A temporary folder beside ``path``, renamed to ``path`` when the block succeeds.

    Parameters
    ----------
    path : path-like
        The folder to write; its parent folder must exist.
    force : bool
        Replace an existing ``path`` (folder or file); without it an existing
        one is refused before anything is written, and one that appeared while
        the block ran is left alone (FileExistsError).

    Yields
    ------
    tmp : pathlib.Path
        An empty folder on the same file system as ``path``: write everything
        there. On an exception it is removed and ``path`` is left as it was.

    Notes
    -----
    The new folder replaces the old one with one rename; with ``force`` the
    old one is first moved aside (one more rename) and deleted after, so a
    reader sees the old folder or the new one, and for an instant none.
    """
    path = Path(path)
    refuse_existing(path, force=force)
    parent = path.absolute().parent
    if not parent.is_dir():
        raise FileNotFoundError(f"folder {parent} of {path} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    try:
        yield tmp
        # mkdtemp makes the folder private; give it the permissions mkdir would.
        os.chmod(tmp, 0o777 & ~_umask())
        if path.exists() or path.is_symlink():
            if not force:
                raise FileExistsError(f"{path} appeared while it was being written: "
                                      "not replaced (use --force, force=True)")
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
            os.replace(path, old / "previous")
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def ensure_parent(path):
    """Create the folder that will hold ``path`` (and its parents) if it is missing.

    The one way every command-line verb makes room for its outputs, called
    before any long work so that a folder that cannot be made fails early.

    Parameters
    ----------
    path : path-like
        An output file or folder; only its parent is created.

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    OutputError
        The folder cannot be created (a file is in the way, no permission); the
        message names it.
    """
    path = Path(path)
    parent = path.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder {parent} for {path}: "
                          f"{exc.strerror or exc}") from None
    return path


def output_format(path, *, formats=None, what="output"):
    """The format of an output file, from its extension.

    Parameters
    ----------
    path : path-like
    formats : dict of str to str, optional
        Extension (lower case, with the dot) to format name; default
        :data:`FORMATS` (``.h5``/``.hdf5`` -> ``"h5"``, ``.csv`` -> ``"csv"``).
    what : str
        How the path is named in the error message (``"--out"``...).

    Returns
    -------
    fmt : str

    Raises
    ------
    OutputError
        Any other extension; the message names the path and the extensions
        expected.
    """
    formats = FORMATS if formats is None else formats
    suffix = Path(path).suffix.lower()
    if suffix not in formats:
        names = sorted(formats)
        expected = ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]
        raise OutputError(f"{what} {str(path)!r}: expected a file name ending in "
                          f"{expected}")
    return formats[suffix]
