"""Dispatching rules for re-planning: ticket priorities of the whole tickets.

:func:`stable_rule_solver` is what :func:`matap.methods.replanning_solvers` gives
:func:`matap.simulate.simulate` for ``fcfs``, ``spt`` and ``lpt`` (docs/replanning.md).
"""

from __future__ import annotations

import numpy as np

from matap.instance import Instance
from matap.mdp import InfeasibleInstance, State
from matap.plan import Plan

from ._tickets import tickets
from .rules import RULES, decode_insert

#: the rules that have a whole-ticket re-planning variant (the registry's fcfs, spt, lpt)
STABLE_RULES = RULES


def stable_rule_solver(rule: str, reference: Instance):
    """Dispatching rule ``rule`` whose ticket priorities stay those of the whole tickets of
    ``reference`` (the estimates of the full instance) when it re-plans; a
    :class:`matap.methods.PlanSolver`.

    On a re-planning instance a ticket in progress has lost its finished tasks; ordering it by
    what is left would move it (LPT: to the end of the list, while its delivery robot is bound
    to it and idles), so the rule here orders the tickets of the instance it is given by the
    aggregated processing time of the *whole* ticket (labels of ``reference``; a group without
    a label there keeps its own), ties in instance order, and completes the plan with
    :func:`matap.heuristics.rules.decode_insert` (the registry's reading: idle-gap insertion,
    safe MDP, the rule's fallback). On an instance of whole tickets this is exactly the
    registry's rule.
    """
    if rule not in STABLE_RULES:
        raise ValueError(f"rule must be one of {STABLE_RULES}, got {rule!r}")
    ref = tickets(reference)
    whole = dict(zip(ref.names, ref.processing.tolist(), strict=True))

    def solve(inst: Instance, objective: str) -> Plan:
        tk = tickets(inst)
        if rule == "fcfs":
            korder = np.arange(len(tk.groups), dtype=np.int64)
        else:
            p = np.asarray([whole.get(n, float(q)) for n, q in
                            zip(tk.names, tk.processing.tolist(), strict=True)])
            korder = np.argsort(p if rule == "spt" else -p, kind="stable").astype(np.int64)
        try:
            state = State(inst, safe=True)
        except InfeasibleInstance as e:
            raise RuntimeError(f"method {rule} returned no plan (infeasible: {e})") from None
        tt, _ = decode_insert(state, tk.task_order(korder))
        return tt.plan(method=rule, stable_tickets=True)

    solve.__name__ = rule
    return solve
