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
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        print(_versions() if args.verbose else f"matap {__version__}")
        return 0
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except MatapInputError as e:
        msg = str(e).replace("\n", " ")
        sys.stderr.write(f"matap {args.command}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
