"""Plain CSV tables with a JSON sidecar, and the package's one JSON encoder.

Every CSV that geomtrack writes (measurement results, model curves, rod
tables, the report's tables) is plain: one header row of column names, then
one row per record, so ``pandas.read_csv(path)`` and
``numpy.genfromtxt(path, names=True, delimiter=",")`` read it with no options.
What is not a column -- the sequence values (theta_c, the scale...), the
units, the provenance -- goes to a JSON sidecar beside it, ``table.json`` for
``table.csv`` (:func:`sidecar_path`).

To stay readable without options, a text cell holds no comma, quote, ``#`` or
line break: they are replaced (``;``, ``'``, space, space) and, when the table
has a sidecar, the original texts are kept there (``text_cells``) and
restored by :func:`read_table`. Numbers are written with ``repr`` (they read
back bit for bit); NaN as an empty field unless asked otherwise.

:func:`to_json` is the one JSON encoder of the package: NaN and infinities
become ``null`` (strict JSON), numpy values, paths, sets and dataclasses are
converted.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import asdict, is_dataclass
from pathlib import Path

import numpy as np

from .atomic import CSV_ONLY, atomic_paths, check_writable, output_format, write_errors
from .errors import GeomtrackError

__all__ = ["TableError", "json_safe", "to_json", "sidecar_path", "write_table",
           "write_table_to", "table_text", "read_table", "read_text", "format_cell"]

_HEADER_KEYS = ("columns", "units", "text_cells")


class TableError(GeomtrackError, ValueError):
    """A table file that cannot be read as a geomtrack table."""


# --- JSON ---------------------------------------------------------------------
def json_safe(obj):
    """``obj`` as plain JSON values: NaN and infinities become None.

    Dicts (keys made str), lists, tuples, sets (sorted), numpy scalars and
    arrays, paths and dataclasses are converted recursively; anything else
    becomes its ``str``.
    """
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return sorted(json_safe(v) for v in obj)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, str) or obj is None:
        return obj
    if isinstance(obj, (Path, os.PathLike)):
        return os.fspath(obj)
    if is_dataclass(obj) and not isinstance(obj, type):
        return json_safe(asdict(obj))
    return str(obj)


def to_json(obj, *, indent=None, sort_keys=True):
    """Strict JSON text of ``obj`` (NaN and infinities as ``null``; keys sorted unless
    ``sort_keys`` is false)."""
    return json.dumps(json_safe(obj), sort_keys=sort_keys, indent=indent, allow_nan=False,
                      ensure_ascii=False)


# --- text files ---------------------------------------------------------------
def read_text(path, *, what, error=None):
    """The text of a UTF-8 file; a UTF-8 byte-order mark at its start is skipped.

    The one way the package reads a text input (scene files, angle lists,
    tables, torque records), so that every one gives the same message for a
    file that is not UTF-8: the byte and its offset, and a hint for UTF-16.

    Parameters
    ----------
    path : path-like
    what : str, keyword-only
        How the file is named in messages (``"scene file PATH"``...).
    error : type, keyword-only
        The exception raised, a subclass of :class:`geomtrack.errors.GeomtrackError`
        taking one message (default :class:`TableError`).

    Returns
    -------
    text : str
        Line ends as in the file (``str.splitlines`` splits them all).

    Raises
    ------
    error
        ``cannot read WHAT: REASON`` when the file cannot be read, or ``WHAT is
        not UTF-8 text: byte 0xNN at offset K cannot be decoded`` (K counted
        in bytes from the start of the file).
    """
    error = TableError if error is None else error
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise error(f"cannot read {what}: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        hint = ""
        if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
            hint = " (it starts with a UTF-16 byte-order mark: save it as UTF-8)"
        raise error(f"{what} is not UTF-8 text: byte 0x{data[exc.start]:02x} at "
                    f"offset {exc.start} cannot be decoded{hint}") from None


# --- CSV ----------------------------------------------------------------------
def sidecar_path(path):
    """The JSON sidecar of a table: ``r.json`` for ``r.csv``."""
    return Path(path).with_suffix(".json")


_UNSAFE = str.maketrans({",": ";", '"': "'", "#": " ", "\n": " ", "\r": " "})


def format_cell(value, *, na_rep=""):
    """One CSV cell: numbers by ``repr``, booleans as 0/1, NaN as ``na_rep``, safe text."""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return repr(v) if math.isfinite(v) else (na_rep if math.isnan(v) else repr(v))
    return str(value).translate(_UNSAFE)


def write_table(path, columns, *, meta=None, units=None, force=False, na_rep=""):
    """Write a plain CSV table, and its JSON sidecar when there is anything for it.

    Parameters
    ----------
    path : path-like, ending in .csv
    columns : dict of str to (N,) array_like
        The columns, in file order, all of the same length.
    meta : dict, optional
        Values that are not columns (sequence values, provenance...): written at
        the top level of the sidecar.
    units : dict of str to str, optional
        The unit of each column, written to the sidecar as ``units``.
    force : bool
        Replace existing files that geomtrack wrote
        (:func:`geomtrack.atomic.refuse_foreign`); without it an existing table
        or sidecar is refused before anything is written.
    na_rep : str
        How NaN is written (default an empty field).

    Returns
    -------
    path : pathlib.Path

    Raises
    ------
    geomtrack.atomic.OutputError
        ``path`` does not end in ``.csv`` (checked before anything is written),
        or it cannot be written (:func:`geomtrack.atomic.check_writable`).

    Notes
    -----
    The table and the sidecar are written to temporary files beside them and
    moved into place together (:func:`geomtrack.atomic.atomic_paths`). The
    sidecar holds ``columns`` (the names, in order), ``units``, ``text_cells``
    (original texts of cells that had to be made safe, by column and row) and
    every key of ``meta``. Without ``meta`` and ``units`` no sidecar is written.
    """
    path = Path(path)
    output_format(path, formats=CSV_ONLY, what="table")   # CSV text only under a .csv name
    targets = [path]
    if meta is not None or units is not None:
        targets.append(sidecar_path(path))
    for target in targets:
        check_writable(target, force=force)
    with write_errors(path), atomic_paths(targets, force=force) as tmps:
        write_table_to(tmps[0], columns, sidecar=tmps[1] if len(tmps) > 1 else None,
                       meta=meta, units=units, na_rep=na_rep, name=path)
    return path


def write_table_to(path, columns, *, sidecar=None, meta=None, units=None, na_rep="",
                   name=None):
    """Write a table (and its sidecar) to the given paths directly, not atomically.

    For writers that commit several files together (``atomic_paths``) and hand
    the temporary paths here. Parameters as for :func:`write_table`; ``sidecar``
    is where the sidecar goes (None: no sidecar) and ``name`` how the table is
    named in error messages.
    """
    name = path if name is None else name
    text, changed = _table_text(columns, na_rep=na_rep, name=name)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    names = [str(n) for n in columns]
    if sidecar is None:
        return
    side = {"columns": names}
    if units is not None:
        side["units"] = {k: str(units[k]) for k in names if k in units}
    if changed:
        side["text_cells"] = changed
    for k, v in (meta or {}).items():
        if k in _HEADER_KEYS:
            raise TableError(f"table {name}: meta key {k!r} is reserved")
        side[k] = v
    with open(sidecar, "w", encoding="utf-8") as fh:
        fh.write(to_json(side, indent=2) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def table_text(columns, *, na_rep=""):
    """The CSV text :func:`write_table` writes for ``columns`` (no sidecar)."""
    return _table_text(columns, na_rep=na_rep, name="in memory")[0]


def _table_text(columns, *, na_rep, name):
    """(CSV text, original texts of the cells made safe: {column: {row: text}})."""
    names = [str(n) for n in columns]
    cols = [columns[n] if isinstance(columns[n], list) else np.asarray(columns[n]).ravel()
            for n in columns]
    n = len(cols[0]) if cols else 0
    for label, c in zip(names, cols):
        if len(c) != n:
            raise TableError(f"table {name}: column {label!r} has {len(c)} values, "
                             f"expected {n} like {names[0]!r}")
    changed = {}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    for i in range(n):
        row = []
        for label, c in zip(names, cols):
            v = c[i]
            cell = format_cell(v, na_rep=na_rep)
            if isinstance(v, (str, np.str_)) and cell != str(v):
                changed.setdefault(label, {})[str(i)] = str(v)
            row.append(cell)
        w.writerow(row)
    return buf.getvalue(), changed


_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*([eE][+-]?\d+)?|\.\d+([eE][+-]?\d+)?|nan|inf|"
                     r"infinity)$", re.I)


def _old_value(text):
    """A value of an old ``# key = value`` header line: int, float or str."""
    t = text.strip()
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t) if _NUMBER.match(t) else t
    except ValueError:
        return t


