"""The MATAP construction MDP (paper section 3.2, with the corrections E2-E4 of matap.md).

A :class:`State` is the current sub-instance: the remaining tasks and, per agent, its initial
task (when it becomes free, ``ready``; where it is, ``pos``; which task it is bound to next,
``bound``). An action is a task t with one agent per required skill. The four valid-action
conditions of eq. (6) are

1. one agent of each skill that t requires, none of any other skill;
2. no agent outside the action is bound to t (lambda_at = 1);
3. no agent of the action is bound to another task;
4. no remaining task precedes t on any skill.

Conditions 2 and 3 make the choice per skill independent, so :meth:`State.valid_tasks` and
:meth:`State.agent_mask` describe the whole action set. The transition applies eq. (3)-(5):
the agents of the action finish t together at z_t = max_a (ready_a + delta_{a,pos_a,t}) +
delta_t, move to t and become bound to t's successor on their skill, if any.

Rewards: C_sum: r = -z_t; C_max: r = -max(z_t - max_a ready_a, 0). Summed over a construction,
C_sum = sum(ready) - sum(r) and C_max = max(ready) - sum(r) (:func:`objective_from_rewards`).

Claim E5 is false (docs/e5-dead-ends.md): with chains on two skills the plain conditions can
lead to a state with tasks left and no valid action. With ``safe=True`` the state also removes
every task whose taking leaves no completion, using the exact test of
:mod:`matap.feasibility`; this never dead-ends and never cuts off a feasible plan (so never an
optimal one).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from .enums import Objective, as_objective
from .feasibility import ChainStructure, SearchLimit
from .instance import Instance
from .plan import Plan

OBJECTIVES = tuple(Objective)  # ("cmax", "csum") as str-valued enum members
ROOT_NODE_LIMIT = 200_000  # completability search at the initial state
STEP_NODE_LIMIT = 20_000  # per look-ahead; beyond it a task is withheld (never a dead end)


class InfeasibleInstance(Exception):
    """The instance has no feasible plan at all (found by the completability search)."""


class FeasibilityUnknown(Exception):
    """The completability search could not decide, within its node limit, whether the instance
    has a feasible plan (only on large instances with chains on several skills)."""


class DeadEnd(Exception):
    """Tasks remain but no valid action exists (only possible with ``safe=False``)."""


@runtime_checkable
class ConstructionMDP(Protocol):
    """The one contract of a construction state over one instance (its implementations:
    :class:`State`, the reference; ``matap.learned.env.EnvRow``, a row of the batched torch
    environment; ``matap.heuristics.decoder.lean_state``, the pure-Python replica of the
    plain transition). ``tests/test_mdp_contract.py`` drives every implementation with the same
    actions and checks that they agree with :class:`State` on every member below.
    """

    inst: Instance

    @property
    def done(self) -> bool:
        """No task left."""
        ...

    def valid_tasks(self) -> np.ndarray:
        """(T,) bool: the tasks the state's mode allows now."""
        ...

    def skill_candidates(self, t: int) -> list[np.ndarray]:
        """For each required skill of t (in skill order), the agents allowed for it."""
        ...

    def earliest_agents(self, t: int) -> tuple[int, ...]:
        """Per required skill of t, the allowed agent that can start t earliest (lowest index on
        ties)."""
        ...

    def step(self, t: int, agents: Sequence[int]) -> float:
        """Take task t with ``agents`` (one per required skill, in skill order); returns z_t."""
        ...

    def objective_value(self, objective: str) -> float:
        """The objective of the construction so far (of the plan, once done)."""
        ...

    def plan(self) -> Plan:
        """Each agent's tasks in the order they were taken."""
        ...


def check_objective(objective: str) -> Objective:
    """``objective`` as an :class:`~matap.enums.Objective`; MatapInputError naming the value
    when it is neither ``cmax`` nor ``csum``."""
    return as_objective(objective)


