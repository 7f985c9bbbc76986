"""The pooled model: per skill, the agents as one pool, solved by CP-SAT.

Every task keeps one start y_v (shared by all the skills it needs) and the chain links
(y_w >= z_u + the cheapest transfer of the link's skill). Per skill s, which agent does what is
dropped: the |A_s| agents become one resource of that capacity (a cumulative). A *block* of s
(a chain on s: one agent does it without a break, :func:`._arcs.blocks`) occupies the pool from
y_head - t to z_tail, where t is the transfer into its head; an agent is busy before its ready
time. For a skill whose blocks can be entered at a cost (a transfer > 0), t is chosen by a
multiple circuit through a depot: each block is entered once, from the depot (an agent's
initial task: y_head >= the smallest ready time + initial transfer) or from another block's
tail (y_head >= z_tail + the cheapest transfer of s on that arc), with at most |A_s| routes.
Other skills take t = the cheapest entry alone.

* **Relaxation, always.** Every feasible plan maps to a solution (each agent's blocks, in its
  order, form one route; its busy intervals never overlap), so the model's optimum, and CP-SAT's
  proven bound when it stops early, are lower bounds on the true optimum
  (:func:`relaxation_bound`, used by ``matap bench bks``).
* **A plan, often.** A solution gives each circuit skill's routes to distinct agents and the
  other skills' blocks to agents by interval partitioning (in start order, to an agent free by
  then). When the agents of each skill are interchangeable (the data center), the plan's
  left-shifted schedule is no later than the solution's, up to the cheapest-entry times of the
  skills without a circuit (e.g. the warehouse robots' 0.5 initial transfer); the evaluator
  scores it (method ``pooled``).

Times are scaled to integers as in :mod:`.cpsat` (rounded down when inexact, so the relaxed
optimum can only fall).
"""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from matap.instance import Instance
from matap.interrupts import cpsat_solve
from matap.mdp import InfeasibleInstance, check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

from ._arcs import TimeData, arc_structure, blocks
from ._windows import completion_caps, earliest_starts, left_shift, safe_horizon, tails


@dataclass
class PooledModel:
    """A built pooled model (:func:`build`)."""

    model: Any
    y: list
    obj: Any
    scale: int
    exact: bool
    const: float
    blocks: dict[int, list[list[int]]]  # skill -> its blocks
    routes: dict[int, dict[tuple[int, int], Any]]  # circuit skill -> (i, j) -> literal (0: depot)
    starts: dict[int, list]  # skill -> busy-interval start expression per block
    info: dict[str, Any] = field(default_factory=dict)


