"""Helpers shared by the exact models (:mod:`.mip`, :mod:`.cpsat`, :mod:`.lns`), one module per
concern, re-exported here so that a model reads ``C.name``:

* :mod:`._arcs`: the arc structure (constraints (d), (e) as fixed arcs), time data, blocks,
  the canonical plan under twin symmetry, a plan from successor maps;
* :mod:`._windows`: earliest starts, tails, horizon, completion caps, left-shifted schedules;
* :mod:`._start`: starting plans (the best fast method, or a ``hint``);
* :mod:`.bounds`: per-skill work (:class:`SkillLoad`) and the combinatorial lower bounds;
* :mod:`._results`: trivial/infeasible results, tolerances, silencing C libraries.
"""

from __future__ import annotations

from matap.graph import topological_order, twin_classes

from ._arcs import (
    START,
    STOP,
    ArcStructure,
    TimeData,
    arc_structure,
    blocks,
    canonical_plan,
    min_transfer_in,
    plan_from_successors,
)
from ._results import ceil_tol, close, infeasible_result, quiet_stdout, trivial_result
from ._start import FAST_METHODS, feasibility_precheck, hint_time, start_plan, upper_bound_plan
from ._windows import (
    completion_caps,
    earliest_starts,
    left_shift,
    safe_horizon,
    tails,
    topological_plan_order,
)
from .bounds import SkillLoad, skill_loads

__all__ = [
    "FAST_METHODS", "START", "STOP", "ArcStructure", "SkillLoad", "TimeData", "arc_structure",
    "blocks", "canonical_plan", "ceil_tol", "close", "completion_caps", "earliest_starts",
    "feasibility_precheck", "hint_time", "infeasible_result", "left_shift", "min_transfer_in",
    "plan_from_successors",
    "quiet_stdout", "safe_horizon", "skill_loads", "start_plan", "tails", "topological_order",
    "topological_plan_order", "trivial_result", "twin_classes", "upper_bound_plan",
]
