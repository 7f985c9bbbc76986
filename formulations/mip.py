"""``mip`` / ``mip-highs``: the paper's MATAP formulation (section 3.1) as a PuLP model.

Variables (names as in an exported ``.lp`` file):

* ``x_<agent>_<u>_<v>`` binary: agent a goes from u to v (``u = start`` is its initial task
  i(a), ``v = stop`` ends its path); created only where a's skill is required by both tasks and
  constraints (d), (e) allow the arc (:func:`matap.formulations._common.arc_structure`);
* ``y_<v>``, ``z_<v>``: start and completion of task v; ``C`` the makespan (cmax);
* ``o_<v>``: a topological rank in [0, T-1], used on arcs of zero length only, where time
  constraints alone would accept a circular wait.

Constraints, named after the paper:

* ``a_<v>``: z_v = y_v + delta_v;                                                         (a)
* ``b_<who>_<u>_<v>``: y_v >= z_u + delta_auv - M_auv (1 - sum x_auv), the linearised (b); one
  row per skill when the skill's agents share their transfer times (the sum runs over them),
  else per agent; ``b_<agent>_start_<v>``: y_v >= ready_a + delta_av - M (1 - x_a,i(a),v);
* ``c_<v>_<s>``: sum over a in A_s of the arcs into v = lambda_sv = 1;                   (c)
* ``d_<s>_<u>_<v>``: sum over a in A_s of x_auv = 1 for every precedence lambda_suv = 1;  (d)
* ``e_<agent>_<v>``: x_a,i(a),v = 1 for every lambda_av = 1;                              (e)
* ``p_<agent>_start`` (one arc leaves i(a)) and ``p_<agent>_<v>`` (arcs in = arcs out): the
  arcs of an agent form one path from i(a), x in the plan space X of the paper;
* ``o_<s>_<u>_<v>``: o_v >= o_u + 1 - T (1 - sum x_auv) on zero-length arcs (no circular wait);
* ``sym_<a>_<b>``: interchangeable agents a < b (same skill, ready time and transfers, no
  ``next``) take their first tasks in index order;
* ``cmax_<v>``: C >= z_v (cmax); the objective is C, or sum z_v plus the ready times (csum);
* ``v_<s>_csum``: the sum of z over the tasks of skill s is at least a scheduling bound of the
  skill's work (:class:`matap.formulations._common.SkillLoad`); for cmax the same bound is the
  lower bound of C, and ``v_<agent>_load``: C >= ready_a + the durations and transfers on a's
  path (the TSP relaxation for one agent).

Big-M values come from the instance: each task's earliest start (ready times and precedence
chains) and latest completion (an upper bound from a quick feasible plan, minus the chain
tails for cmax, minus the other tasks' earliest completions for csum), so M_auv = latest z_u +
delta_auv - earliest y_v, and rows with M <= 0 are dropped as redundant.

Status: PuLP reports a time-limited incumbent as ``Optimal``; only ``sol_status`` tells a
proven optimum (1) from a found solution (2). The proven bound is read from HiGHS's info
(``mip_dual_bound``) and from CBC's log (``Lower bound:`` / ``Objective value:`` lines).
"""

from __future__ import annotations

import os
import re
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pulp

from matap.instance import Instance
from matap.mdp import InfeasibleInstance, check_objective
from matap.methods import MIN_SOLVER_TIME
from matap.plan import Plan, evaluate
from matap.result import Result

from . import _common as C
from ._common import START, STOP


@dataclass
class MipModel:
    """A built model and what is needed to read a plan back from it."""

    prob: pulp.LpProblem
    x: list[dict[tuple[int, int], pulp.LpVariable]]
    objective: str
    const: float
    ub_plan: Plan | None = None
    ub_value: float | None = None
    info: dict[str, Any] = field(default_factory=dict)


_BAD = re.compile(r"[^A-Za-z0-9_]")


def _nm(s: str) -> str:
    return _BAD.sub("_", str(s))


def _var(prob: pulp.LpProblem, name: str, lo: float | None = None, hi: float | None = None,
         cat: str = "Continuous") -> pulp.LpVariable:
    """A variable attached to ``prob``: ``prob.add_variable`` where PuLP has it (3.3 and 4.x),
    else the plain constructor."""
    add = getattr(prob, "add_variable", None)
    if add is not None:
        return add(name, lo, hi, cat=cat)
    return pulp.LpVariable(name, lo, hi, cat=cat)


