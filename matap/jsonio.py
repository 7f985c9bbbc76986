"""Reading and writing JSON documents, gzip-compressed or not (docs/formats.md)."""

from __future__ import annotations

import gzip
import json
import os
import tempfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import FormatError, MatapInputError

_GZIP_MAGIC = b"\x1f\x8b"


class OutputError(MatapInputError):
    """An output path that cannot be written: one line naming it."""

    def __init__(self, path: str | Path, message: str):
        super().__init__(f"cannot write {str(path)!r}: {message}")


def read_json(path: str | Path) -> dict[str, Any]:
    """Read one JSON object from ``path`` (gzip detected from the content, not the name).

    Raises
    ------
    FormatError
        The file is missing, unreadable, empty, not JSON, or not a JSON object.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise FormatError(str(p), "no such file") from None
    except IsADirectoryError:
        raise FormatError(str(p), "is a directory, expected a file") from None
    except OSError as e:
        raise FormatError(str(p), f"cannot read ({e.strerror})") from None
    if raw[:2] == _GZIP_MAGIC:
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as e:
            raise FormatError(str(p), f"broken gzip data ({e})") from None
    if not raw.strip():
        raise FormatError(str(p), "file is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FormatError(str(p), "not UTF-8 text") from None
    try:
        doc = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as e:
        raise FormatError(str(p), f"not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except RecursionError:
        raise FormatError(str(p), "JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise FormatError(str(p), f"expected a JSON object at the top level, got {type(doc).__name__}")
    return doc


MAX_DIGITS = 300
"""Integers in a JSON file with more digits than this are read as :class:`HugeNumber`."""


class HugeNumber(float):
    """An integer too long for a float (read as infinity): the validator names its key."""

    digits: int

    def __new__(cls, digits: int) -> HugeNumber:
        obj = super().__new__(cls, float("inf"))
        obj.digits = digits
        return obj

    def __repr__(self) -> str:
        return f"a number with {self.digits} digits"


def _parse_int(text: str) -> int | float:
    if len(text) > MAX_DIGITS:
        return HugeNumber(len(text.lstrip("-")))
    return int(text)


def _plain(obj: Any) -> Any:
    """json.dumps hook: numpy scalars and arrays become plain Python."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def check_output_path(path: str | Path) -> Path:
    """``path`` as an output file that can be created: its parent folders are created, and a path
    that is a folder, lies under a file, or is in a folder that cannot be written is refused.

    Raises
    ------
    OutputError
        One line naming the path and what is wrong.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, "is a folder, expected a file name")
    parent = p.parent
    for anc in [parent, *parent.parents]:
        if anc.exists():
            if not anc.is_dir():
                raise OutputError(p, f"{str(anc)!r} is a file, not a folder")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(p, f"cannot create its folder ({e.strerror or e})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(p, f"folder {str(parent)!r} is not writable")
    return p


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (through any link or spelling), existing or not."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_distinct(outputs: dict[str, str | Path | None],
                   inputs: dict[str, str | Path | None] | None = None) -> None:
    """Refuse, before any work, output paths that would destroy what the command reads or each
    other: an output that is the same file as an input (through any link or spelling), two
    outputs on one path, and an empty output path. Keys are the flags (named in the error),
    values the paths (None: not given). ``-`` (stdout) and special files (``/dev/null``, a fifo)
    are exempt: writing them replaces nothing.

    Raises
    ------
    MatapInputError
        One line naming both flags and the path.
    """
    def special(v: str | Path) -> bool:
        p = Path(v)
        return str(v) == "-" or (p.exists() and not p.is_file() and not p.is_dir())

    outs = []
    for flag, v in outputs.items():
        if v is None:
            continue
        if str(v) == "":
            raise MatapInputError(f"{flag}: empty path")
        if not special(v):
            outs.append((flag, Path(v)))
    ins = [(f, Path(v)) for f, v in (inputs or {}).items() if v not in (None, "") and not special(v)]
    for i, (flag, p) in enumerate(outs):
        for other, q in ins + outs[:i]:
            if _same_file(p, q):
                what = "the input" if (other, q) in ins else "the output"
                raise MatapInputError(f"{flag}: {str(p)!r} is also {what} {other}; "
                                      "writing it would overwrite that file")


def atomic_write(path: str | Path, data: bytes | Callable[[Path], None]) -> Path:
    """Write ``path`` all at once: the bytes (or what ``data(tmp)`` writes to the temporary file)
    go to a hidden temporary file beside it, which then replaces ``path``. On any failure, the
    temporary file is removed and ``path`` is left as it was: never a partial file, never a
    ``*.tmp`` left behind. Parent folders are created.

    Raises
    ------
    OutputError
        The path cannot be written (named, with the reason).
    """
    p = Path(path)
    if p.exists() and not p.is_dir() and not p.is_file():  # /dev/stdout, /dev/null, a fifo
        return _write_through(p, data)
    if p.is_symlink():  # replace the file the link points to, not the link
        p = p.resolve()
    p = check_output_path(p)
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent)
    except OSError as e:
        raise OutputError(p, f"cannot write ({e.strerror or e})") from None
    tmp = Path(tmp_name)
    try:
        if callable(data):
            os.close(fd)
            data(tmp)
        else:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        tmp.replace(p)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise OutputError(p, f"cannot write ({e.strerror or e})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return p


def _write_through(p: Path, data: bytes | Callable[[Path], None]) -> Path:
    """Write to a special file (a device, a fifo) directly: it cannot be replaced."""
    try:
        if callable(data):
            data(p)
        else:
            with p.open("wb") as f:
                f.write(data)
    except OSError as e:
        raise OutputError(p, f"cannot write ({e.strerror or e})") from None
    return p


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


IMAGE_FORMATS = ("png", "pdf", "svg")
"""The picture formats every drawing command writes (by the file name's extension)."""


def check_image_path(path: str | Path, flag: str = "--out") -> Path:
    """``path`` as a picture to write: a known extension (:data:`IMAGE_FORMATS`), and a path that
    can be created (:func:`check_output_path`). MatapInputError naming the flag otherwise."""
    p = Path(path)
    ext = p.suffix.lower().lstrip(".")
    if ext not in IMAGE_FORMATS:
        raise MatapInputError(f"{flag}: must name a {', '.join('.' + e for e in IMAGE_FORMATS)} "
                              f"file, got {str(path)!r}")
    return check_output_path(p)


def save_figure(fig: Any, path: str | Path, **kw: Any) -> Path:
    """``fig.savefig`` through :func:`atomic_write`: the picture appears whole or not at all."""
    p = check_image_path(path)
    ext = p.suffix.lower().lstrip(".")
    return atomic_write(p, lambda tmp: fig.savefig(tmp, format=ext, **kw))


def dumps(doc: Any, *, indent: int | None = None) -> str:
    """JSON text of ``doc`` (numpy values as plain Python); a NaN or an infinity, which JSON
    cannot hold, raises ``ValueError`` naming it instead of printing ``Infinity``."""
    try:
        return json.dumps(doc, indent=indent, allow_nan=False, default=_plain)
    except ValueError as e:
        raise ValueError(f"not valid JSON: a value is NaN or infinite ({e})") from None


def write_json(doc: dict[str, Any], path: str | Path, *, indent: int | None = 1) -> Path:
    """Write ``doc`` as JSON to ``path`` (gzip when the name ends in ``.gz``); returns the path.

    The output is deterministic: same document, same bytes (gzip without a timestamp). The
    write is atomic (:func:`atomic_write`): a failure leaves nothing behind.
    """
    data = (dumps(doc, indent=indent) + "\n").encode("utf-8")
    if Path(path).name.endswith(".gz"):
        data = gzip.compress(data, mtime=0)
    return atomic_write(path, data)
