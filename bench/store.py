"""The one resumable result writer: a CSV table of rows keyed by some columns, in a locked folder.

Used by the benchmark runner (:mod:`matap.bench.runner`) and open to every study that resumes
work from its own rows. What it promises (docs/reliability.md):

- **One writer per folder.** :class:`ResultStore` takes an exclusive ``flock`` on
  ``FOLDER/.lock`` (the holder's pid is written inside) for as long as it is open; a second
  process gets :class:`~matap.errors.MatapInputError` naming the pid that holds it. The kernel
  releases the lock when its holder dies, so a lock file left by a dead process is simply taken
  over. A table with another name than ``results.csv`` (a study's ``reports/NAME.csv``, beside
  other studies' tables in one folder) is locked on its own, by ``FOLDER/.NAME.csv.lock``.
- **A row counts only when it is complete.** Every row ends with the commit column ``end`` =
  ``ok`` and is appended with one ``write`` and an ``fsync``; when the table is opened, a row
  without its marker or its terminating newline (the torn last record of a killed run), with
  missing or extra fields, or that the caller's ``valid`` rejects, is dropped (and the file
  rewritten atomically), so its job is computed again.
- **The file is read as CSV, not line by line** (:func:`parse_table`): a quoted field may hold
  a newline (an instance file named ``new\\nline.json``), and such a row is read as one row,
  never as a made-up row from its second line.
- **Rows remember their settings.** The caller stores its settings as columns;
  :meth:`ResultStore.mismatch` names the first setting in which a stored row differs from the
  settings of a new request, so that a rerun with other settings never reuses old rows.

Files written before the ``end`` column existed are read as complete when every field is there
and ``valid`` accepts the row.

A study uses it like this (the lock is held inside the ``with``)::

    with ResultStore(out, ["instance", "seed", "value", "time_limit"], ["instance", "seed"]) as st:
        for inst, seed in work:
            row = st.get((inst, str(seed)))
            if row is not None:
                diff = ResultStore.mismatch(row, {"time_limit": limit})
                if diff:
                    raise MatapInputError(f"stored rows differ: {diff}")
                continue  # done by an earlier run
            st.add({"instance": inst, "seed": seed, "value": run(inst, seed),
                    "time_limit": limit})
"""

from __future__ import annotations

import csv
import io
import os
import socket
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from matap.errors import MatapInputError

END = "end"
"""The commit column: ``ok`` in every complete row."""

_HELD: dict[str, tuple[int, int]] = {}  # lock path -> (fd, users) for the locks this process holds


