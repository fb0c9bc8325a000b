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

Before any long work every verb also checks each output
(:func:`check_writable`): a folder where a file is expected, an existing
output without ``force``, an existing output this package did not write
(:func:`refuse_foreign`: ``force`` replaces only geomtrack's own files and
marked folders), and a folder where no file can be made (a probe file of the
writers' temporary name is created and removed there). :func:`refuse_inputs`
refuses an output that is, contains or lies inside one of the run's inputs,
``force`` or not. Temporaries are named ``.NAME.geomtrack-tmp-PID-XXXX`` and
get the mode the umask gives; those of processes that are gone are removed
by the next writer in that folder (:func:`clean_stale`). An error of the file
system while writing (a full disk) is one :class:`OutputError` naming the
output (:func:`write_errors`); HDF5 files are built in memory and written in
one go (:func:`hdf5_for_writing`), so a full disk cannot crash h5py.
"""

from __future__ import annotations

import fnmatch
import glob
import json
import os
import re
import shutil
import tempfile
import time
from contextlib import ExitStack, contextmanager, suppress
from pathlib import Path

from .errors import GeomtrackError, OutputExistsError, OutputFolderNotFoundError

__all__ = ["OutputError", "refuse_existing", "commit", "atomic_path", "atomic_paths",
           "atomic_folder", "ensure_parent", "output_format", "FORMATS", "CSV_ONLY",
           "TMP_TAG",
           "temp_name", "clean_stale", "check_writable", "check_folder_writable",
           "refuse_inputs", "is_geomtrack_file", "refuse_foreign", "mark_folder",
           "folder_is_ours", "write_errors", "hdf5_for_writing", "MARKER"]

#: What every temporary name of the package carries: ``.NAME.geomtrack-tmp-PID-XXXX``.
TMP_TAG = ".geomtrack-tmp-"
_TMP_RE = re.compile(r"^\..*\.geomtrack-tmp-(\d+)-[A-Za-z0-9_]+$")
# A stale temporary of this very PID is one from an earlier process that had it.
_STARTED = time.time()

#: Output format by file extension (lower case, with the dot): the one convention.
FORMATS = {".h5": "h5", ".hdf5": "h5", ".csv": "csv"}
#: The ``formats`` of :func:`output_format` for the outputs that are CSV only
#: (rods tables, torque records): any other name, ``rods.h5`` included, is refused
#: rather than given CSV text under it.
CSV_ONLY = {".csv": "csv"}


class OutputError(GeomtrackError, ValueError):
    """An output path that cannot be written: wrong extension, folder not creatable."""


def _umask():
    # read where the kernel says it (Linux), so that no other thread ever sees the
    # umask set to 0 for the instant os.umask needs to read it
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temp_name(path):
    """The prefix of the temporary names beside ``path``: ``.NAME.geomtrack-tmp-PID-``.

    A random part follows it (``tempfile``); :func:`clean_stale` recognises the
    whole name and the PID of the process that made it.
    """
    return f".{Path(path).name}{TMP_TAG}{os.getpid()}-"


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # another user's process: alive
        return True
    except OSError:
        return False
    return True


def clean_stale(folder):
    """Remove the package's temporaries in ``folder`` left by processes that are gone.

    A temporary (file or folder named ``.NAME.geomtrack-tmp-PID-XXXX``) is
    stale when no process has that PID any more, or when the PID is this
    process's but the temporary is older than this process (an earlier process
    had the same PID). Temporaries of other live processes are left alone (a
    run writing there now). Errors while removing are ignored: a stale
    temporary that cannot be removed does no harm.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    removed : list of pathlib.Path
    """
    folder = Path(folder)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    me = os.getpid()
    for entry in entries:
        m = _TMP_RE.match(entry.name)
        if not m:
            continue
        pid = int(m.group(1))
        try:
            mtime = entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if pid == me:
            stale = mtime < _STARTED - 1.0
        else:
            stale = not _pid_alive(pid)
        if not stale:
            continue
        target = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(target)
            else:
                target.unlink()
            removed.append(target)
        except OSError:
            pass
    return removed


def _reason(exc):
    if isinstance(exc, OSError) and exc.errno is not None:
        return exc.strerror or os.strerror(exc.errno)
    return str(exc) or type(exc).__name__


def check_folder_writable(folder, *, what):
    """Create and remove a probe file of the writers' temporary name in ``folder``.

    Parameters
    ----------
    folder : path-like
        An existing folder.
    what : str
        The output named in the error message.

    Raises
    ------
    OutputError
        The probe cannot be created (read-only file system, no permission, full
        disk); the message names the output, the folder and why.
    """
    folder = Path(folder)
    clean_stale(folder)
    try:
        fd, probe = tempfile.mkstemp(prefix=temp_name(what), dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {what}: the folder {folder} is not writable "
                          f"({_reason(exc)})") from None
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write {what}: a file in {folder} cannot be removed "
                          f"({_reason(exc)})") from None


def check_writable(path, *, force=False, folder=False):
    """Refuse, before any work, an output that could not be written at the end.

    Parameters
    ----------
    path : path-like
        The output file (or, with ``folder``, folder). Its parent folder must
        exist (:func:`ensure_parent`).
    force : bool, keyword-only
        An existing output may be replaced, if this package wrote it
        (:func:`refuse_foreign`).
    folder : bool, keyword-only
        The output is a folder (a report), not a file.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``force`` is false.
    FileNotFoundError
        The parent folder does not exist.
    OutputError
        A file output is an existing folder (or a folder output a file); the
        existing output was not written by this package; the parent folder is
        not writable. Each message names the path.
    """
    path = Path(path)
    parent = path.absolute().parent
    if path.is_dir() and not path.is_symlink() and not folder:
        raise OutputError(f"{path} is a folder: expected a file name for this output")
    if folder and path.exists() and not path.is_dir():
        raise OutputError(f"{path} is a file: expected a folder for this output")
    refuse_existing(path, force=force)
    if not parent.is_dir():
        raise OutputFolderNotFoundError(f"cannot write {path}: the folder {parent} does not exist")
    if path.exists() or path.is_symlink():
        refuse_foreign(path)
    check_folder_writable(parent, what=path)


# --- inputs and outputs must not overlap ------------------------------------------
_GLOB_CHARS = re.compile(r"[*?\[]")


def _input_paths(spec):
    """The real paths an input names: ``file.h5:/dataset`` -> the file, a glob -> its files."""
    text = os.fspath(spec)
    if not os.path.exists(text):
        m = re.match(r"^(.*\.(?:h5|hdf5|he5|nc))(:/.*)?$", text, re.IGNORECASE) or \
            re.match(r"^(.+?):/.*$", text)
        if m and os.path.exists(m.group(1)):
            text = m.group(1)
        elif _GLOB_CHARS.search(text):
            return [Path(os.path.realpath(p)) for p in glob.glob(text)], text
    return [Path(os.path.realpath(text))], None


def _inside(a, b):
    """Whether path ``a`` is ``b`` or lies inside the folder ``b`` (both real, absolute)."""
    return a == b or b in a.parents


def refuse_inputs(outputs, inputs):
    """Refuse outputs that are, contain or lie inside an input, before any work.

    Compared as real paths (symbolic links and ``..`` resolved); an input
    ``file.h5:/dataset`` is its file, a glob every file it matches (and an
    output it would match). Applies with or without ``--force``.

    Parameters
    ----------
    outputs : iterable of (str, path-like or None)
        ``(option, path)`` of every output (sidecars included); None is skipped.
    inputs : iterable of (str, path-like or None)
        ``(name, path)`` of every input the run reads; None is skipped.

    Raises
    ------
    OutputError
        One line naming the output, the input and how they overlap.
    """
    ins = []
    for name, spec in inputs:
        if spec is None:
            continue
        paths, pattern = _input_paths(spec)
        ins.append((name, spec, paths, pattern))
    for opt, out in outputs:
        if out is None:
            continue
        real = Path(os.path.realpath(os.fspath(out)))
        for name, spec, paths, pattern in ins:
            for p in paths:
                if real == p:
                    how = "is"
                elif _inside(p, real):
                    how = "contains"
                elif _inside(real, p):
                    how = "lies inside"
                else:
                    continue
                raise OutputError(f"{opt} {out} {how} the input {name} {spec}: "
                                  "choose an output outside the inputs (not replaced, "
                                  "even with --force)")
            if pattern is not None and fnmatch.fnmatch(str(real),
                                                       os.path.realpath(pattern)):
                raise OutputError(f"{opt} {out} matches the input {name} {spec}: "
                                  "choose an output outside the inputs")


# --- what --force may replace -------------------------------------------------------
#: The file naming a folder as written by this package, and by which writer.
MARKER = ".geomtrack-folder"


def mark_folder(folder, kind, names):
    """Write the marker of a folder this package wrote: its kind and the names it holds.

    Parameters
    ----------
    folder : path-like
    kind : str
        ``"report"``, ``"demo"``...
    names : iterable of str
        Every entry the writer put in the folder (the marker excepted).
    """
    from .tables import to_json   # the package's one JSON encoder (tables imports this module)

    text = to_json({"written_by": "geomtrack", "kind": kind, "names": sorted(set(names))},
                   indent=1) + "\n"
    (Path(folder) / MARKER).write_text(text, encoding="utf-8")


def folder_is_ours(folder, kind=None):
    """Why a folder may not be replaced, or None when this package wrote all of it.

    A folder is this package's when it holds the marker (:func:`mark_folder`)
    of the expected ``kind`` and nothing but the entries the marker lists
    (and the package's own temporaries); an empty folder passes too (nothing
    in it can be lost).
    """
    folder = Path(folder)
    try:
        here = {e.name for e in os.scandir(folder)}
    except OSError as exc:
        return f"it cannot be listed ({_reason(exc)})"
    if not any(not _TMP_RE.match(n) for n in here):
        return None      # an empty folder: nothing in it to lose
    try:
        meta = json.loads((folder / MARKER).read_text(encoding="utf-8"))
        listed = set(meta["names"])
        found_kind = meta.get("kind")
    except (OSError, ValueError, KeyError, TypeError):
        return f"it was not written by geomtrack (no readable {MARKER} in it)"
    if kind is not None and found_kind != kind:
        return f"it is a geomtrack {found_kind} folder, not a {kind} folder"
    extra = sorted(n for n in here - listed - {MARKER} if not _TMP_RE.match(n))
    if extra:
        shown = ", ".join(extra[:3]) + (", ..." if len(extra) > 3 else "")
        return f"it holds files geomtrack did not write ({shown})"
    return None


def is_geomtrack_file(path):
    """Whether ``path`` is a file this package wrote, by its content.

    HDF5 (``.h5``, ``.hdf5``): a root attribute ``geomtrack_version`` (every
    HDF5 writer of the package sets it) or a ``format`` starting with
    ``geomtrack``. TIFF (``.tif``, ``.tiff``): a Software tag starting with
    ``geomtrack`` on its first page (rendered stacks). CSV: a JSON sidecar
    beside it (``NAME.json``) whose ``columns`` are the CSV's header, or a
    first line starting with ``# geomtrack`` (tables of earlier versions). JSON: an object with a ``columns`` list whose CSV
    (``NAME.csv``) is missing or has that header.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        return False
    if suffix in (".h5", ".hdf5"):
        try:
            import h5py

            with h5py.File(path, "r") as f:
                if "geomtrack_version" in f.attrs:
                    return True
                fmt = f.attrs.get("format", "")
                fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
                return fmt.startswith("geomtrack")
        except Exception:      # not HDF5, damaged: not ours
            return False
    if suffix in (".tif", ".tiff"):
        try:
            import tifffile

            with tifffile.TiffFile(path) as tf:
                tag = tf.pages[0].tags.get("Software")
                return tag is not None and str(tag.value).startswith("geomtrack")
        except Exception:      # not TIFF, damaged: not ours
            return False
    if suffix == ".csv":
        try:
            with open(path, encoding="utf-8") as fh:
                first = fh.readline()
        except (OSError, UnicodeDecodeError):
            return False
        if first.startswith("# geomtrack"):
            return True
        cols = _sidecar_columns(path.with_suffix(".json"))
        return cols is not None and first.rstrip("\r\n").split(",") == cols
    if suffix == ".json":
        cols = _sidecar_columns(path)
        if cols is None:
            return False
        csv = path.with_suffix(".csv")
        if not csv.exists():
            return True
        try:
            with open(csv, encoding="utf-8") as fh:
                return fh.readline().rstrip("\r\n").split(",") == cols
        except (OSError, UnicodeDecodeError):
            return False
    try:  # any other table of earlier versions started with '# geomtrack'
        with open(path, encoding="utf-8") as fh:
            return fh.readline().startswith("# geomtrack")
    except (OSError, UnicodeDecodeError):
        return False


