"""The ``matap`` command line (the commands: README.md; the files: docs/formats.md).

Each command lives in its own module under :mod:`matap.commands` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``; this file only discovers and dispatches them.
Command modules import heavy libraries inside ``run``, so that start-up stays fast and torch is
imported only by the commands that use the learned model. Bad input of any kind
(:class:`~matap.errors.MatapInputError`) becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import shlex
import sys

from . import __version__
from .errors import MatapInputError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _versions() -> str:
    import platform

    lines = [f"matap {__version__}", f"python {platform.python_version()} ({sys.platform})"]
    from importlib.metadata import PackageNotFoundError, version

    for pkg in ("numpy", "ortools", "pulp", "highspy", "pandas", "matplotlib", "torch", "dask"):
        try:
            lines.append(f"{pkg} {version(pkg)}")
        except PackageNotFoundError:
            lines.append(f"{pkg} not installed")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    from . import commands

    p = _Parser(prog="matap", description="Multi-Agent Task Assignment Problem toolkit")
    p.add_argument("--version", action="store_true", help="print the version (-v: all versions)")
    p.add_argument("-v", dest="verbose", action="store_true", help=argparse.SUPPRESS)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    mods = []
    for info in pkgutil.iter_modules(commands.__path__):
        if info.name.startswith("_"):
            continue
        mods.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    for mod in sorted(mods, key=lambda m: getattr(m, "ORDER", 50)):
        sp = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(sp)
        sp.set_defaults(_run=mod.run)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns its exit status.

    Bad input (:class:`~matap.errors.MatapInputError`): one line on stderr, status 2. Ctrl-C or
    SIGTERM: one line (``interrupted``), status 130 (143 for SIGTERM); no result of an
    interrupted job is stored. Any other error: one line on stderr, status 1 (set
    ``MATAP_DEBUG=1`` for the traceback).
    """
    import os
    import signal

    command = "matap"
    prev = _terminate_as_interrupt(signal)
    prev_int = signal.getsignal(signal.SIGINT) if prev is not None else None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        # the exact command, for the reports' "Produced by" (bench/header.py)
        args.command_line = shlex.join(["matap", *(sys.argv[1:] if argv is None else argv)])
        command = f"matap {args.command}" if getattr(args, "command", None) else "matap"
        if args.version:
            print(_versions() if args.verbose else f"matap {__version__}")
            return 0
        if not getattr(args, "_run", None):
            parser.print_usage(sys.stderr)
            sys.stderr.write("matap: error: a command is required (matap --help lists them)\n")
            return 2
        return int(args._run(args) or 0)
    except MatapInputError as e:
        from .commands._flags import command_flags, name_flag  # the key named as its flag

        flags = command_flags(parser, getattr(args, "command", None)) if "args" in locals() else ()
        sys.stderr.write(f"{command}: error: {name_flag(e, flags)}\n")
        return 2
    except KeyboardInterrupt as e:
        code = _interrupted(command, e)
        if argv is None:  # the process is ours (console script, python -m matap): leave now,
            # before native solver threads still winding down meet the interpreter's shutdown
            # (a CP-SAT solver stopped early can abort the exit with "terminate called ...")
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except (OSError, ValueError):
                    pass
            os._exit(code)
        return code
    except BrokenPipeError:
        try:  # stdout closed early (matap ... | head): quiet, as other tools
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        except OSError:
            pass
        return 0
    except SystemExit:
        raise
    except Exception as e:  # a bug: one line, never a traceback, unless asked for
        if os.environ.get("MATAP_DEBUG"):
            raise
        import traceback

        last = traceback.format_exception_only(type(e), e)[-1].strip().replace("\n", " ")
        sys.stderr.write(f"{command}: internal error: {last[:500]} (MATAP_DEBUG=1 shows the "
                         f"traceback)\n")
        return 1
    finally:
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)
            if prev_int is not None:
                signal.signal(signal.SIGINT, prev_int)


def _interrupted(command: str, e: KeyboardInterrupt) -> int:
    """The one line and the status of an interrupt (a second Ctrl-C meanwhile is ignored)."""
    import gc
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    e.__traceback__ = None
    del e
    # free the interrupted solver now: a CP-SAT solver left to the interpreter's shutdown aborts
    # the process ("terminate called without an active exception")
    gc.collect()
    term = sys.exc_info()[0] is _Terminated
    sys.stderr.write(f"{command}: interrupted{' (SIGTERM)' if term else ''}; nothing of the job "
                     f"in flight was stored\n")
    return 143 if term else 130


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled as an interrupt."""


def _terminate_as_interrupt(signal):
    """SIGTERM raises :class:`_Terminated` from now on; returns the previous handler (None
    when no handler could be installed: not the main thread)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def on_term(signum, frame):
        raise _Terminated()

    try:
        return signal.signal(signal.SIGTERM, on_term)
    except (ValueError, OSError):
        return None


if __name__ == "__main__":
    sys.exit(main())