def lock_folder(folder: Path, table: str | None = None) -> str:
    """Take the exclusive lock of ``folder`` (or, with ``table``, of the file ``folder/table``
    alone) for this process; returns its key for :func:`unlock_folder`. Re-entrant within one
    process.

    Raises
    ------
    MatapInputError
        Another live process holds the lock (its pid is named).
    """
    import fcntl

    path = folder / (".lock" if table is None else f".{table}.lock")
    what, rule = ((folder, "one run per output folder") if table is None else
                  (folder / table, "one run per result file"))
    key = str(path.resolve())
    if key in _HELD:
        fd, users = _HELD[key]
        _HELD[key] = (fd, users + 1)
        return key
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise MatapInputError(f"cannot write {str(folder)!r}: {e.strerror or e}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        if not isinstance(e, BlockingIOError):  # no locks on this file system (some NFS)
            import sys

            sys.stderr.write(f"matap: warning: cannot lock {str(folder)!r} ({e.strerror or e}); "
                             f"a second run into it would not be stopped\n")
            _HELD[key] = (fd, 1)
            return key
        holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
        os.close(fd)
        who = f"process {holder[0]}" if holder else "another process"
        if len(holder) > 1 and holder[1] != socket.gethostname():
            who += f" on {holder[1]}"
        raise MatapInputError(
            f"{str(what)!r} is in use by {who} ({rule}); wait for it to end or choose another "
            f"{'folder' if table is None else 'file'}") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
    _HELD[key] = (fd, 1)
    return key


def unlock_folder(key: str) -> None:
    """Release one use of a lock taken by :func:`lock_folder` (the lock file stays)."""
    if key not in _HELD:
        return
    fd, users = _HELD[key]
    if users > 1:
        _HELD[key] = (fd, users - 1)
        return
    del _HELD[key]
    os.close(fd)  # closing the last descriptor releases the flock


class ResultStore:
    """Rows of ``FOLDER/NAME`` keyed by ``key`` columns, resumable and safe against kills.

    Parameters
    ----------
    folder
        Created if missing; locked while the store is open (module docstring).
    columns
        The table's columns (the commit column ``end`` is added last).
    key
        Columns that identify a row; a later row with the same key replaces an earlier one.
    name
        The table's file in ``folder``; ``results.csv`` locks the whole folder (the bench's
        output folder), any other name ``NAME`` only itself (``.NAME.lock``, e.g. ``.external.csv.lock``).
    valid
        Extra check of a stored row (e.g. numbers that parse); rejected rows are dropped.
    drop
        Stored rows for which ``drop(row)`` is true are dropped (``--redo``).
    """

    def __init__(self, folder: str | Path, columns: Sequence[str], key: Sequence[str], *,
                 name: str = "results.csv", valid: Callable[[dict[str, str]], bool] | None = None,
                 drop: Callable[[dict[str, str]], bool] | None = None):
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise MatapInputError(f"cannot write {str(self.folder)!r}: it is a file, not a folder")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise MatapInputError(f"cannot write {str(self.folder)!r}: "
                                  f"{e.strerror or e}") from None
        if not os.access(self.folder, os.W_OK | os.X_OK):
            raise MatapInputError(f"cannot write {str(self.folder)!r}: the folder is not writable")
        self.columns = [c for c in columns if c != END] + [END]
        self.key_columns = tuple(key)
        self.path = self.folder / name
        self._lock = lock_folder(self.folder, None if name == "results.csv" else name)
        try:
            self.rows: dict[tuple, dict[str, str]] = {}
            stored = self._read(valid)
            kept = [r for r in stored if not (drop and drop(r))]
            for r in kept:
                self.rows[self.key(r)] = r
            if not self.path.exists() or len(self.rows) != self._n_lines or \
                    self._header != self.columns or not self._clean:
                self._rewrite(list(self.rows.values()))
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ reading
    def key(self, row: Mapping[str, Any]) -> tuple:
        return tuple(str(row[c]) for c in self.key_columns)

    def _read(self, valid: Callable[[dict[str, str]], bool] | None) -> list[dict[str, str]]:
        """The complete rows of the table file, in file order (later rows of one key replace
        earlier ones in :attr:`rows`); sets what decides whether the file is rewritten."""
        self._n_lines, self._header, self._clean = 0, None, True
        if not self.path.exists():
            return []
        try:
            text = _read_text(self.path)
        except OSError as e:
            raise MatapInputError(f"cannot read {str(self.path)!r}: {e.strerror or e}") from None
        header, records, n_records = parse_table(text)
        if not header:
            return []
        self._header = header
        self._n_lines = n_records
        out = []
        for row in table_rows(header, records):
            if any(c not in row for c in self.key_columns):
                continue
            row[END] = "ok"
            if valid is not None and not valid(row):
                continue
            out.append({c: row.get(c, "") for c in self.columns})
        self._clean = text.endswith("\n")  # else the next append would join the last record
        return out

    def get(self, key: tuple) -> dict[str, str] | None:
        return self.rows.get(key)

    def __contains__(self, key: tuple) -> bool:
        return key in self.rows

    @staticmethod
    def mismatch(row: Mapping[str, str], settings: Mapping[str, Any],
                 normal: Callable[[str, Any], Any] | None = None) -> str | None:
        """The first setting in which ``row`` differs from ``settings``, as ``name=stored (now
        new)``; None when they agree. ``normal(name, value)`` brings both sides to one form."""
        norm = normal or (lambda _n, v: "" if v is None else str(v))
        for name, now in settings.items():
            old = row.get(name, "")
            if norm(name, old) != norm(name, now):
                return f"{name}={old or 'none'} (now {'none' if now in (None, '') else now})"
        return None

    def refuse_other_settings(self, wanted: Iterable[tuple[tuple, Mapping[str, Any]]],
                              normal: Callable[[str, Any], Any] | None = None, *,
                              hint: str = "choose another file") -> None:
        """Raise :class:`~matap.errors.MatapInputError` (one line naming the key and the
        :meth:`mismatch`, then ``hint``) for the first ``(key, settings)`` of ``wanted`` whose
        stored row was made with other settings; rows not stored yet are fine."""
        for key, settings in wanted:
            row = self.rows.get(tuple(str(k) for k in key))
            diff = None if row is None else self.mismatch(row, settings, normal)
            if diff:
                raise MatapInputError(f"{str(self.path)!r} holds rows made with other settings "
                                      f"({' '.join(str(k) for k in key)}: {diff}); {hint}")

    # ------------------------------------------------------------------ writing
    def _line(self, row: Mapping[str, Any]) -> str:
        """The record of ``row`` (:func:`record_text`; ``end`` = ``ok``)."""
        return record_text(["ok" if c == END else _cell(row.get(c, "")) for c in self.columns])

    def _rewrite(self, rows: Iterable[Mapping[str, Any]]) -> None:
        from matap.jsonio import atomic_write

        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.columns)
        text = buf.getvalue() + "".join(self._line(r) for r in rows)
        atomic_write(self.path, text.encode("utf-8"))
        self._header = list(self.columns)

    def discard(self, keys: Iterable[tuple]) -> int:
        """Drop the stored rows of ``keys`` (their jobs are then missing, so computed again) and
        rewrite the file atomically without them; returns how many rows were dropped."""
        gone = [k for k in {tuple(str(x) for x in k) for k in keys} if k in self.rows]
        for k in gone:
            del self.rows[k]
        if gone:
            self._rewrite(list(self.rows.values()))
        return len(gone)

    def add(self, row: Mapping[str, Any]) -> dict[str, str]:
        """Append ``row`` (one write, then fsync: all of it or nothing after a kill)."""
        line = self._line(row).encode("utf-8")
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        stored = {c: ("ok" if c == END else _cell(row.get(c, ""))) for c in self.columns}
        self.rows[self.key(stored)] = stored
        return stored

    def close(self) -> None:
        """Release the folder's lock (the rows stay)."""
        if getattr(self, "_lock", None):
            unlock_folder(self._lock)
            self._lock = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()


