"""Build an :class:`~matap.instance.Instance` in a few lines, without writing transfer matrices.

Each call adds one thing and returns the builder, so calls chain::

    inst = (InstanceBuilder(name="tiny")
            .agent("R0", "DR", at=(0, 0), speed=2.0).agent("W0", "HW", at=(10, 0))
            .task("L0", 5, ["DR"], at=(0, 4)).task("P0", 10, ["DR", "HW"], at=(8, 4))
            .task("U0", 3, ["DR"], at=(0, 4)).link("DR", "L0", "P0")
            .build())

Transfer times come either from coordinates or from matrices:

* **coordinates**: every task and agent has ``at=(x, y)`` and every agent a ``speed``
  (distance units per time unit, default 1); the time of agent a from u to v is
  ``distance(u, v) / speed_a`` (``metric``: ``"euclidean"`` or ``"manhattan"``), its initial
  transfer ``distance(a, v) / speed_a``. Agents of one skill with the same speed share the
  skill's matrix; the others get their own (``agent_transfer``).
* **matrices**: :meth:`transfer` (per skill, |T| x |T| in task order), :meth:`agent_transfer`
  and :meth:`initial_transfer` (per agent); these win over coordinates.

:meth:`build` writes the ``matap-instance/1`` document (:meth:`to_dict`) and reads it back with
:meth:`Instance.from_dict`, so every format rule is checked and an error names the key.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

from .errors import MatapInputError
from .instance import Instance

INSTANCE_FORMAT = "matap-instance/1"
METRICS = ("euclidean", "manhattan")


class InstanceBuilder:
    """Collects skills, agents, tasks, links and transfer data; :meth:`build` makes the
    :class:`Instance` (module docstring)."""

    def __init__(self, name: str = "instance", *, time_unit: str = "min",
                 metric: str = "euclidean", skills: Sequence[str] = ()) -> None:
        if metric not in METRICS:
            raise MatapInputError(f"metric: must be one of {', '.join(METRICS)}, got {metric!r}")
        self.name, self.time_unit, self.metric = name, time_unit, metric
        self._skills: list[str] = []
        self._agents: list[dict[str, Any]] = []
        self._tasks: list[dict[str, Any]] = []
        self._links: list[dict[str, str]] = []
        self._transfer: dict[str, list[list[float]]] = {}
        self._agent_transfer: dict[str, list[list[float]]] = {}
        self._initial: dict[str, list[float]] = {}
        self._where: dict[str, tuple[float, float]] = {}
        self._speed: dict[str, float] = {}
        self.meta: dict[str, Any] = {}
        for s in skills:
            self.skill(s)

    # ------------------------------------------------------------------ the parts
    def skill(self, name: str) -> InstanceBuilder:
        """Add skill ``name`` (skills also appear on first use by an agent or a task; their
        order is the order of first appearance)."""
        if name not in self._skills:
            self._skills.append(name)
        return self

    def agent(self, id: str, skill: str, *, at: tuple[float, float] | None = None,
              speed: float = 1.0, ready: float = 0.0, next: str | None = None) -> InstanceBuilder:
        """Add agent ``id`` of ``skill``, free at ``ready`` at place ``at``, bound to task
        ``next`` first (or None)."""
        self.skill(skill)
        self._agents.append({"id": id, "skill": skill, "ready": float(ready), "next": next})
        if at is not None:
            self._where[id] = _point(at, f"agents[{id}].at")
        if not (isinstance(speed, int | float) and math.isfinite(speed) and speed > 0):
            raise MatapInputError(f"agents[{id}].speed: must be a number > 0, got {speed!r}")
        self._speed[id] = float(speed)
        return self

    def task(self, id: str, duration: float, skills: Sequence[str], *,
             at: tuple[float, float] | None = None, ticket: str | None = None,
             kind: str | None = None) -> InstanceBuilder:
        """Add task ``id`` lasting ``duration`` that needs one agent of each of ``skills``, at
        place ``at``; ``ticket`` and ``kind`` are labels."""
        if isinstance(skills, str):
            skills = [skills]
        for s in skills:
            self.skill(s)
        t: dict[str, Any] = {"id": id, "duration": float(duration), "skills": list(skills)}
        if ticket is not None:
            t["ticket"] = ticket
        if kind is not None:
            t["kind"] = kind
        self._tasks.append(t)
        if at is not None:
            self._where[id] = _point(at, f"tasks[{id}].at")
        return self

    def link(self, skill: str, before: str, after: str) -> InstanceBuilder:
        """Precedence: the agent of ``skill`` that does ``before`` does ``after`` right after."""
        self._links.append({"skill": skill, "before": before, "after": after})
        return self

    def chain(self, skill: str, *tasks: str) -> InstanceBuilder:
        """Links along ``tasks`` on ``skill`` (one agent of that skill does them in a row)."""
        for u, v in zip(tasks, tasks[1:], strict=False):
            self.link(skill, u, v)
        return self

    def transfer(self, skill: str, matrix: Sequence[Sequence[float]]) -> InstanceBuilder:
        """The |T| x |T| transfer matrix of ``skill`` (tasks in the order added)."""
        self._transfer[skill] = [[float(x) for x in row] for row in matrix]
        return self

    def agent_transfer(self, agent: str, matrix: Sequence[Sequence[float]]) -> InstanceBuilder:
        """A transfer matrix for one agent (overrides its skill's)."""
        self._agent_transfer[agent] = [[float(x) for x in row] for row in matrix]
        return self

    def initial_transfer(self, agent: str, times: Sequence[float]) -> InstanceBuilder:
        """Agent ``agent``'s times from its initial place to every task."""
        self._initial[agent] = [float(x) for x in times]
        return self

    # ------------------------------------------------------------------ output
    def _distance(self, p: tuple[float, float], q: tuple[float, float]) -> float:
        if self.metric == "manhattan":
            return abs(p[0] - q[0]) + abs(p[1] - q[1])
        return math.hypot(p[0] - q[0], p[1] - q[1])

    def _place(self, id: str, what: str) -> tuple[float, float]:
        if id not in self._where:
            raise MatapInputError(f"{what}[{id}].at: missing (needed for the transfer times; or "
                                  f"give the matrices)")
        return self._where[id]

    def _times_from(self, speed: float) -> list[list[float]]:
        places = [self._place(t["id"], "tasks") for t in self._tasks]
        return [[self._distance(p, q) / speed for q in places] for p in places]

    def to_dict(self) -> dict[str, Any]:
        """The ``matap-instance/1`` document (not yet validated; :meth:`build` validates)."""
        transfer = dict(self._transfer)
        agent_transfer = dict(self._agent_transfer)
        for s in self._skills:
            if s in transfer:
                continue
            mine = [a for a in self._agents if a["skill"] == s and a["id"] not in agent_transfer]
            if not mine:
                continue
            counts = Counter(self._speed[a["id"]] for a in mine)
            common = max(counts, key=counts.__getitem__)  # the most frequent speed, first on ties
            transfer[s] = self._times_from(common)
            for a in mine:
                if self._speed[a["id"]] != common:
                    agent_transfer[a["id"]] = self._times_from(self._speed[a["id"]])
        initial = {}
        for a in self._agents:
            if a["id"] in self._initial:
                initial[a["id"]] = self._initial[a["id"]]
            else:
                p = self._place(a["id"], "agents")
                initial[a["id"]] = [self._distance(p, self._place(t["id"], "tasks"))
                                    / self._speed[a["id"]] for t in self._tasks]
        doc: dict[str, Any] = {
            "format": INSTANCE_FORMAT, "name": self.name, "time_unit": self.time_unit,
            "skills": list(self._skills), "agents": [dict(a) for a in self._agents],
            "tasks": [dict(t) for t in self._tasks], "transfer": transfer,
            "initial_transfer": initial, "precedence": list(self._links),
        }
        if agent_transfer:
            doc["agent_transfer"] = agent_transfer
        if self.meta:
            doc["meta"] = dict(self.meta)
        return doc

    def build(self) -> Instance:
        """The instance (every format rule checked: MatapInputError naming the key)."""
        return Instance.from_dict(self.to_dict())


def _point(at: Any, where: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in at)
    except (TypeError, ValueError):
        raise MatapInputError(f"{where}: must be a pair of numbers (x, y), got {at!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MatapInputError(f"{where}: must be finite, got {at!r}")
    return x, y
