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


Back-ends and decoding: :mod:`matap.heuristics.decoder`.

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

import numpy as np

from matap.anytime import Trace
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.mdp import InfeasibleInstance, check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

from ._tickets import tickets
from .decoder import Decoder, Solution, lean_state, plan_to_solution  # noqa: F401
from .rules import RULES, priority_order, solve_rule

DEFAULT_TIME = 2.0
TEMPERATURE = {"cmax": 0.05, "csum": 0.0}  # default ``temperature`` per objective
_EPS = 1e-9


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
            restart_after: int, temperature: float = 0.0, trace: Trace | None = None) -> Solution:
        """Search from ``start`` until the deadline or ``iterations``; the best solution.

        ``temperature`` > 0 also accepts worse candidates, by a threshold drawn as in
        simulated annealing: a candidate up to ``-temp * ln(u)`` worse (u uniform) is accepted,
        with ``temp`` = ``temperature`` times the start value per task, cooling linearly to 0
        over the budget. ``trace`` records the start's and each new best solution's value.
        """
        cur = best = start
        if trace is not None:
            trace.add(start.value)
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
                    if trace is not None:
                        trace.add(cand.value)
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
            iterations: int | None, restart_after: int, temperature: float,
            trace: Trace | None = None) -> tuple[Plan, float]:
    """Run the search from ``start``; the best plan, judged by the evaluator, and its value."""
    if srch.check:
        _judge(inst, start, objective)
    best = srch.run(start, deadline, iterations, restart_after, temperature, trace)
    out: tuple[Plan, float] | None = None
    for sol in (best, start):
        plan = sol.plan()
        sch = evaluate(inst, plan)
        # always feasible, by construction; the evaluator has the last word, and the result
        # is never worse than the start by its score
        if sch.feasible and (out is None or sch.objective(objective) < out[1]):
            out = (plan, sch.objective(objective))
    if out is None:  # pragma: no cover
        raise RuntimeError("local search produced no feasible plan")
    return out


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
          temperature: float | None = None, start: str | None = None,
          trace: bool = False) -> Result:
    """Local search from the best of fcfs/spt/lpt/greedy for ``objective``.

    The rules start as their priority list with earliest agents; greedy as its plan (exact
    representation or earliest-agent decode of its order, whichever is better). ``start``
    names another registered method (``matap.methods``) to start from its plan instead
    (e.g. ``cpsat`` or ``policy``: ``ls`` as a polish step); it gets half the time budget.
    ``time_limit`` (default 2 s when ``iterations`` is not given either) covers the whole call,
    the starting constructions included. Status ``feasible`` (``infeasible`` with no plan when
    the instance has none); ``meta`` gives the start, its value and the search counters.
    ``trace``: record the start's and every new best value as ``meta["trace"]`` (bound None;
    :mod:`matap.anytime`); it changes no plan.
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
    tr = Trace(t0) if trace else None
    plan, value = _finish(inst, objective, srch, first, deadline, iterations, restart_after,
                          temperature, tr)
    stats = dict(srch.stats, decodes=srch.dec.decodes, steps=srch.dec.steps,
                 lean=srch.dec.lean, improved_by=srch.improved_by)
    elapsed = time.perf_counter() - t0
    if tr is not None:
        stats["trace"] = tr.finish(value, None, elapsed)
    return Result("ls", objective, plan, value, None, "feasible", elapsed,
                  {"start": name, "start_value": first.value, **stats})
