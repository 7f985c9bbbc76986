"""What an execution under true times is, and how it is checked: the records of a simulation
(:class:`SimulationResult`, :class:`Completion`, :class:`Replan`) and the physical checks of
executed times (:func:`check_execution`). The simulator itself is :mod:`matap.simulate`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import MatapInputError
from .instance import Instance
from .plan import Plan, evaluate


@dataclass(frozen=True)
class Completion:
    """One task completion: when, what the plan in force predicted, and whether it re-planned."""

    task: int
    time: float
    predicted: float
    replan: bool

    @property
    def deviation(self) -> float:
        return self.time - self.predicted


@dataclass(frozen=True)
class Replan:
    """One re-plan: when, why (``"deviation"`` or ``"arrival"``), the re-planning instance's
    size, how many moving or waiting agents the new plan turned back, and the solve time."""

    time: float
    reason: str
    n_tasks: int
    diverted: int
    solve_s: float


@dataclass
class SimulationResult:
    """Outcome of one simulated execution (times are absolute, in the instance's unit).

    ``start``/``end``: executed times per task; ``sequences``: each agent's executed tasks in
    order; ``decided_at[v]``: time of the (re-)plan under which task v started; ``planned``: the
    first plan's objective on the estimates; ``realized``: the objective of the executed times
    (initial tasks included, as in docs/formats.md).
    """

    method: str
    objective: str
    threshold: float | None
    start: np.ndarray
    end: np.ndarray
    sequences: list[list[int]]
    decided_at: np.ndarray
    planned: float
    realized: float
    hindsight: float | None
    completions: list[Completion]
    replans: list[Replan]
    solve_calls: int
    solve_s: float
    time_s: float
    fallbacks: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_replans(self) -> int:
        return len(self.replans)

    @property
    def regret(self) -> float | None:
        """100 (realized - hindsight) / hindsight, in percent (None without hindsight)."""
        if self.hindsight is None or not self.hindsight:
            return None
        return 100.0 * (self.realized - self.hindsight) / self.hindsight

    def plan(self, inst: Instance) -> Plan:
        """The plan as executed, with ``meta.schedule = {task id: [start, end]}``."""
        schedule = {inst.task_ids[v]: [float(self.start[v]), float(self.end[v])]
                    for v in range(inst.n_tasks)}
        return Plan.from_lists(self.sequences, {
            "method": self.method, "objective": self.objective,
            "simulation": self.summary(), "schedule": schedule,
        })

    def summary(self) -> dict[str, Any]:
        """The JSON summary (``matap simulate --json``)."""
        def r(x: float | None) -> float | None:
            return None if x is None else round(float(x), 6)

        return {
            "method": self.method, "objective": self.objective,
            "threshold": self.threshold, **self.meta,
            "realized": r(self.realized), "hindsight": r(self.hindsight),
            "regret": r(self.regret), "replans": self.n_replans,
            "replans_arrival": sum(p.reason == "arrival" for p in self.replans),
            "diverted": sum(p.diverted for p in self.replans),
            "planned": r(self.planned), "solve_calls": self.solve_calls,
            "solve_s": r(self.solve_s), "time_s": r(self.time_s), "fallbacks": self.fallbacks,
        }


def objective_of(inst: Instance, end: np.ndarray, objective: str) -> float:
    """C_sum or C_max of completion times ``end`` (initial tasks included, as in docs/formats.md)."""
    if objective == "csum":
        return float(np.sum(end) + inst.ready.sum())
    return max(float(np.max(end)) if len(end) else 0.0,
               float(inst.ready.max()) if inst.n_agents else 0.0)


def check_same_structure(est: Instance, true: Instance) -> None:
    """Raise MatapInputError unless ``true`` has the ids, skills and links of ``est``."""
    keys = {"skills": "skills", "agent_ids": "agents[].id", "task_ids": "tasks[].id",
            "agent_skill": "agents[].skill", "required": "tasks[].skills",
            "succ": "precedence", "next_task": "agents[].next",
            "transfer_index": "agent_transfer (which agents have their own)",
            "ready": "agents[].ready"}
    for f in ("skills", "agent_ids", "task_ids"):
        a, b = getattr(est, f), getattr(true, f)
        if a != b:
            if len(a) != len(b):
                raise MatapInputError(f"true times: {keys[f]}: {len(b)} entries, the instance "
                                      f"has {len(a)}")
            k = next(i for i in range(len(a)) if a[i] != b[i])
            raise MatapInputError(f"true times: {keys[f]}: entry {k} is {b[k]!r}, the "
                                  f"instance's is {a[k]!r}")
    for f in ("agent_skill", "required", "succ", "next_task", "transfer_index", "ready"):
        a, b = np.asarray(getattr(est, f)), np.asarray(getattr(true, f))
        if not np.array_equal(a, b):
            where = ""
            if a.shape == b.shape and a.ndim >= 1:
                i = int(np.argwhere(a != b)[0][-1 if f == "succ" else 0])
                ids = true.agent_ids if f in ("agent_skill", "next_task", "transfer_index",
                                              "ready") else true.task_ids
                where = f" (first at {ids[i]!r})" if i < len(ids) else ""
            raise MatapInputError(f"true times: {keys[f]} differ from the instance's{where}; "
                                  "a truth file may change times only")


def check_execution(true: Instance, res: SimulationResult, release: np.ndarray | None = None,
                    replan_times: Sequence[float] | None = None, tol: float = 1e-6) -> list[str]:
    """Physical checks of an execution; returns the violations (empty when all hold).

    Every task ran once with one agent per required skill, for its true duration; every agent's
    first task starts after ready + its true initial transfer, every later one after the
    previous completion + the true transfer; no task starts before the (re-)plan that decided
    it or before its release; the executed sequences form a feasible plan of ``true`` whose
    eq. (1) times are never later than the executed ones.
    """
    bad: list[str] = []
    T = true.n_tasks
    if np.isnan(res.start).any() or np.isnan(res.end).any():
        bad.append("some task never ran")
        return bad
    if not np.allclose(res.end - res.start, true.duration, atol=tol):
        bad.append("a task did not last its true duration")
    tix = true.transfer_index
    count = np.zeros(T, dtype=int)
    for a, seq in enumerate(res.sequences):
        prev = -1
        for v in seq:
            count[v] += 1
            if prev < 0:
                need = true.ready[a] + true.initial_transfer[a, v]
            else:
                need = res.end[prev] + true.transfer[tix[a], prev, v]
            if res.start[v] < need - tol:
                bad.append(f"agent {true.agent_ids[a]} starts {true.task_ids[v]} at "
                           f"{res.start[v]:.4f} < {need:.4f}")
            prev = v
    if not np.array_equal(count, true.required.sum(axis=1)):
        bad.append("a task ran with the wrong number of agents")
    if np.any(res.start < res.decided_at - tol):
        bad.append("a task started before the plan that decided it")
    if release is not None and np.any(res.start < release - tol):
        bad.append("a task started before its release")
    if replan_times is not None:
        marks = np.asarray(sorted({0.0, *replan_times}))
        if not np.all(np.isin(res.decided_at, marks)):
            bad.append("decided_at is not a (re-)plan time")
    sch = evaluate(true, Plan.from_lists(res.sequences))
    if not sch.feasible:
        bad.append(f"executed sequences are infeasible: {sch.reason}")
    elif np.any(sch.start > res.start + tol):
        bad.append("an executed start is earlier than equation (1) allows")
    return bad
