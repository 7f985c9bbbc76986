"""Helpers shared by the exact models (:mod:`matap.formulations.mip`, :mod:`.cpsat`).

Both models work on the same *arc structure*: for every agent a, the tasks it may serve (those
that need its skill and are not bound to another agent through an initial ``next`` chain), the
first tasks it may take after its initial task i(a), the arcs u -> v it may follow, and the tasks
after which it may stop. Constraints (d) and (e) are applied here, as fixed arcs: a task with an
s-successor has one outgoing s-arc, a task with an s-predecessor one incoming s-arc, and an
agent's ``next`` is its only first task. Arcs u -> v where v precedes u in the precedence order
are dropped (they would close a circular wait).

Also here: time windows valid for every plan whose objective does not exceed a known plan's
(earliest starts from ready times and chains, latest completions from an upper bound), a quick
upper-bound plan (dispatching rules when :mod:`matap.heuristics.rules` exists, else a greedy
roll-out of the MDP), interchangeable-agent classes, and the left-shifted schedule of a plan on
any (possibly scaled and rounded) copy of the time data.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from matap.graph import topological_order, twin_classes
from matap.instance import Instance
from matap.mdp import InfeasibleInstance, State
from matap.plan import Plan, evaluate
from matap.result import Result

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


def earliest_starts(inst: Instance, arcs: ArcStructure, td: TimeData) -> np.ndarray:
    """A lower bound on y_v valid for every feasible plan.

    Per required skill s: the s-predecessor's earliest completion plus the cheapest transfer, or
    the ``next`` agent's ready time plus its initial transfer, or the best eligible agent's
    ready time plus the cheapest way into v (an agent starts no task before its ready time).
    """
    T = inst.n_tasks
    es = np.zeros(T)
    elig: dict[tuple[int, int], list[int]] = {}
    for a in range(inst.n_agents):
        s = int(inst.agent_skill[a])
        for t in arcs.tasks[a].tolist():
            elig.setdefault((s, t), []).append(a)
    into = [np.full(T, np.inf) for _ in range(inst.n_agents)]  # cheapest dur_u + delta_auv
    for a in range(inst.n_agents):
        m = into[a]
        for u, v in arcs.arcs[a]:
            m[v] = min(m[v], td.duration[u] + td.trans[a][u, v])
        for v in arcs.first[a]:
            if v >= 0:
                m[v] = min(m[v], td.init[a, v])
    for v in arcs.order:
        lb = 0.0
        for s in inst.task_skills[v].tolist():
            ags = elig.get((s, v), [])
            if not ags:
                continue
            u = int(inst.pred[s, v])
            if u >= 0:
                c = es[u] + td.duration[u] + min(td.trans[a][u, v] for a in ags)
            else:
                c = min(td.ready[a] + into[a][v] for a in ags)
            lb = max(lb, c)
        es[v] = lb
    return es


def tails(inst: Instance, td: TimeData, arcs: ArcStructure) -> np.ndarray:
    """q_u: a lower bound on (end of the schedule) - z_u from the precedence chains after u."""
    T = inst.n_tasks
    q = np.zeros(T)
    for u in reversed(arcs.order):
        for s in range(inst.n_skills):
            v = int(inst.succ[s, u])
            if v >= 0:
                ags = inst.agents_of_skill[s].tolist()
                d = min(td.trans[a][u, v] for a in ags)
                q[u] = max(q[u], d + td.duration[v] + q[v])
    return q


def safe_horizon(inst: Instance, td: TimeData) -> float:
    """An upper bound on every completion time of every feasible plan's schedule.

    The latest task ends at the end of a chain of waits through distinct tasks, each adding its
    duration and at most the largest transfer into it.
    """
    T = inst.n_tasks
    if T == 0:
        return td.const("cmax")
    max_in = td.init.max(axis=0) if inst.n_agents else np.zeros(T)
    for m in td.trans:
        mm = m.copy()
        np.fill_diagonal(mm, 0.0)
        max_in = np.maximum(max_in, mm.max(axis=0))
    return float(td.ready.max(initial=0.0) + (td.duration + max_in).sum())


def completion_caps(
    inst: Instance, objective: str, td: TimeData, es: np.ndarray, q: np.ndarray,
    ub: float | None,
) -> np.ndarray:
    """Upper bounds on z_v valid for every plan whose objective is at most ``ub``.

    Without ``ub`` the safe horizon; with it, for cmax ``ub - q_v``, for csum ``ub`` minus the
    constant and every other task's earliest completion.
    """
    T = inst.n_tasks
    cap = np.full(T, safe_horizon(inst, td))
    if ub is not None:
        if objective == "cmax":
            cap = np.minimum(cap, ub - q)
        else:
            low = es + td.duration
            cap = np.minimum(cap, ub - td.const("csum") - (low.sum() - low))
    return np.maximum(cap, es + td.duration)


def left_shift(inst: Instance, plan: Plan, td: TimeData) -> tuple[np.ndarray, np.ndarray] | None:
    """Start and completion times of a (feasible) plan by equation (1) on the data ``td``."""
    T = inst.n_tasks
    prev: list[list[tuple[int, int]]] = [[] for _ in range(T)]
    for a, seq in enumerate(plan.sequences):
        p = -1
        for v in seq.tolist():
            prev[v].append((a, p))
            p = v
    y = np.zeros(T)
    z = np.zeros(T)
    order = topological_plan_order(inst, plan)
    if order is None:
        return None
    for v in order:
        t = 0.0
        for a, u in prev[v]:
            r = td.ready[a] + td.init[a, v] if u < 0 else z[u] + td.trans[a][u, v]
            t = max(t, r)
        y[v], z[v] = t, t + td.duration[v]
    return y, z


def topological_plan_order(inst: Instance, plan: Plan) -> list[int] | None:
    """Tasks in an order where every task comes after its predecessor in each agent's
    sequence; None on a circular wait."""
    T = inst.n_tasks
    waiting = np.zeros(T, dtype=np.int64)
    children: list[list[int]] = [[] for _ in range(T)]
    for seq in plan.sequences:
        s = seq.tolist()
        for u, v in zip(s, s[1:], strict=False):
            waiting[v] += 1
            children[u].append(v)
    stack = [v for v in range(T) if waiting[v] == 0]
    out = []
    while stack:
        v = stack.pop()
        out.append(v)
        for c in children[v]:
            waiting[c] -= 1
            if waiting[c] == 0:
                stack.append(c)
    return out if len(out) == T else None


# ---------------------------------------------------------------------- upper-bound plans
def greedy_plan(inst: Instance, objective: str, *, rule: str = "ect") -> Plan:
    """Roll out the dead-end-safe MDP: each step takes the valid task that completes earliest
    (``rule="ect"``) or starts earliest (``"est"``), with the earliest agents.

    Raises :class:`matap.mdp.InfeasibleInstance` when no plan exists.
    """
    st = State(inst, safe=True)
    dur = inst.duration
    while not st.done:
        best = None
        for t in np.flatnonzero(st.valid_tasks()).tolist():
            ag = st.earliest_agents(t)
            z = st.completion_time(t, ag)
            key = (z, t) if rule == "ect" else (z - dur[t], -dur[t], t)
            if best is None or key < best[0]:
                best = (key, t, ag)
        assert best is not None  # safe mode never dead-ends
        st.step(best[1], best[2], check=False)
    return st.plan()


def upper_bound_plan(
    inst: Instance, objective: str, *, use_enum: bool = False, enum_time: float = 1.0
) -> tuple[Plan, float, str]:
    """A good feasible plan quickly: the best of the dispatching rules (when the module
    exists), two greedy MDP roll-outs and, optionally, a time-boxed ``enum``.

    Returns (plan, objective value, name of the method that found it). Raises
    :class:`matap.mdp.InfeasibleInstance` when no plan exists.
    """
    cands: list[tuple[Plan, str]] = []
    for rule in ("ect", "est"):
        cands.append((greedy_plan(inst, objective, rule=rule), f"greedy-{rule}"))
    try:  # written in parallel; optional
        from matap.heuristics import rules  # type: ignore[attr-defined]

        for name in ("solve_spt", "solve_lpt", "solve_fcfs"):
            fn = getattr(rules, name, None)
            if fn is None:
                continue
            try:
                r = fn(inst, objective)
            except Exception:  # noqa: BLE001 - a heuristic's failure must not stop the model
                continue
            if r.plan is not None:
                cands.append((r.plan, name[6:]))
    except ImportError:
        pass
    if use_enum:
        from matap.formulations import enum

        r = enum.solve(inst, objective, time_limit=enum_time)
        if r.plan is not None:
            cands.append((r.plan, "enum"))
    best: tuple[Plan, float, str] | None = None
    for plan, name in cands:
        sch = evaluate(inst, plan)
        if sch.feasible and (best is None or sch.objective(objective) < best[1] - 1e-12):
            best = (plan, float(sch.objective(objective)), name)
    if best is None:
        raise RuntimeError("no heuristic produced a feasible plan")
    return best


def start_plan(
    inst: Instance, objective: str, hint: str | Plan | None = None, *,
    time_limit: float | None = None, seed: int = 0, use_enum: bool = False,
    enum_time: float = 0.5,
) -> tuple[Plan, float, str]:
    """The starting plan of an exact model or of ``lns``: (plan, objective value, source).

    ``hint`` is None (the best fast method: :func:`upper_bound_plan`), the name of any
    registered method (:mod:`matap.methods`; it runs with ``time_limit`` and ``seed``), or a
    :class:`~matap.plan.Plan` of this instance. The plan is re-scored by the evaluator.

    Raises
    ------
    MatapInputError
        ``hint`` names no registered method, or is a plan the evaluator rejects on ``inst``
        (e.g. a plan written for another instance).
    matap.mdp.InfeasibleInstance
        The instance has no feasible plan.
    """
    from matap.errors import MatapInputError

    if hint is None:
        return upper_bound_plan(inst, objective, use_enum=use_enum, enum_time=enum_time)
    if isinstance(hint, Plan):
        if len(hint.sequences) != inst.n_agents:
            raise MatapInputError(f"hint: the plan has {len(hint.sequences)} agents, instance "
                                  f"{inst.name!r} has {inst.n_agents}")
        sch = evaluate(inst, hint)
        if not sch.feasible:
            raise MatapInputError(f"hint: the plan is not feasible for instance {inst.name!r}: "
                                  f"{sch.reason}")
        return hint, float(sch.objective(objective)), str(hint.meta.get("method", "plan"))
    from matap import methods

    if not isinstance(hint, str) or hint not in methods.METHODS:
        raise MatapInputError(f"hint: unknown method {hint!r} (known: {', '.join(methods.METHODS)})")
    res = methods.solve(hint, inst, objective, time_limit=time_limit, seed=seed)
    if res.plan is None:
        if res.status == "infeasible":
            raise InfeasibleInstance(f"hint method {hint} found the instance infeasible")
        plan, value, src = upper_bound_plan(inst, objective)  # e.g. a time-out without a plan
        return plan, value, f"{src} (hint {hint} found none)"
    return res.plan, float(res.value), hint


def hint_time(time_limit: float | None, share: float = 0.2) -> float | None:
    """The time given to a hint method: ``share`` of the caller's limit (None: its default)."""
    return None if time_limit is None else max(0.05, share * float(time_limit))


