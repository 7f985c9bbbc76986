"""Reading and writing JSON documents, gzip-compressed or not (docs/formats.md)."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

from .errors import FormatError

_GZIP_MAGIC = b"\x1f\x8b"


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
        except (OSError, EOFError) as e:
            raise FormatError(str(p), f"broken gzip data ({e})") from None
    if not raw.strip():
        raise FormatError(str(p), "file is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FormatError(str(p), "not UTF-8 text") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise FormatError(str(p), f"not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except RecursionError:
        raise FormatError(str(p), "JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise FormatError(str(p), f"expected a JSON object at the top level, got {type(doc).__name__}")
    return doc


def _plain(obj: Any) -> Any:
    """json.dumps hook: numpy scalars and arrays become plain Python."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_json(doc: dict[str, Any], path: str | Path, *, indent: int | None = 1) -> Path:
    """Write ``doc`` as JSON to ``path`` (gzip when the name ends in ``.gz``); returns the path.

    The output is deterministic: same document, same bytes (gzip without a timestamp).
    """
    p = Path(path)
    if p.parent and not p.parent.exists():
        p.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, indent=indent, allow_nan=False, default=_plain) + "\n"
    data = text.encode("utf-8")
    if p.name.endswith(".gz"):
        data = gzip.compress(data, mtime=0)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_bytes(data)
    tmp.replace(p)
    return p
