"""The paper's dispatching rules (section 5.2): FCFS, SPT and LPT, in three readings.

Every reading

1. groups the tasks by ticket and aggregates each ticket's parameters
   (:mod:`matap.heuristics._tickets`: a ticket's processing time is the sum of its tasks'
   durations plus the mean transfer time of its precedence links; tickets are the ``ticket``
   labels, or the precedence components of unlabelled tasks, so a chain is a ticket and a free
   task its own ticket);
2. orders the tickets: FCFS in the ticket order of the instance, SPT by increasing aggregated
   processing time, LPT by decreasing (ties: instance order). Table 1 of the paper pairs SPT
   with C_sum and LPT with C_max (its text swaps the two in one sentence, erratum E6); the rules
   themselves do not depend on the objective, which only selects the value reported;
3. builds the plan from the resulting *priority list* (ticket after ticket, each ticket's tasks
   in precedence order), in one of three readings (registry names in brackets):

   ``insert`` (``fcfs``, ``spt``, ``lpt``; the paper's reading, see docs/heuristics.md)
       The serial scheme with idle-gap insertion (:mod:`matap.heuristics.insertion`): each task
       of the list, in turn, goes into its agents' timetables wherever it fits without delaying
       a task already scheduled; linked agents stay forced.
   ``append`` (``fcfs-append``, ``spt-append``, ``lpt-append``)
       Each task of the list is appended to the end of its agents' queues (the MDP's step).
   ``nd`` (``fcfs-nd``, ``spt-nd``, ``lpt-nd``)
       Non-delay, inside the MDP: among the valid tasks whose earliest start is the smallest,
       the one the priority list ranks first.

Agent choice (``agent_choice``): ``join`` takes, per required skill, the lowest-index allowed
agent that can be there at the task's common start (the earliest time every skill can meet);
``arrival`` the allowed agent whose own earliest start is smallest (lowest index on ties). The
defaults: ``join`` for ``insert`` and ``nd``, ``arrival`` for ``append`` (the behaviour of the
project's first rules, kept under the ``-append`` names). An agent bound by a precedence link or
an initial ``next`` is always forced.

Every reading steps a dead-end-safe ``State(inst, safe=True)`` (the insertion reading uses it
for the task order and the bindings). **Fallback**: when the next task of the priority list is
not in ``valid_tasks()`` (a predecessor on some skill belongs to a later ticket and is not done,
no agent of a skill is free, or taking it would dead-end, claim E5), the rule takes the earliest
task of the list that is valid. Safe mode never dead-ends, so every reading returns a feasible
plan on every instance that has one; when none exists (:class:`matap.mdp.InfeasibleInstance`)
the result has status ``infeasible`` and no plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from matap.instance import Instance
from matap.mdp import DeadEnd, InfeasibleInstance, State, check_objective
from matap.plan import evaluate
from matap.result import Result

from ._tickets import tickets
from .insertion import AGENT_CHOICES, Timetable

RULES = ("fcfs", "spt", "lpt")
READINGS = ("insert", "append", "nd")
DEFAULT_CHOICE = {"insert": "join", "append": "arrival", "nd": "join"}
_TIE = 1e-9


def priority_order(inst: Instance, rule: str) -> tuple[np.ndarray, list[str]]:
    """The priority list of ``rule`` and the ticket names in the rule's order.

    Returns
    -------
    order
        (T,) int: every task once, ticket after ticket, each ticket in precedence order.
    names
        The tickets' names (label, or first task id) in the rule's order.
    """
    tk = tickets(inst)
    korder = tk.order(rule)
    return tk.task_order(korder), [tk.names[k] for k in korder]


def join_agents(state: State, t: int) -> tuple[int, ...]:
    """Per required skill of t, the lowest-index allowed agent that can be at t by its common
    start y = max over the skills of the earliest allowed agent's ``avail`` (valid action)."""
    cands = state.skill_candidates(t)
    av = [state.avail[c, t] for c in cands]
    y = max(float(x.min()) for x in av)
    return tuple(int(c[np.flatnonzero(x <= y + _TIE)[0]]) for c, x in zip(cands, av, strict=True))


