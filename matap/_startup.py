"""Ctrl-C while ``matap`` (the command) is still starting: one line and exit 130, no traceback.

Importing the package (numpy and the rest) takes about half a second, longer on a loaded
machine, and :func:`matap.cli.main` can only catch an interrupt once it runs. This module is
imported first by ``matap/__init__.py``; only when the process is the command line (the ``matap``
console script or ``python -m matap``) it installs a :data:`sys.excepthook` that turns an
uncaught ``KeyboardInterrupt`` into the one line ``matap: interrupted`` and exit status 130
(docs/reliability.md). Library use (``import matap``) is left alone.
"""

from __future__ import annotations

import os
import sys


def _is_command_line() -> bool:
    """Whether this process was started as ``matap ...`` or ``python -m matap ...``."""
    argv = list(getattr(sys, "orig_argv", None) or sys.argv)
    rest = argv[1:]
    if "-m" in rest:
        i = rest.index("-m")
        return rest[i + 1:i + 2] == ["matap"]
    return bool(rest) and os.path.basename(rest[0]) in ("matap", "matap.exe", "matap-script.py")


def _install() -> None:
    previous = sys.excepthook

    def hook(tp, value, tb):  # noqa: ANN001 (sys.excepthook's signature)
        if isinstance(tp, type) and issubclass(tp, KeyboardInterrupt):
            try:
                sys.stderr.write("matap: interrupted\n")
                sys.stderr.flush()
            finally:
                os._exit(130)
        previous(tp, value, tb)

    sys.excepthook = hook


if _is_command_line():
    _install()