def cbc_solver(**kw: Any) -> pulp.LpSolver:
    """CBC: PuLP 3.x's bundled ``PULP_CBC_CMD`` (deprecated there, silenced), else ``COIN_CMD``
    (PuLP 4.x with ``pulp[cbc]``)."""
    cls = getattr(pulp, "PULP_CBC_CMD", None)
    if cls is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            sol = cls(**kw)
        if sol.available():
            return sol
    return pulp.COIN_CMD(**kw)


def build(
    inst: Instance,
    objective: str,
    *,
    upper_bound: tuple[Plan, float] | None | bool = True,
    symmetry: bool = True,
    name: str | None = None,
    paper_form: bool = False,
    objective_constant: bool = False,
) -> MipModel:
    """Build the MIP of ``inst`` for ``objective`` (cmax or csum).

    Parameters
    ----------
    upper_bound
        ``True``: find a quick feasible plan and use its value for the big-M values and as the
        warm start; a ``(plan, value)`` pair: use that; ``False``/None: the safe horizon only.
    symmetry
        Add the ``sym_`` rows for interchangeable agents.
    paper_form
        Only the paper's model: (a)-(e), the path rows and the ``o_`` rows (without which a
        circular wait through zero-length arcs would pass); no valid inequalities (``v_``),
        no ``sym_`` rows, no heuristic upper bound (``upper_bound`` and ``symmetry`` ignored).
    objective_constant
        Put the objective's constant (csum: the sum of the ready times) into the model as the
        fixed variable ``ready_sum``, so that a solver reading an exported file reports matap's
        value (LP and MPS files drop a constant term). For cmax the constant is the lower bound
        of ``C`` (the largest ready time), which files keep.

    Every optimal plan of the instance is a solution of the model (the windows only exclude
    plans worse than the upper bound).
    """
    check_objective(objective)
    if paper_form:
        upper_bound, symmetry = False, False
    td = C.TimeData.of(inst)
    T, A = inst.n_tasks, inst.n_agents
    arcs = C.arc_structure(inst)
    ub_plan, ub = None, None
    if upper_bound is True:
        ub_plan, ub, _ = C.upper_bound_plan(inst, objective)
    elif isinstance(upper_bound, tuple):
        ub_plan, ub = upper_bound
    es = C.earliest_starts(inst, arcs, td)
    if not np.isfinite(es).all():
        v = int(np.argmin(np.isfinite(es)))
        raise InfeasibleInstance(f"no agent path can reach task {inst.task_ids[v]!r}")
    q = C.tails(inst, td, arcs)
    zcap = C.completion_caps(inst, objective, td, es, q, ub)
    prob = pulp.LpProblem(_nm(name or inst.name or "matap"), pulp.LpMinimize)
    tname = [_nm(t) for t in inst.task_ids]
    aname = [_nm(a) for a in inst.agent_ids]
    sname = [_nm(s) for s in inst.skills]
    used: set[str] = set()

    def uniq(n: str) -> str:
        base, k = n, 1
        while n in used:
            n = f"{base}_{k}"
            k += 1
        used.add(n)
        return n

    def node(u: int) -> str:
        return "start" if u == START else "stop" if u == STOP else tname[u]

    y = [_var(prob, uniq(f"y_{tname[v]}"), float(es[v]), float(zcap[v] - td.duration[v]))
         for v in range(T)]
    z = [_var(prob, uniq(f"z_{tname[v]}"), float(es[v] + td.duration[v]), float(zcap[v]))
         for v in range(T)]
    x: list[dict[tuple[int, int], pulp.LpVariable]] = []
    for a in range(A):
        xa: dict[tuple[int, int], pulp.LpVariable] = {}
        pairs = ([(START, v) for v in arcs.first[a]] + arcs.arcs[a]
                 + [(u, STOP) for u in arcs.last[a]])
        for u, v in pairs:
            xa[(u, v)] = _var(prob, uniq(f"x_{aname[a]}_{node(u)}_{node(v)}"), 0, 1, "Binary")
        x.append(xa)
    const = td.const(objective)
    if objective == "cmax":
        cm = _var(prob, uniq("C"), max(const, float((es + td.duration).max(initial=0.0))))
        prob += cm
        for v in range(T):
            prob += cm >= z[v], uniq(f"cmax_{tname[v]}")
    elif objective_constant:
        prob += pulp.lpSum(z) + _var(prob, uniq("ready_sum"), const, const)
    else:
        prob += pulp.lpSum(z) + const
    # (a)
    for v in range(T):
        prob += z[v] == y[v] + float(td.duration[v]), uniq(f"a_{tname[v]}")
    # paths (x in X)
    for a in range(A):
        xa = x[a]
        if not xa:
            continue
        prob += pulp.lpSum(xa[(START, v)] for v in arcs.first[a]) == 1, uniq(f"p_{aname[a]}_start")
        for v in arcs.tasks[a].tolist():
            inn = [var for (u, w), var in xa.items() if w == v]
            out = [var for (u, w), var in xa.items() if u == v]
            prob += pulp.lpSum(inn) == pulp.lpSum(out), uniq(f"p_{aname[a]}_{tname[v]}")
    # (c)
    into: dict[tuple[int, int], list] = {}
    for a in range(A):
        s = int(inst.agent_skill[a])
        for (_u, v), var in x[a].items():
            if v >= 0:
                into.setdefault((s, v), []).append(var)
    for v in range(T):
        for s in inst.task_skills[v].tolist():
            prob += pulp.lpSum(into.get((s, v), [])) == 1, uniq(f"c_{tname[v]}_{sname[s]}")
    # (d)
    for s in range(inst.n_skills):
        for u in np.flatnonzero(inst.succ[s] >= 0).tolist():
            v = int(inst.succ[s, u])
            terms = [x[a][(u, v)] for a in inst.agents_of_skill[s].tolist() if (u, v) in x[a]]
            prob += pulp.lpSum(terms) == 1, uniq(f"d_{sname[s]}_{tname[u]}_{tname[v]}")
    # (e)
    for a in np.flatnonzero(inst.next_task >= 0).tolist():
        v = int(inst.next_task[a])
        prob += x[a][(START, v)] == 1, uniq(f"e_{aname[a]}_{tname[v]}")
    # (b): group agents of one skill that share their transfer times
    groups: dict[tuple[int, bytes], list[int]] = {}
    for a in range(A):
        groups.setdefault((int(inst.agent_skill[a]), td.trans[a].tobytes()), []).append(a)
    per_skill = {}
    for s, _ in groups:
        per_skill[s] = per_skill.get(s, 0) + 1
    n_big_m = 0
    n_order = 0
    zero_arcs: dict[tuple[int, int, int], list] = {}
    for (s, _), ags in groups.items():
        who = sname[s] if per_skill[s] == 1 else aname[ags[0]]
        arcset: dict[tuple[int, int], list] = {}
        for a in ags:
            for (u, v), var in x[a].items():
                if u >= 0 and v >= 0:
                    arcset.setdefault((u, v), []).append(var)
        for (u, v), vars_ in arcset.items():
            d = float(td.trans[ags[0]][u, v])
            big_m = float(zcap[u] + d - es[v])
            length = float(td.duration[u]) + d
            if length <= 1e-5 * max(1.0, big_m):
                zero_arcs.setdefault((s, u, v), []).extend(vars_)
            if big_m <= 1e-9:
                continue  # always satisfied
            n_big_m += 1
            prob += (y[v] >= z[u] + d - big_m * (1 - pulp.lpSum(vars_)),
                     uniq(f"b_{who}_{tname[u]}_{tname[v]}"))
    for a in range(A):
        for v in arcs.first[a]:
            if v < 0:
                continue
            r = float(td.ready[a] + td.init[a, v])
            big_m = r - float(es[v])
            if big_m <= 1e-9:
                continue
            n_big_m += 1
            prob += (y[v] >= r - big_m * (1 - x[a][(START, v)]),
                     uniq(f"b_{aname[a]}_start_{tname[v]}"))
    # no circular wait through zero-length arcs
    if zero_arcs:
        o = [_var(prob, uniq(f"o_{tname[v]}"), 0, max(T - 1, 0)) for v in range(T)]
        for (s, u, v), vars_ in zero_arcs.items():
            n_order += 1
            prob += (o[v] >= o[u] + 1 - T * (1 - pulp.lpSum(vars_)),
                     uniq(f"o_{sname[s]}_{tname[u]}_{tname[v]}"))
    # valid inequalities: the work of each skill (see _common.SkillLoad)
    n_valid = 0
    for ld in [] if paper_form else C.skill_loads(inst, arcs, td, es):
        if objective == "csum":
            lb = ld.csum_bound()
            if lb > float((es[ld.tasks] + td.duration[ld.tasks]).sum()) + 1e-9:
                prob += (pulp.lpSum(z[v] for v in ld.tasks.tolist()) >= lb,
                         uniq(f"v_{sname[ld.skill]}_csum"))
                n_valid += 1
        else:
            lb = ld.cmax_bound()
            if lb > cm.lowBound + 1e-9:
                cm.lowBound = lb
                n_valid += 1
    if objective == "cmax" and not paper_form:  # each agent works its path from its ready time
        for a in range(A):
            terms = []
            for (u, v), var in x[a].items():
                if v >= 0:
                    d = float(td.init[a, v]) if u == START else float(td.trans[a][u, v])
                    if d + float(td.duration[v]):
                        terms.append((d + float(td.duration[v])) * var)
            if terms:
                prob += cm >= float(td.ready[a]) + pulp.lpSum(terms), uniq(f"v_{aname[a]}_load")
                n_valid += 1
    # symmetry between interchangeable agents: first tasks in index order (idle = T)
    n_sym = 0
    if symmetry:
        for grp in C.twin_classes(inst):
            for a, b in zip(grp, grp[1:], strict=False):

                def first_index(k: int):
                    return pulp.lpSum((v if v >= 0 else T) * x[k][(START, v)]
                                      for v in arcs.first[k])

                prob += first_index(a) <= first_index(b), uniq(f"sym_{aname[a]}_{aname[b]}")
                n_sym += 1
    m = MipModel(prob, x, objective, const, ub_plan, ub,
                 {"big_m_rows": n_big_m, "order_rows": n_order, "symmetry_rows": n_sym,
                  "valid_rows": n_valid, "paper_form": paper_form,
                  "arcs": int(sum(len(xa) for xa in x)), "upper_bound": ub})
    if ub_plan is not None:
        _set_start(m, inst, C.canonical_plan(inst, ub_plan) if symmetry else ub_plan, td)
    return m


