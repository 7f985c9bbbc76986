"""``ls``: local search over priority lists, decoded through the dead-end-safe MDP.

Representation. A solution is a *priority list* ``order`` (every task once) plus an *agent
preference* ``pref`` ((T, S) int, -1 = no preference). It is decoded exactly like a dispatching
rule (:func:`matap.heuristics.rules.decode`): at every step the first task of the list that is
in ``State(inst, safe=True).valid_tasks()`` is taken, with, per required skill, the preferred
agent when it is allowed (free, or bound to the task) and else the agent that can start it
earliest. Decoding through the safe MDP keeps every solution feasible by construction, and every
accepted plan is also one the evaluator accepts (``check=True`` re-judges each one with
:func:`matap.plan.evaluate`).

Any feasible plan is represented exactly: its tasks in a topological order of its schedule
(by start time) with ``pref`` = its agents decode back to the same plan (each next task is valid
and its agents allowed, since the rest of the plan is a completion). So :func:`polish` never
returns a worse plan than it was given.

Moves (drawn at random, seeded):

* ticket reinsertion: take all tasks of one ticket out of the list and put them back as one
  block at a random position (near the old one or anywhere);
* ticket swap: exchange the places of two tickets' blocks;
* task move and task swap in the list;
* agent reassignment: one (task, skill) gets another agent of that skill as preference;
* agent swap: two tasks sharing a skill exchange their agents of that skill;
* agent reset: a ticket's preferences are cleared (earliest agents again).

Agent moves are only drawn for (task, skill) pairs where the agent is a choice (not forced by a
precedence link or an initial ``next``) and the skill has several agents.

Incremental evaluation. Decoding is sequential, and the task taken at step k only depends on the
list up to the position of that task and on the state. A move that leaves positions ``< p``
of the list alone and changes the preferences of tasks first taken at steps ``>= k_pref`` leaves
every step before k0 = min(first step whose pick lies at position >= p, k_pref) as it was. The
search stores copies of the state every few steps (checkpoints) and resumes the decode from the
last checkpoint before k0. A decode is also cut off as soon as a lower bound on its objective
(C_max: the largest completion so far; C_sum: the completions so far plus, per remaining task, its
duration and the smallest ready time) exceeds the current value (plus the annealing threshold).

Back-ends. Where the plain mask cannot dead-end (``ChainStructure.trivially_safe``: at most one
skill carries links, e.g. every data-center instance) the safe mode adds nothing, and the decode
steps :class:`_LeanState`, a pure-Python replica of the MDP transition that takes the same
actions (the tests check it against :class:`matap.mdp.State`) several times faster. Elsewhere it
steps ``State(inst, safe=True)`` itself.

Acceptance: a candidate is accepted when its objective is lower, or equal (within 1e-9) with the
other objective no higher (plateau moves), or, with ``temperature`` > 0, no more than a random
simulated-annealing threshold worse (see :meth:`_Search.run`; default 0.05 for C_max, 0 for
C_sum, chosen on data-center instances). After ``restart_after`` iterations without an
improvement, the search restarts from the best solution with a few random moves applied (a
kick). The best solution is returned, as judged by the evaluator.

Budget: ``time_limit`` seconds, or ``iterations`` candidate decodes (iteration mode: the time
limit is then ignored and the search is deterministic, bit for bit, for a given ``seed``); when
neither is given, 2 seconds.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass

import numpy as np

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.mdp import DeadEnd, InfeasibleInstance, State, check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

from ._tickets import tickets
from .rules import RULES, choose_agents, priority_order, solve_rule

DEFAULT_TIME = 2.0
TEMPERATURE = {"cmax": 0.05, "csum": 0.0}  # default ``temperature`` per objective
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
    waiting = np.zeros(T, dtype=np.int64)
    children: list[list[int]] = [[] for _ in range(T)]
    for seq in plan.sequences:
        seq = seq.tolist()
        for u, v in zip(seq, seq[1:], strict=False):
            waiting[v] += 1
            children[u].append(v)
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


class _Search:
    """The move loop (see the module docstring)."""

    def __init__(self, inst: Instance, objective: str, seed: int, check: bool):
        self.inst = inst
        self.objective = objective
        self.dec = Decoder(inst, objective)
        self.rng = random.Random(seed)
        self.check = check
        tk = tickets(inst)
        self.groups = [g.tolist() for g in tk.groups]
        self.ticket_of = tk.ticket_of
        linked = self.dec.linked_in  # (S, T)
        sizes = [len(a) for a in inst.agents_of_skill]
        self.choices = [
            (t, s) for t in range(inst.n_tasks) for s in inst.task_skills[t].tolist()
            if not linked[s, t] and sizes[s] > 1
        ]
        self.tasks_of_skill = [
            [t for t, s2 in self.choices if s2 == s] for s in range(inst.n_skills)
        ]
        self.stats: dict = {"iterations": 0, "accepted": 0, "improved": 0, "kicks": 0}
        self.kind = ""  # the kind of the last move drawn
        self.improved_by: dict[str, int] = {}

    # ------------------------------------------------------------------ moves
    def _position_move(self, order: np.ndarray) -> np.ndarray:
        rng, T = self.rng, len(order)
        kind = rng.random()
        if kind < 0.35 and len(self.groups) > 1:  # ticket reinsertion
            self.kind = "ticket-move"
            k = rng.randrange(len(self.groups))
            mask = self.ticket_of[order] == k
            block, rest = order[mask], order[~mask]
            first = int(np.argmax(mask))
            if rng.random() < 0.5:
                q = min(max(0, first + rng.randint(-12, 12)), len(rest))
            else:
                q = rng.randint(0, len(rest))
            return np.concatenate([rest[:q], block, rest[q:]])
        if kind < 0.5 and len(self.groups) > 1:  # ticket swap
            self.kind = "ticket-swap"
            a, b = rng.sample(range(len(self.groups)), 2)
            return _swap_tickets(order, self.ticket_of, a, b)
        i = rng.randrange(T)
        j = min(max(0, i + rng.randint(-8, 8)), T - 1) if rng.random() < 0.6 else rng.randrange(T)
        if kind < 0.8:  # task move
            self.kind = "task-move"
            return np.insert(np.delete(order, i), j, order[i])
        self.kind = "task-swap"
        new = order.copy()  # task swap
        new[i], new[j] = new[j], new[i]
        return new

    def _agent_move(self, sol: Solution) -> tuple[np.ndarray, list[int]] | None:
        rng, inst = self.rng, self.inst
        kind = rng.random()
        pref = sol.pref.copy()
        if kind < 0.15:  # reset a ticket's preferences
            self.kind = "agent-reset"
            g = self.groups[rng.randrange(len(self.groups))]
            if not (pref[g] >= 0).any():
                return None
            pref[g] = -1
            return pref, g
        if not self.choices:
            return None
        t, s = self.choices[rng.randrange(len(self.choices))]
        cur = int(sol.agent[t, s])
        if kind < 0.6:  # reassignment
            self.kind = "agent-move"
            ag = inst.agents_of_skill[s]
            a = int(ag[rng.randrange(len(ag))])
            if a == cur:
                return None
            pref[t, s] = a
            return pref, [t]
        self.kind = "agent-swap"
        others = self.tasks_of_skill[s]  # swap
        v = others[rng.randrange(len(others))]
        av = int(sol.agent[v, s])
        if av == cur:
            return None
        pref[t, s], pref[v, s] = av, cur
        return pref, [t, v]

    def candidate(self, sol: Solution, cutoff: float) -> Solution | None | bool:
        """One random move evaluated incrementally; False when the move changed nothing."""
        if self.rng.random() < 0.6 or not self.choices:
            new = self._position_move(sol.order)
            diff = np.flatnonzero(new != sol.order)
            if not len(diff):
                return False
            return self.dec.resume(sol, new, sol.pref, int(diff[0]), self.inst.n_tasks, cutoff)
        mv = self._agent_move(sol)
        if mv is None:
            return False
        pref, changed = mv
        k_pref = min(sol.step_of[t] for t in changed)
        return self.dec.resume(sol, sol.order, pref, self.inst.n_tasks, k_pref, cutoff)

    def kick(self, sol: Solution, n: int) -> Solution:
        """``n`` random position moves applied to ``sol`` without acceptance test."""
        order = sol.order
        for _ in range(n):
            order = self._position_move(order)
        new = self.dec.full(order, sol.pref)
        assert new is not None
        return new

    # ------------------------------------------------------------------ loop
    def run(self, start: Solution, deadline: float, iterations: int | None,
            restart_after: int, temperature: float = 0.0) -> Solution:
        """Search from ``start`` until the deadline or ``iterations``; the best solution.

        ``temperature`` > 0 also accepts worse candidates, by a threshold drawn as in
        simulated annealing: a candidate up to ``-temp * ln(u)`` worse (u uniform) is accepted,
        with ``temp`` = ``temperature`` times the start value per task, cooling linearly to 0
        over the budget.
        """
        cur = best = start
        stale = 0
        it = 0
        t_start = time.perf_counter()
        span = deadline - t_start
        temp0 = temperature * start.value / max(1, self.inst.n_tasks)
        rng = self.rng
        now = t_start
        while iterations is None or it < iterations:
            if (it & 7) == 0:
                now = time.perf_counter()
                if now > deadline:
                    break
            it += 1
            delta = 0.0
            if temp0 > 0:
                frac = (now - t_start) / span if span < float("inf") else 0.0
                if iterations:
                    frac = max(frac, it / iterations)
                temp = temp0 * max(0.0, 1.0 - frac)
                delta = -temp * math.log(1.0 - rng.random()) if temp > 0 else 0.0
            cand = self.candidate(cur, cur.value + delta)
            if cand is False:
                continue
            if cand is not None and (
                _better_or_equal(cand, cur) or (delta > 0 and cand.value <= cur.value + delta)
            ):
                if self.check:
                    _judge(self.inst, cand, self.objective)
                improved = _better(cand, best)
                cur = cand
                self.stats["accepted"] += 1
                if improved:
                    best = cand
                    stale = 0
                    self.stats["improved"] += 1
                    self.improved_by[self.kind] = self.improved_by.get(self.kind, 0) + 1
                    continue
            stale += 1
            if restart_after and stale >= restart_after:
                cur = self.kick(best, 3)
                if self.check:
                    _judge(self.inst, cur, self.objective)
                stale = 0
                self.stats["kicks"] += 1
        self.stats["iterations"] = it
        return best


def _swap_tickets(order: np.ndarray, ticket_of: np.ndarray, a: int, b: int) -> np.ndarray:
    """The list with the blocks of tickets a and b exchanged: ticket b's tasks (in their list
    order) go where ticket a's first task was, and the other way round."""
    tk = ticket_of[order]
    in_a, in_b = tk == a, tk == b
    block_a, block_b = order[in_a], order[in_b]
    first_a, first_b = int(np.argmax(in_a)), int(np.argmax(in_b))
    res: list[np.ndarray] = []
    keep = ~(in_a | in_b)
    cuts = sorted([(first_a, block_b), (first_b, block_a)], key=lambda x: x[0])
    prev = 0
    for at, block in cuts:
        res.append(order[prev:at][keep[prev:at]])
        res.append(block)
        prev = at
    res.append(order[prev:][keep[prev:]])
    return np.concatenate(res)


