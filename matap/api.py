"""The public Python API, re-exported by :mod:`matap` (README, "From Python")::

    import matap
    inst = matap.load("instance.json")                    # or matap.InstanceBuilder()...build()
    res = matap.solve(inst, "cpsat", "cmax", time_limit=10)
    sch = matap.evaluate(inst, res.plan)                  # the single judge
    sch.to_frame()                                        # pandas, one row per (agent, task)
    matap.gantt(inst, res.plan)                           # a matplotlib Figure
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .instance import Instance
from .plan import Plan, Schedule
from .plan import evaluate as _evaluate
from .result import Result

PathLike = str | Path


def load(path: PathLike) -> Instance:
    """Read a ``matap-instance/1`` file (``.json`` or ``.json.gz``); every format rule is
    checked (:class:`~matap.errors.FormatError` naming the key)."""
    return Instance.load(path)


def _instance(instance: Instance | PathLike | Mapping[str, Any]) -> Instance:
    if isinstance(instance, Instance):
        return instance
    if isinstance(instance, str | Path):
        return Instance.load(instance)
    return Instance.from_dict(dict(instance))


def solve(instance: Instance | PathLike | Mapping[str, Any], method: str, objective: str, *,
          time_limit: float | None = None, seed: int = 0, **options: Any) -> Result:
    """Run ``method`` on ``instance`` for ``objective`` (``"cmax"`` or ``"csum"``).

    ``instance``: an :class:`Instance`, a file path or a ``matap-instance/1`` dict. ``method``:
    a registered name (``matap.methods.METHODS``: ``fcfs``, ``lpt``, ``greedy``, ``ls``,
    ``cpsat``, ...), an entry point of the group ``matap.methods`` or
    ``"package.module:function"``. ``time_limit`` bounds the whole call in seconds (None: the
    method's default, see :mod:`matap.methods`); ``options`` are the method's own keyword
    options (an unknown one raises :class:`~matap.errors.OptionError`).

    Returns the :class:`Result`: ``plan`` (None when the method found none), ``value`` (the
    evaluator's objective), ``bound`` (a proven lower bound or None), ``status``
    (:class:`~matap.enums.Status`), ``time_s``.
    """
    from . import methods

    return methods.solve(method, _instance(instance), objective, time_limit=time_limit,
                         seed=seed, **options)


def evaluate(instance: Instance, plan: Plan | PathLike | Mapping[str, Sequence[str]]) -> Schedule:
    """The schedule of ``plan`` by equation (1) (``feasible``, ``start``, ``end``, ``cmax``,
    ``csum``, :meth:`Schedule.to_frame`), or why it is infeasible (``reason``).

    ``plan``: a :class:`Plan`, a ``matap-plan/1`` file, or a mapping ``{agent id: [task id,
    ...]}`` (agents without tasks may be left out).
    """
    if isinstance(plan, str | Path):
        plan = Plan.load(plan, instance)
    elif not isinstance(plan, Plan):
        if all(isinstance(k, str) for k in plan):
            plan = Plan.from_dict({"format": "matap-plan/1", "sequences": dict(plan)}, instance)
    return _evaluate(instance, plan)


def gantt(instance: Instance, *plans: Plan, titles: Sequence[str] | None = None, **kw: Any):
    """A Gantt chart of ``plans`` (one row per agent; a second plan drawn below the first) as
    a ``matplotlib.figure.Figure`` (nothing is shown or written; ``fig.savefig(path)``)."""
    from .plotting import gantt_figure

    return gantt_figure(instance, list(plans), titles=None if titles is None else list(titles), **kw)