def _set_start(m: MipModel, inst: Instance, plan: Plan, td: C.TimeData) -> None:
    """Give every arc variable the initial value of ``plan`` (the warm start)."""
    used = set()
    for a, seq in enumerate(plan.sequences):
        s = [START] + seq.tolist() + [STOP]
        used.update((a, u, v) for u, v in zip(s, s[1:], strict=False))
    for a, xa in enumerate(m.x):
        for (u, v), var in xa.items():
            var.setInitialValue(1 if (a, u, v) in used else 0)


def read_plan(m: MipModel, inst: Instance) -> Plan | None:
    """The plan encoded by the arc values (arcs with value > 0.5), None if they form none."""
    nxt: list[dict[int, int]] = []
    for xa in m.x:
        mp: dict[int, int] = {}
        for (u, v), var in xa.items():
            val = var.value()
            if val is not None and val > 0.5:
                mp[u] = v
        nxt.append(mp)
    return C.plan_from_successors(inst, nxt)


def export_lp(inst: Instance, objective: str, path: str, **kw: Any) -> MipModel:
    """Write the model to ``path`` (``.lp`` or ``.mps``) with the readable names."""
    m = build(inst, objective, **kw)
    if str(path).endswith(".mps"):
        m.prob.writeMPS(path)
    else:
        m.prob.writeLP(path)
    return m