def build(inst: Instance, objective: str, *, ub: float | None = None, circuit: bool = True,
          max_circuit_blocks: int = 150, skills: Collection[int] | None = None) -> PooledModel:
    """The pooled model of ``inst`` (module docstring). ``ub``: the objective of a known plan
    (or any value at least the optimum), used only to narrow the time windows; circuits on the
    skills with a positive entry cost and at most ``max_circuit_blocks`` blocks. ``skills``:
    pool only these (the others keep their chain links only; still a relaxation, no plan)."""
    from ortools.sat.python import cp_model

    from .cpsat import choose_scale, scaled_data

    check_objective(objective)
    T = inst.n_tasks
    td0 = TimeData.of(inst)
    scale, exact = choose_scale(td0, safe_horizon(inst, td0))
    td = scaled_data(td0, scale, exact)
    arcs = arc_structure(inst)
    es = earliest_starts(inst, arcs, td)
    q = tails(inst, td, arcs)
    ub_s = None if ub is None else float(np.ceil(float(ub) * scale + 1e-9))
    cap = completion_caps(inst, objective, td, es, q, ub_s)
    dur = td.duration.astype(np.int64)
    m = cp_model.CpModel()
    lo = np.ceil(es - 1e-9).astype(np.int64)
    hi = np.maximum(lo, np.floor(cap + 1e-9).astype(np.int64) - dur)
    y = [m.NewIntVar(int(lo[v]), int(hi[v]), f"y{v}") for v in range(T)]
    z = [y[v] + int(dur[v]) for v in range(T)]
    const = td.const(objective)
    top = int(hi.max(initial=0) + dur.max(initial=0)) + 1
    C = m.NewIntVar(int(const), max(int(const), top), "C") if objective == "cmax" else None
    big = int(td.init.max(initial=0)) + int(max((float(x.max()) for x in td.trans), default=0))
    all_blocks: dict[int, list[list[int]]] = {}
    routes: dict[int, dict[tuple[int, int], Any]] = {}
    starts_by: dict[int, list] = {}
    n_arcs = 0
    for s in range(inst.n_skills):
        ags = inst.agents_of_skill[s].tolist()
        if not ags:
            continue
        for v in np.flatnonzero(inst.pred[s] >= 0).tolist():
            u = int(inst.pred[s, v])
            m.Add(y[v] >= z[u] + int(min(td.trans[a][u, v] for a in ags)))
        blks = blocks(inst, s)
        if not blks or (skills is not None and s not in skills):
            continue
        all_blocks[s] = blks
        heads = [b[0] for b in blks]
        tails_ = [b[-1] for b in blks]
        cheapest: dict[tuple[int, int], int] = {}  # allowed arc -> cheapest transfer over A_s
        for a in ags:
            for u, v in arcs.arcs[a]:
                c = int(td.trans[a][u, v])
                if c < cheapest.get((u, v), c + 1):
                    cheapest[u, v] = c
        dep: dict[int, tuple[int, int]] = {}  # head -> (cheapest initial transfer, ready + it)
        for a in ags:
            for v in arcs.first[a]:
                if v >= 0:
                    c, r = int(td.init[a, v]), int(td.ready[a] + td.init[a, v])
                    old = dep.get(v)
                    dep[v] = (c, r) if old is None else (min(old[0], c), min(old[1], r))
        into = {(i, j): cheapest[tl, h] for i, tl in enumerate(tails_) for j, h in enumerate(heads)
                if i != j and (tl, h) in cheapest}
        nb = len(blks)
        entries: list[list[tuple[int, Any]]] = [[] for _ in range(nb)]  # (cost, literal)
        for (_i, j), c in into.items():
            entries[j].append((c, None))
        for j, h in enumerate(heads):
            if h in dep:
                entries[j].append((dep[h][0], None))
            if not entries[j]:
                raise ValueError(f"skill {s}: block head {h} cannot be entered")
        costly = any(c > 0 for e in entries for c, _ in e)
        starts = []
        if circuit and costly and 1 < nb <= max_circuit_blocks:
            lits: dict[tuple[int, int], Any] = {}
            carcs = []
            entries = [[] for _ in range(nb)]
            for j, h in enumerate(heads):
                if h in dep:
                    lit = m.NewBoolVar(f"d{s}_{j}")
                    lits[0, j + 1] = lit
                    carcs.append((0, j + 1, lit))
                    entries[j].append((dep[h][0], lit))
                    m.Add(y[h] >= dep[h][1]).OnlyEnforceIf(lit)
                ret = m.NewBoolVar(f"r{s}_{j}")
                lits[j + 1, 0] = ret
                carcs.append((j + 1, 0, ret))
            for (i, j), c in into.items():
                lit = m.NewBoolVar(f"a{s}_{i}_{j}")
                lits[i + 1, j + 1] = lit
                carcs.append((i + 1, j + 1, lit))
                entries[j].append((c, lit))
                m.Add(y[heads[j]] - c >= z[tails_[i]]).OnlyEnforceIf(lit)
            n_arcs += len(carcs)
            m.AddMultipleCircuit(carcs)
            m.Add(sum(lits[0, j + 1] for j in range(nb) if (0, j + 1) in lits) <= len(ags))
            routes[s] = lits
            for j, h in enumerate(heads):
                st = m.NewIntVar(int(lo[h]) - big, int(hi[h]), f"bs{s}_{j}")
                m.Add(st == y[h] - sum(c * lit for c, lit in entries[j]))
                starts.append(st)
        else:
            for j, h in enumerate(heads):
                starts.append(y[h] - int(min(c for c, _ in entries[j])))
        starts_by[s] = starts
        ivs, sizes = [], []
        for j in range(nb):
            size = m.NewIntVar(int(dur[blks[j]].sum()), top + big, f"sz{s}_{j}")
            sizes.append(size)
            ivs.append(m.NewIntervalVar(starts[j], size, z[tails_[j]], f"iv{s}_{j}"))
        demands = [1] * nb
        for a in ags:
            if int(td.ready[a]) > 0:
                ivs.append(m.NewFixedSizeIntervalVar(0, int(td.ready[a]), f"ready{a}"))
                demands.append(1)
        m.AddCumulative(ivs, demands, len(ags))
        if C is not None:  # energy: the agents' busy times fit in [0, C]
            m.Add(len(ags) * C >= sum(sizes) + int(sum(int(td.ready[a]) for a in ags)))
    if C is not None:
        for v in range(T):
            m.Add(C >= z[v])
        obj = C
    else:
        obj = sum(z)
    m.Minimize(obj)
    return PooledModel(m, y, obj, scale, exact, const, all_blocks, routes, starts_by,
                       {"scale": scale, "exact_scaling": exact, "circuit_arcs": n_arcs,
                        "circuit_skills": sorted(routes)})


