"""Execution under uncertainty and re-planning (paper sections 3.3 and 5.4; docs/replanning.md).

:func:`simulate` executes a method's plan on the *true* times of an instance while the method
only ever sees the *estimates*, and re-plans with the same method on the state of the moment
whenever a finished task's completion deviates from the current plan's prediction by more than
a threshold, or new tickets are released.

Execution model
---------------
Every agent works through a queue (its part of the current plan). After finishing a task it
leaves at once for the next task of its queue; the leg takes the true transfer time. A task
starts when all its agents have arrived and lasts its true duration. Between two re-plans this
is equation (1) on the true times, so without deviations the executed times are the plan's.

Re-planning at time tau (at a completion, or at a release) builds a ``matap-instance/1``
instance (:func:`replan_instance`) with absolute times, so that its C_sum and C_max are the
original objective up to a constant:

* tasks that started before tau are gone (finished or ongoing), tasks that started at tau or
  later and the newly released ones stay, with their estimated durations and transfer times and
  the precedence links among them;
* every agent's initial task becomes what it is doing (eq. 3-5 again):

  - **busy** on a task u started at y_u and not finished: ready = max(tau, y_u + estimated
    duration of u) (the planner does not know the true remaining time), transfer times from u;
    ``next`` = u's successor on the agent's skill when u is inside a chain;
  - **not yet available** (its initial task, ready > tau) or **returning** (see below) to the
    place of its last finished task u: ready = the time it is back there (known exactly),
    transfer times from u;
  - **moving or waiting**: it finished u at f <= tau and has been on its way to (or waiting at)
    the next task w of the old plan since its departure time d <= tau: ready = tau; the transfer
    to w is what is left of the estimated leg, max(0, d + est(u, w) - tau), or 0 once it has
    arrived; the transfer to any other task v is back + est(u, v), where back = min(tau - d,
    true(u, w)) is the time it has been moving (observed, not forecast);
  - **idle** at the place of u (nothing left in its queue): ready = tau, transfer times from u.

  (u is the agent's initial task i(a) while it has finished nothing; its transfers are then the
  instance's initial transfers.) ``next`` is kept for chains in progress and for an initial
  ``next`` not done yet.

**What happens to a moving or waiting agent when a re-plan changes its next task.** If the new
plan gives it the same next task w, nothing changes: it continues its leg and arrives when it
would have. If the new plan gives it another task v (or nothing), it turns back at tau and
retraces its path to the place of u, which takes exactly the time it has been moving (back, as
above; an agent already waiting at w retraces the whole leg), and then drives to v: it arrives
at tau + back + true(u, v). This is always physically possible (it only uses legs the instance
defines, no shortcut from an unknown mid-way point), it is pessimistic (a real robot could cut
across), and the planner is charged for it, since the re-planning instance carries back in the
agent's transfer times. An agent turned back with nothing to do waits at u's place. So

* every executed task starts at or after the (re-)plan that decided it, and at or after each of
  its agents' previous completion plus the true transfer time (later than eq. (1) only where an
  agent was turned back);
* no agent is ever in two places: its executed tasks are disjoint in time and spaced by at least
  the true transfer times.

Deviations are |true completion - predicted completion| with the prediction of the plan in force
(for a task that was running when that plan was made: the ready time the re-planning instance
gave it). A deviation above the threshold (strictly; threshold 0 re-plans at every deviation)
triggers a re-plan only while some task has not started yet (otherwise there is nothing to
decide). Several completions at the same instant give one re-plan.

Dynamic arrivals: a ticket listed in ``arrivals`` (see :func:`parse_arrivals`) is held back
until its release time; then a re-plan (always, with ``plan once`` too) adds its tasks.

Methods: any solver ``(instance, objective) -> Plan`` plans and re-plans; by name through
:func:`matap.methods.replanning_solvers`, with which the dispatching rules re-plan with the
priorities of the whole tickets (:func:`matap.heuristics.replanning.stable_rule_solver`;
docs/replanning.md shows why: ranked by what is left of it, LPT pushes a ticket in progress to
the end of its list while the ticket's delivery robot idles).

Regret: ``hindsight`` is the same method on the true instance (looking into the future; with
arrivals, every ticket known at time 0), ``regret = 100 (realized - hindsight) / hindsight``.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .arrivals import Arrival, load_arrivals, parse_arrivals, release_times
from .errors import MatapInputError
from .execution import (
    Completion,
    Replan,
    SimulationResult,
    check_execution,
    check_same_structure,
    objective_of,
)
from .instance import Instance
from .mdp import check_objective
from .plan import Plan, evaluate

__all__ = [  # the simulator, and what it returns and reads (re-exported for callers)
    "Arrival",
    "Completion",
    "Replan",
    "Simulation",
    "SimulationResult",
    "Solver",
    "check_execution",
    "check_same_structure",
    "load_arrivals",
    "objective_of",
    "parse_arrivals",
    "release_times",
    "replan_instance",
    "simulate",
]

EPS = 1e-9  # deviations within EPS count as none (floating noise)

Solver = Callable[[Instance, str], Plan]


# ---------------------------------------------------------------------------- helpers
def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


# ---------------------------------------------------------------------------- the simulator
@dataclass
class AgentState:
    """Where agent a stands between re-plans.

    ``anchor``: its last finished or ongoing task (-1: its initial task); ``free``: when it
    leaves the anchor's place toward ``queue[0]`` (for an ongoing task: its true end);
    ``queue``: the tasks of the current plan it has not started.
    """

    anchor: int
    free: float
    queue: list[int]


def replan_instance(est: Instance, keep: np.ndarray, ready: np.ndarray, initial: np.ndarray,
                    next_task: np.ndarray, *, name: str = "", meta: dict | None = None) -> Instance:
    """The re-planning instance: tasks ``keep`` (old indices, increasing) of ``est`` with their
    estimated times and the precedence links among them; per agent the given ``ready`` (A,),
    ``initial`` transfers (A, len(keep)) and ``next`` (old task index or -1).

    Built directly from arrays (fast); ``Instance.from_dict(result.to_dict())`` validates it.
    """
    keep = np.asarray(keep, dtype=np.int64)
    new = np.full(est.n_tasks, -1, dtype=np.int64)
    new[keep] = np.arange(len(keep))
    succ = est.succ[:, keep]
    succ = np.where(succ >= 0, new[np.maximum(succ, 0)], -1)
    pred = est.pred[:, keep]
    pred = np.where(pred >= 0, new[np.maximum(pred, 0)], -1)
    nxt = np.where(next_task >= 0, new[np.maximum(next_task, 0)], -1)
    if np.any((next_task >= 0) & (nxt < 0)):
        raise ValueError("an agent's next task is not among the kept tasks")
    tickets = tuple(est.tickets[i] for i in keep) if est.tickets else ()
    kinds = tuple(est.kinds[i] for i in keep) if est.kinds else ()
    return dataclasses.replace(
        est,
        name=name or est.name,
        ready=_frozen(np.asarray(ready, dtype=float)),
        next_task=_frozen(nxt.astype(np.int64)),
        task_ids=tuple(est.task_ids[i] for i in keep),
        duration=_frozen(est.duration[keep]),
        required=_frozen(est.required[keep]),
        transfer=_frozen(est.transfer[:, keep][:, :, keep]),
        initial_transfer=_frozen(np.asarray(initial, dtype=float)),
        succ=_frozen(succ),
        pred=_frozen(pred),
        tickets=tickets,
        kinds=kinds,
        meta=dict(meta or {}),
    )


class Simulation:
    """One execution of ``solver``'s plans of ``est`` on the true times ``true``.

    Use :func:`simulate`; this class holds the state of the event loop (attributes are
    documented in docs/replanning.md).
    """

    def __init__(self, est: Instance, true: Instance, solver: Solver, objective: str, *,
                 threshold: float | None, arrivals: Sequence[Arrival] = (),
                 keep_instances: bool = False):
        self.est, self.true, self.solver, self.objective = est, true, solver, objective
        self.threshold = threshold
        self.release = release_times(est, arrivals)
        self.pending_releases = sorted({float(t) for t in self.release if t > 0})
        T, A = est.n_tasks, est.n_agents
        self.known = self.release <= 0
        self.start = np.full(T, np.nan)
        self.end = np.full(T, np.nan)
        self.committed = np.zeros(T, dtype=bool)
        self.decided_at = np.full(T, np.nan)
        self.predicted = np.full(T, np.nan)
        self.history: list[list[int]] = [[] for _ in range(A)]
        self.agents = [AgentState(-1, float(est.ready[a]), []) for a in range(A)]
        self.plan_time = 0.0
        self.completions: list[Completion] = []
        self.replans: list[Replan] = []
        self.solve_calls = 0
        self.solve_s = 0.0
        self.fallbacks = 0
        self.planned = float("nan")
        self.keep_instances = keep_instances
        self.instances: list[Instance] = []  # re-planning instances (keep_instances=True)
        self._tix = est.transfer_index

    # ---------------------------------------------------------------- transfer rows
    def _est_row(self, a: int, u: int) -> np.ndarray:
        """Estimated transfer times of agent a from task u (-1: its initial task) to every task."""
        e = self.est
        return e.initial_transfer[a] if u < 0 else e.transfer[self._tix[a], u]

    def _true_leg(self, a: int, u: int, v: int) -> float:
        t = self.true
        return float(t.initial_transfer[a, v] if u < 0 else t.transfer[self._tix[a], u, v])

    # ---------------------------------------------------------------- planning
    def _solve(self, inst: Instance) -> Plan:
        t0 = time.perf_counter()
        try:
            return self.solver(inst, self.objective)
        finally:
            self.solve_calls += 1
            self.solve_s += time.perf_counter() - t0

    def _started(self, v: int, tau: float) -> bool:
        """Task v (queued) has started before tau, or has (zero duration) finished at tau."""
        return bool(self.start[v] < tau or self.end[v] <= tau)

    def _plan_at(self, tau: float, reason: str) -> None:
        """Commit what has started before tau, build the re-planning instance, solve it and
        install the new queues (module docstring)."""
        est = self.est
        A = est.n_agents
        # 1. tasks that started before tau are committed (physical facts)
        for a, st in enumerate(self.agents):
            q = st.queue
            k = 0
            while k < len(q) and self._started(q[k], tau):
                k += 1
            if k:
                for v in q[:k]:
                    if not self.committed[v]:
                        self.committed[v] = True
                        self.decided_at[v] = self.plan_time
                self.history[a].extend(q[:k])
                st.anchor = q[k - 1]
                st.free = float(self.end[q[k - 1]])
                st.queue = q[k:]
        keep = np.flatnonzero(self.known & ~self.committed)
        # 2. every agent's initial task in the re-planning instance
        ready = np.empty(A)
        initial = np.empty((A, len(keep)))
        next_task = np.full(A, -1, dtype=np.int64)
        mode: list[tuple[str, float, int]] = []  # (mode, back, target)
        for a, st in enumerate(self.agents):
            u = st.anchor
            row = self._est_row(a, u)
            target = st.queue[0] if st.queue else -1
            if u >= 0 and self.end[u] > tau:  # busy on u: estimated completion
                ready[a] = max(tau, float(self.start[u] + est.duration[u]))
                initial[a] = row[keep]
                mode.append(("busy", 0.0, target))
            elif st.free > tau:  # initial task not over, or returning to u's place
                ready[a] = st.free
                initial[a] = row[keep]
                mode.append(("busy", 0.0, target))
            elif target >= 0:  # moving toward (or waiting at) target since st.free
                leg = self._true_leg(a, u, target)
                back = min(tau - st.free, leg)
                ready[a] = tau
                initial[a] = back + row[keep]
                j = int(np.searchsorted(keep, target))
                arrived = tau - st.free >= leg
                initial[a, j] = 0.0 if arrived else max(0.0, st.free + float(row[target]) - tau)
                mode.append(("moving", back, target))
            else:  # idle at u's place
                ready[a] = tau
                initial[a] = row[keep]
                mode.append(("idle", 0.0, -1))
            s = int(est.agent_skill[a])
            forced = int(est.next_task[a]) if u < 0 else int(est.succ[s, u])
            if forced >= 0 and not self.committed[forced]:
                next_task[a] = forced
        inst = replan_instance(est, keep, ready, initial, next_task,
                               name=f"{est.name}@{tau:g}",
                               meta={"replan": {"of": est.name, "time": tau, "reason": reason}})
        if self.keep_instances:
            self.instances.append(inst)
        # 3. solve (a failed re-plan keeps the old queues when no task is new)
        t0 = time.perf_counter()
        old_queues = [list(st.queue) for st in self.agents]
        queued = {v for q in old_queues for v in q}
        new_tasks = any(v not in queued for v in keep.tolist())
        try:
            plan = self._solve(inst) if len(keep) else Plan.from_lists([[] for _ in range(A)])
            sch = evaluate(inst, plan)
            if not sch.feasible:
                raise RuntimeError(sch.reason)
        except Exception:
            if new_tasks or reason == "initial":
                raise
            self.fallbacks += 1
            pos = np.full(est.n_tasks, -1, dtype=np.int64)
            pos[keep] = np.arange(len(keep))
            plan = Plan.from_lists([[int(pos[v]) for v in q] for q in old_queues])
            sch = evaluate(inst, plan)
        solve_s = time.perf_counter() - t0
        queues = [[int(keep[i]) for i in seq] for seq in plan.sequences]
        # 4. install: agents turned back pay for their way back to u's place
        diverted = 0
        for a, st in enumerate(self.agents):
            m, back, target = mode[a]
            q = queues[a]
            if m == "moving" and not (q and q[0] == target):
                diverted += int(tau > st.free)
                st.free = tau + back
            elif m == "idle":
                st.free = tau
            st.queue = q
        self.predicted[keep] = sch.end
        for a, st in enumerate(self.agents):  # running tasks: the instance's estimate
            if st.anchor >= 0 and self.end[st.anchor] > tau:
                self.predicted[st.anchor] = ready[a]
        self.plan_time = tau
        self._execute()
        if reason == "initial":
            self.planned = float(sch.objective(self.objective))
        else:
            self.replans.append(Replan(tau, reason, len(keep), diverted, solve_s))

    # ---------------------------------------------------------------- execution
    def _execute(self) -> None:
        """True start and end of every queued task under the current queues (eq. (1) on the
        true times, from each agent's anchor and departure time)."""
        true = self.true
        dur = true.duration
        tix = self._tix
        waiting: dict[int, int] = {}
        arrive: dict[int, float] = {}
        children: dict[int, list[tuple[int, int]]] = {}
        for a, st in enumerate(self.agents):
            prev = -1
            for v in st.queue:
                waiting.setdefault(v, 0)
                if prev < 0:
                    r = st.free + self._true_leg(a, st.anchor, v)
                    arrive[v] = max(arrive.get(v, -math.inf), r)
                else:
                    waiting[v] += 1
                    children.setdefault(prev, []).append((a, v))
                prev = v
        stack = [v for v, n in waiting.items() if n == 0]
        done = 0
        while stack:
            v = stack.pop()
            done += 1
            y = arrive.get(v, 0.0)
            self.start[v] = y
            z = y + float(dur[v])
            self.end[v] = z
            for a, c in children.get(v, ()):
                r = z + float(true.transfer[tix[a], v, c])
                if r > arrive.get(c, -math.inf):
                    arrive[c] = r
                waiting[c] -= 1
                if waiting[c] == 0:
                    stack.append(c)
        if done < len(waiting):
            raise RuntimeError("circular wait in the executed plan")

    def _pending(self, tau: float) -> list[tuple[float, int]]:
        """(end, task) of every started-or-queued task that has not finished by tau."""
        out = []
        for st in self.agents:
            if st.anchor >= 0 and self.end[st.anchor] > tau:
                out.append((float(self.end[st.anchor]), st.anchor))
            out.extend((float(self.end[v]), v) for v in st.queue)
        return sorted(set(out))

    def run(self) -> None:
        """The event loop: completions in time order, releases, re-plans."""
        self._plan_at(0.0, "initial")
        tau = 0.0
        events = self._pending(-1.0)
        heapq.heapify(events)
        while events or self.pending_releases:
            nxt_c = events[0][0] if events else math.inf
            nxt_r = self.pending_releases[0] if self.pending_releases else math.inf
            if nxt_r < nxt_c:
                tau = nxt_r
                self.pending_releases.pop(0)
                self.known |= self.release <= tau
                self._plan_at(tau, "arrival")
                events = [e for e in self._pending(tau) if e[0] >= tau]
                heapq.heapify(events)
                continue
            tau = nxt_c
            batch = []
            while events and events[0][0] == tau:
                batch.append(heapq.heappop(events)[1])
            trigger = False
            for v in batch:
                dev = abs(float(self.end[v] - self.predicted[v]))
                fire = self.threshold is not None and dev > self.threshold + EPS and not trigger
                self.completions.append(Completion(v, tau, float(self.predicted[v]), fire))
                trigger = trigger or fire
            released = bool(self.pending_releases) and self.pending_releases[0] <= tau
            if released:
                self.pending_releases.pop(0)
                self.known |= self.release <= tau
            unstarted = any(not self._started(v, tau) for st in self.agents for v in st.queue)
            if released or (trigger and unstarted):
                self._plan_at(tau, "arrival" if released else "deviation")
                events = [e for e in self._pending(tau) if e[0] >= tau]
                heapq.heapify(events)
            elif trigger:  # nothing left to decide: record the completion as not re-planned
                last = self.completions[-len(batch):]
                self.completions[-len(batch):] = [dataclasses.replace(c, replan=False)
                                                  for c in last]
        # everything queued has run: commit it
        for a, st in enumerate(self.agents):
            for v in st.queue:
                if not self.committed[v]:
                    self.committed[v] = True
                    self.decided_at[v] = self.plan_time
            self.history[a].extend(st.queue)
            st.queue = []


def simulate(est: Instance, true: Instance, solver: Solver, objective: str, *,
             threshold: float | None = 10.0, arrivals: Sequence[Arrival] = (),
             hindsight: bool | float | Solver = True,
             keep_instances: bool = False) -> SimulationResult:
    """Execute ``solver``'s plans of ``est`` on the true times ``true`` (module docstring).

    Parameters
    ----------
    est, true
        The estimates (what the solver sees) and the true times (same structure, e.g. from
        :func:`matap.uncertainty.realize`).
    solver
        A callable ``(instance, objective) -> Plan`` (:class:`matap.methods.PlanSolver`) that
        plans and re-plans; for a registered method by name, see
        :func:`matap.methods.replanning_solvers` (the rules then keep the whole tickets'
        priorities) or :func:`matap.methods.solver`. Its ``__name__`` names the result.
    threshold
        Re-plan when a completion deviates from the prediction by more than this (instance time
        unit); None plans once (releases still re-plan).
    arrivals
        Tickets held back until their release (:func:`parse_arrivals`).
    hindsight
        True: also solve ``true`` with ``solver`` (looking into the future); a solver: solve
        ``true`` with that one; a number: use it as the hindsight value; False: none (regret
        None).

    Returns
    -------
    SimulationResult
        Executed times obeying the true durations and transfer times (see
        :func:`check_execution`), the realized objective, hindsight, re-plans.
    """
    check_objective(objective)
    check_same_structure(est, true)
    if threshold is not None and not (math.isfinite(threshold) and threshold >= 0):
        raise MatapInputError(f"threshold: must be a number >= 0, got {threshold}")
    if isinstance(solver, str):
        raise TypeError("simulate() takes a solver, not a method name: "
                        "see matap.methods.replanning_solvers")
    name = getattr(solver, "__name__", "custom")
    future = solver if hindsight is True else hindsight
    t0 = time.perf_counter()
    sim = Simulation(est, true, solver, objective, threshold=threshold, arrivals=arrivals,
                     keep_instances=keep_instances)
    sim.run()
    realized = objective_of(true, sim.end, objective)
    h: float | None
    if hindsight is False:
        h = None
    elif callable(future):
        h = objective_of(true, evaluate(true, future(true, objective)).end, objective)
    else:
        h = float(hindsight)
    res = SimulationResult(
        method=name, objective=objective, threshold=threshold, start=sim.start.copy(),
        end=sim.end.copy(), sequences=[list(h_) for h_ in sim.history],
        decided_at=sim.decided_at.copy(), planned=sim.planned, realized=realized, hindsight=h,
        completions=sim.completions, replans=sim.replans, solve_calls=sim.solve_calls,
        solve_s=sim.solve_s, time_s=time.perf_counter() - t0, fallbacks=sim.fallbacks,
    )
    if keep_instances:
        res.meta["_instances"] = sim.instances  # tests only; not JSON
    return res
