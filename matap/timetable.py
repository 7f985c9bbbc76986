"""Per-agent timetables: one row per agent and task, for the people who carry a plan out.

``matap solve ... --timetable out.csv`` and ``matap simulate ... --timetable out.csv`` write
:data:`COLUMNS`: the agent, the task, its ticket and kind, where it happens, and when the task
starts and ends (the evaluator's schedule for ``solve``, the executed true times for
``simulate``). Rows are grouped by agent (file order), each agent's tasks in the order it does
them. Times are in the instance's unit with two decimals, or clock times ``HH:MM`` (rounded to
the minute) from a start of the day given with ``--start HH:MM``; a time on a later day reads
``+1d HH:MM``. ``--timetable -`` prints the table on stdout.
"""

from __future__ import annotations

import csv
import io
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MatapInputError
from .instance import Instance

COLUMNS = ("agent", "task", "ticket", "kind", "location", "start", "end")
_MINUTES_PER = {"min": 1.0, "minute": 1.0, "minutes": 1.0, "s": 1 / 60, "sec": 1 / 60,
                "second": 1 / 60, "seconds": 1 / 60, "h": 60.0, "hour": 60.0, "hours": 60.0}
_CLOCK = re.compile(r"^([01]?\d|2[0-3]):([0-5]\d)$")


def parse_clock(text: str, flag: str = "--start") -> float:
    """Minutes after midnight of ``HH:MM`` (00:00 to 23:59).

    Raises
    ------
    MatapInputError
        Not a clock time; the message names ``flag``.
    """
    m = _CLOCK.match(str(text).strip())
    if not m:
        raise MatapInputError(f'{flag}: must be a clock time HH:MM (00:00-23:59), got "{text}"')
    return 60.0 * int(m.group(1)) + int(m.group(2))


def clock(minutes: float) -> str:
    """``HH:MM`` of a time in minutes after midnight (rounded), ``+Nd HH:MM`` past a day."""
    total = int(math.floor(minutes + 0.5))
    day, rest = divmod(total, 24 * 60)
    hh, mm = divmod(rest, 60)
    return (f"+{day}d " if day else "") + f"{hh:02d}:{mm:02d}"


def location(inst: Instance, task: int) -> str:
    """Where a task happens, from the generator's ``meta``: the rack (room, floor, aisle,
    position) of a process, the workstations for a load or unload; else the named place of
    ``meta.task_node``; "" when the instance says nothing."""
    meta = inst.meta or {}
    ticket = inst.tickets[task] if inst.tickets else None
    kind = inst.kinds[task] if inst.kinds else None
    for t in meta.get("tickets", []) or []:
        if isinstance(t, dict) and t.get("id") == ticket:
            if kind == "process":
                return (f"{t.get('room')} floor {t.get('floor')} aisle {t.get('aisle')} "
                        f"position {t.get('rack')}")
            if kind in ("load", "unload"):
                return "workstations"
    try:
        names = meta["nodes"]["names"]
        return str(names[int(meta["task_node"][task])])
    except (KeyError, IndexError, TypeError, ValueError):
        return ""


def rows(inst: Instance, sequences: Sequence[Sequence[int]], start: np.ndarray, end: np.ndarray
         ) -> list[dict[str, Any]]:
    """One dict per (agent, task) with the keys of :data:`COLUMNS` (times as floats)."""
    out = []
    for a, seq in enumerate(sequences):
        for t in [int(v) for v in seq]:
            out.append({
                "agent": inst.agent_ids[a], "task": inst.task_ids[t],
                "ticket": (inst.tickets[t] if inst.tickets else None) or "",
                "kind": (inst.kinds[t] if inst.kinds else None) or "",
                "location": location(inst, t),
                "start": float(start[t]), "end": float(end[t]),
            })
    return out


def _minutes_per_unit(inst: Instance) -> float:
    unit = (inst.time_unit or "min").strip().lower()
    if unit not in _MINUTES_PER:
        raise MatapInputError(f'--start: needs the instance time unit min, s or h, got "{unit}"')
    return _MINUTES_PER[unit]


def check_output(path: str | None, flag: str = "--timetable", *, json_too: bool = False) -> None:
    """Refuse a timetable path that cannot be written (before any work is done); ``-`` (stdout)
    is refused beside ``--json``, whose object is the only thing printed on stdout."""
    if path == "-" and json_too:
        raise MatapInputError(f"{flag}: - (stdout) cannot be combined with --json")
    if path is None or path == "-":
        return
    p = Path(path)
    if p.is_dir():
        raise MatapInputError(f"{flag}: {p} is a folder, expected a .csv file")
    if p.parent != Path("") and not p.parent.is_dir():
        raise MatapInputError(f"{flag}: folder {p.parent} does not exist")


def write(path: str, inst: Instance, sequences: Sequence[Sequence[int]], start: np.ndarray,
          end: np.ndarray, *, day_start: float | None = None) -> str:
    """Write the timetable as CSV to ``path`` (``-``: stdout); returns ``path``.

    ``day_start``: minutes after midnight of time 0; the times are then clock times.
    """
    scale = _minutes_per_unit(inst) if day_start is not None else 1.0
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows(inst, sequences, start, end):
        if day_start is None:
            s, e = f"{r['start']:.2f}", f"{r['end']:.2f}"
        else:
            s, e = clock(day_start + r["start"] * scale), clock(day_start + r["end"] * scale)
        w.writerow([r["agent"], r["task"], r["ticket"], r["kind"], r["location"], s, e])
    if path == "-":
        sys.stdout.write(buf.getvalue())
    else:
        from .jsonio import atomic_write

        atomic_write(path, buf.getvalue().encode("utf-8"))  # whole or nothing, no *.tmp left
    return path