def choose_agents(state: State, t: int, pref: np.ndarray | None = None,
                  choice: str = "arrival") -> tuple[int, ...]:
    """Agents for task ``t``: per required skill the allowed agent of ``choice`` (``arrival``:
    the earliest-starting one; ``join``: :func:`join_agents`), or the preferred agent
    ``pref[s]`` (>= 0) of that skill when it is allowed (free, or bound to t).

    The result is always a valid action for ``t`` when t is valid.
    """
    agents = state.earliest_agents(t) if choice == "arrival" else join_agents(state, t)
    if pref is None:
        return agents
    inst = state.inst
    out = list(agents)
    for i, s in enumerate(inst.task_skills[t].tolist()):
        p = int(pref[s])
        if p < 0 or p == out[i]:
            continue
        if state.bound_at[s, t] < 0 and state.bound[p] < 0:
            out[i] = p
    return tuple(out)


def _next_task(state: State, order: np.ndarray, nxt: int) -> tuple[int, int, bool]:
    """(position of the first remaining task of ``order`` from ``nxt``, the task to take, whether
    that was a fallback): the first remaining task when valid, else the earliest valid one."""
    remaining = state.remaining
    while not remaining[order[nxt]]:
        nxt += 1
    t = int(order[nxt])
    valid = state.valid_tasks()
    if valid[t]:
        return nxt, t, False
    tail = valid[order[nxt:]]
    if not tail.any():
        raise DeadEnd(f"{state.n_remaining} tasks left and no valid action")
    return nxt, int(order[nxt + int(np.argmax(tail))]), True


def decode(
    state: State, order: Sequence[int] | np.ndarray, pref: np.ndarray | None = None,
    choice: str = "arrival",
) -> int:
    """Complete ``state`` in place by the priority list ``order`` (the ``append`` reading);
    returns the fallback count.

    At each step the first remaining task of ``order`` is taken when valid, else the earliest
    valid task of ``order`` (the fallback); its agents come from :func:`choose_agents` with
    ``pref[t]`` (a (T, S) int array, -1 = the ``choice`` agent) when given. ``order`` must list
    every remaining task. With ``state.safe`` this never dead-ends; otherwise it may raise
    :class:`matap.mdp.DeadEnd`.
    """
    order = np.asarray(order, dtype=np.int64)
    nxt = 0
    fallbacks = 0
    while not state.done:
        nxt, t, fb = _next_task(state, order, nxt)
        fallbacks += fb
        agents = choose_agents(state, t, None if pref is None else pref[t], choice)
        state.step(t, agents, check=False)
    return fallbacks


class _Bindings:
    """Pure-Python mirror of the MDP's bookkeeping for the ``insert`` reading: remaining tasks,
    open predecessors, agents bound by a link or an initial ``next``, free agents per skill.
    With at most one linked skill the plain conditions 1-4 never dead-end, so :meth:`valid` is
    the safe mask; otherwise the caller also steps a safe :class:`State` and asks it."""

    def __init__(self, inst: Instance):
        self.inst = inst
        self.skills = [inst.task_skills[t].tolist() for t in range(inst.n_tasks)]
        self.agent_skill = inst.agent_skill.tolist()
        self.succ = inst.succ.tolist()
        self.remaining = [True] * inst.n_tasks
        self.npred = (inst.pred >= 0).sum(axis=0).tolist()
        self.bound = inst.next_task.tolist()
        self.bound_at: dict[tuple[int, int], int] = {
            (self.agent_skill[a], t): a for a, t in enumerate(self.bound) if t >= 0}
        self.free = [sum(1 for a in inst.agents_of_skill[s].tolist() if self.bound[a] < 0)
                     for s in range(inst.n_skills)]

    def valid(self, t: int) -> bool:
        if not self.remaining[t] or self.npred[t] > 0:
            return False
        return all((s, t) in self.bound_at or self.free[s] > 0 for s in self.skills[t])

    def step(self, t: int, agents: tuple[int, ...]) -> None:
        self.remaining[t] = False
        for s in self.skills[t]:
            self.bound_at.pop((s, t), None)
            v = self.succ[s][t]
            if v >= 0:
                self.npred[v] -= 1
        for a in agents:
            s = self.agent_skill[a]
            was_bound = self.bound[a] >= 0
            nxt = self.succ[s][t]
            self.bound[a] = nxt
            if nxt >= 0:
                self.bound_at[(s, nxt)] = a
            self.free[s] += int(nxt < 0) - int(not was_bound)


