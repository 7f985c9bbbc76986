"""``lns``: large-neighbourhood search with CP-SAT as the repair step (anytime).

Start from a plan (``hint``: any registered method, default ``ls`` with a fifth of the time), then
repeatedly

1. choose a *window*: a set of precedence components (the tickets of a data-center instance,
   the chains of a random one) picked by one of three rules, drawn at random with the seed:
   ``time`` (the components whose tasks start nearest a random time of the incumbent's
   schedule), ``tickets`` (random components), ``agent`` (the components served by one random
   agent and its time neighbours);
2. keep every other task on its incumbent agent, in its incumbent order (the arcs between kept
   tasks are those of the incumbent; window tasks may be inserted anywhere, on any agent);
3. let CP-SAT re-optimise that restricted model (:func:`matap.formulations.cpsat.build` with a
   restricted arc structure), the incumbent as a complete hint and as the upper bound;
4. accept the result when the evaluator scores it no worse than the incumbent.

The window grows after a repair CP-SAT proves optimal (the neighbourhood was easy) and shrinks
after one that times out. Every accepted plan is re-scored by the evaluator; the returned plan is
never worse than the start. ``bound`` is the combinatorial lower bound of
:mod:`matap.formulations.bounds` (no proof of optimality comes from a restricted model),
so ``status`` is ``optimal`` only when the value meets that bound.
"""

from __future__ import annotations

import time

import numpy as np
from ortools.sat.python import cp_model

from matap.anytime import Trace
from matap.graph import link_components
from matap.instance import Instance
from matap.interrupts import cpsat_solve
from matap.mdp import InfeasibleInstance, check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

from . import _common as C
from . import bounds, cpsat
from ._common import STOP

DEFAULT_TIME = 10.0  # seconds when no time limit is given
_EPS = 1e-9


def components(inst: Instance) -> list[np.ndarray]:
    """The tasks grouped by precedence links over every skill (a ticket's chain, or a single
    task), each component sorted by index (:func:`matap.graph.link_components`)."""
    return link_components(inst)


def restricted_arcs(inst: Instance, full: C.ArcStructure, plan: Plan, free: np.ndarray,
                    near: np.ndarray | None = None) -> C.ArcStructure:
    """The arcs of the neighbourhood of ``plan`` where the tasks with ``free[t]`` may move.

    Every kept task stays with its agent; between two consecutive kept tasks of an agent only
    the incumbent arc or a detour through free tasks remains (the order constraints added by
    :func:`_keep_order` forbid reordering); free tasks keep their arcs of ``full`` to each other
    and to the kept tasks with ``near[t]`` (all kept tasks when ``near`` is None), and may
    start or end an agent's path where its first or last kept task is near (or it has none).
    The incumbent itself uses only these arcs.
    """
    tasks, first, arcs, last = [], [], [], []
    for a in range(inst.n_agents):
        seq = plan.sequences[a].tolist()
        kept = [v for v in seq if not free[v]]
        kset = set(kept)
        red = dict(zip(kept, kept[1:], strict=False))
        if near is None:
            nr = kset
        else:
            nr = {v for v in kept if near[v]}
        # a free task may open (close) the path when no kept task precedes (follows) the
        # window on this agent
        open_ok = not kept or kept[0] in nr
        close_ok = not kept or kept[-1] in nr

        def ok(v: int, kset=kset) -> bool:
            return bool(free[v]) or v in kset

        tasks.append(np.asarray([v for v in full.tasks[a].tolist() if ok(v)], dtype=np.int64))
        fa = []
        for v in full.first[a]:
            if v == STOP:
                if not kept:
                    fa.append(v)
            elif (free[v] and open_ok) or (kept and v == kept[0]):
                fa.append(v)
        first.append(fa)
        ar = []
        for u, v in full.arcs[a]:
            if not (ok(u) and ok(v)):
                continue
            if u in kset and v in kset:
                if red.get(u) != v:
                    continue
            elif u in kset and u not in nr or v in kset and v not in nr:
                continue
            ar.append((u, v))
        arcs.append(ar)
        last.append([u for u in full.last[a] if (free[u] and close_ok) or (kept and u == kept[-1])])
    return C.ArcStructure(tasks, first, arcs, last, full.fixed, full.before, full.order)