class State:
    """A mutable MDP state over ``inst``; :meth:`step` applies an action in place.

    Parameters
    ----------
    inst
        The instance (the initial state).
    safe
        Dead-end-safe mode: :meth:`valid_tasks` keeps only tasks after which a completion
        exists. Raises :class:`InfeasibleInstance` at construction when none exists at all.
    """

    def __init__(self, inst: Instance, *, safe: bool = True):
        self.inst = inst
        self.safe = safe
        self.chains = _chains(inst)
        T, A, S = inst.n_tasks, inst.n_agents, inst.n_skills
        self.remaining = np.ones(T, dtype=bool)
        self.n_remaining = T
        self.pos = np.full(A, -1, dtype=np.int64)
        self.ready = inst.ready.astype(np.float64).copy()
        self.bound = inst.next_task.copy()
        self.bound_at = np.full((S, T), -1, dtype=np.int64)  # agent bound to t on skill s
        for a in np.flatnonzero(self.bound >= 0):
            self.bound_at[inst.agent_skill[a], self.bound[a]] = a
        self.npred = (inst.pred >= 0).sum(axis=0).astype(np.int64)
        self.free = np.array(
            [int(np.sum(self.bound[inst.agents_of_skill[s]] < 0)) for s in range(S)],
            dtype=np.int64,
        )
        # avail[a, t]: earliest time agent a could start t from where it is now
        self.avail = self.ready[:, None] + inst.initial_transfer
        self.max_ready = float(self.ready.max()) if A else 0.0
        self.actions: list[tuple[int, tuple[int, ...]]] = []
        self.rewards: dict[str, list[float]] = {"cmax": [], "csum": []}
        self._witness: list[int] | None = None
        self._found: dict[int, list[int]] = {}  # look-ahead results of this state
        self._unsafe: set[int] = set()
        self.inconclusive = 0  # look-aheads cut by the node limit (tasks withheld to stay safe)
        if safe and not self.chains.trivially_safe and T:
            try:
                w = self.chains.completion(self.remaining, node_limit=ROOT_NODE_LIMIT)
            except SearchLimit:
                raise FeasibilityUnknown(
                    f"could not decide within {ROOT_NODE_LIMIT} search nodes whether a feasible "
                    "plan exists"
                ) from None
            if w is None:
                raise InfeasibleInstance(
                    "no feasible plan exists: every order of the tasks runs out of free agents"
                )
            self._witness = w

    # ------------------------------------------------------------------ queries
    @property
    def done(self) -> bool:
        return self.n_remaining == 0

    def plain_valid_tasks(self) -> np.ndarray:
        """(T,) bool: tasks with at least one valid action under conditions 1-4."""
        inst = self.inst
        need_free = inst.required.T & (self.bound_at < 0)  # (S, T)
        starved = (need_free & (self.free[:, None] <= 0)).any(axis=0)
        return self.remaining & (self.npred == 0) & ~starved

    def valid_tasks(self) -> np.ndarray:
        """(T,) bool: the tasks the current mode allows (``safe``: no dead end after them)."""
        v = self.plain_valid_tasks()
        if not self.safe or self.chains.trivially_safe:
            return v
        ch = self.chains
        w = self._witness
        for t in np.flatnonzero(v & ch.opening).tolist():
            if (w and w[0] == t) or t in self._found:
                continue
            if t in self._unsafe:
                v[t] = False
                continue
            R = self.remaining.copy()
            R[t] = False
            if ch.slack(R):
                self._found[t] = ch.topological(R)
                continue
            quick = ch.quick_witness(R, t, w)
            if quick is not None:
                self._found[t] = quick
                continue
            try:
                order = ch.completion(R, node_limit=STEP_NODE_LIMIT)
            except SearchLimit:
                # undecided: withhold t; the witness's first task always stays available
                self.inconclusive += 1
                v[t] = False
                continue
            if order is None:
                v[t] = False
                self._unsafe.add(t)
            else:
                self._found[t] = order
        return v

    def agent_mask(self, t: int) -> np.ndarray:
        """(A,) bool: agents that may serve task t (of any required skill)."""
        inst = self.inst
        m = np.zeros(inst.n_agents, dtype=bool)
        for s in inst.task_skills[t]:
            b = self.bound_at[s, t]
            if b >= 0:
                m[b] = True
            else:
                ag = inst.agents_of_skill[s]
                m[ag[self.bound[ag] < 0]] = True
        return m

    def skill_candidates(self, t: int) -> list[np.ndarray]:
        """For each required skill of t (in skill order), the agents allowed for it."""
        inst = self.inst
        out = []
        for s in inst.task_skills[t]:
            b = self.bound_at[s, t]
            if b >= 0:
                out.append(np.array([b]))
            else:
                ag = inst.agents_of_skill[s]
                out.append(ag[self.bound[ag] < 0])
        return out

    def is_valid(self, t: int, agents: Sequence[int]) -> bool:
        """Conditions 1-4 for the action (t, agents)."""
        inst = self.inst
        if not (0 <= t < inst.n_tasks) or not self.remaining[t] or self.npred[t] > 0:
            return False
        agents = list(agents)
        if len(agents) != len(set(agents)):
            return False
        sk = sorted(int(inst.agent_skill[a]) for a in agents)
        if sk != inst.task_skills[t].tolist():
            return False
        for a in agents:
            if self.bound[a] >= 0 and self.bound[a] != t:
                return False
        for s in inst.task_skills[t]:
            b = self.bound_at[s, t]
            if b >= 0 and b not in agents:
                return False
        return True

    def earliest_agents(self, t: int) -> tuple[int, ...]:
        """Per required skill, the allowed agent that can start t earliest (lowest index on ties)."""
        return tuple(int(c[np.argmin(self.avail[c, t])]) for c in self.skill_candidates(t))

    def completion_time(self, t: int, agents: Sequence[int]) -> float:
        """z_t if (t, agents) were taken now (eq. 3)."""
        return float(self.avail[list(agents), t].max()) + float(self.inst.duration[t])

    def reward(self, t: int, agents: Sequence[int], objective: str) -> float:
        z = self.completion_time(t, agents)
        return -z if objective == "csum" else -max(z - self.max_ready, 0.0)

    # ------------------------------------------------------------------ transition
    def step(self, t: int, agents: Iterable[int], *, check: bool = True) -> float:
        """Take action (t, agents); returns z_t. With ``check``, invalid actions raise ValueError."""
        inst = self.inst
        agents = tuple(int(a) for a in agents)
        if check and not self.is_valid(t, agents):
            raise ValueError(f"invalid action: task {inst.task_ids[t]} with agents {agents}")
        z = self.completion_time(t, agents)
        self.rewards["csum"].append(-z)
        self.rewards["cmax"].append(-max(z - self.max_ready, 0.0))
        self.max_ready = max(self.max_ready, z)
        self.remaining[t] = False
        self.n_remaining -= 1
        for s in inst.task_skills[t]:
            self.bound_at[s, t] = -1
        for a in agents:
            s = inst.agent_skill[a]
            was_bound = self.bound[a] >= 0
            nxt = inst.succ[s, t]
            self.bound[a] = nxt
            if nxt >= 0:
                self.bound_at[s, nxt] = a
            self.free[s] += int(nxt < 0) - int(not was_bound)
            self.ready[a] = z
            self.pos[a] = t
            self.avail[a] = z + inst.transfer[inst.transfer_index[a], t]
        for s in inst.task_skills[t]:
            v = inst.succ[s, t]
            if v >= 0:
                self.npred[v] -= 1
        w = self._witness
        if w is not None:
            if w and w[0] == t:
                self._witness = w[1:]
            elif t in self._found:
                self._witness = self._found[t]
            elif not self.chains.opening[t]:
                self._witness = [u for u in w if u != t]  # exchange lemma
            else:  # an opening task taken without the look-ahead: recompute (may be None)
                try:
                    self._witness = self.chains.completion(self.remaining)
                except SearchLimit:
                    self._witness = None
        self._found = {}
        self._unsafe = set()
        self.actions.append((int(t), agents))
        return z

    def copy(self) -> State:
        new = object.__new__(State)
        new.__dict__.update(self.__dict__)
        for k in ("remaining", "pos", "ready", "bound", "bound_at", "npred", "free", "avail"):
            setattr(new, k, getattr(self, k).copy())
        new.actions = list(self.actions)
        new.rewards = {k: list(v) for k, v in self.rewards.items()}
        new._witness = list(self._witness) if self._witness is not None else None
        new._found = dict(self._found)
        new._unsafe = set(self._unsafe)
        return new

    def plan(self, **meta) -> Plan:
        """The plan built so far (each agent's tasks in the order they were assigned)."""
        seqs: list[list[int]] = [[] for _ in range(self.inst.n_agents)]
        for t, agents in self.actions:
            for a in agents:
                seqs[a].append(t)
        return Plan.from_lists(seqs, meta)

    def objective_value(self, objective: str) -> float:
        """Objective of the finished construction, from the rewards."""
        return objective_from_rewards(self.inst, self.rewards[objective], objective)


def objective_from_rewards(inst: Instance, rewards: Sequence[float], objective: str) -> float:
    """C_sum = sum(ready) - sum(r); C_max = max(ready) - sum(r) (the initial tasks' constant)."""
    const = float(inst.ready.sum()) if objective == "csum" else (
        float(inst.ready.max()) if inst.n_agents else 0.0
    )
    return const - float(np.sum(rewards))


def _chains(inst: Instance) -> ChainStructure:
    return inst.memo("_chain_structure", lambda: ChainStructure(inst))


def rollout(state: State, choose) -> State:
    """Run ``choose(state) -> (task, agents)`` until the state is done; returns the state.

    Raises :class:`DeadEnd` when tasks remain and no task is valid.
    """
    while not state.done:
        if not state.valid_tasks().any():
            raise DeadEnd(f"{state.n_remaining} tasks left and no valid action")
        t, agents = choose(state)
        state.step(t, agents, check=False)
    return state