_CBC_OBJ = re.compile(r"^Objective value:\s*([-+0-9.eE]+)", re.M)
_CBC_LB = re.compile(r"^Lower bound:\s*([-+0-9.eE]+)", re.M)
_CBC_RESULT = re.compile(r"^Result - (.*)$", re.M)


def _cbc_bound(log: str) -> tuple[float | None, float | None, str]:
    """(proven lower bound, incumbent objective, result line) from a CBC log (objectives as
    CBC sees them, without the model's constant)."""
    res = _CBC_RESULT.findall(log)
    result = res[-1].strip() if res else ""
    ob = _CBC_OBJ.findall(log)
    obj = float(ob[-1]) if ob else None
    lb = _CBC_LB.findall(log)
    if lb:
        return float(lb[-1]), obj, result
    if result.startswith("Optimal") and obj is not None:
        return obj, obj, result
    return None, obj, result


def _solve(inst: Instance, objective: str, solver: str, *, time_limit: float | None,
           seed: int, threads: int | None = None, msg: bool = False, precheck: bool = True,
           symmetry: bool = True, hint: str | Plan | None = None, **_: Any) -> Result:
    check_objective(objective)
    method = "mip" if solver == "cbc" else "mip-highs"
    t0 = time.perf_counter()
    triv = C.trivial_result(method, inst, objective, t0)
    if triv is not None:
        return triv
    ub: tuple[Plan, float] | bool = False
    if precheck or hint is not None:
        try:
            plan0, val0, _ = C.start_plan(inst, objective, hint,
                                          time_limit=C.hint_time(time_limit), seed=seed)
            ub = (plan0, val0)
        except InfeasibleInstance:
            return C.infeasible_result(method, objective, t0, source="completability search")
    try:
        m = build(inst, objective, upper_bound=ub, symmetry=symmetry)
    except InfeasibleInstance as e:
        return C.infeasible_result(method, objective, t0, source=f"model structure: {e}")
    remaining = None
    if time_limit is not None:
        # the limit covers the whole call (matap.methods); the solver gets what is left of it
        remaining = max(MIN_SOLVER_TIME, time_limit - (time.perf_counter() - t0))
    bound: float | None = None
    extra: dict[str, Any] = dict(m.info)
    if solver == "cbc":
        # the bundled CBC can segfault given a warm start (-mips) with a short -sec: no warm
        # start under WARM_START_MIN_TIME, and a crashed run is retried once without it
        warm = m.ub_plan is not None and (remaining is None or remaining >= WARM_START_MIN_TIME)
        log, crash = None, None
        for attempt in range(2):
            left = remaining
            if time_limit is not None:
                left = max(MIN_SOLVER_TIME, time_limit - (time.perf_counter() - t0))
            try:
                log = _run_cbc(m, left, seed, threads, warm)
                break
            except pulp.PulpSolverError as e:
                crash = e
                warm = False
                extra["cbc_crashes"] = attempt + 1
        if log is None:
            raise RuntimeError(f"CBC failed twice on this model ({str(crash).splitlines()[0]})")
        extra["warm_start"] = warm
        bound, solver_obj, result_line = _cbc_bound(log)
        extra["cbc_result"] = result_line
    else:
        from matap.interrupts import highs_solver

        sol = highs_solver(msg=msg, timeLimit=remaining, threads=threads, gapRel=0.0,
                           gapAbs=1e-7, random_seed=int(seed))  # Ctrl-C: stops at once
        started = _highs_warm_start(sol, m)
        with C.quiet_stdout(not msg):
            m.prob.solve(sol)
        extra["warm_start"] = any(started)
        h = m.prob.solverModel
        solver_obj = None
        try:
            info = h.getInfo()
            db = float(info.mip_dual_bound)
            if np.isfinite(db):
                bound = db
            ob = float(h.getObjectiveValue())
            solver_obj = ob if np.isfinite(ob) else None
        except Exception:  # noqa: BLE001 - bound is optional information
            bound = None
    status_code, sol_status = m.prob.status, m.prob.sol_status
    if bound is not None:
        # the solvers do not see the objective's constant (sum of ready times): add it back
        offset = m.const if m.objective == "csum" else 0.0
        if solver_obj is not None and sol_status in (pulp.LpSolutionOptimal,
                                                     pulp.LpSolutionIntegerFeasible):
            offset = float(pulp.value(m.prob.objective)) - solver_obj
        bound += offset
    plan = None
    if sol_status in (pulp.LpSolutionOptimal, pulp.LpSolutionIntegerFeasible):
        plan = read_plan(m, inst)
    elapsed = time.perf_counter() - t0
    value = None
    if plan is not None:
        sch = evaluate(inst, plan)
        if not sch.feasible:  # tolerance trouble: fall back to the warm-start plan
            extra["read_error"] = sch.reason
            plan = None
        else:
            value = float(sch.objective(objective))
    if m.ub_plan is not None and m.ub_value is not None and (
            value is None or m.ub_value < value - 1e-9 * max(1.0, abs(value))):
        # never worse than the start: a time-limited incumbent (HiGHS, CBC without its warm
        # start) can be worse than the plan the model was built from, and a model that the
        # solver calls infeasible still has that plan
        plan, value = m.ub_plan, float(m.ub_value)
        extra["plan_from"] = "start"
    if sol_status == pulp.LpSolutionInfeasible or status_code == pulp.LpStatusInfeasible:
        if m.ub_plan is None:
            return C.infeasible_result(method, objective, t0, **extra)
        # the model cannot be infeasible when a plan is known: report what we have
        extra["solver_said"] = "infeasible"
    if sol_status == pulp.LpSolutionOptimal and value is not None:
        model_obj = pulp.value(m.prob.objective)
        bound = float(model_obj) if bound is None else min(float(bound), float(model_obj))
    if bound is not None and value is not None:
        bound = min(bound, value)
    if value is None:
        status = "unknown"
    elif sol_status == pulp.LpSolutionOptimal and bound is not None and C.close(value, bound):
        status = "optimal"
    elif bound is not None and C.close(value, bound, 1e-9):
        status = "optimal"
    else:
        status = "feasible"
    extra["pulp_status"] = pulp.LpStatus.get(status_code, str(status_code))
    extra["sol_status"] = int(sol_status)
    return Result(method, objective, plan, value, bound, status, elapsed, extra)


