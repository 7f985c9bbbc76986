"""Serial schedule generation with idle-gap insertion: the paper's reading of its rules.

Section 5.2 of the paper: the rules walk the tickets in priority order and "assign the agent
within each required category that can begin execution the earliest". Here "can begin the
earliest" counts the idle gaps of an agent's timetable: a task may go wherever it fits between
two tasks already scheduled (transfer in, its duration, transfer out to the next task) without
delaying any of them, or after the agent's last task.

:class:`Timetable` keeps, for every agent, its tasks in order with their start and end times
(the *internal* timetable). :meth:`Timetable.windows` lists the start windows ``[lo, hi]`` of a
task on one agent; :meth:`Timetable.place` finds the task's common start (the earliest time that
every required skill can meet) and inserts it. Rules of the scheme:

* **No delay.** Only gaps where the task fits are used; the times of the tasks already in the
  timetable never change (the property tests check this against a brute-force timetable).
* **Linked agents stay forced.** An agent bound by a precedence link (or by its initial
  ``next``) is the only candidate of its skill, and for a task with a successor on skill s the
  s-agent is placed after its last task, so that the successor can follow right behind it; until
  the successor is placed the agent takes nothing else (it is *bound*, exactly as in the MDP).
* **Agent choice.** ``"join"`` (default): the common start y is the earliest time covered, for
  every required skill, by a window of some allowed agent; each skill then takes the lowest-index
  agent whose window contains y. ``"arrival"``: each skill takes the agent whose own earliest
  window opens first (lowest index on ties), and y is the earliest time those agents share.
* **No circular waits.** Every agent's tasks stay sorted by (start, order of placement): a task
  is never put in front of a task that starts at the same time. So the per-agent sequences have
  a schedule, and the evaluator's times (equation (1): each task as early as its sequences allow)
  are never later than the internal ones.

The task order (which task next) is the caller's: :mod:`matap.heuristics.rules` walks the
rule's priority list through a dead-end-safe :class:`matap.mdp.State`, which also tracks the
bindings.
"""

from __future__ import annotations

import bisect

import numpy as np

from matap.instance import Instance
from matap.plan import Plan

AGENT_CHOICES = ("join", "arrival")
_INF = float("inf")
_STRICT = 1e-9  # a zero-length fit ends this much before the next task's start (no ties)


Window = tuple[float, float, int, int]
"""A start window of a task on one agent, ``(lo, hi, agent, pos)``: any start in [lo, hi] fits
at position ``pos`` of the agent's sequence."""


