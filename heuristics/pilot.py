"""``pilot``: a rollout (pilot) method over the non-delay dispatching rules.

The construction is the non-delay one of the ``-nd`` rules
(:func:`matap.heuristics.rules.decode_nondelay`): at every step a task is taken among the valid
tasks whose earliest start is the smallest (:func:`~matap.heuristics.rules.nondelay_candidates`),
with its ``join`` agents. Where a ``-nd`` rule takes the candidate its priority list ranks first,
the pilot method tries every candidate: for each one it completes the plan with the rule (the
*base* rule, ``rule``: by default SPT for C_sum and LPT for C_max, the paper's pairing) and takes
the candidate whose completion has the smallest objective (ties: the rule's rank). This is the
rollout algorithm of Bertsekas, Tsitsiklis and Wu (1997) and the pilot method of Duin and Voss
(1999) with a dispatching rule as the pilot.

Promises:

* **never worse than the base rule** (``<rule>-nd`` with ``join`` agents): the method is
  *fortified*, it returns the best complete plan it met, and the first step's completions
  include the rule's own plan; since the rule's completion is sequentially consistent (after
  the rule's own choice it continues as the rule would), the plan of the final step is already
  the best one met, and the fortification is a guarantee rather than a repair;
* **anytime**: with a ``time_limit`` the search stops once the budget is spent and the rest of
  the plan is the best completion met so far (so the first promise holds at any budget; with
  ``None``, the default, it runs to its end);
* deterministic (``seed`` is unused) and feasible: it steps the dead-end-safe
  :class:`matap.mdp.State`, so it returns a plan whenever the instance has one (status
  ``infeasible`` with no plan otherwise).

Cost: at step k one completion of the remaining n - k steps per candidate, so about
n^2 |N| / 2 MDP steps for n tasks and |N| candidates per step: about 3.5 s for 40 tickets
(about 100 tasks) on this project's CPU, 47 s for 100, growing like n^3 with the size
(measured, ``reports/pilot/summary.md``, ``python -m matap.bench.studies.pilot``); with
``width`` 2 about 0.2 s and 5 s at 200 tickets (``reports/pilot/200t``). The learned
``policy`` ranks the same candidate sets with a network instead of completions.
"""

from __future__ import annotations

import time

import numpy as np

from matap.instance import Instance
from matap.mdp import InfeasibleInstance, State, check_objective
from matap.result import Result

from .rules import _TIE, RULES, decode_nondelay, join_agents, nondelay_candidates, priority_order

#: the base rule of each objective when ``rule`` is not given (the paper's pairing, Table 1)
DEFAULT_RULE = {"csum": "spt", "cmax": "lpt"}


def _complete(state: State, order: np.ndarray, task: int) -> State:
    """A copy of ``state`` that takes ``task`` (``join`` agents), completed by the non-delay
    reading of the priority list ``order``."""
    nxt = state.copy()
    nxt.step(task, join_agents(nxt, task), check=False)
    decode_nondelay(nxt, order)
    return nxt


def check_width(width: int | None) -> None:
    """ValueError (naming ``width``) unless ``width`` is None or an integer >= 1."""
    if width is not None and (isinstance(width, bool) or not isinstance(width, int)
                              or width < 1):
        raise ValueError(f"width: must be an integer >= 1, or null (None) for every "
                         f"candidate, got {width!r}")