def _better(a: Solution, b: Solution) -> bool:
    """Strictly better: lower objective, or equal objective and lower other objective."""
    if a.value < b.value - _EPS:
        return True
    return a.value <= b.value + _EPS and a.second < b.second - _EPS


def _better_or_equal(a: Solution, b: Solution) -> bool:
    if a.value < b.value - _EPS:
        return True
    return a.value <= b.value + _EPS and a.second <= b.second + _EPS


def _judge(inst: Instance, sol: Solution, objective: str) -> None:
    sch = evaluate(inst, sol.plan())
    if not sch.feasible:
        raise AssertionError(f"local search accepted an infeasible plan: {sch.reason}")
    if abs(sch.objective(objective) - sol.value) > 1e-6 * max(1.0, abs(sol.value)):
        raise AssertionError(
            f"decoded value {sol.value} differs from the evaluator's {sch.objective(objective)}"
        )


def _budget(time_limit: float | None, iterations: int | None) -> float:
    """The deadline: with ``iterations`` none (iteration mode: ``time_limit`` is ignored, so that
    a run is reproducible bit for bit for a given seed, whatever the machine's speed)."""
    if iterations is not None:
        if iterations < 0:
            raise MatapInputError(f"iterations: must be >= 0, got {iterations}")
        return float("inf")
    if time_limit is None:
        time_limit = DEFAULT_TIME
    return time.perf_counter() + time_limit


