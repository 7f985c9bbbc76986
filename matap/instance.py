"""MATAP instances: the ``matap-instance/1`` format, its validation, and the array form.

Every method works on :class:`Instance`, whose data are read-only numpy arrays indexed by task,
agent and skill position (the order of the file). :func:`Instance.from_dict` checks every rule
of docs/formats.md and raises :class:`~matap.errors.FormatError` with one line naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError
from .jsonio import read_json, write_json

INSTANCE_FORMAT = "matap-instance/1"
MAX_TIME = 1e9
"""The largest time value (duration, transfer, ready time) an instance may hold (docs/formats.md):
every method computes sums of such values exactly enough, and nothing overflows."""
_TOP_KEYS = {
    "format", "name", "time_unit", "skills", "agents", "tasks", "transfer", "agent_transfer",
    "initial_transfer", "precedence", "meta",
}
_REQUIRED_TOP = ("format", "skills", "agents", "tasks", "initial_transfer")
_AGENT_KEYS = {"id", "skill", "ready", "next"}
_TASK_KEYS = {"id", "duration", "skills", "ticket", "kind"}
_PREC_KEYS = {"skill", "before", "after"}


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(x: Any, where: str) -> float:
    """A finite number in [0, MAX_TIME] (JSON true/false are not numbers)."""
    if not _is_number(x):
        raise FormatError(where, f"must be a number, got {_show(x)}")
    try:
        v = float(x)
    except OverflowError:
        raise FormatError(where, f"must be at most {MAX_TIME:g}, got {_show(x)}") from None
    if not math.isfinite(v) and not hasattr(x, "digits"):
        raise FormatError(where, f"must be finite, got {_show(x)}")
    if v < 0:
        raise FormatError(where, f"must be >= 0, got {_show(x)}")
    if v > MAX_TIME:
        raise FormatError(where, f"must be at most {MAX_TIME:g} (the largest time value), "
                                 f"got {_show(x) if hasattr(x, 'digits') else format(v, 'g')}")
    return v


def _show(x: Any) -> str:
    if isinstance(x, int) and not isinstance(x, bool) and x.bit_length() > 160:
        return f"a number with about {int(x.bit_length() * 0.30103) + 1} digits"
    s = repr(x) if not isinstance(x, str) else '"' + x + '"'
    if isinstance(x, bool):
        s = "true" if x else "false"
    elif x is None:
        s = "null"
    elif isinstance(x, (list, dict)):
        s = type(x).__name__ + (f" of length {len(x)}" if isinstance(x, list) else "")
    return s if len(s) <= 60 else s[:57] + "..."


def _string(x: Any, where: str) -> str:
    if not isinstance(x, str):
        raise FormatError(where, f"must be a string, got {_show(x)}")
    if not x:
        raise FormatError(where, "must be a non-empty string")
    return x


def _list(x: Any, where: str) -> list:
    if not isinstance(x, list):
        raise FormatError(where, f"must be a list, got {_show(x)}")
    return x


def _object(x: Any, where: str) -> dict:
    if not isinstance(x, dict):
        raise FormatError(where, f"must be an object, got {_show(x)}")
    return x


def _no_extra(d: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise FormatError(f"{where}.{extra[0]}" if where else extra[0], "unknown key")


def _record(x: Any, where: str, allowed: set[str], required: tuple[str, ...]) -> dict:
    """``x`` as an entry of a list (a task, an agent, a link): an object with only ``allowed``
    keys and every ``required`` one."""
    _object(x, where)
    _no_extra(x, allowed, where)
    for k in required:
        if k not in x:
            raise FormatError(f"{where}.{k}", "missing")
    return x


def _vector(x: Any, n: int, where: str) -> np.ndarray:
    """A list of ``n`` finite numbers >= 0, as float64."""
    _list(x, where)
    if len(x) != n:
        raise FormatError(where, f"must have {n} entries (one per task), got {len(x)}")
    for j, v in enumerate(x):
        if not _is_number(v):
            raise FormatError(f"{where}[{j}]", f"must be a number, got {_show(v)}")
    try:
        arr = np.asarray(x, dtype=np.float64).reshape(n)
    except OverflowError:
        arr = np.array([_number(v, f"{where}[{j}]") for j, v in enumerate(x)], dtype=np.float64)
    bad = ~np.isfinite(arr) | (arr < 0) | (arr > MAX_TIME)
    if bad.any():
        j = int(np.argmax(bad))
        _number(x[j], f"{where}[{j}]")
    return arr


def _matrix(x: Any, n: int, where: str) -> np.ndarray:
    """An ``n`` x ``n`` matrix of finite numbers >= 0 (list of rows), as float64."""
    _list(x, where)
    if len(x) != n:
        raise FormatError(where, f"must be a {n} x {n} matrix (one row per task), got {len(x)} rows")
    out = np.empty((n, n), dtype=np.float64)
    for i, row in enumerate(x):
        out[i] = _vector(row, n, f"{where}[{i}]")
    return out


@dataclass(frozen=True, eq=False)
class Instance:
    """A MATAP instance in array form (read-only).

    Attributes
    ----------
    skills : tuple of str, length S
    agent_ids : tuple of str, length A
    agent_skill : int array (A,)
        Skill index of each agent.
    ready : float array (A,)
        delta_i(a), when the agent's initial task ends.
    next_task : int array (A,)
        lambda_av as a task index (-1: none).
    task_ids : tuple of str, length T
    duration : float array (T,)
    required : bool array (T, S)
        lambda_su.
    transfer : float array (K, T, T)
        Distinct transfer matrices: the S skill matrices first (zeros where a skill has none),
        then one per agent with an ``agent_transfer``.
    transfer_index : int array (A,)
        Which matrix of ``transfer`` agent a uses: delta_auv = transfer[transfer_index[a], u, v].
    initial_transfer : float array (A, T)
        delta_av.
    succ, pred : int arrays (S, T)
        Successor and predecessor of each task per skill (lambda_suv), -1 where none.
    """

    name: str
    time_unit: str
    skills: tuple[str, ...]
    agent_ids: tuple[str, ...]
    agent_skill: np.ndarray
    ready: np.ndarray
    next_task: np.ndarray
    task_ids: tuple[str, ...]
    duration: np.ndarray
    required: np.ndarray
    transfer: np.ndarray
    transfer_index: np.ndarray
    initial_transfer: np.ndarray
    succ: np.ndarray
    pred: np.ndarray
    tickets: tuple[str | None, ...] = ()
    kinds: tuple[str | None, ...] = ()
    meta: dict = field(default_factory=dict)
    skill_has_transfer: tuple[bool, ...] = ()

    # ------------------------------------------------------------------ sizes and lookups
    @property
    def n_tasks(self) -> int:
        return len(self.task_ids)

    @property
    def n_agents(self) -> int:
        return len(self.agent_ids)

    @property
    def n_skills(self) -> int:
        return len(self.skills)

    @cached_property
    def task_index(self) -> dict[str, int]:
        return {t: i for i, t in enumerate(self.task_ids)}

    @cached_property
    def agent_index(self) -> dict[str, int]:
        return {a: i for i, a in enumerate(self.agent_ids)}

    @cached_property
    def agents_of_skill(self) -> tuple[np.ndarray, ...]:
        """Agent indices of each skill, in file order."""
        return tuple(_frozen(np.flatnonzero(self.agent_skill == s)) for s in range(self.n_skills))

    @cached_property
    def task_skills(self) -> tuple[np.ndarray, ...]:
        """Required skill indices of each task."""
        return tuple(_frozen(np.flatnonzero(self.required[t])) for t in range(self.n_tasks))

    @cached_property
    def n_assignments(self) -> int:
        """Number of (task, agent) pairs in any feasible plan."""
        return int(self.required.sum())

    @cached_property
    def linked_skills(self) -> tuple[int, ...]:
        """Skills that carry a precedence link or an initial ``next`` dependency."""
        s = set(np.flatnonzero((self.succ >= 0).any(axis=1)).tolist())
        s |= {int(self.agent_skill[a]) for a in np.flatnonzero(self.next_task >= 0)}
        return tuple(sorted(s))

    def memo(self, key: str, build: Callable[[], Any]) -> Any:
        """``build()``, computed once per instance and kept on it under ``key`` (structures the
        methods derive from an instance: the chain structure, the tickets)."""
        value = self.__dict__.get(key)
        if value is None:
            value = build()
            object.__setattr__(self, key, value)
        return value

    def agent_transfer(self, a: int) -> np.ndarray:
        """delta_a.. as a (T, T) matrix (row: from task, column: to task)."""
        return self.transfer[self.transfer_index[a]]

    @cached_property
    def has_agent_transfer(self) -> np.ndarray:
        return _frozen(self.transfer_index >= self.n_skills)

    # ------------------------------------------------------------------ file format
    @classmethod
    def from_dict(cls, d: Any) -> Instance:
        """Validate a ``matap-instance/1`` document and build the instance.

        Raises
        ------
        FormatError
            On the first rule of docs/formats.md that the document breaks, naming the key.
        """
        _object(d, "instance")
        _no_extra(d, _TOP_KEYS, "")
        for k in _REQUIRED_TOP:
            if k not in d:
                raise FormatError(k, "missing")
        if d["format"] != INSTANCE_FORMAT:
            raise FormatError("format", f'must be "{INSTANCE_FORMAT}", got {_show(d["format"])}')
        name = d.get("name", "")
        if not isinstance(name, str):
            raise FormatError("name", f"must be a string, got {_show(name)}")
        time_unit = d.get("time_unit", "min")
        if not isinstance(time_unit, str):
            raise FormatError("time_unit", f"must be a string, got {_show(time_unit)}")
        meta = d.get("meta", {})
        if meta is None:
            meta = {}
        _object(meta, "meta")

        # skills
        skills = _list(d["skills"], "skills")
        if not skills:
            raise FormatError("skills", "must list at least one skill")
        sidx: dict[str, int] = {}
        for i, s in enumerate(skills):
            _string(s, f"skills[{i}]")
            if s in sidx:
                raise FormatError(f"skills[{i}]", f'duplicate skill "{s}"')
            sidx[s] = i
        S = len(skills)

        # tasks
        tasks = _list(d["tasks"], "tasks")
        T = len(tasks)
        tidx: dict[str, int] = {}
        duration = np.zeros(T)
        required = np.zeros((T, S), dtype=bool)
        tickets: list[str | None] = []
        kinds: list[str | None] = []
        for j, t in enumerate(tasks):
            w = f"tasks[{j}]"
            _record(t, w, _TASK_KEYS, ("id", "duration", "skills"))
            tid = _string(t["id"], f"{w}.id")
            if tid in tidx:
                raise FormatError(f"{w}.id", f'duplicate task id "{tid}"')
            tidx[tid] = j
            duration[j] = _number(t["duration"], f"{w}.duration")
            req = _list(t["skills"], f"{w}.skills")
            if not req:
                raise FormatError(f"{w}.skills", "must list at least one skill")
            for k, s in enumerate(req):
                if not isinstance(s, str):
                    raise FormatError(f"{w}.skills[{k}]", f"must be a string, got {_show(s)}")
                if s not in sidx:
                    raise FormatError(f"{w}.skills[{k}]", f'unknown skill "{s}" (not in skills)')
                if required[j, sidx[s]]:
                    raise FormatError(f"{w}.skills[{k}]", f'skill "{s}" repeated')
                required[j, sidx[s]] = True
            for k, store in (("ticket", tickets), ("kind", kinds)):
                v = t.get(k)
                if v is not None and not isinstance(v, str):
                    raise FormatError(f"{w}.{k}", f"must be a string, got {_show(v)}")
                store.append(v)

        # agents
        agents = _list(d["agents"], "agents")
        A = len(agents)
        aidx: dict[str, int] = {}
        agent_skill = np.zeros(A, dtype=np.int64)
        ready = np.zeros(A)
        next_task = np.full(A, -1, dtype=np.int64)
        for i, a in enumerate(agents):
            w = f"agents[{i}]"
            _record(a, w, _AGENT_KEYS, ("id", "skill"))
            aid = _string(a["id"], f"{w}.id")
            if aid in aidx:
                raise FormatError(f"{w}.id", f'duplicate agent id "{aid}"')
            if aid in tidx:
                raise FormatError(f"{w}.id", f'"{aid}" is also a task id (ids must be disjoint)')
            aidx[aid] = i
            sk = a["skill"]
            if not isinstance(sk, str):
                raise FormatError(f"{w}.skill", f"must be a string, got {_show(sk)}")
            if sk not in sidx:
                raise FormatError(f"{w}.skill", f'unknown skill "{sk}" (not in skills)')
            agent_skill[i] = sidx[sk]
            ready[i] = _number(a.get("ready", 0.0), f"{w}.ready")
            nx = a.get("next")
            if nx is not None:
                if not isinstance(nx, str):
                    raise FormatError(f"{w}.next", f"must be a task id or null, got {_show(nx)}")
                if nx not in tidx:
                    raise FormatError(f"{w}.next", f'unknown task "{nx}"')
                if not required[tidx[nx], sidx[sk]]:
                    raise FormatError(f"{w}.next", f'task "{nx}" does not require skill "{sk}"')
                next_task[i] = tidx[nx]

        for s in range(S):
            if required[:, s].any() and not (agent_skill == s).any():
                j = int(np.argmax(required[:, s]))
                raise FormatError(
                    f"tasks[{j}].skills", f'skill "{skills[s]}" is required but no agent has it'
                )
        seen_next: dict[tuple[int, int], int] = {}
        for i in np.flatnonzero(next_task >= 0):
            key = (int(agent_skill[i]), int(next_task[i]))
            if key in seen_next:
                raise FormatError(
                    f"agents[{i}].next",
                    f'agents "{agents[seen_next[key]]["id"]}" and "{agents[i]["id"]}" of skill '
                    f'"{skills[key[0]]}" share the next task "{tasks[key[1]]["id"]}"',
                )
            seen_next[key] = int(i)

        # precedence
        succ = np.full((S, T), -1, dtype=np.int64)
        pred = np.full((S, T), -1, dtype=np.int64)
        prec = d.get("precedence", [])
        if prec is None:
            prec = []
        _list(prec, "precedence")
        for k, p in enumerate(prec):
            w = f"precedence[{k}]"
            _record(p, w, _PREC_KEYS, ())
            for key in ("skill", "before", "after"):
                if key not in p:
                    raise FormatError(f"{w}.{key}", "missing")
                if not isinstance(p[key], str):
                    raise FormatError(f"{w}.{key}", f"must be a string, got {_show(p[key])}")
            sk, u, v = p["skill"], p["before"], p["after"]
            if sk not in sidx:
                raise FormatError(f"{w}.skill", f'unknown skill "{sk}"')
            for key, t in (("before", u), ("after", v)):
                if t not in tidx:
                    raise FormatError(f"{w}.{key}", f'unknown task "{t}"')
                if not required[tidx[t], sidx[sk]]:
                    raise FormatError(f"{w}.{key}", f'task "{t}" does not require skill "{sk}"')
            s, ui, vi = sidx[sk], tidx[u], tidx[v]
            if ui == vi:
                raise FormatError(w, f'precedence cycle: "{u}" before itself on skill "{sk}"')
            if succ[s, ui] >= 0:
                raise FormatError(
                    f"{w}.before",
                    f'task "{u}" already has successor "{tasks[succ[s, ui]]["id"]}" on skill "{sk}"',
                )
            if pred[s, vi] >= 0:
                raise FormatError(
                    f"{w}.after",
                    f'task "{v}" already has predecessor "{tasks[pred[s, vi]]["id"]}" on skill "{sk}"',
                )
            succ[s, ui] = vi
            pred[s, vi] = ui
        _check_acyclic(succ, pred, [t["id"] for t in tasks], skills)
        for i in np.flatnonzero(next_task >= 0):
            s, t = int(agent_skill[i]), int(next_task[i])
            if pred[s, t] >= 0:
                raise FormatError(
                    f"agents[{i}].next",
                    f'task "{tasks[t]["id"]}" has predecessor "{tasks[pred[s, t]]["id"]}" on skill '
                    f'"{skills[s]}", so it cannot be the next task of "{agents[i]["id"]}"',
                )

        # transfer times
        tr = d.get("transfer", {})
        if tr is None:
            tr = {}
        _object(tr, "transfer")
        atr = d.get("agent_transfer", {})
        if atr is None:
            atr = {}
        _object(atr, "agent_transfer")
        for sk in tr:
            if sk not in sidx:
                raise FormatError(f"transfer.{sk}", f'unknown skill "{sk}"')
        for aid in atr:
            if aid not in aidx:
                raise FormatError(f"agent_transfer.{aid}", f'unknown agent "{aid}"')
        overrides = [a for a in (x["id"] for x in agents) if a in atr]
        K = S + len(overrides)
        transfer = np.zeros((K, T, T))
        has_tr = []
        for s, sk in enumerate(skills):
            if sk in tr:
                transfer[s] = _matrix(tr[sk], T, f"transfer.{sk}")
                has_tr.append(True)
            else:
                members = np.flatnonzero(agent_skill == s)
                lacking = [agents[i]["id"] for i in members if agents[i]["id"] not in atr]
                if lacking:
                    raise FormatError(
                        f"transfer.{sk}",
                        f'missing (agent "{lacking[0]}" of skill "{sk}" has no agent_transfer)',
                    )
                has_tr.append(False)
        transfer_index = agent_skill.copy()
        for k, aid in enumerate(overrides):
            transfer[S + k] = _matrix(atr[aid], T, f"agent_transfer.{aid}")
            transfer_index[aidx[aid]] = S + k

        itr = _object(d["initial_transfer"], "initial_transfer")
        for aid in itr:
            if aid not in aidx:
                raise FormatError(f"initial_transfer.{aid}", f'unknown agent "{aid}"')
        initial = np.zeros((A, T))
        for i, a in enumerate(agents):
            if a["id"] not in itr:
                raise FormatError(f"initial_transfer.{a['id']}", "missing")
            initial[i] = _vector(itr[a["id"]], T, f"initial_transfer.{a['id']}")

        return cls(
            name=name,
            time_unit=time_unit,
            skills=tuple(skills),
            agent_ids=tuple(a["id"] for a in agents),
            agent_skill=_frozen(agent_skill),
            ready=_frozen(ready),
            next_task=_frozen(next_task),
            task_ids=tuple(t["id"] for t in tasks),
            duration=_frozen(duration),
            required=_frozen(required),
            transfer=_frozen(transfer),
            transfer_index=_frozen(transfer_index),
            initial_transfer=_frozen(initial),
            succ=_frozen(succ),
            pred=_frozen(pred),
            tickets=tuple(tickets),
            kinds=tuple(kinds),
            meta=dict(meta),
            skill_has_transfer=tuple(has_tr),
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``matap-instance/1`` document of this instance (round-trips through from_dict)."""
        tasks = []
        for j, tid in enumerate(self.task_ids):
            t: dict[str, Any] = {
                "id": tid,
                "duration": float(self.duration[j]),
                "skills": [self.skills[s] for s in self.task_skills[j]],
            }
            if self.tickets and self.tickets[j] is not None:
                t["ticket"] = self.tickets[j]
            if self.kinds and self.kinds[j] is not None:
                t["kind"] = self.kinds[j]
            tasks.append(t)
        agents = [
            {
                "id": aid,
                "skill": self.skills[self.agent_skill[i]],
                "ready": float(self.ready[i]),
                "next": self.task_ids[self.next_task[i]] if self.next_task[i] >= 0 else None,
            }
            for i, aid in enumerate(self.agent_ids)
        ]
        has_tr = self.skill_has_transfer or (True,) * self.n_skills
        doc: dict[str, Any] = {
            "format": INSTANCE_FORMAT,
            "name": self.name,
            "time_unit": self.time_unit,
            "skills": list(self.skills),
            "agents": agents,
            "tasks": tasks,
            "transfer": {
                sk: self.transfer[s].tolist() for s, sk in enumerate(self.skills) if has_tr[s]
            },
        }
        over = {
            aid: self.transfer[self.transfer_index[i]].tolist()
            for i, aid in enumerate(self.agent_ids)
            if self.transfer_index[i] >= self.n_skills
        }
        if over:
            doc["agent_transfer"] = over
        doc["initial_transfer"] = {
            aid: self.initial_transfer[i].tolist() for i, aid in enumerate(self.agent_ids)
        }
        doc["precedence"] = [
            {"skill": self.skills[s], "before": self.task_ids[u], "after": self.task_ids[v]}
            for s in range(self.n_skills)
            for u, v in enumerate(self.succ[s])
            if v >= 0
        ]
        doc["meta"] = self.meta
        return doc

    @classmethod
    def load(cls, path: str | Path) -> Instance:
        """Read and validate an instance file (``.json`` or ``.json.gz``)."""
        doc = read_json(path)
        if doc.get("format") == "matap-plan/1":
            raise FormatError(str(path), "is a matap-plan/1 file, expected an instance")
        return cls.from_dict(doc)

    def save(self, path: str | Path) -> Path:
        """Write the instance as ``matap-instance/1`` (gzip when the name ends in ``.gz``)."""
        return write_json(self.to_dict(), path)


def _check_acyclic(succ: np.ndarray, pred: np.ndarray, tids: list[str], skills: list) -> None:
    """Reject a cycle in the union of all skills' precedence links (no plan could exist)."""
    from .graph import topological_order

    S, T = succ.shape
    order = topological_order(succ, pred)
    if len(order) < T:
        # report one cycle: walk predecessors from a task left over
        left = set(range(T)) - set(order)
        u = min(left)
        path = [u]
        while True:
            nxt = next(int(pred[s, u]) for s in range(S) if pred[s, u] in left)
            if nxt in path:
                cyc = path[path.index(nxt):][::-1]
                break
            path.append(nxt)
            u = nxt
        names = " -> ".join(f'"{tids[c]}"' for c in cyc + [cyc[0]])
        raise FormatError("precedence", f"precedence cycle {names}")
