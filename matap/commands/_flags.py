"""The command line's side of "library errors name the key, the CLI adds the flag".

A library error (:class:`~matap.errors.MatapInputError`, not a file's
:class:`~matap.errors.FormatError`) whose message starts with a key (``variance: ...``,
``checkpoint: ...``, ``time_limit: ...``) that is the name of one of the command's flags is
shown naming the flag (``--variance: ...``, ``--time-limit: ...``): :func:`name_flag`, applied
by :func:`matap.cli.main` to every error it reports.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Collection

from matap.errors import FormatError, MatapInputError

_KEY = re.compile(r"^([a-z][a-z0-9_]*)(?=[:\[.])")


def name_flag(error: MatapInputError, flags: Collection[str]) -> str:
    """The one-line message of ``error``, its leading key replaced by the flag of that name
    (``_`` read as ``-``) when ``flags`` has it; file errors are left as they are."""
    msg = str(error).replace("\n", " ")
    if isinstance(error, FormatError):
        return msg
    m = _KEY.match(msg)
    if m:
        flag = "--" + m.group(1).replace("_", "-")
        if flag in flags:
            return flag + msg[m.end():]
    return msg


def command_flags(parser: argparse.ArgumentParser, command: str | None) -> set[str]:
    """The option strings of ``matap COMMAND`` (empty when there is no such command)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            return set(action.choices[command]._option_string_actions)
    return set()