def add_hint(pm: PooledModel, inst: Instance, plan: Plan) -> None:
    """Hint the model with a feasible plan's left-shifted schedule and block routes."""
    sh = left_shift(inst, plan, TimeData.of(inst))
    if sh is None:
        return
    ys = np.floor(sh[0] * pm.scale + 1e-9).astype(np.int64)
    for v, var in enumerate(pm.y):
        pm.model.AddHint(var, int(ys[v]))
    for s, lits in pm.routes.items():
        hpos = {b[0]: j + 1 for j, b in enumerate(pm.blocks[s])}
        on = set()
        for a in inst.agents_of_skill[s].tolist():
            order = [hpos[int(v)] for v in plan.sequences[a] if int(v) in hpos]
            for u, w in zip([0, *order], [*order, 0], strict=True):
                if order:
                    on.add((u, w))
        for k, lit in lits.items():
            pm.model.AddHint(lit, k in on)


def _solver(time_limit: float, workers: int, seed: int):
    from ortools.sat.python import cp_model

    solver = cp_model.CpSolver()
    prm = solver.parameters
    prm.num_workers = max(1, int(workers))
    prm.random_seed = int(seed)
    prm.max_time_in_seconds = max(0.05, float(time_limit))
    return solver


def read_plan(pm: PooledModel, solver, inst: Instance) -> Plan | None:
    """A plan from the solver's solution (module docstring), or None when its routes cannot be
    given to agents (more routes than agents, a broken route)."""
    seqs: list[list[int]] = [[] for _ in range(inst.n_agents)]
    for s, blks in pm.blocks.items():
        ags = inst.agents_of_skill[s].tolist()
        if s in pm.routes:
            on = [k for k, lit in pm.routes[s].items() if solver.BooleanValue(lit)]
            succ = {i: j for i, j in on if i != 0}
            firsts = sorted(j for i, j in on if i == 0)
            if len(firsts) > len(ags):
                return None
            seen = 0
            for a, j in zip(ags, firsts, strict=False):
                while j != 0 and seen <= len(blks):
                    seqs[a].extend(blks[j - 1])
                    seen += 1
                    j = succ.get(j, 0)
            if seen != len(blks):
                return None
        else:  # interval partitioning in start order
            st = [solver.Value(x) for x in pm.starts[s]]
            free = {a: int(np.floor(float(inst.ready[a]) * pm.scale + 1e-9)) for a in ags}
            for j in sorted(range(len(blks)), key=lambda j: (st[j], blks[j][0])):
                ok = [a for a in ags if free[a] <= st[j]]
                a = max(ok, key=lambda a: free[a]) if ok else min(ags, key=lambda a: free[a])
                seqs[a].extend(blks[j])
                tl = blks[j][-1]
                free[a] = solver.Value(pm.y[tl]) + int(np.floor(
                    float(inst.duration[tl]) * pm.scale + 1e-9))
    return Plan.from_lists(seqs)