def _starts_from_plan(srch: _Search, plan: Plan, label: str) -> list[tuple[Solution, str]]:
    """The exact representation of ``plan`` and the earliest-agent decode of its list."""
    order, pref = plan_to_solution(srch.inst, plan)
    exact = srch.dec.full(order, pref)
    free = srch.dec.full(order, np.full_like(pref, -1))
    assert exact is not None and free is not None
    return [(exact, label), (free, label + "+earliest")]


def _finish(inst: Instance, objective: str, srch: _Search, start: Solution, deadline: float,
            iterations: int | None, restart_after: int, temperature: float
            ) -> tuple[Plan, float]:
    """Run the search from ``start``; the best plan, judged by the evaluator, and its value."""
    if srch.check:
        _judge(inst, start, objective)
    best = srch.run(start, deadline, iterations, restart_after, temperature)
    for sol in (best, start):
        plan = sol.plan()
        sch = evaluate(inst, plan)
        if sch.feasible:  # always, by construction; the evaluator has the last word
            return plan, sch.objective(objective)
    raise RuntimeError("local search produced no feasible plan")  # pragma: no cover


def polish(inst: Instance, plan: Plan, objective: str, *, time_limit: float | None = None,
           seed: int = 0, iterations: int | None = None, check: bool = False,
           restart_after: int = 400, temperature: float | None = None) -> Plan:
    """Improve a feasible ``plan`` by local search; returns a feasible plan no worse than it.

    The search starts from the better of the plan's exact representation and the
    earliest-agent decode of its task list (module docstring).

    Parameters
    ----------
    plan
        A feasible plan (else ``ValueError``).
    time_limit, iterations
        Budget: seconds, or candidate decodes (iteration mode: the time limit is ignored);
        neither: 2 seconds.
    seed
        Seed of the move choices.
    check
        Re-judge every accepted solution with the evaluator (for tests; slower).
    restart_after
        Iterations without improvement before a kick from the best solution (0: never).
    """
    check_objective(objective)
    if temperature is None:
        temperature = TEMPERATURE[objective]
    deadline = _budget(time_limit, iterations)
    given = evaluate(inst, plan)
    if not given.feasible:
        raise ValueError(f"plan is infeasible: {given.reason}")
    if inst.n_tasks == 0:
        return plan
    srch = _Search(inst, objective, seed, check)
    starts = _starts_from_plan(srch, plan, "plan")
    start = min(starts, key=lambda x: (x[0].value, x[0].second))[0]
    best, value = _finish(inst, objective, srch, start, deadline, iterations, restart_after,
                          temperature)
    if value <= given.objective(objective) + _EPS:
        return best.with_meta(**plan.meta)
    return plan


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          iterations: int | None = None, check: bool = False, restart_after: int = 400,
          temperature: float | None = None, start: str | None = None) -> Result:
    """Local search from the best of fcfs/spt/lpt/greedy for ``objective``.

    The rules start as their priority list with earliest agents; greedy as its plan (exact
    representation or earliest-agent decode of its order, whichever is better). ``start``
    names another registered method (``matap.methods``) to start from its plan instead
    (e.g. ``cpsat`` or ``policy``: ``ls`` as a polish step); it gets half the time budget.
    ``time_limit`` (default 2 s when ``iterations`` is not given either) covers the whole call,
    the starting constructions included. Status ``feasible`` (``infeasible`` with no plan when
    the instance has none); ``meta`` gives the start, its value and the search counters.
    """
    from .greedy import solve as greedy_solve

    check_objective(objective)
    if temperature is None:
        temperature = TEMPERATURE[objective]
    t0 = time.perf_counter()
    deadline = _budget(time_limit, iterations)
    try:
        srch = _Search(inst, objective, seed, check)
    except InfeasibleInstance as e:
        return Result("ls", objective, None, None, None, "infeasible",
                      time.perf_counter() - t0, {"reason": str(e)})
    T, S = inst.n_tasks, inst.n_skills
    if T == 0:
        plan = srch.dec.root.plan()
        return Result("ls", objective, plan, evaluate(inst, plan).objective(objective), None,
                      "feasible", time.perf_counter() - t0, {"start": None})
    starts: list[tuple[Solution, str]] = []
    if start is not None:
        from matap import methods

        budget = None if deadline == float("inf") else (deadline - time.perf_counter()) / 2
        res = methods.solve(start, inst, objective, time_limit=budget, seed=seed)
        if res.plan is None:
            raise RuntimeError(f"start method {start} returned no plan ({res.status})")
        starts += _starts_from_plan(srch, res.plan, start)
    for rule in RULES if start is None else ():
        order, _ = priority_order(inst, rule)
        sol = srch.dec.full(order, np.full((T, S), -1, dtype=np.int64))
        assert sol is not None
        starts.append((sol, f"{rule}-append"))
        ins = solve_rule(inst, objective, rule)  # the paper's reading (idle-gap insertion)
        if ins.plan is not None:
            starts += _starts_from_plan(srch, ins.plan, rule)
    if start is None:
        g = greedy_solve(inst, objective)
        assert g.plan is not None
        starts += _starts_from_plan(srch, g.plan, "greedy")
    first, name = min(starts, key=lambda x: (x[0].value, x[0].second))
    plan, value = _finish(inst, objective, srch, first, deadline, iterations, restart_after,
                          temperature)
    stats = dict(srch.stats, decodes=srch.dec.decodes, steps=srch.dec.steps,
                 lean=srch.dec.lean, improved_by=srch.improved_by)
    return Result("ls", objective, plan, value, None, "feasible", time.perf_counter() - t0,
                  {"start": name, "start_value": first.value, **stats})
