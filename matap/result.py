"""The one result type every method returns (rules, exact models, learned policy)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .enums import Objective, Status
from .plan import Plan

STATUSES = tuple(Status)  # ("optimal", "feasible", "infeasible", "unknown") as str-valued members


@dataclass
class Result:
    """Outcome of one method on one instance and objective.

    ``value`` is the evaluator's objective of ``plan`` (None without a plan); ``bound`` a proven
    lower bound (exact methods) or None; ``status`` one of :data:`STATUSES`, ``optimal`` only when
    optimality is proven; ``time_s`` the method's own solve time.
    """

    method: str
    objective: Objective
    plan: Plan | None
    value: float | None
    bound: float | None
    status: Status
    time_s: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        try:
            self.status = Status(self.status)
        except ValueError:
            raise ValueError(f"status must be one of {[str(s) for s in STATUSES]}, "
                             f"got {self.status!r}") from None
        if self.objective in tuple(Objective):
            self.objective = Objective(self.objective)

    def to_json(self, plan_path: str | None = None) -> dict[str, Any]:
        return {
            "method": self.method,
            "objective": self.objective,
            "value": self.value,
            "bound": self.bound,
            "status": self.status,
            "time_s": round(self.time_s, 6),
            "plan": plan_path,
            **({"meta": self.meta} if self.meta else {}),
        }
