"""The header every report starts with: the exact command that produced it and the machine it
ran on, measured (cores, CPU model, load average) rather than written by hand.

Every report writer (``bench/report.py``, ``bench/table2.py``, ``bench/bks.py`` and every study
in ``bench/studies/``) starts its report with :func:`report_header` (title, command, machine), or,
for a report whose header is a sentence or a JSON field, with :func:`command_line` /
:func:`study_command` and :func:`machine_line`.
"""

from __future__ import annotations

import os
import platform
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command line that launched this run, as a shell would read it.

    With ``argv`` (called from Python: a notebook, a test, another tool), exactly those words,
    e.g. ``command_line(["matap", "bench", "table1"])``. Without, from ``sys.argv``: the
    ``matap`` script or ``python -m matap`` read ``matap ...``; ``python -m pkg.mod`` reads
    ``python -m pkg.mod ...``; a script reads ``python path/to/script.py ...`` (the path
    relative to the working folder where it lies below it).
    """
    if argv is not None:
        return shlex.join(list(argv))
    args = list(sys.argv) or ["python"]
    head, rest = args[0], args[1:]
    if head == "-c":
        return shlex.join(["python", "-c", "...", *rest])
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    modname = getattr(spec, "name", None) or ""
    if Path(head).name == "matap" or modname in ("matap", "matap.__main__"):
        return shlex.join(["matap", *rest])
    if modname:
        return shlex.join(["python", "-m", modname.removesuffix(".__main__"), *rest])
    if head.endswith(".py"):
        return shlex.join(["python", _relative(Path(head)), *rest])
    return shlex.join(args)


def study_command(module: str, argv: Sequence[str] | None = None) -> str:
    """``python -m MODULE ARGS`` for a study, without its ``--note TEXT`` (the note goes below
    the command in the report, not into it). ``argv``: the study's arguments (default
    ``sys.argv[1:]``)."""
    args = list(argv if argv is not None else sys.argv[1:])
    if "--note" in args:
        k = args.index("--note")
        del args[k:k + 2]
    args = [x for x in args if not x.startswith("--note=")]
    return command_line(["python", "-m", module, *args])


def _relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except (OSError, ValueError):
        return str(path)


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else ``platform.processor()``), or "unknown CPU"."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return " ".join(line.split(":", 1)[1].split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def cores() -> int:
    """Cores this process may use (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def load_average() -> tuple[float, float, float] | None:
    try:
        return os.getloadavg()
    except (AttributeError, OSError):
        return None


def machine_line() -> str:
    """``Machine: 2 cores (of 2), Intel(R) Xeon(R) ..., load average 1.52 / 1.31 / 1.10 at the
    start (1 / 5 / 15 min); ...``: measured when called."""
    n, total = cores(), os.cpu_count() or cores()
    la = load_average()
    load = ("load average unknown" if la is None else
            f"load average {la[0]:.2f} / {la[1]:.2f} / {la[2]:.2f} (1 / 5 / 15 min) when the "
            "report was written")
    busy = ""
    if la is not None and la[0] > 0.5 * n:
        busy = "; the machine was shared with other work, so times are pessimistic"
    return (f"Machine: {n} cores (of {total}), {cpu_model()}, {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}; {load}{busy}.")


def report_header(title: str, command: str | None = None, *, argv: Sequence[str] | None = None,
                  note: str = "", machine: str | None = None,
                  commands: Sequence[str] = ()) -> list[str]:
    """The first lines of a markdown report: title, "Produced by" with the command in a code
    block (or, where ``commands`` (:func:`command_log`) holds more than one, every command in
    order), the study's ``note`` (how its rows came, e.g. from several sittings) when given, the
    machine line (``machine``: one stored when the figures were measured; default: now)."""
    cmd = command if command is not None else command_line(argv)
    if len(commands) > 1:  # rows from several runs (e.g. --objective O --redo M)
        produced = ["Produced by (in this order; `results.csv` keeps the latest run of each "
                    "row):", "", *[f"- `{c}`" for c in commands]]
    else:
        produced = ["Produced by:", "", "```", cmd, "```"]
    return [f"# {title}", "", *produced, "",
            *([note, ""] if note else []), machine or machine_line(), ""]


def command_log(out: Path, command: str, report: str = "report.md") -> list[str]:
    """The commands whose rows ``out/results.csv`` holds, in order, with ``command`` last:
    ``out/commands.txt``, which this appends ``command`` to (once). A folder written before
    the log existed starts it with the command in its ``report`` (``report.md``)."""
    log = out / "commands.txt"
    if log.exists():
        cmds = [c for c in log.read_text().splitlines() if c.strip()]
    else:
        cmds = []
        old = out / report
        if old.exists():
            text = old.read_text().split("```")
            if len(text) > 2 and text[1].strip() and "\n" not in text[1].strip():
                cmds = [text[1].strip()]
    if command not in cmds:
        cmds.append(command)
    log.write_text("\n".join(cmds) + "\n")
    return cmds
