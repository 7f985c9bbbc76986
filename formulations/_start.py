"""Starting plans of the exact models and of ``lns``: the best fast method (dispatching rules
and the greedy of :mod:`matap.heuristics.greedy`), or any registered method or plan given as
``hint``; they serve as the solver's first solution and as the upper bound of the windows."""

from __future__ import annotations

from matap.instance import Instance
from matap.mdp import InfeasibleInstance, State
from matap.plan import Plan, evaluate

FAST_METHODS = ("greedy", "spt", "lpt", "fcfs")


def upper_bound_plan(
    inst: Instance, objective: str, *, use_enum: bool = False, enum_time: float = 1.0
) -> tuple[Plan, float, str]:
    """A good feasible plan quickly: the best of the fast constructive methods (``greedy``,
    ``spt``, ``lpt``, ``fcfs``: :data:`FAST_METHODS`) and, optionally, a time-boxed ``enum``.

    Returns (plan, objective value, name of the method that found it). Raises
    :class:`matap.mdp.InfeasibleInstance` when no plan exists.
    """
    from matap.heuristics import greedy, rules

    cands: list[tuple[Plan, str]] = []
    for name, fn in (("greedy", greedy.solve), ("spt", rules.solve_spt), ("lpt", rules.solve_lpt),
                     ("fcfs", rules.solve_fcfs)):
        r = fn(inst, objective)
        if r.status == "infeasible":
            raise InfeasibleInstance(f"{name}: the instance has no feasible plan")
        if r.plan is not None:
            cands.append((r.plan, name))
    if use_enum:
        from matap.formulations import enum

        r = enum.solve(inst, objective, time_limit=enum_time)
        if r.plan is not None:
            cands.append((r.plan, "enum"))
    best: tuple[Plan, float, str] | None = None
    for plan, name in cands:
        sch = evaluate(inst, plan)
        if sch.feasible and (best is None or sch.objective(objective) < best[1] - 1e-12):
            best = (plan, float(sch.objective(objective)), name)
    if best is None:
        raise RuntimeError("no heuristic produced a feasible plan")
    return best


def start_plan(
    inst: Instance, objective: str, hint: str | Plan | None = None, *,
    time_limit: float | None = None, seed: int = 0, use_enum: bool = False,
    enum_time: float = 0.5,
) -> tuple[Plan, float, str]:
    """The starting plan of an exact model or of ``lns``: (plan, objective value, source).

    ``hint`` is None (the best fast method: :func:`upper_bound_plan`), the name of any
    registered method (:mod:`matap.methods`; it runs with ``time_limit`` and ``seed``), or a
    :class:`~matap.plan.Plan` of this instance. The plan is re-scored by the evaluator.

    Raises
    ------
    MatapInputError
        ``hint`` names no registered method, or is a plan the evaluator rejects on ``inst``
        (e.g. a plan written for another instance).
    matap.mdp.InfeasibleInstance
        The instance has no feasible plan.
    """
    from matap.errors import MatapInputError

    if hint is None:
        return upper_bound_plan(inst, objective, use_enum=use_enum, enum_time=enum_time)
    if isinstance(hint, Plan):
        if len(hint.sequences) != inst.n_agents:
            raise MatapInputError(f"hint: the plan has {len(hint.sequences)} agents, instance "
                                  f"{inst.name!r} has {inst.n_agents}")
        sch = evaluate(inst, hint)
        if not sch.feasible:
            raise MatapInputError(f"hint: the plan is not feasible for instance {inst.name!r}: "
                                  f"{sch.reason}")
        return hint, float(sch.objective(objective)), str(hint.meta.get("method", "plan"))
    from matap import methods

    if not isinstance(hint, str) or hint not in methods.METHODS:
        raise MatapInputError(f"hint: unknown method {hint!r} (known: {', '.join(methods.METHODS)})")
    res = methods.solve(hint, inst, objective, time_limit=time_limit, seed=seed)
    if res.plan is None:
        if res.status == "infeasible":
            raise InfeasibleInstance(f"hint method {hint} found the instance infeasible")
        plan, value, src = upper_bound_plan(inst, objective)  # e.g. a time-out without a plan
        return plan, value, f"{src} (hint {hint} found none)"
    return res.plan, float(res.value), hint


def hint_time(time_limit: float | None, share: float = 0.2) -> float | None:
    """The time given to a hint method: ``share`` of the caller's limit (None: its default)."""
    return None if time_limit is None else max(0.05, share * float(time_limit))


def feasibility_precheck(inst: Instance) -> bool:
    """True when a feasible plan exists (the exact completability search of the MDP)."""
    try:
        State(inst, safe=True)
    except InfeasibleInstance:
        return False
    return True