def read_table(path, *, text=()):
    """Read a table written by :func:`write_table` (or an older ``#``-header CSV).

    Parameters
    ----------
    path : path-like
    text : sequence of str
        Columns to read as text whatever they hold (an all-empty text column
        would otherwise read as NaN).

    Returns
    -------
    columns : dict of str to (N,) ndarray
        Float arrays for the columns whose every non-empty cell is a number (an
        empty cell is NaN), str arrays for the others; in file order.
    meta : dict
        The sidecar's content (``units`` among it) when there is one; for an
        older CSV, the ``# key = value`` lines before the header (numbers
        converted).

    Raises
    ------
    TableError
        The file cannot be read or is not UTF-8 (:func:`read_text`), has no
        header, or a row of the wrong length; the message names the file and the
        line.
    """
    p = Path(path)
    content = read_text(p, what=f"table {p}")
    meta = {}
    lines = content.splitlines()
    start = 0
    while start < len(lines) and (lines[start].startswith("#") or not lines[start].strip()):
        key, sep, value = lines[start][1:].strip().partition(" = ")
        if sep:
            meta[key.strip()] = _old_value(value)
        start += 1
    reader = list(csv.reader(lines[start:]))
    if not reader:
        raise TableError(f"table {p} has no header line")
    names = [h.strip() for h in reader[0]]
    body = [r for r in reader[1:] if r]
    for k, r in enumerate(body):
        if len(r) != len(names):
            raise TableError(f"table {p}, line {start + 2 + k} has {len(r)} values, "
                             f"expected {len(names)} like the header")
    side = sidecar_path(p)
    if side != p and side.is_file():
        what = f"the sidecar {side} of table {p}"
        try:
            meta = json.loads(read_text(side, what=what))
        except ValueError as exc:       # TableError names the file already
            if isinstance(exc, TableError):
                raise
            raise TableError(f"cannot read {what}: {exc}") from None
        if not isinstance(meta, dict):
            raise TableError(f"the sidecar {side} of table {p} is not a JSON object")
    restore = meta.pop("text_cells", {}) or {}
    cols = {}
    for j, name in enumerate(names):
        cells = [r[j].strip() for r in body]
        if name not in text and all(c == "" or _NUMBER.match(c) for c in cells):
            cols[name] = np.array([float(c) if c else math.nan for c in cells], dtype=float)
        else:
            cells = [r[j] for r in body]
            for i, orig in (restore.get(name) or {}).items():
                if int(i) < len(cells):
                    cells[int(i)] = orig
            cols[name] = np.array(cells, dtype=str)
    return cols, meta