def write_table(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write a one-shot summary table (nothing to resume) as CSV all at once: the columns are
    the first row's keys; the file is replaced atomically (:func:`matap.jsonio.atomic_write`),
    so a killed run leaves the previous file or the new one, never a short one."""
    from matap.jsonio import atomic_write

    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else [], lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return atomic_write(path, buf.getvalue().encode())


def parse_redo(text: str, option: str = "--redo") -> set[tuple[str, str | None]]:
    """A ``--redo`` list of studies: comma-separated METHOD (every objective) or
    METHOD:OBJECTIVE. An unknown objective is one line naming it."""
    from matap.errors import MatapInputError
    from matap.mdp import OBJECTIVES

    out: set[tuple[str, str | None]] = set()
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        method, _, obj = item.partition(":")
        if obj and obj not in OBJECTIVES:
            raise MatapInputError(f"{option}: unknown objective {obj!r} in {item!r} "
                                  f"(use {' or '.join(OBJECTIVES)})")
        out.add((method, obj or None))
    return out


def redo_matches(redo: set[tuple[str, str | None]], row: Mapping[str, str]) -> bool:
    """Whether a stored row (``method`` and ``objective`` columns) is named by ``redo``."""
    return (row["method"], None) in redo or (row["method"], row["objective"]) in redo


def as_number(_name: str, v: Any) -> Any:
    """A :meth:`ResultStore.mismatch` normaliser: numbers compare as numbers (``60`` ==
    ``60.0``), anything else as text, empty as None."""
    if v in (None, ""):
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def parse_table(text: str) -> tuple[list[str] | None, list[list[str]], int]:
    """The header and the complete records of a CSV table written by :class:`ResultStore`.

    The text is read with the ``csv`` module as a whole, so a quoted field may span lines
    (a newline in an instance name). Returns ``(header, records, n)``: ``header`` is None for
    an empty file; ``records`` are the data records with as many fields as the header, each
    ended by its newline (a final record without it is torn, left out); ``n`` counts every
    data record seen, damaged ones included (when ``len(records) != n`` the caller rewrites
    the file). Never raises.

    Damage is dropped, never misread: a record that the ``csv`` module cannot read (a field
    over its 128 kB limit, a stray quote) or with another number of fields is left out, and
    after it a record counts again only from one that is exactly what :class:`ResultStore`
    writes for its fields (:func:`record_text`), so that the second line of a damaged
    multi-line record (``line",fcfs,...``) is never taken for a row. Records before any
    damage may be written differently (quoted where they need not be, ``\\r\\n`` ends).
    """
    lines = io.StringIO(text, newline="").readlines()
    reader = csv.reader(lines, strict=True)
    header: list[str] | None = None
    records: list[list[str]] = []
    n = 0
    start = 0  # the line the next record starts on
    resync = False  # after damage: wait for a record in the writer's own form
    torn_end = len(lines) if lines and not lines[-1].endswith(("\n", "\r")) else -1
    while True:
        try:
            fields = next(reader)
        except StopIteration:
            break
        except csv.Error:
            start = reader.line_num
            if header is not None:
                n, resync = n + 1, True
            continue
        source, start = "".join(lines[start:reader.line_num]), reader.line_num
        if header is None:
            header = fields or None  # blank lines before the header are skipped
            continue
        n += 1
        if len(fields) != len(header):
            resync = True
            continue
        if resync:
            if source.endswith("\r\n"):
                source = source[:-2] + "\n"
            if source != record_text(fields):
                continue
            resync = False
        if reader.line_num == torn_end:
            continue  # the last record has no newline: torn by a kill
        records.append(fields)
    if header is None:
        return None, [], 0
    return header, records, n


def record_text(cells: Sequence[str]) -> str:
    """The text :class:`ResultStore` writes for one record of ``cells``: CSV ended by ``\\n``,
    a cell quoted when it holds a comma, a quote or a newline; every cell quoted when one
    holds a ``\\r`` (the ``csv`` module quotes only the characters of its line terminator,
    ``\\n`` here), so that every cell reads back as it was written."""
    buf = io.StringIO()
    quoting = csv.QUOTE_ALL if any("\r" in c for c in cells) else csv.QUOTE_MINIMAL
    csv.writer(buf, lineterminator="\n", quoting=quoting).writerow(cells)
    return buf.getvalue()


def table_rows(header: Sequence[str], records: Iterable[Sequence[str]]) -> list[dict[str, str]]:
    """The rows (``column -> text``) of ``records`` that are complete: as many fields as the
    header, and the commit column ``end`` = ``ok`` where the header has one (tables written
    before it existed are read as complete when every field is there). Damaged records are
    left out."""
    marked = END in header
    out = []
    for fields in records:
        if len(fields) != len(header):
            continue  # torn or damaged
        row = dict(zip(header, fields, strict=True))
        if marked and row[END] != "ok":
            continue
        out.append(row)
    return out


def read_table(path: str | Path) -> list[dict[str, str]]:
    """The complete rows of a table file (:func:`parse_table`, :func:`table_rows`); an empty
    list for a missing or unreadable file."""
    try:
        text = _read_text(Path(path))
    except OSError:
        return []
    header, records, _ = parse_table(text)
    return table_rows(header, records) if header else []


def _read_text(path: Path) -> str:
    """The file's text as written: newlines not translated (a ``\\r`` inside a quoted field
    stays one), bytes that are not UTF-8 replaced."""
    with path.open(encoding="utf-8", errors="replace", newline="") as f:
        return f.read()


def _cell(v: Any) -> str:
    """A CSV cell: floats without binary noise (12 significant digits), None as empty."""
    if v is None:
        return ""
    if isinstance(v, float):
        return format(v, ".12g")
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):  # numpy scalar
        v = v.item()
        if isinstance(v, float):
            return format(v, ".12g")
    return str(v)
