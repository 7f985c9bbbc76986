"""The arc structure shared by the exact models (:mod:`.mip`, :mod:`.cpsat`, :mod:`.lns`).

For every agent a: the tasks it may serve (those that need its skill and are not bound to
another agent through an initial ``next`` chain), the first tasks it may take after its initial
task i(a), the arcs u -> v it may follow, and the tasks after which it may stop. Constraints (d)
and (e) are applied here, as fixed arcs: a task with an s-successor has one outgoing s-arc, a
task with an s-predecessor one incoming s-arc, and an agent's ``next`` is its only first task.
Arcs u -> v where v precedes u in the precedence order are dropped (they would close a circular
wait). Also: the time data a model reads (:class:`TimeData`), precedence blocks, the
canonical form of a plan under twin-agent symmetry, and reading a plan back from arcs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from matap.graph import topological_order, twin_classes
from matap.instance import Instance
from matap.plan import Plan

START = -1  # the initial task i(a) as an arc end point
STOP = -2  # the "end" of an agent's path


@dataclass(frozen=True)
class TimeData:
    """The time data a model uses (float for the MIP, scaled integers for CP-SAT).

    ``trans[a]`` is agent a's (T, T) transfer matrix, ``init[a, v]`` delta_av.
    """

    duration: np.ndarray
    ready: np.ndarray
    init: np.ndarray
    trans: tuple[np.ndarray, ...]

    @classmethod
    def of(cls, inst: Instance) -> TimeData:
        return cls(
            np.asarray(inst.duration, dtype=float),
            np.asarray(inst.ready, dtype=float),
            np.asarray(inst.initial_transfer, dtype=float),
            tuple(np.asarray(inst.agent_transfer(a), dtype=float) for a in range(inst.n_agents)),
        )

    def map(self, f) -> TimeData:
        """Apply ``f`` to every array (e.g. scale and round)."""
        return TimeData(f(self.duration), f(self.ready), f(self.init),
                        tuple(f(m) for m in self.trans))

    def const(self, objective: str) -> float:
        """The initial tasks' share of the objective (sum or max of the ready times)."""
        if objective == "csum":
            return float(self.ready.sum())
        return float(self.ready.max()) if len(self.ready) else 0.0


@dataclass
class ArcStructure:
    """Which arcs each agent may use (constraints (d) and (e) applied as fixed arcs).

    Attributes
    ----------
    tasks : list of int arrays
        ``tasks[a]``: the tasks agent a may serve.
    first : list of lists
        ``first[a]``: tasks a may take right after i(a) (STOP in it when a may stay idle).
    arcs : list of lists of (u, v)
        Task-to-task arcs a may follow.
    last : list of lists
        Tasks after which a may stop.
    fixed : (S, T) int array
        The only agent allowed on t for skill s (an initial ``next`` chain), -1 where free.
    before : (T, T) bool array
        ``before[u, v]``: u precedes v in the union of the precedence chains.
    """

    tasks: list[np.ndarray]
    first: list[list[int]]
    arcs: list[list[tuple[int, int]]]
    last: list[list[int]]
    fixed: np.ndarray
    before: np.ndarray
    order: list[int] = field(default_factory=list)


def arc_structure(inst: Instance) -> ArcStructure:
    """The candidate arcs of every agent (see the module docstring)."""
    T, S, A = inst.n_tasks, inst.n_skills, inst.n_agents
    order = topological_order(inst.succ, inst.pred, depth_first=True)
    before = np.zeros((T, T), dtype=bool)
    for u in reversed(order):  # successors first
        for s in range(S):
            v = int(inst.succ[s, u])
            if v >= 0:
                before[u, v] = True
                before[u] |= before[v]
    fixed = np.full((S, T), -1, dtype=np.int64)
    for a in np.flatnonzero(inst.next_task >= 0).tolist():
        s, t = int(inst.agent_skill[a]), int(inst.next_task[a])
        while t >= 0:
            fixed[s, t] = a
            t = int(inst.succ[s, t])
    tasks, first, arcs, last = [], [], [], []
    for a in range(A):
        s = int(inst.agent_skill[a])
        cand = [t for t in range(T) if inst.required[t, s] and fixed[s, t] in (-1, a)]
        tasks.append(np.asarray(cand, dtype=np.int64))
        heads = [v for v in cand if inst.pred[s, v] < 0 and fixed[s, v] < 0]
        if inst.next_task[a] >= 0:
            first.append([int(inst.next_task[a])])
        else:
            first.append(heads + [STOP])
        ar: list[tuple[int, int]] = []
        la: list[int] = []
        for u in cand:
            w = int(inst.succ[s, u])
            if w >= 0:
                ar.append((u, w))
                continue
            la.append(u)
            ar.extend((u, v) for v in heads if v != u and not before[v, u])
        arcs.append(ar)
        last.append(la)
    return ArcStructure(tasks, first, arcs, last, fixed, before, order)


def min_transfer_in(inst: Instance) -> np.ndarray:
    """(A, T): the cheapest transfer agent a can make into task t from any other task (inf
    with a single task)."""
    A, T = inst.n_agents, inst.n_tasks
    out = np.full((A, T), np.inf)
    if T > 1:
        for a in range(A):
            m = inst.agent_transfer(a).astype(float)
            np.fill_diagonal(m, np.inf)
            out[a] = m.min(axis=0)
    return out


def blocks(inst: Instance, s: int) -> list[list[int]]:
    """The maximal precedence chains on skill s among the tasks that require s (single tasks
    included), each in chain order. One agent of skill s does a whole block without a break."""
    out = []
    for v in np.flatnonzero(inst.required[:, s] & (inst.pred[s] < 0)).tolist():
        blk = [v]
        while inst.succ[s, blk[-1]] >= 0:
            blk.append(int(inst.succ[s, blk[-1]]))
        out.append(blk)
    return out


def canonical_plan(inst: Instance, plan: Plan) -> Plan:
    """The same schedule with interchangeable agents' sequences ordered by first task index
    (idle last), so that the plan satisfies the models' symmetry-breaking rows (a hint or warm
    start that breaks them would be rejected by the solver)."""
    seqs = [s.copy() for s in plan.sequences]
    T = inst.n_tasks
    for grp in twin_classes(inst):
        got = sorted((seqs[a] for a in grp), key=lambda q: int(q[0]) if len(q) else T)
        for a, q in zip(grp, got, strict=True):
            seqs[a] = q
    return Plan(tuple(seqs), dict(plan.meta))


def plan_from_successors(inst: Instance, nxt: Sequence[dict[int, int]]) -> Plan | None:
    """Follow each agent's successor map from START until STOP; None if a map is broken."""
    seqs = []
    for a in range(inst.n_agents):
        m = nxt[a]
        seq = []
        u = m.get(START, STOP)
        seen = set()
        while u != STOP:
            if u in seen or u is None:
                return None
            seen.add(u)
            seq.append(u)
            u = m.get(u, STOP)
        seqs.append(seq)
    return Plan.from_lists(seqs)
