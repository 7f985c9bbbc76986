"""``policy-pilot``: the policy's greedy plan improved by a rollout along its own order.

The shipped policy (``policy``: greedy, non-delay decoding) builds its plan; the order in which
it took the tasks is then a priority list, and :func:`matap.heuristics.pilot.rollout` runs the
pilot method with that list as its base rule: at each non-delay step the ``width`` candidates
the list ranks first are each completed by the list (non-delay reading, ``join`` agents) and
the best completion's candidate is taken. Replayed as a list, the policy's order rebuilds the
policy's plan exactly (every task before ``order[k]`` in the list is already taken at step k),
and the list is sequentially consistent, so

* the plan is **never worse than** ``policy``'s (``meta.policy_value``; fortified as
  ``pilot``, so also at any time limit);
* it is a function of (instance, seed, checkpoint, width) alone, as ``policy``'s plan is.

Where ``pilot`` completes with the paper's rule (LPT / SPT), this completes with what the
network learned; at ``width`` 2 that is worth 0.6 (C_max) and 2.1 (C_sum) points of change
against FCFS over ``pilot`` at the same width, for about 0.3 s per 40-ticket instance
(``reports/pilot/summary.md``, ``python -m matap.bench.studies.pilot``).
"""

from __future__ import annotations

import time
from pathlib import Path

from matap.heuristics.pilot import check_width, rollout
from matap.instance import Instance
from matap.mdp import State, check_objective
from matap.result import Result

from .inference import default_checkpoint, solve_many

#: the default ``width``: one completion per step with more than one candidate
DEFAULT_WIDTH = 2


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          checkpoint: str | Path | None = None, width: int | None = DEFAULT_WIDTH) -> Result:
    """``policy-pilot`` (module docstring): ``checkpoint`` as ``policy`` (default the shipped
    ``<objective>-nd.pt``), ``width`` completions per step (``None``: every candidate; 1 is
    ``policy`` itself), ``time_limit`` for the rollout (the greedy construction always runs;
    then the best completion met is returned), ``seed`` the policy's.

    ``meta``: ``policy_value`` (the greedy plan's objective), ``width``, ``steps``,
    ``completions``, ``stopped``, ``checkpoint``.

    Raises
    ------
    ValueError
        ``width`` not None nor an integer >= 1.
    matap.errors.MatapInputError
        As ``policy`` (checkpoint missing, of another objective or feature layout, an instance
        of other skills).
    """
    check_objective(objective)
    check_width(width)
    t0 = time.perf_counter()
    orders: dict[int, list[int]] = {}
    greedy = solve_many([inst], objective, checkpoint=checkpoint, seed=seed, nondelay=True,
                        orders=orders)[0]
    if greedy.status != "feasible":
        return Result("policy-pilot", objective, None, None, None, greedy.status,
                      time.perf_counter() - t0, dict(greedy.meta))
    deadline = None if time_limit is None else t0 + time_limit
    final, stats = rollout(State(inst, safe=True), orders[0], objective, width=width,
                           deadline=deadline)
    value = final.objective_value(objective)
    meta = {"policy_value": greedy.value, "width": width, "steps": stats["steps"],
            "completions": stats["completions"], "stopped": stats["stopped"],
            "checkpoint": str(checkpoint or default_checkpoint(objective, True))}
    return Result("policy-pilot", objective, final.plan(), value, None, "feasible",
                  time.perf_counter() - t0, meta)