WARM_START_MIN_TIME = 5.0
"""Seconds of solver time below which CBC gets no warm start (see :func:`_solve`)."""


def _highs_warm_start(sol: pulp.LpSolver, m: MipModel) -> list[bool]:
    """Make ``sol`` (a PuLP HiGHS solver) pass the arcs' initial values (the warm start set by
    :func:`_set_start`) to HiGHS as its first solution: PuLP's HiGHS interface ignores initial
    values, so they are given with ``Highs.setSolution`` (a sparse start; HiGHS completes the
    continuous variables) once the model is built. Returns a list that holds True after the
    solve when HiGHS accepted the start."""
    started: list[bool] = []
    build_model = sol.buildSolverModel

    def build_and_start(lp: pulp.LpProblem) -> None:
        build_model(lp)
        given = [var for xa in m.x for var in xa.values() if var.varValue is not None]
        if not given:
            return
        idx = np.array([var.index for var in given], dtype=np.int32)
        val = np.array([float(var.varValue) for var in given], dtype=np.float64)
        try:
            st = lp.solverModel.setSolution(len(given), idx, val)
        except (TypeError, AttributeError):  # a highspy without the sparse form: no start
            return
        import highspy

        started.append(st != highspy.HighsStatus.kError)

    sol.buildSolverModel = build_and_start
    return started