def near_spans(plan: Plan, free: np.ndarray, y: np.ndarray, z: np.ndarray,
               gap_factor: float = 0.0) -> np.ndarray:
    """:func:`near_window` for each cluster of the free tasks in time (free tasks whose
    incumbent intervals are separated by kept work form separate windows)."""
    idx = np.flatnonzero(free)
    order = idx[np.argsort(y[idx], kind="stable")]
    near = np.zeros(len(free), dtype=bool)
    group = [int(order[0])]
    end = float(z[order[0]])
    groups = []
    for t in order[1:].tolist():
        busy_between = ((y > end) & (z < y[t]) & ~free).any()
        if busy_between:
            groups.append(group)
            group = [t]
        else:
            group.append(t)
        end = max(end, float(z[t]))
    groups.append(group)
    for g in groups:
        f = np.zeros(len(free), dtype=bool)
        f[g] = True
        near |= near_window(plan, f, y, z) & ~free
    return near


def near_window(plan: Plan, free: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Kept tasks whose incumbent interval meets the free tasks' time span, and on each agent
    the kept task just before and just after that span (where a free task may be inserted)."""
    lo, hi = float(y[free].min()), float(z[free].max())
    near = (z >= lo) & (y <= hi) & ~free
    for seq in plan.sequences:
        kept = [v for v in seq.tolist() if not free[v]]
        idx = [k for k, v in enumerate(kept) if near[v]]
        if idx:
            near[kept[max(idx[0] - 1, 0)]] = True
            near[kept[min(idx[-1] + 1, len(kept) - 1)]] = True
        else:  # the window lies between two kept tasks of this agent (or before/after all)
            before = [v for v in kept if z[v] < lo]
            after = [v for v in kept if y[v] > hi]
            if before:
                near[before[-1]] = True
            if after:
                near[after[0]] = True
    return near


def _keep_order(cpm: cpsat.CpModel, inst: Instance, plan: Plan, free: np.ndarray,
                dur: np.ndarray) -> None:
    """Consecutive kept tasks of one agent keep their order: s_w >= s_u + delta_u."""
    m = cpm.model
    for seq in plan.sequences:
        kept = [v for v in seq.tolist() if not free[v]]
        for u, w in zip(kept, kept[1:], strict=False):
            m.Add(cpm.start[w] >= cpm.start[u] + int(dur[u]))


class _Windows:
    """Draws windows of components; the size adapts to how hard the last repair was."""

    def __init__(self, inst: Instance, rng: np.random.Generator, size: int):
        self.inst = inst
        self.rng = rng
        self.comps = components(inst)
        self.comp_of = np.zeros(inst.n_tasks, dtype=np.int64)
        for k, c in enumerate(self.comps):
            self.comp_of[c] = k
        self.size = size  # target number of free tasks

    def draw(self, plan: Plan, y: np.ndarray) -> tuple[np.ndarray, str]:
        """(free tasks, rule): about ``size`` free tasks, whole components."""
        rule = str(self.rng.choice(["time", "time", "two", "two", "tickets", "agent"]))
        if rule == "two":  # two time windows: tasks may move from one to the other
            size = self.size
            self.size = max(1, size // 2)
            f1, _ = self._draw(plan, y, "time")
            f2, _ = self._draw(plan, y, "time")
            self.size = size
            return f1 | f2, rule
        return self._draw(plan, y, rule)

    def _draw(self, plan: Plan, y: np.ndarray, rule: str) -> tuple[np.ndarray, str]:
        T = self.inst.n_tasks
        if rule == "tickets":
            order = self.rng.permutation(len(self.comps))
        else:
            if rule == "agent":
                busy = [a for a, s in enumerate(plan.sequences) if len(s)]
                a = int(self.rng.choice(busy))
                seq = plan.sequences[a]
                centre = float(y[int(self.rng.choice(seq))])
            else:
                centre = float(self.rng.uniform(y.min(initial=0.0), y.max(initial=0.0)))
            key = np.abs(y - centre) + self.rng.uniform(0, 1e-6, T)
            tasks = np.argsort(key, kind="stable")
            seen: list[int] = []
            for t in tasks.tolist():
                c = int(self.comp_of[t])
                if c not in seen:
                    seen.append(c)
            order = np.asarray(seen)
        free = np.zeros(T, dtype=bool)
        for c in order.tolist():
            if free.sum() >= self.size:
                break
            free[self.comps[c]] = True
        return free, rule

    def grow(self) -> None:
        self.size = min(self.inst.n_tasks, self.size + 1)

    def shrink(self) -> None:
        self.size = max(2, self.size - 1)


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          hint: str | Plan | None = "ls", window: int = 8, repair_time: float = 1.0,
          workers: int = 1, max_digits: int = 3, iterations: int | None = None,
          trace: bool = False) -> Result:
    """Large-neighbourhood search (module docstring).

    Parameters
    ----------
    time_limit
        Seconds for the whole call, the start included (default :data:`DEFAULT_TIME`).
    seed
        Seeds the window choices and CP-SAT.
    hint
        The start: a registered method's name (run with a fifth of the time; default ``ls``),
        a plan, or None (the best fast method).
    window
        Initial number of free tasks per repair (adapted during the search).
    repair_time
        Seconds per CP-SAT repair at most.
    workers
        CP-SAT threads per repair (default 1).
    iterations
        Stop after this many repairs (for tests; the time limit still applies).
    trace
        Record the start's value (once the start and the bound are known) and every improving
        repair as ``meta["trace"]`` (:mod:`matap.anytime`; the bound is the combinatorial one
        throughout). It changes no plan.
    """
    check_objective(objective)
    t0 = time.perf_counter()
    limit = DEFAULT_TIME if time_limit is None else float(time_limit)
    deadline = t0 + limit
    triv = C.trivial_result("lns", inst, objective, t0)
    if triv is not None:
        return triv
    try:
        plan, value, src = C.start_plan(inst, objective, hint, time_limit=C.hint_time(limit),
                                        seed=seed)
    except InfeasibleInstance as e:
        return C.infeasible_result("lns", objective, t0, source=str(e))
    start_value = value
    full = C.arc_structure(inst)
    rng = np.random.default_rng(seed)
    win = _Windows(inst, rng, max(2, min(window, inst.n_tasks)))
    stats = {"repairs": 0, "improved": 0, "proved": 0, "timeouts": 0}
    bound = bounds.lower_bound(inst, objective)
    tr = Trace(t0) if trace else None
    if tr is not None:
        tr.add(value, bound)
    td = C.TimeData.of(inst)
    while time.perf_counter() < deadline - 0.05:
        if iterations is not None and stats["repairs"] >= iterations:
            break
        if bound is not None and value <= bound + _EPS * max(1.0, abs(bound)):
            break
        y, z = C.left_shift(inst, plan, td)
        free, rule = win.draw(plan, y)
        near = None if rule == "tickets" else near_spans(plan, free, y, z)
        arcs = restricted_arcs(inst, full, plan, free, near)
        try:
            cpm = cpsat.build(inst, objective, hint=plan, ub_plan=plan, symmetry=False,
                              max_digits=max_digits, arcs=arcs, flow=False)
        except InfeasibleInstance:  # pragma: no cover - the incumbent lies in every window
            continue
        ti = cpsat.scaled_data(td, cpm.scale, cpm.exact)
        _keep_order(cpm, inst, plan, free, ti.duration)
        solver = cp_model.CpSolver()
        prm = solver.parameters
        prm.num_workers = int(workers)
        prm.random_seed = int(seed + stats["repairs"])
        prm.max_time_in_seconds = max(0.05, min(repair_time, deadline - time.perf_counter()))
        st = cpsat_solve(solver, cpm.model)  # Ctrl-C: KeyboardInterrupt (matap.interrupts)
        stats["repairs"] += 1
        if st == cp_model.OPTIMAL:
            stats["proved"] += 1
            win.grow()
        elif st == cp_model.FEASIBLE or st == cp_model.UNKNOWN:
            stats["timeouts"] += 1
            win.shrink()
        if st not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            continue
        cand = cpsat.read_plan(cpm, solver, inst)
        if cand is None:
            continue
        sch = evaluate(inst, cand)
        if not sch.feasible:
            continue
        v = float(sch.objective(objective))
        if v < value - _EPS * max(1.0, abs(value)):
            stats["improved"] += 1
            plan, value = cand, v
            if tr is not None:
                tr.add(value)
        elif v <= value + _EPS * max(1.0, abs(value)):
            plan = cand  # a plateau move keeps the search moving
    if bound is not None:
        bound = min(bound, value)
    status = "optimal" if bound is not None and C.close(value, bound, 1e-9) else "feasible"
    elapsed = time.perf_counter() - t0
    extra = {"start": src, "start_value": start_value, "window": win.size, **stats}
    if tr is not None:
        extra["trace"] = tr.finish(value, bound, elapsed)
    return Result("lns", objective, plan, value, bound, status, elapsed, extra)
