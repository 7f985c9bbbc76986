"""Method lookup for the commands: the registry's checks, with the command line's flags named."""

from __future__ import annotations

from typing import Any

from matap.errors import MatapInputError, OptionError


def check_method(name: str, options: dict[str, Any], flags: dict[str, str] | None = None) -> None:
    """Check ``--method name`` and the options the flags gave (``matap.methods.check_options``).

    ``flags`` maps an option to the flag it came from (default ``--OPTION`` with ``-`` for
    ``_``). Raises MatapInputError naming the flag: ``--workers: method 'fcfs' has no option
    'workers' ...``.
    """
    from matap import methods

    try:
        methods.check_options(name, options)
    except OptionError as e:
        flag = (flags or {}).get(e.option, "--" + e.option.replace("_", "-"))
        raise MatapInputError(f"{flag}: {e.detail}") from None
    except MatapInputError as e:
        raise MatapInputError(f"--method: {str(e).removeprefix('method: ')}") from None