def _run_cbc(m: MipModel, time_limit: float | None, seed: int, threads: int | None,
             warm: bool) -> str:
    """One CBC run of ``m`` (the solution is read into ``m.prob``); returns CBC's log.

    Raises ``pulp.PulpSolverError`` when CBC dies (a crash, no solution file).
    """
    with tempfile.TemporaryDirectory() as tmp:
        log_path = os.path.join(tmp, "cbc.log")
        opts = [f"randomSeed {seed + 1}", "randomCbcSeed", str(seed + 1)]
        sol = cbc_solver(msg=False, timeLimit=time_limit, logPath=log_path, warmStart=warm,
                         threads=threads, gapRel=0.0, gapAbs=1e-7, options=opts[:1])
        try:
            m.prob.solve(sol)
        except KeyboardInterrupt:  # Ctrl-C to this process only: CBC must not run on alone
            from matap.interrupts import kill_tree

            kill_tree(os.getpid(), include_self=False)
            raise
        try:
            with open(log_path) as f:
                return f.read()
        except OSError:
            return ""


def solve_cbc(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
              threads: int | None = None, msg: bool = False, precheck: bool = True,
              symmetry: bool = True, hint: str | Plan | None = None) -> Result:
    """Solve with CBC (bundled with PuLP). Options: ``threads``, ``precheck`` (default True:
    run the exact completability test and a quick heuristic first), ``symmetry``, ``hint``
    (the warm start: a registered method's name or a plan, as for ``cpsat``)."""
    return _solve(inst, objective, "cbc", time_limit=time_limit, seed=seed, threads=threads,
                  msg=msg, precheck=precheck, symmetry=symmetry, hint=hint)


def solve_highs(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
                threads: int | None = None, msg: bool = False, precheck: bool = True,
                symmetry: bool = True, hint: str | Plan | None = None) -> Result:
    """Solve with HiGHS (highspy through PuLP); same options as :func:`solve_cbc`."""
    return _solve(inst, objective, "highs", time_limit=time_limit, seed=seed, threads=threads,
                  msg=msg, precheck=precheck, symmetry=symmetry, hint=hint)
