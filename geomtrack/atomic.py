"""Write output files so that they are never seen half-written.

Every writer of the package (results, model curves, rod tables) writes to a
temporary file in the target's own folder and moves it into place at the end,
so a crash or a full disk leaves either the old file or none, never a torn
one; without ``force`` an existing file is refused, also one that appeared
while the file was being written.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["refuse_existing", "commit", "atomic_path"]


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
