"""Decoding a priority list through the dead-end-safe MDP, for local search
(:mod:`matap.heuristics.local_search`): a solution is a list ``order`` plus agent preferences
``pref``; :class:`Decoder` turns it into a plan step by step, incrementally from checkpoints.

Back-ends. Where the plain mask cannot dead-end (``ChainStructure.trivially_safe``: at most one
skill carries links, e.g. every data-center instance) the safe mode adds nothing, and the decode
steps :class:`_LeanState`, a pure-Python replica of the MDP transition that takes the same
actions (the tests check it against :class:`matap.mdp.State`) several times faster. Elsewhere it
steps ``State(inst, safe=True)`` itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from matap.graph import sequence_graph
from matap.instance import Instance
from matap.mdp import DeadEnd, State
from matap.plan import Plan, evaluate

from .rules import choose_agents

_EPS = 1e-9


class _MDPState:
    """The decoding interface over :class:`matap.mdp.State` (safe mode, any instance)."""

    __slots__ = ("st", "zsum")

    def __init__(self, st: State, zsum: float = 0.0):
        self.st = st
        self.zsum = zsum

    @property
    def remaining(self) -> np.ndarray:
        return self.st.remaining

    @property
    def n_remaining(self) -> int:
        return self.st.n_remaining

    @property
    def max_ready(self) -> float:
        return self.st.max_ready

    def min_ready(self) -> float:
        return float(self.st.ready.min())

    def first_valid(self, order: list[int], nxt: int) -> int:
        """Position in ``order`` (>= nxt, the first remaining one) of the first valid task."""
        st = self.st
        valid = st.valid_tasks()
        if valid[order[nxt]]:
            return nxt
        tail = valid[np.asarray(order[nxt:])]
        if not tail.any():
            raise DeadEnd(f"{st.n_remaining} tasks left and no valid action")
        return nxt + int(np.argmax(tail))

    def choose(self, t: int, prow: np.ndarray) -> tuple[int, ...]:
        return choose_agents(self.st, t, prow)

    def step(self, t: int, agents: tuple[int, ...]) -> float:
        z = self.st.step(t, agents, check=False)
        self.zsum += z
        return z

    def copy(self) -> _MDPState:
        return _MDPState(self.st.copy(), self.zsum)

    def plan(self) -> Plan:
        return self.st.plan()


class _LeanData:
    """Static data of an instance as Python lists, for :class:`_LeanState`."""

    def __init__(self, inst: Instance):
        T, S = inst.n_tasks, inst.n_skills
        self.inst = inst
        self.T = T
        self.dur = inst.duration.astype(float).tolist()
        self.skills = [ts.tolist() for ts in inst.task_skills]
        self.succ = inst.succ.tolist()
        self.npred = (inst.pred >= 0).sum(axis=0).tolist()
        self.agents_of_skill = [ag.tolist() for ag in inst.agents_of_skill]
        self.askill = inst.agent_skill.tolist()
        mats = [m.tolist() for m in inst.transfer]
        self.trans = [mats[k] for k in inst.transfer_index.tolist()]  # per agent, shared lists
        self.itr = inst.initial_transfer.astype(float).tolist()
        self.ready = inst.ready.astype(float).tolist()
        self.bound = inst.next_task.tolist()
        self.bound_at = [[-1] * T for _ in range(S)]
        for a, t in enumerate(self.bound):
            if t >= 0:
                self.bound_at[self.askill[a]][t] = a
        self.free = [sum(1 for a in ag if self.bound[a] < 0) for ag in self.agents_of_skill]
        self.max_ready = max(self.ready) if self.ready else 0.0
        self.n_agents = inst.n_agents


class _LeanState:
    """A pure-Python replica of the plain transition of :class:`matap.mdp.State` (conditions
    1-4, eq. 3-5; agents' start times computed on demand instead of the (A, T) ``avail``).

    Used only where the plain mask cannot dead-end (``ChainStructure.trivially_safe``: at most
    one linked skill), so it takes exactly the actions the safe MDP would; the test suite checks
    that it decodes every list exactly like :class:`_MDPState`.
    """

    __slots__ = ("d", "remaining", "npred", "ready", "pos", "bound", "bound_at", "free",
                 "n_remaining", "max_ready", "zsum", "actions")

    @classmethod
    def root(cls, d: _LeanData) -> _LeanState:
        st = object.__new__(cls)
        st.d = d
        st.remaining = [True] * d.T
        st.npred = list(d.npred)
        st.ready = list(d.ready)
        st.pos = [-1] * d.n_agents
        st.bound = list(d.bound)
        st.bound_at = [row[:] for row in d.bound_at]
        st.free = list(d.free)
        st.n_remaining = d.T
        st.max_ready = d.max_ready
        st.zsum = 0.0
        st.actions = []
        return st

    def copy(self) -> _LeanState:
        st = object.__new__(_LeanState)
        st.d = self.d
        st.remaining = self.remaining[:]
        st.npred = self.npred[:]
        st.ready = self.ready[:]
        st.pos = self.pos[:]
        st.bound = self.bound[:]
        st.bound_at = [row[:] for row in self.bound_at]
        st.free = self.free[:]
        st.n_remaining = self.n_remaining
        st.max_ready = self.max_ready
        st.zsum = self.zsum
        st.actions = self.actions[:]
        return st

    def min_ready(self) -> float:
        return min(self.ready)

    def _avail(self, a: int, t: int) -> float:
        p = self.pos[a]
        return self.ready[a] + (self.d.itr[a][t] if p < 0 else self.d.trans[a][p][t])

    def first_valid(self, order: list[int], nxt: int) -> int:
        rem, npred, bound_at, free = self.remaining, self.npred, self.bound_at, self.free
        skills = self.d.skills
        for i in range(nxt, len(order)):
            t = order[i]
            if not rem[t] or npred[t]:
                continue
            for s in skills[t]:
                if bound_at[s][t] < 0 and free[s] <= 0:
                    break
            else:
                return i
        raise DeadEnd(f"{self.n_remaining} tasks left and no valid action")

    def choose(self, t: int, prow: np.ndarray) -> tuple[int, ...]:
        d = self.d
        bound = self.bound
        out = []
        for s in d.skills[t]:
            b = self.bound_at[s][t]
            if b >= 0:
                out.append(b)
                continue
            p = int(prow[s])
            if p >= 0 and bound[p] < 0:
                out.append(p)
                continue
            best, best_v = -1, np.inf
            for a in d.agents_of_skill[s]:
                if bound[a] < 0:
                    v = self._avail(a, t)
                    if v < best_v:
                        best, best_v = a, v
            out.append(best)
        return tuple(out)

    def step(self, t: int, agents: tuple[int, ...]) -> float:
        d = self.d
        z = max(self._avail(a, t) for a in agents) + d.dur[t]
        self.zsum += z
        if z > self.max_ready:
            self.max_ready = z
        self.remaining[t] = False
        self.n_remaining -= 1
        bound_at, succ = self.bound_at, d.succ
        for s in d.skills[t]:
            bound_at[s][t] = -1
        for a in agents:
            s = d.askill[a]
            was_bound = self.bound[a] >= 0
            nxt = succ[s][t]
            self.bound[a] = nxt
            if nxt >= 0:
                bound_at[s][nxt] = a
            self.free[s] += (nxt < 0) - (not was_bound)
            self.ready[a] = z
            self.pos[a] = t
        for s in d.skills[t]:
            v = succ[s][t]
            if v >= 0:
                self.npred[v] -= 1
        self.actions.append((t, agents))
        return z

    def plan(self) -> Plan:
        seqs: list[list[int]] = [[] for _ in range(self.d.n_agents)]
        for t, agents in self.actions:
            for a in agents:
                seqs[a].append(t)
        return Plan.from_lists(seqs)

    # the rest of matap.mdp.ConstructionMDP (not used on the decoder's hot path)
    @property
    def inst(self) -> Instance:
        return self.d.inst

    @property
    def done(self) -> bool:
        return self.n_remaining == 0

    def valid_tasks(self) -> np.ndarray:
        """(T,) bool: conditions 1-4 (the plain mask)."""
        skills, bound_at, free = self.d.skills, self.bound_at, self.free
        return np.array([self.remaining[t] and not self.npred[t]
                         and all(bound_at[s][t] >= 0 or free[s] > 0 for s in skills[t])
                         for t in range(self.d.T)], dtype=bool)

    def skill_candidates(self, t: int) -> list[np.ndarray]:
        out = []
        for s in self.d.skills[t]:
            b = self.bound_at[s][t]
            out.append(np.array([b] if b >= 0 else
                                [a for a in self.d.agents_of_skill[s] if self.bound[a] < 0],
                                dtype=np.int64))
        return out

    def earliest_agents(self, t: int) -> tuple[int, ...]:
        return self.choose(t, np.full(len(self.bound_at), -1, dtype=np.int64))

    def objective_value(self, objective: str) -> float:
        if objective == "csum":
            return float(sum(self.d.ready)) + self.zsum
        return float(self.max_ready)


def lean_state(inst: Instance) -> _LeanState:
    """The pure-Python replica of the plain MDP at the root of ``inst`` (a
    :class:`matap.mdp.ConstructionMDP`; it equals the safe mode where
    ``ChainStructure.trivially_safe``)."""
    return _LeanState.root(_LeanData(inst))


@dataclass
class Solution:
    """A decoded solution: the list, the preferences and everything the incremental decode
    needs (``picks[k]``: task taken at step k, ``pickpos[k]``: its position in ``order``,
    ``step_of[t]``, ``agent[t, s]``: agent of skill s on t or -1, ``checkpoints[k]``: state
    before step k)."""

    order: np.ndarray
    pref: np.ndarray
    value: float
    second: float
    picks: list[int]
    pickpos: list[int]
    step_of: list[int]
    agent: np.ndarray
    checkpoints: dict
    state: _MDPState | _LeanState  # the finished state

    def plan(self) -> Plan:
        return self.state.plan()


class Decoder:
    """Decodes (order, pref) through the dead-end-safe MDP, fully or incrementally.

    Parameters
    ----------
    inst, objective
        The instance and the objective of the search.
    every
        Distance in steps between two stored checkpoints.
    lean
        Use :class:`_LeanState` (same decisions, several times faster) when the instance is
        trivially safe; ``False`` always steps :class:`matap.mdp.State`.
    """

    def __init__(self, inst: Instance, objective: str, *, every: int = 8, lean: bool = True):
        self.inst = inst
        self.objective = objective
        self.other = "csum" if objective == "cmax" else "cmax"
        self.every = max(1, int(every))
        mdp_root = State(inst, safe=True)  # raises InfeasibleInstance
        self.lean = bool(lean and mdp_root.chains.trivially_safe)
        self.linked_in = mdp_root.chains.linked_in
        self.root: _MDPState | _LeanState = (
            _LeanState.root(_LeanData(inst)) if self.lean else _MDPState(mdp_root)
        )
        self.const_sum = float(inst.ready.sum())
        self.const_max = float(inst.ready.max()) if inst.n_agents else 0.0
        self.decodes = 0
        self.steps = 0

    def value(self, st: _MDPState | _LeanState, objective: str) -> float:
        """Objective of a finished decode (initial tasks included, as the evaluator)."""
        if objective == "csum":
            return self.const_sum + st.zsum
        return max(self.const_max, st.max_ready)

    def full(self, order: np.ndarray, pref: np.ndarray, cutoff: float = np.inf) -> Solution | None:
        """Decode from scratch; None when cut off (lower bound above ``cutoff``)."""
        T = self.inst.n_tasks
        base = Solution(order, pref, np.nan, np.nan, [-1] * T, [-1] * T, [-1] * T,
                        np.full((T, self.inst.n_skills), -1, np.int64), {}, self.root)
        return self._run(base, order, pref, 0, cutoff)

    def resume(self, sol: Solution, order: np.ndarray, pref: np.ndarray, p: int,
               k_pref: int, cutoff: float = np.inf) -> Solution | None:
        """Decode (order, pref), reusing ``sol`` where the new list agrees with ``sol.order``
        on positions ``< p`` and the preferences differ only for tasks taken at steps
        ``>= k_pref`` in ``sol``."""
        k0 = next((k for k, q in enumerate(sol.pickpos) if q >= p), len(sol.pickpos))
        return self._run(sol, order, pref, min(k0, k_pref), cutoff)

    def _run(self, old: Solution, order: np.ndarray, pref: np.ndarray, k0: int,
             cutoff: float) -> Solution | None:
        inst = self.inst
        self.decodes += 1
        every = self.every
        c = (k0 // every) * every
        while c > 0 and c not in old.checkpoints:  # only k0 >= T could miss one
            c -= every
        if c == 0:
            st = self.root.copy()
            cps: dict = {}
        else:
            st = old.checkpoints[c].copy()
            cps = {k: v for k, v in old.checkpoints.items() if k <= c}
        picks = old.picks[:]
        pickpos = old.pickpos[:]
        step_of = old.step_of[:]
        agent = old.agent.copy()
        for t in picks[c:]:
            if t >= 0:
                step_of[t] = -1
                agent[t] = -1
        olist = order.tolist()
        remaining = st.remaining
        dur = inst.duration.tolist()
        csum = self.objective == "csum"
        partial = self.const_sum + st.zsum
        rem_dur = sum(dur[t] for t in olist if remaining[t])
        task_skills = inst.task_skills
        k = c
        nxt = 0
        while st.n_remaining:
            while not remaining[olist[nxt]]:
                nxt += 1
            pp = st.first_valid(olist, nxt)
            t = olist[pp]
            if k % every == 0 and k not in cps:
                cps[k] = st.copy()
            agents = st.choose(t, pref[t])
            z = st.step(t, agents)
            picks[k] = t
            pickpos[k] = pp
            step_of[t] = k
            agent[t, task_skills[t]] = agents
            k += 1
            if csum:
                partial += z
                rem_dur -= dur[t]
                lb = partial + rem_dur + st.n_remaining * st.min_ready() if st.n_remaining \
                    else partial
            else:
                lb = st.max_ready
            if lb > cutoff + _EPS:
                self.steps += k - c
                return None
        self.steps += k - c
        return Solution(order, pref, self.value(st, self.objective), self.value(st, self.other),
                        picks, pickpos, step_of, agent, cps, st)


def plan_to_solution(inst: Instance, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
    """(order, pref) that decode back to the feasible ``plan`` (module docstring).

    ``order`` is a topological order of the plan's agent sequences, by start time (ties: end
    time, then task index); ``pref[t, s]`` is the plan's skill-s agent of t.
    """
    import heapq

    sch = evaluate(inst, plan)
    if not sch.feasible:
        raise ValueError(f"plan is infeasible: {sch.reason}")
    T, S = inst.n_tasks, inst.n_skills
    pref = np.full((T, S), -1, dtype=np.int64)
    for t in range(T):
        for s, a in zip(inst.task_skills[t].tolist(), sch.agents[t], strict=True):
            pref[t, s] = a
    waiting, children = sequence_graph(plan, T)
    heap = [(float(sch.start[t]), float(sch.end[t]), t) for t in range(T) if waiting[t] == 0]
    heapq.heapify(heap)
    order: list[int] = []
    while heap:
        _, _, t = heapq.heappop(heap)
        order.append(t)
        for v in children[t]:
            waiting[v] -= 1
            if waiting[v] == 0:
                heapq.heappush(heap, (float(sch.start[v]), float(sch.end[v]), v))
    return np.asarray(order, dtype=np.int64), pref
