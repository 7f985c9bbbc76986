"""``greedy``: earliest completion time first, over all valid actions of the MDP.

At every step the method takes, among the tasks of ``State.valid_tasks()`` (dead-end-safe mode),
the action (task, agents) that completes earliest. For a task t the earliest completion is
reached by taking, for every required skill, the allowed agent that can start t earliest (the
forced agent when one is bound to t): z_t = max over the required skills of that agent's
``avail[a, t]``, plus delta_t. The completion times of all tasks are computed at once from
``state.avail`` (one masked minimum per skill), so a step costs O(A T) numpy work.

Ties (completion times within 1e-9) are broken by the objective:

* ``csum``: the shorter task first (it occupies its agents for less time, SPT-like), then the
  lower task index;
* ``cmax``: the task with the longest *tail* first (its duration plus the longest chain of
  durations and link transfer times after it through precedence links, i.e. the most critical
  task), then the lower task index.

Feasibility: only valid tasks of the safe mode are taken, so the method never dead-ends and
returns a feasible plan whenever one exists (status ``infeasible``, no plan, otherwise).
"""

from __future__ import annotations

import time

import numpy as np

from matap.graph import topological_order
from matap.instance import Instance
from matap.mdp import DeadEnd, InfeasibleInstance, State, check_objective
from matap.result import Result

from ._tickets import link_transfer
from .sequence import must_be_last

_TIE = 1e-9


def tails(inst: Instance) -> np.ndarray:
    """(T,) float: delta_t plus the longest path after t through precedence links (any skill),
    counting the durations of the later tasks and the mean transfer of every link used."""
    per_skill = link_transfer(inst)
    tail = inst.duration.astype(np.float64).copy()
    for t in reversed(topological_order(inst.succ, inst.pred)):
        best = 0.0
        for s in range(inst.n_skills):
            v = int(inst.succ[s, t])
            if v >= 0:
                best = max(best, per_skill[s, v] + tail[v])
        tail[t] += best
    return tail


def completion_times(state: State) -> np.ndarray:
    """(T,) float: earliest completion of every task if it were taken now with its best agents
    (inf where some required skill has no allowed agent; meaningful for valid tasks only)."""
    inst = state.inst
    T = inst.n_tasks
    avail = state.avail
    free = state.bound < 0
    start = np.zeros(T)
    cols = np.arange(T)
    for s in range(inst.n_skills):
        req = inst.required[:, s]
        ag = inst.agents_of_skill[s]
        fa = ag[free[ag]]
        m = avail[fa].min(axis=0) if len(fa) else np.full(T, np.inf)
        b = state.bound_at[s]
        forced = b >= 0
        if forced.any():
            m = m.copy()
            m[forced] = avail[b[forced], cols[forced]]
        np.maximum(start, np.where(req, m, 0.0), out=start)
    return start + inst.duration


def tie_key(inst: Instance, objective: str) -> np.ndarray:
    """(T,) float: the tie-break key of ``objective``, smaller first (module docstring)."""
    check_objective(objective)
    return inst.duration.astype(np.float64) if objective == "csum" else -tails(inst)


def choose(state: State, key: np.ndarray,
           defer: np.ndarray | None = None) -> tuple[int, tuple[int, ...]]:
    """The greedy action in ``state``: the valid task of earliest completion (ties: smallest
    ``key``, then lowest index) with its earliest-starting agents. A task of ``defer`` (tasks
    of one skill that must be done last, :func:`matap.heuristics.sequence.must_be_last`) is
    taken only when no other task of its skill remains (or nothing else is valid).

    Raises :class:`matap.mdp.DeadEnd` when no task is valid.
    """
    valid = state.valid_tasks()
    if not valid.any():
        raise DeadEnd(f"{state.n_remaining} tasks left and no valid action")
    z = np.where(valid, completion_times(state), np.inf)
    if defer is not None:
        req = state.inst.required
        others = (req & (state.remaining & ~defer)[:, None]).any(axis=0)  # per skill
        wait = defer & valid & (req & others[None, :]).any(axis=1)
        if wait.any() and np.isfinite(np.where(wait, np.inf, z)).any():
            z = np.where(wait, np.inf, z)
    cand = np.flatnonzero(z <= z.min() + _TIE)
    t = int(cand[np.argmin(key[cand])]) if len(cand) > 1 else int(cand[0])
    return t, state.earliest_agents(t)


def solve(inst: Instance, objective: str, *, time_limit: float | None = None,
          seed: int = 0) -> Result:
    """Earliest-completion greedy construction (``time_limit`` and ``seed`` unused).

    Returns a :class:`~matap.result.Result` with status ``feasible`` (or ``infeasible`` with no
    plan when the instance has no feasible plan); ``value`` is the plan's objective.
    """
    check_objective(objective)
    t0 = time.perf_counter()
    try:
        state = State(inst, safe=True)
    except InfeasibleInstance as e:
        return Result("greedy", objective, None, None, None, "infeasible",
                      time.perf_counter() - t0, {"reason": str(e)})
    key = tie_key(inst, objective)
    defer = must_be_last(inst, objective)
    defer = defer if defer.any() else None
    while not state.done:
        t, agents = choose(state, key, defer)
        state.step(t, agents, check=False)
    return Result("greedy", objective, state.plan(), state.objective_value(objective), None,
                  "feasible", time.perf_counter() - t0, {})
