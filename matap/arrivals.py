"""Dynamic arrivals: tickets held back until their release time (``matap simulate --arrivals``,
docs/replanning.md).

A document is a JSON list of ``{"time": t, "ticket": id}`` (:func:`parse_arrivals`); the
simulator (:mod:`matap.simulate`) releases each ticket's tasks at its time with a re-plan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MatapInputError
from .instance import MAX_TIME, Instance


@dataclass(frozen=True)
class Arrival:
    """Ticket ``ticket`` (a ``ticket`` label of the instance) becomes known at ``time``."""

    time: float
    ticket: str


def parse_arrivals(doc: Any, inst: Instance, where: str = "arrivals") -> tuple[Arrival, ...]:
    """Validate an arrivals document: a JSON list of ``{"time": t, "ticket": id}``.

    Each ticket is a ``ticket`` label of ``inst``, listed at most once, released at a finite
    time >= 0. Its tasks are held back until then; a precedence link or an agent's initial
    ``next`` may not reach into a held ticket from outside it. A time is at most
    :data:`matap.instance.MAX_TIME`, the cap of every time of an instance.

    Raises
    ------
    MatapInputError
        One line naming the entry at fault.
    """
    if not isinstance(doc, list):
        raise MatapInputError(f"{where}: must be a list of {{\"time\": t, \"ticket\": id}}")
    labels = {t for t in inst.tickets if t is not None}
    seen: set[str] = set()
    out = []
    for k, e in enumerate(doc):
        w = f"{where}[{k}]"
        if not isinstance(e, dict) or set(e) - {"time", "ticket"} or "ticket" not in e \
                or "time" not in e:
            raise MatapInputError(f"{w}: must be an object with the keys time and ticket")
        t, tk = e["time"], e["ticket"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or t < 0 or (
                isinstance(t, float) and not math.isfinite(t)):
            raise MatapInputError(f"{w}.time: must be a number >= 0, got {t!r}")
        if t > MAX_TIME:  # as every time of an instance (exact ints: no overflow on huge ones)
            shown = format(t, "g") if isinstance(t, float) else (
                str(t) if len(str(t)) <= 20 else f"a number with {len(str(t))} digits")
            raise MatapInputError(f"{w}.time: must be at most {MAX_TIME:g} (the largest time "
                                  f"value), got {shown}")
        if not isinstance(tk, str) or tk not in labels:
            raise MatapInputError(f"{w}.ticket: unknown ticket {tk!r}")
        if tk in seen:
            raise MatapInputError(f"{w}.ticket: ticket {tk!r} listed twice")
        seen.add(tk)
        out.append(Arrival(float(t), tk))
    release = release_times(inst, out)
    for s in range(inst.n_skills):
        for u in np.flatnonzero(inst.succ[s] >= 0).tolist():
            v = int(inst.succ[s, u])
            if release[u] != release[v]:
                raise MatapInputError(
                    f"{where}: precedence {inst.task_ids[u]} -> {inst.task_ids[v]} joins tasks "
                    "released at different times")
    for a in np.flatnonzero(inst.next_task >= 0).tolist():
        if release[inst.next_task[a]] > 0:
            raise MatapInputError(
                f"{where}: agent {inst.agent_ids[a]}'s initial next task "
                f"{inst.task_ids[inst.next_task[a]]} is held back")
    return tuple(out)


def load_arrivals(path: str | Path, inst: Instance) -> tuple[Arrival, ...]:
    """Read and validate an arrivals file (:func:`parse_arrivals`)."""
    import json

    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise MatapInputError(f"arrivals: cannot read {str(path)!r} as JSON ({e})") from None
    return parse_arrivals(doc, inst, "arrivals")


def release_times(inst: Instance, arrivals: Sequence[Arrival]) -> np.ndarray:
    """(T,) release time of every task: its ticket's arrival time, 0 for the others."""
    when = {a.ticket: a.time for a in arrivals}
    tickets = inst.tickets or (None,) * inst.n_tasks
    return np.asarray([when.get(t, 0.0) if t is not None else 0.0 for t in tickets], dtype=float)