def relaxation_bound(inst: Instance, objective: str, *, time_limit: float = 5.0, workers: int = 1,
                     seed: int = 0, ub: float | None = None, plan: Plan | None = None,
                     circuit: bool = True, skills: Collection[int] | None = None,
                     cap: float | None = None) -> tuple[float | None, str, dict]:
    """(bound, status, meta): CP-SAT's proven lower bound of the pooled relaxation within
    ``time_limit`` seconds (None when it proved nothing); ``status`` is ``optimal`` when the
    relaxation was solved, else ``bound``. ``plan`` (a feasible plan) hints the search; ``ub``
    narrows the windows (at least the optimum: a plan's value); ``skills`` as in :func:`build`.
    ``meta["relaxed_value"]``: the best relaxed solution found (no relaxation bound of this
    model can exceed it). ``cap``: search only solutions of value at most ``cap`` (a probe);
    when CP-SAT proves there is none, the bound is the next value above ``cap`` (status
    ``above_cap``); a solution found (``relaxed_value``) shows the relaxation cannot prove
    more than its value."""
    from ortools.sat.python import cp_model

    t0 = time.perf_counter()
    if inst.n_tasks == 0:
        return None, "bound", {}
    pm = build(inst, objective, ub=ub, circuit=circuit, skills=skills)
    if plan is not None:
        add_hint(pm, inst, plan)
    off = pm.const if objective == "csum" else 0.0
    cap_s = None
    if cap is not None:
        cap_s = int(np.floor(float(cap) * pm.scale - off + 1e-9))
        pm.model.Add(pm.obj <= cap_s)
    solver = _solver(time_limit - (time.perf_counter() - t0), workers, seed)
    st = cpsat_solve(solver, pm.model)  # Ctrl-C: KeyboardInterrupt (matap.interrupts)
    meta = dict(pm.info, cp_status=solver.StatusName(st))
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        meta["relaxed_value"] = (solver.ObjectiveValue()
                                 + (pm.const if objective == "csum" else 0.0)) / pm.scale
    if st == cp_model.OPTIMAL:
        b, status = float(solver.ObjectiveValue()), "optimal"
    elif st in (cp_model.FEASIBLE, cp_model.UNKNOWN):
        b, status = float(solver.BestObjectiveBound()), "bound"
    elif st == cp_model.INFEASIBLE and cap_s is not None:
        return (cap_s + 1 + off) / pm.scale, "above_cap", meta
    else:  # infeasible within ub: ub was below the optimum; no claim
        return None, "bound", meta
    if not np.isfinite(b):
        return None, status, meta
    return (b + (pm.const if objective == "csum" else 0.0)) / pm.scale, status, meta


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          workers: int = 1, hint: str | Plan | None = None, step: float = 0.02) -> Result:
    """The pooled model as a method (plans scored by the evaluator; the bound is the best of
    :mod:`.bounds` and the relaxation's proofs).

    First CP-SAT minimises the model from the start plan (``hint``: a method's name or a plan;
    default the best fast method) for a sixth of the time; it often proves small instances.
    Then it probes: find a solution at least ``step`` (a fraction) below the incumbent within
    a third of the time; a solution read back as a better plan becomes the incumbent, a proof
    that there is none raises the bound to the cap, and a time-out or a proof halves the step.
    ``time_limit`` (default 10 s) covers the whole call.
    """
    from ortools.sat.python import cp_model

    from . import bounds
    from ._results import infeasible_result, trivial_result
    from ._start import hint_time, start_plan

    check_objective(objective)
    t0 = time.perf_counter()
    triv = trivial_result("pooled", inst, objective, t0)
    if triv is not None:
        return triv
    limit = 10.0 if time_limit is None else float(time_limit)
    try:
        p0, v0, src = start_plan(inst, objective, hint, time_limit=hint_time(limit), seed=seed,
                                 use_enum=False, enum_time=0.5)
    except InfeasibleInstance as e:  # no start plan: the instance has no feasible plan
        return infeasible_result("pooled", objective, t0, source=str(e))
    plan, value = p0, v0
    lb = bounds.lower_bound(inst, objective)
    meta: dict[str, Any] = {"hint": src, "improved": 0, "probes": 0}

    def left() -> float:
        return limit - (time.perf_counter() - t0)

    def take(pm: PooledModel, solver) -> bool:
        nonlocal plan, value
        p = read_plan(pm, solver, inst)
        if p is None:
            return False
        sch = evaluate(inst, p)
        if sch.feasible and float(sch.objective(objective)) < value - 1e-9:
            plan, value = p, float(sch.objective(objective))
            meta["improved"] += 1
            return True
        return False

    pm = build(inst, objective, ub=value)
    meta.update(pm.info)
    off = pm.const if objective == "csum" else 0.0
    add_hint(pm, inst, plan)
    solver = _solver(max(0.05, left() / 6), workers, seed)
    st = cpsat_solve(solver, pm.model)  # Ctrl-C: KeyboardInterrupt (matap.interrupts)
    meta["cp_status"] = solver.StatusName(st)
    if st in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        take(pm, solver)
        rb = solver.ObjectiveValue() if st == cp_model.OPTIMAL else solver.BestObjectiveBound()
        if np.isfinite(rb):
            lb = max(lb, (float(rb) + off) / pm.scale)
    frac = float(step)
    while st != cp_model.OPTIMAL and left() > 0.5 and value - lb > 1e-9 * max(1.0, value):
        cap = max(lb, value * (1 - frac))
        pm = build(inst, objective, ub=value)
        cap_s = int(np.floor(cap * pm.scale - off + 1e-9))
        pm.model.Add(pm.obj <= cap_s)
        solver = _solver(max(0.05, min(left(), max(2.0, limit / 3))), workers,
                         seed + meta["probes"])
        pst = cpsat_solve(solver, pm.model)
        meta["probes"] += 1
        if pst in (cp_model.OPTIMAL, cp_model.FEASIBLE) and take(pm, solver):
            continue
        if pst == cp_model.INFEASIBLE:
            lb = max(lb, (cap_s + 1 + off) / pm.scale)
        frac /= 2
        if value * frac < 1.0 / pm.scale:
            break
    bound = min(lb, value)
    status = "optimal" if abs(value - bound) <= 1e-9 * max(1.0, value) else "feasible"
    return Result("pooled", objective, plan, value, bound, status, time.perf_counter() - t0, meta)


