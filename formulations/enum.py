"""``enum``: exhaustive search over MDP action orders with bound pruning (an exact oracle).

Depth-first branch and bound over the actions of :class:`matap.mdp.State` (plain valid-action
mask: a dead end is simply a leaf without a plan). Every feasible plan has a topological order of
its tasks, and taking the tasks in that order is valid, so the search space holds every feasible
plan and the best leaf is optimal. Three reductions keep it exact:

* commutation: two consecutive actions with disjoint agents lead to the same state in either
  order, so the search only takes them with increasing task index;
* twins: agents of one skill with the same ready time, transfers and no ``next`` are
  interchangeable until first used, so only the lowest-indexed unused twin is tried;
* bounds: a node is cut when a lower bound on the objective (each remaining task completes no
  earlier than the best agent of each required skill can reach it, from where it is now or from
  any task by the cheapest transfer into it) reaches the incumbent.

Meant for instances up to about 8 tasks.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from matap.graph import twin_representative
from matap.instance import Instance
from matap.mdp import State
from matap.result import Result

from ._arcs import min_transfer_in


class _Search:
    def __init__(self, inst: Instance, objective: str, deadline: float, node_limit: int | None):
        self.inst = inst
        self.obj = objective
        self.deadline = deadline
        self.node_limit = node_limit
        self.twins = twin_representative(inst)
        self.min_in = min_transfer_in(inst)
        self.best = np.inf
        self.best_actions: list | None = None
        self.nodes = 0
        self.complete = True
        self.dead_ends = 0

    def lower_bound(self, st: State, acc: float) -> float:
        inst = self.inst
        R = np.flatnonzero(st.remaining)
        if not len(R):
            return acc
        # earliest start of each remaining task per agent: from where it is now, or after its
        # current ready time from any task (ready only grows, transfers at least min_in)
        start = np.minimum(st.avail[:, R], st.ready[:, None] + self.min_in[:, R])
        bound_now = st.bound[:, None] == R[None, :]
        start = np.where(bound_now, st.avail[:, R], start)
        lb = np.zeros(len(R))
        for s in range(inst.n_skills):
            ag = inst.agents_of_skill[s]
            if not len(ag):
                continue
            m = start[ag].min(axis=0)
            lb = np.where(inst.required[R, s], np.maximum(lb, m), lb)
        z = lb + inst.duration[R]
        if self.obj == "csum":
            return acc + float(z.sum())
        return max(acc, float(z.max()))

    def children(self, st: State, last: tuple[int, tuple[int, ...]] | None):
        tasks = np.flatnonzero(st.plain_valid_tasks())
        out = []
        for t in tasks.tolist():
            cands = []
            for c in st.skill_candidates(t):
                seen, keep = set(), []
                for a in c.tolist():
                    k = self.twins[a] if st.pos[a] < 0 else -1 - a
                    if k in seen:
                        continue
                    seen.add(k)
                    keep.append(a)
                cands.append(keep)
            for agents in itertools.product(*cands):
                if last is not None and t < last[0] and not set(agents) & set(last[1]):
                    continue
                out.append((st.completion_time(t, agents), t, agents))
        out.sort()
        return out

    def run(self, st: State, acc: float, last) -> None:
        self.nodes += 1
        if (self.nodes & 255) == 0 and time.perf_counter() > self.deadline:
            self.complete = False
        if self.node_limit is not None and self.nodes > self.node_limit:
            self.complete = False
        if not self.complete:
            return
        if st.done:
            if acc < self.best - 1e-9:
                self.best = acc
                self.best_actions = list(st.actions)
            return
        kids = self.children(st, last)
        if not kids:
            self.dead_ends += 1
            return
        for z, t, agents in kids:
            new_acc = acc + z if self.obj == "csum" else max(acc, z)
            child = st.copy()
            child.step(t, agents, check=False)
            if self.lower_bound(child, new_acc) >= self.best - 1e-9:
                continue
            self.run(child, new_acc, (t, agents))
            if not self.complete:
                return


def search(inst: Instance, objective: str, *, time_limit: float | None = None,
           node_limit: int | None = None) -> tuple[_Search, State]:
    """Run the branch and bound; returns the search record and the root state."""
    deadline = time.perf_counter() + (float("inf") if time_limit is None else time_limit)
    root = State(inst, safe=False)
    srch = _Search(inst, objective, deadline, node_limit)
    const = float(inst.ready.sum()) if objective == "csum" else float(inst.ready.max(initial=0.0))
    srch.run(root, const, None)
    return srch, root


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          node_limit: int | None = None) -> Result:
    """Exact optimum by exhaustive search (status ``optimal`` or ``infeasible`` when complete)."""
    t0 = time.perf_counter()
    srch, root = search(inst, objective, time_limit=time_limit, node_limit=node_limit)
    plan = None
    if srch.best_actions is not None:
        st = State(inst, safe=False)
        for t, agents in srch.best_actions:
            st.step(t, agents, check=False)
        plan = st.plan()
    if srch.complete:
        status = "optimal" if plan is not None else "infeasible"
        bound = srch.best if plan is not None else None
    else:
        status = "feasible" if plan is not None else "unknown"
        const = float(inst.ready.sum()) if objective == "csum" else float(inst.ready.max(initial=0.0))
        bound = srch.lower_bound(root, const)
    return Result("enum", objective, plan, None if plan is None else float(srch.best),
                  None if bound is None else float(bound), status, time.perf_counter() - t0,
                  {"nodes": srch.nodes})
