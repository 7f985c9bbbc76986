"""``cpsat``: MATAP as an OR-Tools CP-SAT model (exact given time, anytime otherwise).

Model
-----
* one fixed-size interval per task (start s_v, duration delta_v);
* a presence literal per (agent, task) the agent may serve, and an optional interval on it,
  with a no-overlap per agent (redundant with the circuits, it strengthens propagation);
* per agent a circuit over a depot node (its initial task i(a)) and its candidate tasks: a
  task's self-loop literal is "a does not do it", the depot's self-loop "a stays idle"; an arc
  u -> v with literal l enforces s_v >= s_u + delta_u + delta_auv, an arc from the depot
  s_v >= ready_a + delta_av (transition times on the arcs);
* (c): exactly one present agent of each required skill per task;
* (d) and (e) as fixed arcs: a task with an s-successor has only that outgoing s-arc, a task
  with an s-predecessor only that incoming one, an agent with a ``next`` only that first arc
  (and sum over A_s of x_suv = 1 is stated too);
* zero-length arcs (delta_u + delta_auv = 0 after scaling) also enforce rank_v >= rank_u + 1
  on a rank variable per task, so that no circular wait of zero total time is accepted;
* cmax: C is at least each agent's ready time plus the durations and transfers on its path;
* interchangeable agents (same skill, ready time and transfers, no ``next``) take their first
  tasks in index order (symmetry breaking);
* lockstep agents (the only agents of two skills required by the same tasks) take the same arcs
  (:func:`lockstep_pairs`);
* the combinatorial lower bound (:mod:`.bounds`) as a row ``objective >= bound``;
* a hint: the best of the dispatching rules / a greedy MDP roll-out (and ``enum`` on tiny
  instances).

Integer times
-------------
CP-SAT needs integers. The times are multiplied by 10^k with the smallest k in 0..``max_digits``
that makes every number an integer (so data with 2 decimals are exact at k = 2); the bound is
then exact. Data with more digits are scaled by 10^max_digits and rounded *down*: every plan's
objective on the rounded data is at most its true objective (a schedule is monotone in the
times), so the solver's bound, divided by the scale, stays a valid lower bound for the true data.
Every plan is re-scored with the evaluator on the true data, and ``optimal`` is reported only when
that value meets the bound. ``meta`` records ``scale`` and ``exact_scaling``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ortools.sat.python import cp_model

from matap.anytime import Trace
from matap.instance import Instance
from matap.mdp import InfeasibleInstance, check_objective
from matap.methods import MIN_SOLVER_TIME
from matap.plan import Plan, evaluate
from matap.result import Result

from . import _common as C
from ._common import START, STOP

PRESOLVE_MAX_ARCS = 10_000
# C_max: CP-SAT's full-problem workers when ``params`` names none, and the least number of
# threads that runs both. Propagation without a linear relaxation (``no_lp``) proves the
# data-center instances: C_max at 10-12 tickets (2/2/1/1) on every seed in seconds, where the
# default portfolio on 2 workers (LP-based search first) left 4 of 6 unproven at 11-12 tickets
# (the rows of reports/exact-scaling.md before this setting, commit 366799d); the LP-based
# search (``default_lp``) proves the TSP-like ones (TSPLIB tours up to 29 nodes), which
# ``no_lp`` alone left open in a trial run of the external study (not kept). On 2 workers
# CP-SAT runs only the first full-problem subsolver, so C_max gets one more thread.
CMAX_SUBSOLVERS = ("no_lp", "default_lp")
CMAX_MIN_WORKERS = 3
FLOW_MAX_ARCS = 20_000  # csum flow rows (one integer variable per arc) up to this many arcs


def choose_scale(td: C.TimeData, horizon: float, *, max_digits: int = 3,
                 max_value: float = 2.0**50) -> tuple[int, bool]:
    """(10^k, exact): the smallest power of ten making all times integers, else the largest
    allowed one (rounding down). ``max_value`` caps horizon x scale."""
    vals = np.concatenate([td.duration.ravel(), td.ready.ravel(), td.init.ravel()]
                          + [m.ravel() for m in td.trans])
    vals = np.unique(vals)
    best = 1
    for k in range(max_digits + 1):
        sc = 10**k
        if horizon * sc > max_value and k > 0:
            break
        best = sc
        x = vals * sc
        if np.all(np.abs(x - np.round(x)) <= 1e-6):
            return sc, True
    return best, False


def scaled_data(td: C.TimeData, scale: int, exact: bool) -> C.TimeData:
    """The integer times (as floats holding integers): rounded when exact, floored otherwise."""
    if exact:
        return td.map(lambda a: np.round(a * scale))
    return td.map(lambda a: np.floor(a * scale + 1e-9))


@dataclass
class CpModel:
    """A built CP-SAT model and its variables."""

    model: cp_model.CpModel
    arcs: list[dict[tuple[int, int], Any]]
    start: list[Any]
    obj: Any
    scale: int
    exact: bool
    const: float
    flows: list[dict[tuple[int, int], Any]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


def build(inst: Instance, objective: str, *, hint: Plan | None = None,
          ub_plan: Plan | None = None, symmetry: bool = True, no_overlap: bool = True,
          cumulative: bool = True, max_digits: int = 3,
          arcs: C.ArcStructure | None = None, flow: bool | None = None,
          lower_bound: float | None = None, lockstep: bool = True) -> CpModel:
    """Build the CP-SAT model; ``ub_plan`` bounds the windows (every plan at least as good
    stays a solution), ``hint`` is given to the solver as a starting solution. ``arcs``
    replaces the instance's arc structure (``lns`` passes a restricted one: the model then
    ranges over the plans using only those arcs). ``flow`` adds the flow rows of
    :func:`_flow_rows` (default: for csum up to :data:`FLOW_MAX_ARCS` arcs).
    ``lower_bound``: a proven lower bound on the objective (true data, e.g.
    :func:`matap.formulations.bounds.lower_bound`), stated as ``objective >= bound``; used only
    when the integer scaling is exact (on rounded-down data a bound of the true data need not
    hold) and recorded as ``info["lower_bound_scaled"]``. ``lockstep``: agents that must serve
    the same tasks in the same order take the same arcs (:func:`lockstep_pairs`).

    Raises :class:`matap.mdp.InfeasibleInstance` when the arc structure leaves some task with
    no agent able to reach it.
    """
    td = C.TimeData.of(inst)
    T, A = inst.n_tasks, inst.n_agents
    horizon = C.safe_horizon(inst, td)
    scale, exact = choose_scale(td, horizon, max_digits=max_digits)
    ti = scaled_data(td, scale, exact)
    if arcs is None:
        arcs = C.arc_structure(inst)
    es = C.earliest_starts(inst, arcs, ti)
    if not np.isfinite(es).all():
        v = int(np.argmin(np.isfinite(es)))
        raise InfeasibleInstance(f"no agent path can reach task {inst.task_ids[v]!r}")
    q = C.tails(inst, ti, arcs)
    ub = None
    ub_times = None
    if ub_plan is not None:
        ub_times = C.left_shift(inst, ub_plan, ti)
        if ub_times is not None:
            z = ub_times[1]
            ub = float(max(z.max(initial=0.0), ti.const("cmax"))) if objective == "cmax" else (
                float(z.sum() + ti.const("csum")))
    cap = C.completion_caps(inst, objective, ti, es, q, ub)
    dur = ti.duration.astype(np.int64)
    m = cp_model.CpModel()
    start = [m.NewIntVar(int(es[v]), int(cap[v] - dur[v]), f"s_{inst.task_ids[v]}")
             for v in range(T)]
    for v in range(T):
        m.NewFixedSizeIntervalVar(start[v], int(dur[v]), f"i_{inst.task_ids[v]}")
    pres: list[dict[int, Any]] = []
    xs: list[dict[tuple[int, int], Any]] = []
    elig: dict[tuple[int, int], list[int]] = {}
    for a in range(A):
        s = int(inst.agent_skill[a])
        for v in arcs.tasks[a].tolist():
            elig.setdefault((s, v), []).append(a)
    rank = None
    n_zero = 0
    n_time = 0
    sizes: list = []
    for a in range(A):
        aid = inst.agent_ids[a]
        s = int(inst.agent_skill[a])
        tasks = arcs.tasks[a].tolist()
        pa: dict[int, Any] = {}
        xa: dict[tuple[int, int], Any] = {}
        if not tasks:
            pres.append(pa)
            xs.append(xa)
            continue
        nodes = {v: k + 1 for k, v in enumerate(tasks)}
        circuit = []
        for v in tasks:
            p = m.NewBoolVar(f"p_{aid}_{inst.task_ids[v]}")
            if len(elig[(s, v)]) == 1:
                m.Add(p == 1)
            pa[v] = p
            circuit.append((nodes[v], nodes[v], p.Not()))
        for v in arcs.first[a]:
            if v == STOP:
                idle = m.NewBoolVar(f"idle_{aid}")
                xa[(START, STOP)] = idle
                circuit.append((0, 0, idle))
                for p in pa.values():
                    m.AddImplication(p, idle.Not())
                continue
            lit = m.NewBoolVar(f"x_{aid}_start_{inst.task_ids[v]}")
            xa[(START, v)] = lit
            circuit.append((0, nodes[v], lit))
            r = int(ti.ready[a] + ti.init[a, v])
            if r > es[v]:
                m.Add(start[v] >= r).OnlyEnforceIf(lit)
                n_time += 1
        for u, v in arcs.arcs[a]:
            lit = m.NewBoolVar(f"x_{aid}_{inst.task_ids[u]}_{inst.task_ids[v]}")
            xa[(u, v)] = lit
            circuit.append((nodes[u], nodes[v], lit))
            d = int(ti.trans[a][u, v])
            if cap[u] + d > es[v]:
                m.Add(start[v] >= start[u] + int(dur[u]) + d).OnlyEnforceIf(lit)
                n_time += 1
            if dur[u] + d == 0:
                if rank is None:
                    rank = [m.NewIntVar(0, max(T - 1, 0), f"rank_{inst.task_ids[w]}")
                            for w in range(T)]
                m.Add(rank[v] >= rank[u] + 1).OnlyEnforceIf(lit)
                n_zero += 1
        for u in arcs.last[a]:
            lit = m.NewBoolVar(f"x_{aid}_{inst.task_ids[u]}_stop")
            xa[(u, STOP)] = lit
            circuit.append((nodes[u], 0, lit))
        m.AddCircuit(circuit)
        if no_overlap and len(tasks) > 1:
            # a is busy on a block (its chain on a's skill) from the head's start minus the
            # cheapest transfer into it until the tail's end; its blocks never overlap
            m_in = {}
            for (u, v), _lit in xa.items():
                if v >= 0:
                    d = int(ti.init[a, v]) if u == START else int(ti.trans[a][u, v])
                    m_in[v] = min(m_in.get(v, d), d)
            ivs = []
            for blk in C.blocks(inst, s):
                if blk[0] not in pa or blk[0] not in m_in:
                    continue
                ivs.append(_block_interval(m, blk, start, dur, cap, m_in[blk[0]],
                                           pa[blk[0]], f"{aid}_{inst.task_ids[blk[0]]}",
                                           sizes))
            if len(ivs) > 1:
                m.AddNoOverlap(ivs)
        pres.append(pa)
        xs.append(xa)
    # (c)
    for v in range(T):
        for s in inst.task_skills[v].tolist():
            m.AddExactlyOne([pres[a][v] for a in elig.get((s, v), [])])
    # (d)
    for s in range(inst.n_skills):
        for u in np.flatnonzero(inst.succ[s] >= 0).tolist():
            v = int(inst.succ[s, u])
            lits = [xs[a][(u, v)] for a in inst.agents_of_skill[s].tolist() if (u, v) in xs[a]]
            m.AddExactlyOne(lits)
            # whichever agent it is, v starts after u plus the cheapest such transfer
            ags = [a for a in inst.agents_of_skill[s].tolist() if (u, v) in xs[a]]
            if ags:
                d = min(int(ti.trans[a][u, v]) for a in ags)
                m.Add(start[v] >= start[u] + int(dur[u]) + d)
            for a in inst.agents_of_skill[s].tolist():
                if u in pres[a] and v in pres[a]:
                    m.Add(pres[a][u] == pres[a][v])
    # (e)
    for a in np.flatnonzero(inst.next_task >= 0).tolist():
        m.Add(xs[a][(START, int(inst.next_task[a]))] == 1)
    # symmetry between interchangeable agents
    n_sym = 0
    if symmetry:
        for grp in C.twin_classes(inst):
            for a, b in zip(grp, grp[1:], strict=False):
                if not xs[a] or not xs[b]:
                    continue

                def first_index(k: int):
                    return sum((v if v >= 0 else T) * xs[k][(START, v)] for v in arcs.first[k])

                m.Add(first_index(a) <= first_index(b))
                n_sym += 1
    n_tied = _tie_lockstep_agents(m, inst, xs) if lockstep else 0
    flows: list[dict[tuple[int, int], Any]] = [{} for _ in range(A)]
    n_arcs = sum(len(x) for x in xs)
    if flow is None:
        flow = objective == "csum" and n_arcs <= FLOW_MAX_ARCS
    if flow and objective == "csum":
        flows = _flow_rows(m, inst, ti, dur, start, pres, xs)
    # redundant constraints: at most |A_s| tasks of skill s at a time; per-skill load bounds
    loads = C.skill_loads(inst, arcs, ti, es)
    lb_cmax = 0.0
    for ld in loads:
        if ld.n_agents >= 2 and cumulative:
            ivs = []
            for blk in C.blocks(inst, ld.skill):
                k = int(np.flatnonzero(ld.tasks == blk[0])[0])
                mv = int(ld.busy[k] - dur[blk[0]])
                ivs.append(_block_interval(m, blk, start, dur, cap, mv, None,
                                           f"{inst.skills[ld.skill]}_{inst.task_ids[blk[0]]}",
                                           sizes))
            m.AddCumulative(ivs, [1] * len(ivs), ld.n_agents)
        if objective == "csum":
            lb = C.ceil_tol(ld.csum_bound())
            if lb > float((es[ld.tasks] + dur[ld.tasks]).sum()):
                m.Add(sum(start[v] for v in ld.tasks.tolist()) + int(dur[ld.tasks].sum())
                      >= int(lb))
        else:
            lb_cmax = max(lb_cmax, C.ceil_tol(ld.cmax_bound()))
    const = ti.const(objective)
    lb_given = 0
    if lower_bound is not None and exact and math.isfinite(lower_bound):
        # the scaled objective is scale x the true one: the bound scales exactly
        lb_given = int(C.ceil_tol(float(lower_bound) * scale, 1e-7))
        if ub is not None:
            lb_given = min(lb_given, int(ub))
    if objective == "cmax":
        lo = int(max(const, float((es + dur).max(initial=0.0)), lb_cmax, lb_given))
        hi = int(max(lo, cap.max(initial=0.0), const))
        if ub is not None:
            hi = int(max(lo, min(hi, ub)))
        obj = m.NewIntVar(lo, hi, "C")
        for v in range(T):
            m.Add(obj >= start[v] + int(dur[v]))
        # each agent works its tasks and transfers one after another from its ready time
        for a in range(A):
            if not xs[a]:
                continue
            load = [int(dur[v]) * p for v, p in pres[a].items()]
            for (u, v), lit in xs[a].items():
                if v >= 0:
                    d = int(ti.init[a, v]) if u == START else int(ti.trans[a][u, v])
                    if d:
                        load.append(d * lit)
            m.Add(obj >= int(ti.ready[a]) + sum(load))
        m.Minimize(obj)
    else:
        obj = sum(start) + int(dur.sum()) + int(const)
        if lb_given:
            m.Add(obj >= lb_given)
        m.Minimize(obj)
    cpm = CpModel(m, xs, start, obj, scale, exact, const, flows,
                  {"scale": scale, "exact_scaling": exact, "arcs": int(sum(len(x) for x in xs)),
                   "time_rows": n_time, "zero_arcs": n_zero, "symmetry_rows": n_sym,
                   "upper_bound_scaled": ub, "flow_rows": bool(flow and objective == "csum"),
                   "lower_bound_scaled": lb_given or None, "lockstep_pairs": n_tied})
    lb_static = float((es + dur).sum()) + const
    if objective == "csum":
        for ld in loads:
            rest = np.ones(T, dtype=bool)
            rest[ld.tasks] = False
            lb_static = max(lb_static, C.ceil_tol(ld.csum_bound())
                            + float((es[rest] + dur[rest]).sum()) + const)
        lb_static = max(lb_static, float(lb_given))
    else:
        lb_static = float(lo)
    cpm.info["static_bound_scaled"] = lb_static
    if hint is not None:
        _hint(cpm, inst, C.canonical_plan(inst, hint) if symmetry else hint, ti, pres, rank,
              objective, sizes)
    return cpm


def lockstep_pairs(inst: Instance) -> list[tuple[int, int]]:
    """Pairs (a, b) of agents that serve the same tasks in the same order in every plan.

    a is the only agent of its skill s, b the only agent of its skill s', and exactly the
    same tasks require s and s' (the data center's workstation pair WR, WS). Then a and b
    both do all those tasks, and in the same order: at the first place where their orders
    differ a's next task u waits for b, which does u only after its own next task v, and v
    waits for a, which does v only after u (a circular wait, no schedule).
    """
    out = []
    sole = [int(inst.agents_of_skill[s][0]) if len(inst.agents_of_skill[s]) == 1 else -1
            for s in range(inst.n_skills)]
    for s in range(inst.n_skills):
        for s2 in range(s + 1, inst.n_skills):
            if sole[s] < 0 or sole[s2] < 0:
                continue
            if np.array_equal(inst.required[:, s], inst.required[:, s2]):
                out.append((sole[s], sole[s2]))
    return out


def _tie_lockstep_agents(m: cp_model.CpModel, inst: Instance, xs) -> int:
    """x_a(u, v) = x_b(u, v) for every lockstep pair (arcs only one of them may take are
    closed for the other too); the number of pairs tied."""
    n = 0
    for a, b in lockstep_pairs(inst):
        if not xs[a] or not xs[b]:
            continue
        for key in set(xs[a]) | set(xs[b]):
            la, lb = xs[a].get(key), xs[b].get(key)
            if la is not None and lb is not None:
                m.Add(la == lb)
            elif la is not None:
                m.Add(la == 0)
            else:
                m.Add(lb == 0)
        n += 1
    return n


def _flow_rows(m: cp_model.CpModel, inst: Instance, ti: C.TimeData, dur: np.ndarray, start,
               pres, xs) -> list[dict[tuple[int, int], Any]]:
    """Flow rows for csum (the single-commodity flow of the traveling repairman LPs).

    f_auv counts the tasks agent a does from v on when it goes u -> v (0 when it does not):
    f_auv <= n_a x_auv, f_auv >= x_auv, and at each task v, inflow - outflow = [a does v].
    Along a's path every task ends no earlier than ready_a plus the lengths (transfer plus
    duration) of the arcs before it, so per skill s the sum of z over its tasks is at least
    sum over a in A_s of (ready_a n_a + sum over arcs of length_auv f_auv). The rows are
    valid for every plan and tighten the linear relaxation that CP-SAT's bound relies on.
    """
    A = inst.n_agents
    flows: list[dict[tuple[int, int], Any]] = [{} for _ in range(A)]
    rhs: dict[int, list] = {}
    for a in range(A):
        if not xs[a]:
            continue
        n = len(pres[a])
        aid = inst.agent_ids[a]
        fa: dict[tuple[int, int], Any] = {}
        terms = []
        for (u, v), lit in xs[a].items():
            if v < 0:
                continue
            f = m.NewIntVar(0, n, f"f_{aid}_{u}_{v}")
            m.Add(f <= n * lit)
            m.Add(f >= lit)
            fa[(u, v)] = f
            d = int(ti.init[a, v]) if u == START else int(ti.trans[a][u, v])
            if d + int(dur[v]):
                terms.append((d + int(dur[v])) * f)
        inflow: dict[int, list] = {}
        outflow: dict[int, list] = {}
        for (u, v), f in fa.items():
            inflow.setdefault(v, []).append(f)
            if u >= 0:
                outflow.setdefault(u, []).append(f)
        for v, p in pres[a].items():
            m.Add(sum(inflow.get(v, [])) - sum(outflow.get(v, [])) == p)
        ready = int(ti.ready[a])
        if ready:
            terms.extend(ready * p for p in pres[a].values())
        rhs.setdefault(int(inst.agent_skill[a]), []).extend(terms)
        flows[a] = fa
    for s_, terms in rhs.items():
        tasks = np.flatnonzero(inst.required[:, s_]).tolist()
        if terms:
            m.Add(sum(start[v] for v in tasks) + int(dur[tasks].sum()) >= sum(terms))
    return flows


def _block_interval(m: cp_model.CpModel, blk: list[int], start, dur: np.ndarray,
                    cap: np.ndarray, m_head: int, lit, name: str, sizes: list):
    """Interval [start(head) - m_head, end(tail)] of a chain ``blk`` (optional on ``lit``);
    its size variable is recorded in ``sizes`` (for the hint)."""
    head, tail = blk[0], blk[-1]
    lo = int(dur[blk].sum()) + m_head
    hi = max(lo, int(cap[tail]) + m_head)
    size = m.NewIntVar(lo, hi, f"bs_{name}")
    sizes.append((size, head, tail, m_head, lo, hi))
    st = start[head] - m_head
    en = start[tail] + int(dur[tail])
    if lit is None:
        return m.NewIntervalVar(st, size, en, f"b_{name}")
    return m.NewOptionalIntervalVar(st, size, en, lit, f"b_{name}")


def _hint(cpm: CpModel, inst: Instance, plan: Plan, ti: C.TimeData, pres, rank,
          objective: str, sizes: list) -> None:
    """A complete hint (every variable), so that CP-SAT can take the plan as its first
    solution at once instead of diving through tens of thousands of decisions."""
    times = C.left_shift(inst, plan, ti)
    order = C.topological_plan_order(inst, plan)
    if times is None or order is None:
        return
    m = cpm.model
    used = set()
    for a, seq in enumerate(plan.sequences):
        s = [START] + seq.tolist() + [STOP]
        used.update((a, u, v) for u, v in zip(s, s[1:], strict=False))
        for v in pres[a]:
            m.AddHint(pres[a][v], v in set(seq.tolist()))
    for a, xa in enumerate(cpm.arcs):
        for (u, v), lit in xa.items():
            m.AddHint(lit, (a, u, v) in used)
    for v in range(inst.n_tasks):
        m.AddHint(cpm.start[v], int(round(times[0][v])))
    for a, fa in enumerate(cpm.flows):
        if not fa:
            continue
        seq = plan.sequences[a].tolist()
        left = {v: len(seq) - k for k, v in enumerate(seq)}
        path = set(zip([START] + seq, seq, strict=False))
        for (u, v), f in fa.items():
            m.AddHint(f, left[v] if (u, v) in path else 0)
    if rank is not None:
        pos = {v: k for k, v in enumerate(order)}
        for v in range(inst.n_tasks):
            m.AddHint(rank[v], pos[v])
    if objective == "cmax":
        m.AddHint(cpm.obj, int(round(max(times[1].max(initial=0.0), ti.const("cmax")))))
    y, z = times
    for size, head, tail, m_head, lo, hi in sizes:
        val = int(round(z[tail] - y[head])) + m_head  # free when the interval is absent
        m.AddHint(size, int(min(max(val, lo), hi)))


def read_plan(cpm: CpModel, solver: cp_model.CpSolver, inst: Instance) -> Plan | None:
    nxt = []
    for xa in cpm.arcs:
        mp: dict[int, int] = {}
        for (u, v), lit in xa.items():
            if solver.BooleanValue(lit):
                mp[u] = v
        nxt.append(mp)
    return C.plan_from_successors(inst, nxt)


def _trace_callback(tr: Trace, cpm: CpModel, solver: cp_model.CpSolver, inst: Instance,
                    objective: str, start_value: float | None) -> cp_model.CpSolverSolutionCallback:
    """Record the start plan's value and the static bound now, then (during the search) each
    solution's evaluator value with the bound at that moment, and each bound improvement."""
    static = float(cpm.info["static_bound_scaled"])
    tr.add(start_value, static / cpm.scale)

    class _Cb(cp_model.CpSolverSolutionCallback):
        def on_solution_callback(self) -> None:
            plan = read_plan(cpm, self, inst)
            sch = evaluate(inst, plan) if plan is not None else None
            b = self.BestObjectiveBound()
            tr.add(float(sch.objective(objective)) if sch is not None and sch.feasible else None,
                   max(static, b) / cpm.scale if math.isfinite(b) else None)

    def on_bound(b: float) -> None:
        if math.isfinite(b):
            tr.add(None, max(static, float(b)) / cpm.scale)

    solver.best_bound_callback = on_bound
    return _Cb()


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          workers: int | None = None, precheck: bool = True, symmetry: bool = True,
          no_overlap: bool = True, cumulative: bool = True, use_enum_hint: bool | None = None,
          max_digits: int = 3, presolve: bool | None = None, log: bool = False,
          hint: str | Plan | None = None, flow: bool | None = None, trace: bool = False,
          params: dict[str, Any] | None = None, bounds: bool = True,
          lockstep: bool = True) -> Result:
    """Solve with CP-SAT.

    Options: ``workers`` (threads, default: the machine's cores), ``precheck`` (run the exact
    completability test first and take a heuristic plan as hint and upper bound),
    ``symmetry``, ``no_overlap`` (per-agent block intervals), ``cumulative`` (per-skill
    capacity), ``use_enum_hint`` (default: on for up to 7 tasks),
    ``max_digits`` (decimal digits kept by the integer scaling), ``presolve`` (default: on up
    to :data:`PRESOLVE_MAX_ARCS` arcs; on paper-sized models CP-SAT's presolve alone can take
    the whole time limit), ``log``, ``hint`` (the starting plan: a registered method's name,
    run with a fifth of the time limit, or a :class:`~matap.plan.Plan`; default the best fast
    method, :func:`matap.formulations._common.start_plan`). The hint is the solver's first
    solution and bounds the time windows; it never changes the optimum. ``flow``: the csum flow
    rows (:func:`_flow_rows`; default on up to :data:`FLOW_MAX_ARCS` arcs). ``trace``: record
    the start plan, every solution and bound improvement of the search (a solution callback and
    CP-SAT's best-bound callback) as ``meta["trace"]`` (:mod:`matap.anytime`); it changes no plan.
    ``bounds``: state the combinatorial lower bound (:func:`matap.formulations.bounds.lower_bound`)
    as ``objective >= bound`` in the model (a redundant row: the bound holds for every plan).
    ``lockstep``: agents that serve the same tasks in the same order in every plan take the
    same arcs (:func:`lockstep_pairs`; redundant, like ``symmetry``).
    ``params``: CP-SAT parameters to set (name: value, e.g. ``{"linearization_level": 2}``).
    For C_max with 2 or more workers, unless ``params`` sets ``subsolvers``, the full-problem
    workers are :data:`CMAX_SUBSOLVERS` and CP-SAT runs at least :data:`CMAX_MIN_WORKERS`
    threads (``meta["workers"]`` and ``meta["subsolvers"]`` say what ran); one worker runs
    CP-SAT's default search.
    """
    check_objective(objective)
    t0 = time.perf_counter()
    tr = Trace(t0) if trace else None
    triv = C.trivial_result("cpsat", inst, objective, t0)
    if triv is not None:
        return triv
    ub_plan = None
    hint_src = None
    if precheck or hint is not None:
        if use_enum_hint is None:
            use_enum_hint = inst.n_tasks <= 7
        try:
            ub_plan, ub_start, hint_src = C.start_plan(inst, objective, hint,
                                                time_limit=C.hint_time(time_limit), seed=seed,
                                                use_enum=use_enum_hint, enum_time=0.5)
        except InfeasibleInstance:
            return C.infeasible_result("cpsat", objective, t0, source="completability search")
    lb = None
    if bounds:
        from .bounds import lower_bound

        lb = lower_bound(inst, objective)
    try:
        cpm = build(inst, objective, hint=ub_plan, ub_plan=ub_plan, symmetry=symmetry,
                    no_overlap=no_overlap, cumulative=cumulative, max_digits=max_digits, flow=flow,
                    lower_bound=lb, lockstep=lockstep)
    except InfeasibleInstance as e:
        return C.infeasible_result("cpsat", objective, t0, source=f"model structure: {e}")
    solver = cp_model.CpSolver()
    prm = solver.parameters
    prm.num_workers = int(workers) if workers else (os.cpu_count() or 1)
    prm.random_seed = int(seed)
    if time_limit is not None:
        # the limit covers the whole call (matap.methods); the solver gets what is left of it
        prm.max_time_in_seconds = max(MIN_SOLVER_TIME,
                                      float(time_limit) - (time.perf_counter() - t0))
    prm.log_search_progress = bool(log)
    if presolve is None:  # big models: presolve (probing) can eat the whole time limit
        presolve = cpm.info["arcs"] <= PRESOLVE_MAX_ARCS
    prm.cp_model_presolve = bool(presolve)
    params = dict(params or {})
    if objective == "cmax" and prm.num_workers > 1 and "subsolvers" not in params:
        prm.subsolvers.extend(CMAX_SUBSOLVERS)
        prm.num_workers = max(prm.num_workers, CMAX_MIN_WORKERS)
    for k, v in params.items():
        if not hasattr(prm, k):
            from matap.errors import MatapInputError

            raise MatapInputError(f"params: CP-SAT has no parameter {k!r}")
        if isinstance(v, (list, tuple)):  # repeated fields (e.g. subsolvers)
            getattr(prm, k).extend(v)
        else:
            setattr(prm, k, v)
    from matap.interrupts import cpsat_solve

    callback = None
    if tr is not None:
        callback = _trace_callback(tr, cpm, solver, inst, objective,
                                   ub_start if ub_plan is not None else None)
    st = cpsat_solve(solver, cpm.model, callback)  # Ctrl-C: KeyboardInterrupt, never a result
    extra: dict[str, Any] = dict(cpm.info)
    extra["hint"] = hint_src
    extra["workers"] = int(prm.num_workers)
    extra["subsolvers"] = list(prm.subsolvers) or None
    extra["presolve"] = bool(presolve)
    extra["cp_status"] = solver.StatusName(st)
    plan, value = None, None
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        plan = read_plan(cpm, solver, inst)
        if plan is not None:
            sch = evaluate(inst, plan)
            if sch.feasible:
                value = float(sch.objective(objective))
            else:
                extra["read_error"] = sch.reason
                plan = None
    if ub_plan is not None:
        # with rounded-down data the model's best plan can be worse on the true data than the
        # heuristic plan it started from: keep the better one (and a model the solver calls
        # infeasible still has that plan)
        ub_value = float(evaluate(inst, ub_plan).objective(objective))
        if value is None or ub_value < value - 1e-9:
            plan, value = ub_plan, ub_value
            extra["plan_from"] = hint_src
    elapsed = time.perf_counter() - t0
    if st == cp_model.INFEASIBLE:
        if plan is None:
            return C.infeasible_result("cpsat", objective, t0, **extra)
        extra["solver_said"] = "infeasible"
    if st == cp_model.MODEL_INVALID:
        raise RuntimeError(f"CP-SAT model invalid: {cpm.model.Validate()}")
    # the bound: the solver's (meaningful once the search ran: OPTIMAL or FEASIBLE), never
    # below the model's static bound (per-skill work bounds, earliest completions)
    bound = None
    if st != cp_model.INFEASIBLE:
        b = float(cpm.info["static_bound_scaled"])
        if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
            sb = solver.BestObjectiveBound() if st == cp_model.FEASIBLE else solver.ObjectiveValue()
            if math.isfinite(sb):
                b = max(b, float(sb))
        bound = b / cpm.scale
        if value is not None:
            bound = min(bound, value)
    if value is None:
        status = "unknown"
    elif bound is not None and C.close(value, bound, 1e-9):
        status = "optimal"
    else:
        status = "feasible"
    if tr is not None:
        extra["trace"] = tr.finish(value, bound, elapsed)
    return Result("cpsat", objective, plan, value, bound, status, elapsed, extra)
