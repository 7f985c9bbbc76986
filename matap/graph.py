"""Structure of an instance shared by the methods: orders over the precedence links and
interchangeable (twin) agents.

Precedence links are ``succ[s, u] = v`` / ``pred[s, v] = u`` ((S, T) int arrays, -1 = none;
:class:`matap.instance.Instance`): on skill s, the agent that does u does v right after.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # matap.instance itself uses topological_order
    from .instance import Instance
    from .plan import Plan


def topological_order(succ: np.ndarray, pred: np.ndarray, tasks: Sequence[int] | None = None, *,
                      depth_first: bool = False) -> list[int]:
    """Tasks (all, or ``tasks``) in an order compatible with every link among them (Kahn's
    algorithm over the links of all skills).

    Ties: the smallest task index among the tasks whose predecessors are all placed; with
    ``depth_first`` the task a placement has just released goes first (a stack seeded in index
    order, successors pushed in skill order). On a cycle the order is shorter than the task
    set: the tasks left out are those on or after a cycle.
    """
    S = succ.shape[0]
    members = range(succ.shape[1]) if tasks is None else tasks
    inside = None if tasks is None else set(int(t) for t in tasks)
    pending = {}
    for t in members:
        t = int(t)
        pending[t] = sum(1 for s in range(S) if pred[s, t] >= 0
                         and (inside is None or int(pred[s, t]) in inside))
    ready = [t for t in pending if pending[t] == 0]
    out: list[int] = []
    if depth_first:
        ready.sort(reverse=True)
        take, put = ready.pop, ready.append
    else:
        heapq.heapify(ready)
        take, put = (lambda: heapq.heappop(ready)), (lambda v: heapq.heappush(ready, v))
    while ready:
        u = take()
        out.append(u)
        for s in range(S):
            v = int(succ[s, u])
            if v >= 0 and v in pending:
                pending[v] -= 1
                if pending[v] == 0:
                    put(v)
    return out


def twin_classes(inst: Instance) -> list[list[int]]:
    """Groups (size >= 2, agents in index order) of interchangeable agents: same skill, ready
    time, initial transfers and transfers, no ``next``. Swapping the whole sequences of two
    such agents changes no time."""
    groups: dict[tuple, list[int]] = {}
    for a in range(inst.n_agents):
        if inst.next_task[a] >= 0:
            continue
        key = (
            int(inst.agent_skill[a]),
            float(inst.ready[a]),
            inst.initial_transfer[a].tobytes(),
            inst.agent_transfer(a).tobytes(),
        )
        groups.setdefault(key, []).append(a)
    return [g for g in groups.values() if len(g) >= 2]


def twin_representative(inst: Instance) -> np.ndarray:
    """(A,) int: per agent, the smallest index of its twin class (itself when it has no twin)."""
    cls = np.arange(inst.n_agents)
    for g in twin_classes(inst):
        cls[g] = g[0]
    return cls


def link_roots(inst: Instance, within: np.ndarray | None = None) -> np.ndarray:
    """(T,) int: per task, the smallest task of its component under the precedence links of
    every skill (a ticket's chain, or the task alone); with ``within`` ((T,) bool), only links
    between two tasks of ``within`` join."""
    T = inst.n_tasks
    parent = list(range(T))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for s in range(inst.n_skills):
        for u in np.flatnonzero(inst.succ[s] >= 0).tolist():
            v = int(inst.succ[s, u])
            if within is not None and not (within[u] and within[v]):
                continue
            ru, rv = find(u), find(v)
            if ru != rv:
                parent[max(ru, rv)] = min(ru, rv)
    return np.asarray([find(t) for t in range(T)], dtype=np.int64)


def link_components(inst: Instance) -> list[np.ndarray]:
    """The components of :func:`link_roots`, each sorted by task index, in the order of their
    smallest task."""
    groups: dict[int, list[int]] = {}
    for t, r in enumerate(link_roots(inst).tolist()):
        groups.setdefault(r, []).append(t)
    return [np.asarray(g, dtype=np.int64) for g in groups.values()]


def group_index(groups: Sequence[np.ndarray], n: int) -> np.ndarray:
    """(n,) int: per item 0..n-1, the index of the group holding it (each item in one group)."""
    out = np.empty(n, dtype=np.int64)
    for k, g in enumerate(groups):
        out[g] = k
    return out


def kahn(waiting, children: Sequence[Sequence[int]], stack: list[int]) -> list[int]:
    """Kahn's algorithm with a stack: pops the last task of ``stack`` (the caller's seed, its
    order is the tie rule), places it and pushes every child whose ``waiting`` count (number of
    parents not placed, decremented in place) reaches 0. Returns the placed tasks in order
    (shorter than the graph on a cycle)."""
    out: list[int] = []
    while stack:
        v = stack.pop()
        out.append(v)
        for c in children[v]:
            waiting[c] -= 1
            if waiting[c] == 0:
                stack.append(c)
    return out


def sequence_graph(plan: Plan, n_tasks: int) -> tuple[np.ndarray, list[list[int]]]:
    """The graph "u right before v in some agent's sequence" of ``plan``: per task the number
    of such predecessors ((T,) int) and the list of its successors."""
    waiting = np.zeros(n_tasks, dtype=np.int64)
    children: list[list[int]] = [[] for _ in range(n_tasks)]
    for seq in plan.sequences:
        s = seq.tolist()
        for u, v in zip(s, s[1:], strict=False):
            waiting[v] += 1
            children[u].append(v)
    return waiting, children