def feasibility_precheck(inst: Instance) -> bool:
    """True when a feasible plan exists (the exact completability search of the MDP)."""
    try:
        State(inst, safe=True)
    except InfeasibleInstance:
        return False
    return True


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


def trivial_result(method: str, inst: Instance, objective: str, t0: float) -> Result | None:
    """The result for an instance without tasks (the empty plan is optimal), else None."""
    if inst.n_tasks:
        return None
    plan = Plan.from_lists([[] for _ in range(inst.n_agents)])
    v = float(evaluate(inst, plan).objective(objective))
    return Result(method, objective, plan, v, v, "optimal", time.perf_counter() - t0)


def infeasible_result(method: str, objective: str, t0: float, **meta) -> Result:
    return Result(method, objective, None, None, None, "infeasible", time.perf_counter() - t0,
                  dict(meta))


@contextlib.contextmanager
def quiet_stdout(active: bool = True) -> Iterator[None]:
    """Silence file descriptor 1 (C libraries print banners there, which would break
    ``--json``)."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as dn:
            os.dup2(dn.fileno(), 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def close(a: float, b: float, tol: float = 1e-6) -> bool:
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def ceil_tol(x: float, tol: float = 1e-9) -> float:
    """ceil(x) that does not round 3.0000000001 up to 4."""
    return float(math.ceil(x - tol * max(1.0, abs(x))))


# ---------------------------------------------------------------------- valid inequalities
@dataclass(frozen=True)
class SkillLoad:
    """The work of one skill: its tasks and the agents' busy time on each.

    Each agent of skill s is busy on v from y_v - m_v to z_v, where m_v is the cheapest
    transfer into v (from i(a) or any allowed task); these intervals never overlap within one
    agent's sequence, and none starts before the agent's ready time.
    """

    skill: int
    tasks: np.ndarray
    busy: np.ndarray  # duration_v + m_v
    release: np.ndarray  # max(earliest start - m_v, smallest ready time)
    n_agents: int
    ready_sum: float
    ready_min: float
    block_w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    block_p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    block_const: float = 0.0

    def csum_bound(self) -> float:
        """A lower bound on the sum of z_v over the skill's tasks: the best of two.

        Tasks: with one agent, preemptive shortest-remaining-time on the busy intervals with
        releases (the optimum of 1|r_j,pmtn|sum C_j); with m agents, shortest-busy-first from the
        smallest ready time (the optimum of P||sum C_j).

        Blocks (a chain on the skill is done by one agent without a break): block J with k_J
        tasks and busy time p_J starts at S_J and its tasks end no earlier than S_J plus their
        prefix of p_J, so the sum is at least sum_J k_J S_J + const; sum_J k_J (S_J + p_J) is a
        weighted completion time on m agents, bounded by Smith's rule on one agent m times faster
        plus (m-1)/(2m) sum k_J p_J (Eastman, Even and Isaacs, 1964).
        """
        n = len(self.tasks)
        if n == 0:
            return 0.0
        if self.n_agents == 1:
            lb_tasks = _srpt(self.busy, self.release)
        else:
            p = np.sort(self.busy)[::-1]  # longest first: multiplier 1, 1, ..., 2, 2, ...
            mult = np.arange(n) // self.n_agents + 1
            lb_tasks = float(n * self.ready_min + (p * mult).sum())
        lb_blocks = 0.0
        if len(self.block_w):
            w, p, m = self.block_w, self.block_p, self.n_agents
            order = np.argsort(-(w / np.maximum(p, 1e-12)), kind="stable")
            wspt = float((w[order] * np.cumsum(p[order])).sum())
            lb_blocks = (wspt / m + (m - 1) / (2 * m) * float((w * p).sum())
                         + float(w.sum()) * self.ready_min + self.block_const)
        return max(lb_tasks, lb_blocks)

    def cmax_bound(self) -> float:
        """A lower bound on the makespan: the agents' ready times plus the total busy time,
        shared as evenly as possible."""
        if len(self.tasks) == 0:
            return 0.0
        return float((self.ready_sum + self.busy.sum()) / self.n_agents)


def _srpt(p: np.ndarray, r: np.ndarray) -> float:
    """Sum of completion times of preemptive SRPT on one machine (optimal for 1|r,pmtn|sum C)."""
    import heapq

    order = np.argsort(r, kind="stable")
    rem: list[tuple[float, int]] = []
    t = 0.0
    total = 0.0
    k = 0
    n = len(p)
    while k < n or rem:
        if not rem:
            t = max(t, float(r[order[k]]))
        while k < n and r[order[k]] <= t + 1e-12:
            heapq.heappush(rem, (float(p[order[k]]), int(order[k])))
            k += 1
        left, j = heapq.heappop(rem)
        nxt = float(r[order[k]]) if k < n else np.inf
        if t + left <= nxt + 1e-12:
            t += left
            total += t
        else:
            heapq.heappush(rem, (left - (nxt - t), j))
            t = nxt
    return total


def skill_loads(inst: Instance, arcs: ArcStructure, td: TimeData,
                es: np.ndarray) -> list[SkillLoad]:
    """One :class:`SkillLoad` per skill with tasks."""
    T = inst.n_tasks
    m_in = np.full((inst.n_skills, T), np.inf)
    for a in range(inst.n_agents):
        s = int(inst.agent_skill[a])
        for u, v in arcs.arcs[a]:
            m_in[s, v] = min(m_in[s, v], td.trans[a][u, v])
        for v in arcs.first[a]:
            if v >= 0:
                m_in[s, v] = min(m_in[s, v], td.init[a, v])
    out = []
    for s in range(inst.n_skills):
        tasks = np.flatnonzero(inst.required[:, s])
        ags = inst.agents_of_skill[s]
        if not len(tasks) or not len(ags):
            continue
        mv = np.where(np.isfinite(m_in[s, tasks]), m_in[s, tasks], 0.0)
        busy = td.duration[tasks] + mv
        rmin = float(td.ready[ags].min())
        rel = np.maximum(es[tasks] - mv, rmin)
        pos = {int(t): k for k, t in enumerate(tasks.tolist())}
        bw, bp, bconst = [], [], 0.0
        for blk in blocks(inst, s):
            pre = 0.0
            prefixes = []
            for t in blk:
                pre += float(busy[pos[t]])
                prefixes.append(pre)
            bw.append(len(blk))
            bp.append(pre)
            bconst += sum(prefixes) - len(blk) * pre
        out.append(SkillLoad(s, tasks, busy, rel, len(ags), float(td.ready[ags].sum()), rmin,
                             np.asarray(bw, float), np.asarray(bp, float), bconst))
    return out