def _sidecar_columns(path):
    """The ``columns`` a table sidecar lists, or None: a tolerant peek that decides
    whether a file is ours (it must never raise on a stranger's file), not a
    reading of its metadata, which is :func:`geomtrack.tables.read_table`'s."""
    try:
        meta = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    cols = meta.get("columns") if isinstance(meta, dict) else None
    return [str(c) for c in cols] if isinstance(cols, list) else None


def refuse_foreign(path, *, kind=None):
    """Refuse to replace an existing output that this package did not write.

    ``--force`` replaces only a geomtrack output: a folder by its marker and
    contents (:func:`folder_is_ours`), a file by its content
    (:func:`is_geomtrack_file`). A missing ``path`` passes.

    Raises
    ------
    OutputError
        The message names the path and why it is kept.
    """
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return
    if path.is_dir():
        why = folder_is_ours(path, kind)
        if why is not None:
            raise OutputError(f"{path} is not replaced, even with --force: {why}; "
                              "choose another output or remove it yourself")
        return
    if not is_geomtrack_file(path):
        raise OutputError(f"{path} is not replaced, even with --force: it is not a file "
                          "geomtrack wrote; choose another output or remove it yourself")


@contextmanager
def write_errors(path, *, hdf5=False):
    """Turn an error of the file system while writing ``path`` into one OutputError.

    A full disk, a quota, a read-only file system: ``OSError`` (and, for HDF5,
    the ``RuntimeError`` h5py raises when it cannot flush or close a file)
    becomes :class:`OutputError` naming the path; FileExistsError and
    FileNotFoundError pass unchanged (they already name it).
    """
    try:
        yield
    except (FileExistsError, FileNotFoundError, OutputError):
        raise
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}; the previous file, if "
                          "any, is left as it was") from None
    except RuntimeError as exc:
        if not hdf5:
            raise
        raise OutputError(f"cannot write {path}: {_reason(exc)}; the previous file, if "
                          "any, is left as it was") from None