def decode_insert(state: State, order: Sequence[int] | np.ndarray, choice: str = "join",
                  trace: Callable[[int, Timetable], None] | None = None
                  ) -> tuple[Timetable, int]:
    """Complete ``state`` by the priority list ``order`` in the ``insert`` reading.

    Tasks are taken in the order of :func:`decode` (first valid task of the list); each is
    placed by :meth:`Timetable.place` into the idle gaps of its allowed agents (the bound agent
    of a linked skill, or every free agent, after its last task when t has a successor on that
    skill). With at most one linked skill the bindings are tracked in pure Python and ``state``
    is left as it is; otherwise the same actions are stepped in ``state``, whose safe mask picks
    the valid tasks. Returns the timetable (whose sequences are the plan) and the fallback count.
    ``trace(t, timetable)``, when given, is called after each placement (for the tests).
    """
    inst = state.inst
    order = np.asarray(order, dtype=np.int64).tolist()
    tt = Timetable(inst)
    bind = _Bindings(inst)
    mirror = not (state.chains.trivially_safe or not state.safe)
    of_skill = [inst.agents_of_skill[s].tolist() for s in range(inst.n_skills)]
    succ = bind.succ
    nxt = 0
    fallbacks = 0
    for _ in range(inst.n_tasks):
        while not bind.remaining[order[nxt]]:
            nxt += 1
        t = order[nxt]
        if mirror:
            valid = state.valid_tasks()
            ok = bool(valid[t])
        else:
            ok = bind.valid(t)
        if not ok:
            fallbacks += 1
            rest = order[nxt + 1:]
            t = next((u for u in rest if (valid[u] if mirror else bind.valid(u))), -1)
            if t < 0:
                raise DeadEnd(f"{inst.n_tasks - _} tasks left and no valid action")
        bound = bind.bound
        cands = []
        for s in bind.skills[t]:
            b = bind.bound_at.get((s, t), -1)
            if b >= 0:
                cands.append([(b, True)])
            else:
                last = succ[s][t] >= 0
                cands.append([(a, last) for a in of_skill[s] if bound[a] < 0])
        _y, agents = tt.place(t, cands, choice)
        bind.step(t, agents)
        if trace is not None:
            trace(t, tt)
        if mirror:
            state.step(t, agents, check=False)
    return tt, fallbacks


def decode_nondelay(state: State, order: Sequence[int] | np.ndarray, choice: str = "join") -> int:
    """Complete ``state`` with the non-delay reading: at each step, among the valid tasks whose
    earliest start (max over the required skills of the earliest allowed agent's ``avail``; the
    bound agent where one is bound) is smallest (within 1e-9), the one ranked first in ``order``.
    Its agents: ``join``, the lowest-index allowed agent of each skill that is there by that
    start; ``arrival``, the earliest one. Returns how often the task taken was not the first
    remaining task of the list."""
    inst = state.inst
    T, S = inst.n_tasks, inst.n_skills
    order = np.asarray(order, dtype=np.int64)
    rank = np.empty(T, dtype=np.int64)
    rank[order] = np.arange(len(order))
    of_skill = inst.agents_of_skill
    E = np.stack([skill_earliest(state, s) for s in range(S)]) if S else np.zeros((0, T))
    deviations = 0
    while not state.done:
        valid = state.valid_tasks()
        if not valid.any():
            raise DeadEnd(f"{state.n_remaining} tasks left and no valid action")
        est = np.where(valid, E.max(axis=0), np.inf)
        cand = np.flatnonzero(est <= est.min() + _TIE)
        t = int(cand[np.argmin(rank[cand])]) if len(cand) > 1 else int(cand[0])
        first = order[np.argmax(state.remaining[order])]
        deviations += int(first != t)
        agents = []
        for s in inst.task_skills[t].tolist():
            bt = int(state.bound_at[s, t])
            if bt >= 0:
                agents.append(bt)
                continue
            ag = of_skill[s]
            fa = ag[state.bound[ag] < 0]
            av = state.avail[fa, t]
            k = int(np.argmax(av <= est[t] + _TIE)) if choice == "join" else int(np.argmin(av))
            agents.append(int(fa[k]))
        state.step(t, agents, check=False)
        for s in inst.task_skills[t].tolist():
            E[s] = skill_earliest(state, s)
    return deviations


def skill_earliest(state: State, s: int) -> np.ndarray:
    """(T,) the earliest start of every task on skill ``s`` in ``state``: the smallest
    ``avail`` of a free agent of the skill, the bound agent's where one is bound to the task
    (0 where the task does not require ``s``; inf where no agent of ``s`` is free)."""
    inst = state.inst
    T = inst.n_tasks
    ag = inst.agents_of_skill[s]
    fa = ag[state.bound[ag] < 0]
    m = state.avail[fa].min(axis=0) if len(fa) else np.full(T, np.inf)
    b = state.bound_at[s]
    forced = b >= 0
    if forced.any():
        m = np.where(forced, state.avail[np.maximum(b, 0), np.arange(T)], m)
    return np.where(inst.required[:, s], m, 0.0)