def rollout(state: State, order, objective: str, *, width: int | None = None,
            deadline: float | None = None, record: dict | None = None) -> tuple[State, dict]:
    """The pilot method (module docstring) from ``state`` (a dead-end-safe state) with the
    priority list ``order`` (every task of the instance, best first) as its base rule:
    returns the completed state and ``{"steps", "completions", "base_value", "stopped"}``
    (``base_value``: the list's own completion of ``state``, None where no step had two
    candidates). ``width``: complete only the list's first ``width`` candidates of a step.
    ``deadline``: a :func:`time.perf_counter` time after which the search stops and the best
    completion met is returned (``stopped``). ``state`` itself is advanced. ``record``: a
    dict that receives the search's own numbers, ``order`` (the task taken at each step, so
    the non-delay replay of ``order`` with ``join`` agents rebuilds the plan), ``pairs``
    ([step, task] for every candidate valued at a step with two or more, the list's choice
    included) and ``vals`` (the objective of that candidate's completion by the list; for the
    list's choice, the kept completion's, which is the same plan): the ``regret-pilot``
    teacher's data (:func:`matap.learned.train.pilot_regret_teacher`).

    The result is never worse than the list's own completion of ``state``: the list is
    sequentially consistent (after its own choice it goes on as it would have), so the
    completion kept at a step is the completion of the list's choice at the next one."""
    order = np.asarray(order, dtype=np.int64)
    rank = np.empty(state.inst.n_tasks, dtype=np.int64)
    rank[order] = np.arange(len(order))
    chosen: State | None = None  # the completion of the prefix taken so far (the plan kept)
    chosen_value = np.inf
    base_value = None
    steps = completions = 0
    stopped = False
    taken: list[int] = []
    pairs: list[list[int]] = []
    vals: list[float] = []
    while not state.done:
        cand = sorted(nondelay_candidates(state).tolist(), key=lambda u: rank[u])[:width]
        if not cand:  # cannot happen in safe mode
            raise RuntimeError(f"pilot: no valid task with {state.n_remaining} left")
        if len(cand) == 1:
            t = cand[0]
        else:
            if deadline is not None and chosen is not None and time.perf_counter() >= deadline:
                stopped = True
                break
            steps += 1
            t = cand[0]
            if chosen is None:  # the first branching step: the list's own plan
                chosen = _complete(state, order, t)
                chosen_value = base_value = chosen.objective_value(objective)
                completions += 1
            # else: the list's choice here is what the kept completion took next (the list is
            # sequentially consistent), so its completion is ``chosen`` itself
            if record is not None:
                pairs.append([len(taken), int(t)])
                vals.append(float(chosen_value))
            for c in cand[1:]:
                if deadline is not None and time.perf_counter() >= deadline:
                    stopped = True  # checked before every completion: one step can take seconds
                    break
                done = _complete(state, order, c)
                completions += 1
                v = done.objective_value(objective)
                if record is not None:
                    pairs.append([len(taken), int(c)])
                    vals.append(float(v))
                if v < chosen_value - _TIE:
                    t, chosen, chosen_value = c, done, v
            if stopped:
                break
        state.step(t, join_agents(state, t), check=False)
        taken.append(int(t))
    if record is not None:
        record.update(order=taken, pairs=pairs, vals=vals)
    final = chosen if stopped else state
    if chosen is not None and chosen.objective_value(objective) < \
            final.objective_value(objective) - _TIE:
        final = chosen  # fortified; never taken while the list is sequentially consistent
    return final, {"steps": steps, "completions": completions, "base_value": base_value,
                   "stopped": stopped}


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          rule: str | None = None, width: int | None = None) -> Result:
    """The pilot method of the module docstring with base rule ``rule`` (``fcfs``, ``spt``,
    ``lpt``; ``None``: SPT for C_sum, LPT for C_max). ``width``: only the ``width`` candidates
    the rule ranks first are completed at each step (``None``: all; 1 is the rule itself), for
    a cost about ``width / |N|`` of the full method. ``time_limit`` bounds the search (the rest
    of the plan is then the best completion met); ``seed`` is unused.

    ``meta``: ``rule``, ``steps`` (construction steps decided by the completions),
    ``completions`` (completions run), ``base_value`` (the rule's own plan's objective, the
    first step's completion of the rule's choice) and ``stopped`` (True where the time limit
    ended the search early).

    Raises
    ------
    ValueError
        Unknown objective or rule, or a bad ``width`` (naming the value).
    """
    check_objective(objective)
    rule = DEFAULT_RULE[objective] if rule is None else rule
    if rule not in RULES:
        raise ValueError(f"rule: must be one of {', '.join(RULES)}, got {rule!r}")
    check_width(width)
    t0 = time.perf_counter()
    try:
        state = State(inst, safe=True)
    except InfeasibleInstance as e:
        return Result("pilot", objective, None, None, None, "infeasible",
                      time.perf_counter() - t0, {"reason": str(e)})
    final, stats = rollout(state, priority_order(inst, rule)[0], objective, width=width,
                           deadline=None if time_limit is None else t0 + time_limit)
    value = final.objective_value(objective)
    meta = {"rule": rule, "steps": stats["steps"], "completions": stats["completions"],
            "base_value": value if stats["base_value"] is None else stats["base_value"],
            "stopped": stats["stopped"]}
    return Result("pilot", objective, final.plan(), value, None, "feasible",
                  time.perf_counter() - t0, meta)
