"""Combinatorial lower bounds on C_max and C_sum, valid for every feasible plan.

Each bound is a relaxation computed in milliseconds to seconds (no solver); the exact models
state the same quantities as constraints, and ``lns`` and the benchmark library report their
maximum. ``docs/formulation.md`` (section "Lower bounds") says where each comes from.

C_max (:func:`cmax_bounds`):

* ``ready``: the largest ready time (the initial tasks end then);
* ``chain``: a precedence chain (critical path): earliest start e_v (ready times, cheapest
  transfers, chain predecessors) plus delta_v plus the tail q_v of the chain after v;
* ``skill``: per skill s with m agents: every agent works its tasks one after another from its
  ready time, each task costing its duration plus the cheapest transfer into it, so the busiest
  agent ends no earlier than (sum of ready times + sum of those costs) / m; the schedule then
  lasts at least the shortest tail of a task of s.

C_sum (:func:`csum_bounds`):

* ``earliest``: the sum of the earliest completions e_v + delta_v, plus the ready times;
* ``skill``: per skill s, the sum of z_v over its tasks is at least a machine-scheduling optimum
  of its work (:meth:`matap.formulations._common.SkillLoad.csum_bound`: SRPT with releases on one
  agent, shortest-first on m agents, a block (chain) version with Smith's rule), the other tasks
  counted at their earliest completions.
"""

from __future__ import annotations

import numpy as np

from matap.instance import Instance
from matap.mdp import check_objective

from . import _common as C


def _data(inst: Instance):
    arcs = C.arc_structure(inst)
    td = C.TimeData.of(inst)
    es = C.earliest_starts(inst, arcs, td)
    q = C.tails(inst, td, arcs)
    loads = C.skill_loads(inst, arcs, td, es)
    return td, es, q, loads


def cmax_bounds(inst: Instance) -> dict[str, float]:
    """The C_max lower bounds by name (module docstring); each is valid on its own."""
    td, es, q, loads = _data(inst)
    out = {"ready": td.const("cmax")}
    if inst.n_tasks:
        out["chain"] = float((es + td.duration + q).max())
    best = 0.0
    for ld in loads:
        if len(ld.tasks):
            best = max(best, ld.cmax_bound() + float(q[ld.tasks].min()))
    out["skill"] = best
    return out


def csum_bounds(inst: Instance) -> dict[str, float]:
    """The C_sum lower bounds by name (module docstring); each is valid on its own."""
    td, es, _q, loads = _data(inst)
    const = td.const("csum")
    low = es + td.duration
    out = {"earliest": float(low.sum()) + const}
    best = 0.0
    for ld in loads:
        rest = np.ones(inst.n_tasks, dtype=bool)
        rest[ld.tasks] = False
        best = max(best, ld.csum_bound() + float(low[rest].sum()) + const)
    out["skill"] = best
    return out


def lower_bound(inst: Instance, objective: str) -> float:
    """The best of the combinatorial bounds of ``objective`` (a valid lower bound)."""
    check_objective(objective)
    parts = cmax_bounds(inst) if objective == "cmax" else csum_bounds(inst)
    return max(parts.values())
