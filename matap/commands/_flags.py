"""The command line's side of "library errors name the key, the CLI adds the flag"."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from matap.errors import MatapInputError


@contextmanager
def flag(key: str, name: str) -> Iterator[None]:
    """Re-raise a library error about ``key`` (a message starting ``key:``, ``key[`` or
    ``key.``) as the same one-line error naming the flag ``name`` instead; other errors pass."""
    try:
        yield
    except MatapInputError as e:
        msg = str(e)
        if msg.startswith((key + ":", key + "[", key + ".")):
            raise MatapInputError(name + msg[len(key):]) from None
        raise