def main(argv: list[str] | None = None) -> int:
    """``python -m matap.formulations.pooled SET_DIR``: per instance of a matap-lib set, the best
    known value, the combinatorial bound, the pooled relaxation's proven bound and its best
    relaxed solution (the relaxation's optimum lies between those two), hinted with the stored
    best plan."""
    import argparse
    import csv
    import sys
    from pathlib import Path

    from . import bounds

    ap = argparse.ArgumentParser(prog="python -m matap.formulations.pooled",
                                 description=main.__doc__.split("\n")[0])
    ap.add_argument("set_dir")
    ap.add_argument("--objective", default="cmax")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--skills", default=None, help="comma-separated skill names to pool "
                                                   "(default: all)")
    ap.add_argument("--limit-instances", type=int, default=None)
    ap.add_argument("--cap", type=float, default=None,
                    help="probe: only relaxed solutions of value at most CAP times the best known")
    ap.add_argument("--no-hint", action="store_true", help="do not hint the stored plan")
    a = ap.parse_args(argv)
    d = Path(a.set_dir)
    rows = {(r["instance"], r["objective"]): r for r in csv.DictReader(open(d / "bks.csv"))}
    names = sorted(p.name[: -len(".json.gz")] for p in (d / "instances").glob("*.json.gz"))
    w = csv.writer(sys.stdout, lineterminator="\n")
    w.writerow(["instance", "objective", "best_known", "combinatorial", "pooled_bound",
                "pooled_status", "relaxed_value", "skills", "time_s"])
    for name in names[: a.limit_instances]:
        inst = Instance.load(d / "instances" / f"{name}.json.gz")
        sk = None if a.skills is None else [inst.skills.index(x) for x in a.skills.split(",")]
        row = rows[name, a.objective]
        plan = Plan.load(d / "plans" / f"{name}.{a.objective}.json", inst)
        t0 = time.perf_counter()
        v = float(row["value"])
        b, status, meta = relaxation_bound(inst, a.objective, time_limit=a.time_limit, ub=v,
                                           plan=None if a.no_hint else plan, skills=sk,
                                           cap=None if a.cap is None else a.cap * v)
        w.writerow([name, a.objective, row["value"], f"{bounds.lower_bound(inst, a.objective):.2f}",
                    "" if b is None else f"{b:.2f}", status,
                    f"{meta['relaxed_value']:.2f}" if "relaxed_value" in meta else "",
                    a.skills or "all", f"{time.perf_counter() - t0:.1f}"])
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
