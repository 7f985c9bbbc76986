"""The best non-delay plan: depth-first search over the choices of the ``-nd`` readings.

A *non-delay plan* is one that the non-delay construction can build: at every step the task is
one of the valid tasks whose earliest start is the smallest
(:func:`matap.heuristics.rules.nondelay_candidates`) and its agents are the ``join`` agents
(:func:`matap.heuristics.rules.join_agents`). The ``-nd`` rules each pick one such plan by a
priority list; the learned ``policy-nd`` ranks the same candidates. :func:`best_nondelay`
enumerates the candidates at every step, depth first (in the order of the objective's rule,
SPT for C_sum and LPT for C_max, so the first leaf is that rule's plan), and prunes a branch as
soon as its partial objective reaches the incumbent: both objectives only grow along a
construction (C_sum adds each task's completion time, C_max is the running maximum), so the
pruning never cuts the best plan. Within ``node_limit`` nodes it returns the best non-delay
plan and says so (``complete``); past it, the best one found, which is never worse than the
``-nd`` rule it starts from (the first leaf is always reached).

Measured (``reports/nondelay-optimum.md``, ``python -m matap.bench.studies.nondelay_optimum``):
on the 20 instances of the ``gaps`` preset (2-6 tickets, 2/2/1/1 agents, at most 5,400 nodes,
0.5 s each) and the 7-ticket ones the best non-delay plan equals CP-SAT's proven optimum, both
objectives; at 8 tickets one instance's optimum needs a delay (2.3 % on C_sum). So the
non-delay plans do not always hold an optimum; ``tests/test_nd_search.py`` checks the search
against the enumeration of every non-delay plan and against the optimum over all plans.

It is the ``opt-nd`` teacher of :mod:`matap.learned.train`: a target the non-delay policy can
replay exactly, optimal where the search completes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from matap.instance import Instance
from matap.mdp import State, check_objective
from matap.plan import Plan, evaluate

from .rules import join_agents, nondelay_candidates, priority_order

#: default node budget of :func:`best_nondelay` (6 tickets on 2/2/1/1 agents: about 5,000)
NODE_LIMIT = 200_000


@dataclass
class NondelayBest:
    """The result of :func:`best_nondelay`."""

    plan: Plan
    value: float  # the evaluator's objective of ``plan``
    order: list[int]  # the tasks in the order the construction took them
    complete: bool  # True: the search finished, ``plan`` is the best non-delay plan
    nodes: int  # search nodes (states) visited


def best_nondelay(inst: Instance, objective: str, *, node_limit: int = NODE_LIMIT
                  ) -> NondelayBest:
    """The best non-delay plan of ``inst`` for ``objective`` (module docstring).

    Raises :class:`matap.mdp.InfeasibleInstance` / :class:`matap.mdp.FeasibilityUnknown` as
    ``State(inst, safe=True)`` does; the search itself steps the dead-end-safe state, so every
    leaf is a feasible plan."""
    check_objective(objective)
    if node_limit < 1:
        raise ValueError(f"node_limit must be >= 1, got {node_limit}")
    order, _ = priority_order(inst, "spt" if objective == "csum" else "lpt")
    rank = np.empty(inst.n_tasks, dtype=np.int64)
    rank[np.asarray(order, dtype=np.int64)] = np.arange(len(order))
    best: dict = {"value": np.inf, "plan": None, "order": None}
    nodes = 0
    complete = True

    def dfs(st: State, acc: float) -> None:
        nonlocal nodes, complete
        nodes += 1
        if st.done:
            val = acc if objective == "csum" else st.max_ready
            if val < best["value"] - 1e-9:
                best.update(value=val, plan=st.plan(), order=[t for t, _ in st.actions])
            return
        cand = nondelay_candidates(st)
        for t in sorted(cand.tolist(), key=lambda u: rank[u]):
            if nodes >= node_limit and best["plan"] is not None:
                complete = False
                return
            nxt = st.copy()
            z = nxt.step(t, join_agents(nxt, t), check=False)
            part = acc + z if objective == "csum" else nxt.max_ready
            if part >= best["value"] - 1e-9:
                continue  # the objective only grows: this branch cannot win
            dfs(nxt, part)

    dfs(State(inst, safe=True), 0.0)
    plan = best["plan"]
    return NondelayBest(plan, evaluate(inst, plan).objective(objective), best["order"], complete,
                        nodes)
