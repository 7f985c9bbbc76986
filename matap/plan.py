"""Plans (``matap-plan/1``) and the schedule evaluator, the single judge of every plan.

:func:`evaluate` turns a plan into start and completion times by equation (1) of the paper, or
says why the plan is infeasible: a required skill missing or doubled, an agent on a task that does
not need its skill, constraint (d) or (e) broken, or a circular wait between agents. It runs in
time linear in the number of assignments.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError
from .instance import Instance
from .jsonio import read_json, write_json

PLAN_FORMAT = "matap-plan/1"
_PLAN_KEYS = {"format", "instance", "sequences", "meta"}


@dataclass(frozen=True, eq=False)
class Plan:
    """One task sequence per agent (initial task left out), as task indices.

    ``sequences[a]`` is an int array of task indices for agent index ``a``; every agent has an
    entry (possibly empty).
    """

    sequences: tuple[np.ndarray, ...]
    meta: dict = field(default_factory=dict)

    @classmethod
    def from_lists(cls, seqs: Sequence[Sequence[int]], meta: dict | None = None) -> Plan:
        return cls(tuple(np.asarray(s, dtype=np.int64) for s in seqs), dict(meta or {}))

    @classmethod
    def from_dict(cls, d: Any, inst: Instance) -> Plan:
        """Validate a ``matap-plan/1`` document against ``inst`` (ids known, types right).

        Feasibility is not checked here; :func:`evaluate` does that.
        """
        if not isinstance(d, dict):
            raise FormatError("plan", "must be a JSON object")
        extra = sorted(set(d) - _PLAN_KEYS)
        if extra:
            raise FormatError(extra[0], "unknown key")
        if "format" not in d:
            raise FormatError("format", f'missing (expected "{PLAN_FORMAT}")')
        if d.get("format") != PLAN_FORMAT:
            raise FormatError("format", f'must be "{PLAN_FORMAT}", got {d.get("format")!r}')
        if "sequences" not in d:
            raise FormatError("sequences", "missing")
        name = d.get("instance")
        if name is not None and not isinstance(name, str):
            raise FormatError("instance", f"must be a string, got {name!r}")
        seqs = d["sequences"]
        if not isinstance(seqs, dict):
            raise FormatError("sequences", "must be an object mapping agent ids to task lists")
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise FormatError("meta", "must be an object")
        out: list[list[int]] = [[] for _ in range(inst.n_agents)]
        for aid, seq in seqs.items():
            if aid not in inst.agent_index:
                raise FormatError(f"sequences.{aid}", f'unknown agent "{aid}"')
            if not isinstance(seq, list):
                raise FormatError(f"sequences.{aid}", "must be a list of task ids")
            a = inst.agent_index[aid]
            for k, tid in enumerate(seq):
                if not isinstance(tid, str):
                    raise FormatError(f"sequences.{aid}[{k}]", f"must be a task id, got {tid!r}")
                if tid not in inst.task_index:
                    raise FormatError(f"sequences.{aid}[{k}]", f'unknown task "{tid}"')
                out[a].append(inst.task_index[tid])
        return cls.from_lists(out, meta)

    def to_dict(self, inst: Instance) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "instance": inst.name,
            "sequences": {
                inst.agent_ids[a]: [inst.task_ids[t] for t in seq]
                for a, seq in enumerate(self.sequences)
                if len(seq)
            },
            "meta": self.meta,
        }

    @classmethod
    def load(cls, path: str | Path, inst: Instance) -> Plan:
        doc = read_json(path)
        if doc.get("format") == "matap-instance/1":
            raise FormatError(str(path), "is a matap-instance/1 file, expected a plan")
        return cls.from_dict(doc, inst)

    def save(self, path: str | Path, inst: Instance) -> Path:
        return write_json(self.to_dict(inst), path)

    def with_meta(self, **kw: Any) -> Plan:
        return Plan(self.sequences, {**self.meta, **kw})


@dataclass(frozen=True, eq=False)
class Schedule:
    """Result of evaluating a plan.

    ``feasible`` is False with ``reason`` set when the plan has no schedule; otherwise ``start``
    and ``end`` hold y_v and z_v per task index, ``agents[v]`` the agents of task v (one per
    required skill, in skill order), and ``cmax``/``csum`` the objectives of docs/formats.md (the
    initial tasks included).
    """

    feasible: bool
    reason: str = ""
    start: np.ndarray | None = None
    end: np.ndarray | None = None
    agents: tuple[tuple[int, ...], ...] = ()
    cmax: float = float("nan")
    csum: float = float("nan")
    instance: Instance | None = field(default=None, repr=False)
    plan: Plan | None = field(default=None, repr=False)

    def to_frame(self):
        """The schedule as a ``pandas.DataFrame``, one row per (agent, task): the columns of
        :data:`matap.timetable.COLUMNS` (``agent``, ``task``, ``ticket``, ``kind``,
        ``location``, ``start``, ``end``; ids as in the instance, times in its unit), grouped
        by agent in instance order, each agent's tasks in the order it does them.

        Raises ``ValueError`` for an infeasible plan (it has no schedule).
        """
        import pandas as pd

        from .timetable import COLUMNS, rows

        if not self.feasible or self.instance is None or self.plan is None:
            raise ValueError(f"no schedule to tabulate: {self.reason or 'not from evaluate()'}")
        return pd.DataFrame(rows(self.instance, self.plan.sequences, self.start, self.end),
                            columns=list(COLUMNS))

    def objective(self, name: str) -> float:
        if name not in ("cmax", "csum"):
            raise ValueError(f"objective must be cmax or csum, got {name!r}")
        return self.cmax if name == "cmax" else self.csum

    def to_json(self, inst: Instance) -> dict[str, Any]:
        if not self.feasible:
            return {"feasible": False, "reason": self.reason}
        return {
            "feasible": True,
            "cmax": float(self.cmax),
            "csum": float(self.csum),
            "schedule": {
                inst.task_ids[v]: [float(self.start[v]), float(self.end[v])]
                for v in range(inst.n_tasks)
            },
        }


def _infeasible(reason: str) -> Schedule:
    return Schedule(False, reason)


def evaluate(inst: Instance, plan: Plan | Mapping[int, Sequence[int]]) -> Schedule:
    """Schedule of ``plan`` on ``inst`` by equation (1), or the reason it is infeasible.

    Checks, in order: each agent visits a task at most once and only tasks that need its skill;
    every task has exactly one agent of each required skill; constraint (e) (an agent's ``next``
    is its first task); constraint (d) (the skill-s agent of u does v right after u); no circular
    wait. Cost: O(T + A + number of assignments).
    """
    if not isinstance(plan, Plan):
        plan = Plan.from_lists([plan.get(a, []) for a in range(inst.n_agents)])
    seqs = [s.tolist() for s in plan.sequences]
    T, A = inst.n_tasks, inst.n_agents
    if len(seqs) != A:
        raise ValueError(f"plan has {len(seqs)} sequences for {A} agents")
    tid, aid, skills = inst.task_ids, inst.agent_ids, inst.skills
    req = inst.required
    askill = inst.agent_skill.tolist()
    # who[v][s] = agent of skill s on v
    who = [[-1] * inst.n_skills for _ in range(T)]
    prev_of: list[list[tuple[int, int]]] = [[] for _ in range(T)]  # (agent, previous task or -1)
    for a, seq in enumerate(seqs):
        s = askill[a]
        prev = -1
        for v in seq:
            if not 0 <= v < T:
                raise ValueError(f"task index {v} out of range")
            if not req[v, s]:
                return _infeasible(
                    f'agent "{aid[a]}" (skill {skills[s]}) is on task "{tid[v]}", which does not '
                    f"require {skills[s]}"
                )
            if who[v][s] >= 0:
                b = who[v][s]
                if b == a:
                    return _infeasible(f'agent "{aid[a]}" visits task "{tid[v]}" twice')
                return _infeasible(
                    f'task "{tid[v]}": skill {skills[s]} doubled (agents "{aid[b]}" and "{aid[a]}")'
                )
            who[v][s] = a
            prev_of[v].append((a, prev))
            prev = v
    for v in range(T):
        for s in inst.task_skills[v]:
            if who[v][s] < 0:
                return _infeasible(f'task "{tid[v]}": skill {skills[s]} missing (no agent assigned)')
    # (e): an agent's next task is its first task
    for a in np.flatnonzero(inst.next_task >= 0).tolist():
        t = int(inst.next_task[a])
        first = seqs[a][0] if seqs[a] else -1
        if first != t:
            got = f'"{tid[first]}"' if first >= 0 else "nothing"
            return _infeasible(
                f'constraint (e): agent "{aid[a]}" must do "{tid[t]}" right after its initial task, '
                f"does {got}"
            )
    # (d): the skill-s agent of u does v right after u
    succ = inst.succ
    for s in range(inst.n_skills):
        for u in np.flatnonzero(succ[s] >= 0).tolist():
            v = int(succ[s, u])
            a = who[u][s]
            if who[v][s] != a:
                return _infeasible(
                    f'constraint (d): "{tid[u]}" and "{tid[v]}" must share their {skills[s]} agent '
                    f'("{aid[a]}" and "{aid[who[v][s]]}")'
                )
            # v must follow u immediately in a's sequence
            if (a, u) not in prev_of[v]:
                return _infeasible(
                    f'constraint (d): agent "{aid[a]}" must do "{tid[v]}" right after "{tid[u]}"'
                )
    # schedule by Kahn's algorithm over "previous task in some agent's sequence"
    waiting = [0] * T
    children: list[list[int]] = [[] for _ in range(T)]
    for v in range(T):
        for _a, u in prev_of[v]:
            if u >= 0:
                waiting[v] += 1
                children[u].append(v)
    ready = inst.ready.tolist()
    dur = inst.duration.tolist()
    itr = inst.initial_transfer
    trans = inst.transfer
    tix = inst.transfer_index.tolist()
    start = [0.0] * T
    end = [0.0] * T
    stack = [v for v in range(T) if waiting[v] == 0]
    done = 0
    while stack:
        v = stack.pop()
        done += 1
        y = 0.0
        for a, u in prev_of[v]:
            r = ready[a] + itr[a, v] if u < 0 else end[u] + trans[tix[a], u, v]
            if r > y:
                y = r
        start[v] = y
        end[v] = y + dur[v]
        for c in children[v]:
            waiting[c] -= 1
            if waiting[c] == 0:
                stack.append(c)
    if done < T:
        stuck = [v for v in range(T) if waiting[v] > 0]
        return _infeasible(_describe_cycle(inst, prev_of, waiting, stuck))
    end_arr = np.asarray(end)
    cmax = max(float(end_arr.max()) if T else 0.0, float(inst.ready.max()) if A else 0.0)
    csum = float(end_arr.sum() + inst.ready.sum())
    agents = tuple(tuple(who[v][s] for s in inst.task_skills[v]) for v in range(T))
    return Schedule(True, "", np.asarray(start), end_arr, agents, cmax, csum, inst, plan)


def _describe_cycle(inst: Instance, prev_of, waiting, stuck: list[int]) -> str:
    """Name one circular wait among the tasks that never became ready."""
    left = set(stuck)
    v = stuck[0]
    path: list[tuple[int, int]] = []  # (task, agent it waits through)
    visited: dict[int, int] = {}
    while v not in visited:
        visited[v] = len(path)
        a, u = next((a, u) for a, u in prev_of[v] if u in left)
        path.append((v, a))
        v = u
    cyc = path[visited[v]:]
    tid, aid = inst.task_ids, inst.agent_ids
    parts = [f'"{tid[t]}" waits for agent "{aid[a]}"' for t, a in cyc]
    return "circular wait: " + ", ".join(parts) + f' (back to "{tid[cyc[0][0]]}")'


def sequences_from_order(inst: Instance, actions: Sequence[tuple[int, Sequence[int]]]) -> Plan:
    """Build a plan from MDP actions (task, agents) in the order they were taken."""
    seqs: list[list[int]] = [[] for _ in range(inst.n_agents)]
    for t, agents in actions:
        for a in agents:
            seqs[a].append(int(t))
    return Plan.from_lists(seqs)
