"""The words passed around between methods, the registry and the reports, as types.

Both are :class:`enum.StrEnum`: a member *is* its string (``Objective.CMAX == "cmax"``,
``json.dumps`` and f-strings give ``cmax``), so code and files that compare or store the bare
strings keep working.
"""

from __future__ import annotations

from enum import StrEnum


class Objective(StrEnum):
    """What a plan is scored by: the makespan C_max or the sum of completion times C_sum."""

    CMAX = "cmax"
    CSUM = "csum"


class Status(StrEnum):
    """How a method's run ended.

    ``optimal``: the plan is proven optimal (``bound`` equals ``value``); ``feasible``: a plan
    without proof; ``infeasible``: proven that the instance has no plan; ``unknown``: no plan
    and no proof (e.g. the time limit was spent first).
    """

    OPTIMAL = "optimal"
    FEASIBLE = "feasible"
    INFEASIBLE = "infeasible"
    UNKNOWN = "unknown"


def as_objective(value: str) -> Objective:
    """``value`` as an :class:`Objective`.

    Raises
    ------
    MatapInputError
        ``value`` is neither ``cmax`` nor ``csum`` (the message names the value).
    """
    try:
        return Objective(value)
    except ValueError:
        from .errors import MatapInputError

        raise MatapInputError(f"objective: must be cmax or csum, got {value!r}") from None