@contextmanager
def hdf5_for_writing(path):
    """An h5py file built in memory, written to ``path`` in one go when the block ends.

    HDF5 on a full disk fails while flushing its caches, then again while
    releasing every object, and can end in a segmentation fault; built in
    memory, the file reaches the disk with one plain write, whose failure is
    an ordinary ``OSError`` (then turned into one line by :func:`write_errors`).
    Outputs of the package are tables, small enough for memory.

    Yields
    ------
    f : h5py.File
        Open for writing; nothing reaches ``path`` if the block raises.
    """
    import io

    import h5py

    buf = io.BytesIO()
    f = h5py.File(buf, "w")
    try:
        yield f
    except BaseException:
        try:
            f.close()
        except Exception:     # the block's own error is the one to report
            pass
        raise
    f.close()
    with open(path, "wb") as fh:
        fh.write(buf.getbuffer())
        fh.flush()
        os.fsync(fh.fileno())


def refuse_existing(path, *, force):
    """Raise FileExistsError naming ``path`` if it exists and ``force`` is false."""
    path = Path(path)
    if not force and (path.exists() or path.is_symlink()):
        raise OutputExistsError(f"{path} exists: use --force to overwrite it "
                                "(force=True in Python)")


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
        raise OutputExistsError(f"{path} exists: use --force to overwrite it "
                                "(force=True in Python)") from None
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
    if path.is_dir() and not path.is_symlink():
        raise OutputError(f"{path} is a folder: expected a file name for this output")
    folder = path.parent
    if not folder.is_dir():
        raise OutputFolderNotFoundError(f"folder {folder} of {path} does not exist")
    clean_stale(folder)
    fd, tmp = tempfile.mkstemp(prefix=temp_name(path), dir=folder)
    os.close(fd)
    try:
        # mkstemp makes the file private (0600); give it the mode open() would.
        os.chmod(tmp, 0o666 & ~_umask())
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
        raise OutputFolderNotFoundError(f"folder {parent} of {path} does not exist")
    clean_stale(parent)
    tmp = Path(tempfile.mkdtemp(prefix=temp_name(path), dir=parent))
    try:
        yield tmp
        # mkdtemp makes the folder private; give it the permissions mkdir would.
        os.chmod(tmp, 0o777 & ~_umask())
        if path.exists() or path.is_symlink():
            if not force:
                raise OutputExistsError(f"{path} appeared while it was being written: "
                                      "not replaced (use --force, force=True)")
            old = Path(tempfile.mkdtemp(prefix=temp_name(path), dir=parent))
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
    missing = [p for p in [parent, *parent.parents] if not p.exists()]
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder {parent} for {path}: "
                          f"{exc.strerror or exc}") from None
    if _MADE:
        _MADE[-1].extend(missing)
    return path


#: The folders :func:`ensure_parent` created inside each open
#: :func:`removed_if_failed` block (innermost last).
_MADE = []


@contextmanager
def removed_if_failed():
    """A block whose failure (any exception, Ctrl-C too) takes away the folders
    :func:`ensure_parent` made in it, where they are still empty: a verb that
    stopped leaves nothing on disk, not even the folders it made room in.
    Folders that were there, or that hold anything, stay."""
    _MADE.append([])
    try:
        yield
    except BaseException:
        # deepest first: a parent after its children
        for folder in sorted(set(_MADE[-1]), key=lambda p: len(p.parts), reverse=True):
            with suppress(OSError):
                folder.rmdir()          # only an empty folder
        raise
    finally:
        _MADE.pop()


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