class Timetable:
    """Per-agent task sequences with their internal start and end times.

    Parameters
    ----------
    inst
        The instance; transfer matrices are copied to nested lists once (fast scalar access).
    """

    def __init__(self, inst: Instance):
        self.inst = inst
        self.tr = [m.tolist() for m in inst.transfer]
        self.tidx = inst.transfer_index.tolist()
        self.init = inst.initial_transfer.tolist()
        self.ready = inst.ready.astype(float).tolist()
        self.dur = inst.duration.astype(float).tolist()
        self.succ = [inst.succ[s].tolist() for s in range(inst.n_skills)]
        self.skill = inst.agent_skill.tolist()
        self.first = inst.next_task.tolist()
        A = inst.n_agents
        self.seq: list[list[int]] = [[] for _ in range(A)]
        self.st: list[list[float]] = [[] for _ in range(A)]
        self.en: list[list[float]] = [[] for _ in range(A)]
        self.start = [_INF] * inst.n_tasks
        self.end = [_INF] * inst.n_tasks

    # ------------------------------------------------------------------ windows
    def windows(self, a: int, t: int, *, last_only: bool = False, after: float = -_INF
                ) -> list[Window]:
        """Start windows of task t on agent a, in time order.

        Position i means between the agent's tasks i-1 (its initial task for i = 0) and i. A
        window is kept when the task fits: start >= previous end + transfer in, and start +
        duration + transfer out <= the next task's start (strictly before it when that sum is
        0). A position inside a precedence chain of the agent (between u and its successor on
        the agent's skill), or before the agent's initial ``next`` task, is closed.
        ``last_only``: only the window after the agent's last task. ``after``: windows that
        end before this time may be left out (the caller knows the start is not earlier).
        """
        m = self.tr[self.tidx[a]]
        seq, st, en = self.seq[a], self.st[a], self.en[a]
        n = len(seq)
        if last_only or n == 0:
            lo = en[-1] + m[seq[-1]][t] if n else self.ready[a] + self.init[a][t]
            return [(lo, _INF, a, n)]
        d = self.dur[t]
        row = m[t]
        succ = self.succ[self.skill[a]]
        i0 = bisect.bisect_left(st, after) if after > -_INF else 0
        if i0 == 0:
            lo = self.ready[a] + self.init[a][t]
            closed = self.first[a] >= 0
        else:
            p = seq[i0 - 1]
            lo = en[i0 - 1] + m[p][t]
            closed = succ[p] >= 0
        out: list[Window] = []
        for i in range(i0, n):
            nx = seq[i]
            if not closed:
                gap = d + row[nx]
                hi = st[i] - gap
                if gap <= 0:
                    hi -= _STRICT
                if hi >= lo:
                    out.append((lo, hi, a, i))
            lo = en[i] + m[nx][t]
            closed = succ[nx] >= 0
        out.append((lo, _INF, a, n))
        return out

    # ------------------------------------------------------------------ placement
    def place(self, t: int, candidates: list[list[tuple[int, bool]]], choice: str = "join"
              ) -> tuple[float, tuple[int, ...]]:
        """Insert task t; returns (start, agents in skill order).

        ``candidates[k]`` lists, for the k-th required skill of t, the allowed agents as
        ``(agent, last_only)``. See the module docstring for ``choice``.
        """
        # skills whose every candidate goes last bound the start from below: gaps that close
        # before that bound are skipped
        per_skill: list[list[Window] | None] = [None] * len(candidates)
        bound = -_INF
        for k, cands in enumerate(candidates):
            if all(last for _, last in cands):
                ws = [w for a, _ in cands for w in self.windows(a, t, last_only=True)]
                per_skill[k] = ws
                bound = max(bound, min(w[0] for w in ws))
        for k, cands in enumerate(candidates):
            if per_skill[k] is None:
                per_skill[k] = [w for a, last in cands
                                for w in self.windows(a, t, last_only=last, after=bound)]
        if choice == "join":
            y = common_start(per_skill)
            chosen = [min((w for w in ws if w[0] <= y <= w[1]), key=_agent) for ws in per_skill]
        elif choice == "arrival":
            firsts = []
            for ws in per_skill:
                best = min(ws, key=_lo_agent)[2]
                firsts.append([w for w in ws if w[2] == best])
            y = common_start(firsts)
            chosen = [next(w for w in ws if w[0] <= y <= w[1]) for ws in firsts]
        else:
            raise ValueError(f"agent_choice: must be one of {AGENT_CHOICES}, got {choice!r}")
        z = y + self.dur[t]
        for _, _, a, i in chosen:
            self.seq[a].insert(i, t)
            self.st[a].insert(i, y)
            self.en[a].insert(i, z)
        self.start[t] = y
        self.end[t] = z
        return y, tuple(w[2] for w in chosen)

    def plan(self, **meta) -> Plan:
        """The per-agent sequences as a plan."""
        return Plan.from_lists(self.seq, meta)

    def times(self) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) of every task in the internal timetable (inf: not placed)."""
        return np.asarray(self.start), np.asarray(self.end)


def common_start(per_skill: list[list[Window]]) -> float:
    """The earliest time y such that every list holds a window [lo, hi] with lo <= y <= hi.

    Each list must end with an unbounded window, so y exists. Fixed point of y <- the largest,
    over the lists, of the earliest covered time >= y.
    """
    y = max(min(w[0] for w in ws) for ws in per_skill)
    while True:
        nxt = y
        for ws in per_skill:
            best = _INF
            for lo, hi, _, _ in ws:
                if hi >= y:
                    c = lo if lo > y else y
                    if c < best:
                        best = c
            if best > nxt:
                nxt = best
        if nxt == y:
            return y
        y = nxt


def _agent(w: Window) -> int:
    return w[2]


def _lo_agent(w: Window) -> tuple[float, int]:
    return (w[0], w[2])