def nondelay_candidates(state: State, valid: np.ndarray | None = None) -> np.ndarray:
    """The valid tasks of ``state`` whose earliest start (the max over their skills of
    :func:`skill_earliest`) is the smallest, within 1e-9: the non-delay set the ``-nd``
    readings choose from (sorted task indices; empty when no task is valid)."""
    inst = state.inst
    if valid is None:
        valid = state.valid_tasks()
    if not valid.any():
        return np.zeros(0, dtype=np.int64)
    E = np.zeros(inst.n_tasks)
    for s in range(inst.n_skills):
        E = np.maximum(E, skill_earliest(state, s))
    est = np.where(valid, E, np.inf)
    return np.flatnonzero(est <= est.min() + _TIE)


def solve_rule(inst: Instance, objective: str, rule: str, reading: str = "insert",
               agent_choice: str | None = None) -> Result:
    """Run dispatching rule ``rule`` (``fcfs``, ``spt``, ``lpt``) in ``reading`` (``insert``,
    ``append``, ``nd``) with ``agent_choice`` (``join``, ``arrival``; default per reading, see
    the module docstring) and report ``objective``.

    Raises
    ------
    ValueError
        Unknown rule, reading or agent choice (naming the value).
    """
    check_objective(objective)
    if reading not in READINGS:
        raise ValueError(f"reading: must be one of {', '.join(READINGS)}, got {reading!r}")
    choice = DEFAULT_CHOICE[reading] if agent_choice is None else agent_choice
    if choice not in AGENT_CHOICES:
        raise ValueError(f"agent_choice: must be one of {', '.join(AGENT_CHOICES)}, got {choice!r}")
    name = rule if reading == "insert" else f"{rule}-{reading}"
    t0 = time.perf_counter()
    order, names = priority_order(inst, rule)
    try:
        state = State(inst, safe=True)
    except InfeasibleInstance as e:
        return Result(name, objective, None, None, None, "infeasible",
                      time.perf_counter() - t0, {"reason": str(e)})
    meta: dict = {"ticket_order": names, "tickets": len(names), "reading": reading,
                  "agent_choice": choice}
    if reading == "insert":
        tt, meta["fallbacks"] = decode_insert(state, order, choice)
        plan = tt.plan()  # scored by the evaluator (the internal times are an upper bound)
        value = evaluate(inst, plan).objective(objective)
    elif reading == "append":
        meta["fallbacks"] = decode(state, order, choice=choice)
        plan, value = state.plan(), state.objective_value(objective)
    else:
        meta["list_deviations"] = decode_nondelay(state, order, choice)
        plan, value = state.plan(), state.objective_value(objective)
    return Result(name, objective, plan, value, None, "feasible", time.perf_counter() - t0, meta)


def _solver(rule: str, reading: str):
    def solve(inst: Instance, objective: str, *, time_limit: float | None = None,
              seed: int = 0, agent_choice: str | None = None) -> Result:
        return solve_rule(inst, objective, rule, reading, agent_choice)

    what = {"fcfs": "First Come First Serve (tickets in the instance's order)",
            "spt": "Shortest Processing Time first (the paper's C_sum baseline)",
            "lpt": "Longest Processing Time first (the paper's C_max baseline)"}[rule]
    how = {"insert": "serial scheme with idle-gap insertion (the paper's reading)",
           "append": "appended to the agents' queues", "nd": "non-delay, inside the MDP"}[reading]
    solve.__name__ = f"solve_{rule}" + ("" if reading == "insert" else f"_{reading}")
    solve.__doc__ = (f"{what}, {how}; option ``agent_choice`` (``join``/``arrival``). "
                     "``time_limit`` and ``seed`` are unused.")
    return solve


solve_fcfs = _solver("fcfs", "insert")
solve_spt = _solver("spt", "insert")
solve_lpt = _solver("lpt", "insert")
solve_fcfs_append = _solver("fcfs", "append")
solve_spt_append = _solver("spt", "append")
solve_lpt_append = _solver("lpt", "append")
solve_fcfs_nd = _solver("fcfs", "nd")
solve_spt_nd = _solver("spt", "nd")
solve_lpt_nd = _solver("lpt", "nd")
