"""Time windows valid for every plan whose objective does not exceed a known plan's: earliest
starts (ready times, cheapest transfers, chains), chain tails, a safe horizon, latest
completions from an upper bound, and the left-shifted schedule of a plan on any (possibly
scaled and rounded) copy of the time data."""

from __future__ import annotations

import numpy as np

from matap.graph import kahn, sequence_graph
from matap.instance import Instance
from matap.plan import Plan

from ._arcs import ArcStructure, TimeData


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
    waiting, children = sequence_graph(plan, T)
    out = kahn(waiting, children, [v for v in range(T) if waiting[v] == 0])
    return out if len(out) == T else None
