"""``matap bench table2``: the paper's Table 2, regret of planning once and of re-planning.

Grid (paper section 5.4): data-center instances of 40/60/80/100 tickets (8/8/3/2 agents), both
objectives, low and high variance (docs/datacenter.md), planning once and re-planning at
thresholds of 20/15/10/7.5 minutes; per cell the mean regret against looking into the future
(the same method on the true times) and the mean number of re-plans, beside the paper's figures
(its learned policy; shared/seed/matap-datacenter-paper.txt, Table 2).

Methods: ``--methods M1,M2`` runs each listed method for every objective; by default each
objective gets its best dispatching rule (LPT for C_max, SPT for C_sum; the report checks which
rule is best on the estimates) and the shipped learned policy ``policy``
(:data:`matap.bench.presets.POLICIES`, when torch is installed). The
policies' hindsight solves run batched over the instances (``bench/batched.py``), and each
group's plan at time 0 is solved once for all thresholds; the re-plans within one simulation
depend on its execution and run one after the other.
Beside the paper's hindsight, ``best.csv`` holds the best plan known on the true times
(:func:`best_known_value`), the reference of the ``vs best known`` rows. One true-time draw
per (instance, variance), shared by all methods, objectives and thresholds (paired
comparison), seeded by the instance name and ``--seed``.

Output (``--out``, default ``reports/table2``): ``results.csv`` with one row per (instance,
method, objective, variance, threshold), committed as groups finish; a rerun with the same
arguments skips every row already there (so ``--methods policy`` later adds the policy's rows
to the same table), and refuses rows made with another ``--seed`` (their ``truth_seed``);
``--redo M1,M2`` drops the stored rows of those methods first;
``best.csv`` (per seed), ``rules.csv`` (the rule check), ``report.md``, ``regret.png``. The
three tables are :class:`~matap.bench.store.ResultStore` tables: the folder is locked while a
run writes, a torn row of a killed run is dropped and computed again.
"""

from __future__ import annotations

import math
import os
import time
import zlib
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from matap.errors import MatapInputError

TICKETS = (40, 60, 80, 100)
VARIANCES = ("low", "high")
THRESHOLDS: tuple[float | None, ...] = (None, 20.0, 15.0, 10.0, 7.5)
OBJECTIVES = ("cmax", "csum")
DEFAULT_METHODS = {"cmax": "lpt", "csum": "spt"}
COUNT = 128
SEED0 = 30_000

COLUMNS = ["instance", "tickets", "n_tasks", "method", "objective", "variance", "threshold",
           "realized", "hindsight", "regret", "replans", "replans_arrival", "diverted",
           "planned", "solve_calls", "time_s", "truth_seed", "error", "best_known"]
BEST_ITERATIONS = 100  # ls iterations on the true times: the best plan we know (best_known)

# The paper's Table 2 (learned policy): (objective, tickets, variance) -> five
# (regret %, re-plans) pairs: planning once, then thresholds 20, 15, 10, 7.5 min.
PAPER_TABLE2: dict[tuple[str, int, str], tuple[tuple[float, int], ...]] = {
    ("cmax", 40, "low"): ((6.99, 0), (4.71, 1), (3.22, 3), (2.09, 7), (1.28, 13)),
    ("cmax", 60, "low"): ((7.13, 0), (4.65, 2), (3.46, 4), (1.26, 11), (0.73, 19)),
    ("cmax", 80, "low"): ((7.11, 0), (4.82, 3), (3.36, 6), (1.38, 15), (1.01, 25)),
    ("cmax", 100, "low"): ((7.05, 0), (4.19, 4), (2.81, 7), (1.38, 19), (0.76, 31)),
    ("cmax", 40, "high"): ((14.72, 0), (5.73, 5), (3.29, 11), (1.95, 20), (1.68, 27)),
    ("cmax", 60, "high"): ((15.80, 0), (5.48, 8), (3.38, 16), (1.57, 30), (1.24, 42)),
    ("cmax", 80, "high"): ((15.57, 0), (4.94, 12), (2.40, 22), (1.83, 40), (0.95, 55)),
    ("cmax", 100, "high"): ((15.22, 0), (4.88, 15), (2.35, 26), (1.03, 49), (0.35, 68)),
    ("csum", 40, "low"): ((5.16, 0), (3.78, 1), (3.16, 3), (1.98, 7), (1.16, 12)),
    ("csum", 60, "low"): ((5.95, 0), (3.96, 2), (3.55, 4), (2.04, 11), (1.17, 18)),
    ("csum", 80, "low"): ((6.34, 0), (4.55, 3), (3.52, 5), (1.97, 15), (1.29, 25)),
    ("csum", 100, "low"): ((6.68, 0), (4.63, 4), (3.89, 7), (2.24, 19), (1.32, 31)),
    ("csum", 40, "high"): ((12.64, 0), (6.46, 6), (4.38, 10), (2.22, 19), (1.66, 28)),
    ("csum", 60, "high"): ((14.41, 0), (7.07, 8), (5.25, 16), (3.00, 30), (2.56, 41)),
    ("csum", 80, "high"): ((15.34, 0), (7.28, 12), (4.77, 21), (2.95, 38), (2.42, 55)),
    ("csum", 100, "high"): ((16.79, 0), (7.82, 15), (4.45, 33), (3.17, 48), (3.02, 69)),
}


def threshold_label(t: float | None) -> str:
    """``once`` for planning once, else the threshold as written (``20``, ``7.5``)."""
    return "once" if t is None else f"{t:g}"


def truth_seed(instance: str, seed: int) -> int:
    """Seed of the true-time draw of ``instance`` (same for every method and objective)."""
    return zlib.crc32(f"{instance}:{seed}".encode()) & 0x7FFFFFFF


def instance_sets(count: int = COUNT):
    """The preset's instance sets, one per ticket count (seeds ``SEED0 + 1000 * tickets + k``)."""
    from .presets import PAPER_AGENTS, InstanceSet

    return [InstanceSet(f"t2-{n}t", n, PAPER_AGENTS, count, SEED0 + 1000 * n) for n in TICKETS]


@dataclass(frozen=True)
class Group:
    """The rows of one (instance, method, objective, variance), all thresholds still to do."""

    instance: str
    path: str
    method: str
    objective: str
    variance: str
    thresholds: tuple[float | None, ...]
    seed: int
    time_limit: float | None
    hindsight: float | None = None  # from a row already done (resume) or a batched solve
    best_known: float | None = None  # ls on the true times (best.csv), shared by all methods


def run_group(g: Group) -> list[dict[str, Any]]:
    """Draw the true times once, compute hindsight once, simulate every threshold of ``g``."""
    from matap import methods
    from matap.instance import Instance
    from matap.simulate import objective_of, simulate
    from matap.uncertainty import realize

    est = Instance.load(g.path)
    ts = truth_seed(g.instance, g.seed)
    base = {"instance": g.instance, "tickets": len({t for t in est.tickets if t is not None}),
            "n_tasks": est.n_tasks, "method": g.method, "objective": g.objective,
            "variance": g.variance, "truth_seed": ts,
            "best_known": "" if g.best_known is None else g.best_known}
    rows: list[dict[str, Any]] = []
    try:
        true = realize(est, g.variance, ts)
        solver, future = methods.replanning_solvers(g.method, est, time_limit=g.time_limit,
                                                    seed=g.seed)
        solver = _memo(solver)  # the plan at time 0 is the same for every threshold
        h = g.hindsight
        if h is None:
            from matap.plan import evaluate

            h = objective_of(true, evaluate(true, future(true, g.objective)).end, g.objective)
    except Exception as e:  # recorded, not raised: one failure must not stop the sweep
        return [{**base, "threshold": threshold_label(t), "error": _last_line(e)}
                for t in g.thresholds]
    for t in g.thresholds:
        t0 = time.perf_counter()
        try:
            r = simulate(est, true, solver, g.objective, threshold=t, hindsight=h)
        except Exception as e:
            rows.append({**base, "threshold": threshold_label(t), "hindsight": h,
                         "time_s": round(time.perf_counter() - t0, 4), "error": _last_line(e)})
            continue
        s = r.summary()
        rows.append({**base, "threshold": threshold_label(t), "realized": s["realized"],
                     "hindsight": s["hindsight"], "regret": s["regret"], "replans": s["replans"],
                     "replans_arrival": s["replans_arrival"], "diverted": s["diverted"],
                     "planned": s["planned"], "solve_calls": s["solve_calls"],
                     "time_s": round(time.perf_counter() - t0, 4), "error": ""})
    return rows


def _digest(inst) -> str:
    """A content hash of an instance (what a deterministic solver's plan depends on)."""
    import hashlib

    h = hashlib.sha1()
    for a in (inst.duration, inst.ready, inst.next_task, inst.required, inst.transfer,
              inst.transfer_index, inst.initial_transfer, inst.succ, inst.pred,
              inst.agent_skill):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _memo(solver):
    """``solver`` remembering its plans by instance content (every method here is seeded, so
    the same instance gives the same plan): simulations of one group at different thresholds
    share the plan at time 0 instead of solving it again."""
    cache: dict[tuple[str, str], Any] = {}

    def solve(inst, objective):
        k = (_digest(inst), str(objective))
        if k not in cache:
            cache[k] = solver(inst, objective)
        return cache[k]

    solve.__name__ = getattr(solver, "__name__", "solver")
    return solve


def best_known_value(path: str, objective: str, variance: str, seed: int) -> float:
    """The best plan we know on the true times of one (instance, variance): ``ls`` for
    :data:`BEST_ITERATIONS` iterations (from the best of the rules and ``greedy``; iteration
    mode is deterministic for a seed, unlike a time budget) on the true instance."""
    from matap import methods
    from matap.instance import Instance
    from matap.uncertainty import realize

    est = Instance.load(path)
    true = realize(est, variance, truth_seed(_name_of(path), seed))
    return float(methods.solve("ls", true, objective, iterations=BEST_ITERATIONS,
                               seed=seed).value)


def _name_of(path: str) -> str:
    from .runner import instance_key

    return instance_key(path)


def _batched_hindsight(groups: list[Group]) -> list[Group]:
    """For methods with a batch solve (``bench/batched.py``: the learned policy), the hindsight
    solves (the method on the true times) of all groups in one batched call per (method,
    objective); the groups get their hindsight value."""
    from dataclasses import replace

    from matap import methods
    from matap.instance import Instance
    from matap.plan import evaluate
    from matap.simulate import objective_of
    from matap.uncertainty import realize

    from .batched import batch_function

    todo: dict[tuple, list[int]] = defaultdict(list)
    for i, g in enumerate(groups):
        if g.hindsight is None and batch_function(g.method) is not None:
            todo[(g.method, g.objective, g.seed, g.time_limit)].append(i)
    out = list(groups)
    for (method, obj, seed, tl), idx in todo.items():
        trues = []
        for i in idx:
            g = groups[i]
            trues.append(realize(Instance.load(g.path), g.variance, truth_seed(g.instance, seed)))
        methods.check_options(method, {})
        res = batch_function(method)(trues, obj, time_limit=tl, seed=seed)
        for i, true, r in zip(idx, trues, res, strict=True):
            if r.plan is not None:
                h = objective_of(true, evaluate(true, r.plan).end, obj)
                out[i] = replace(groups[i], hindsight=h)
    return out


def _last_line(e: BaseException) -> str:
    import traceback

    return traceback.format_exception_only(type(e), e)[-1].strip().replace("\n", " ")[:300]


def _key(r: dict[str, Any]) -> tuple[str, str, str, str, str]:
    return (str(r["instance"]), str(r["method"]), str(r["objective"]), str(r["variance"]),
            str(r["threshold"]))


KEY = ("instance", "method", "objective", "variance", "threshold")
"""The key columns of ``results.csv``."""


def _complete(r: dict[str, str]) -> bool:
    """A stored row that counts: it has a time, or the error that ended its group."""
    return r.get("time_s", "") != "" or bool(r.get("error"))


def _text(r: dict[str, Any]) -> dict[str, str]:
    """A row's cells as text (``str`` of the values, as the table has always been written)."""
    return {k: "" if v is None else str(v) for k, v in r.items()}


def _execute(groups: list[Group], workers: int) -> Iterator[list[dict[str, Any]]]:
    if workers <= 1:
        for g in groups:
            yield run_group(g)
        return
    from matap.pool import pool_map

    yield from pool_map(run_group, [(g,) for g in groups], workers)


def _methods(args) -> dict[str, list[str]]:
    objectives = OBJECTIVES if args.objective is None else (args.objective,)
    if args.methods:
        from .suite import _methods as method_list

        return {o: method_list(args.methods) for o in objectives}
    from .presets import POLICIES

    return {o: [DEFAULT_METHODS[o], *(POLICIES if _policy_available() else [])]
            for o in objectives}


def _policy_available() -> bool:
    """The learned policy (torch installed): run by default beside the rules."""
    from .presets import _policy_available as available

    return available()


def run(args: Any) -> int:
    """Entry point of ``matap bench table2`` (flags of matap/commands/bench.py)."""
    from matap.mdp import check_objective

    if args.objective is not None:
        check_objective(args.objective)
    if getattr(args, "scheduler", None):
        raise MatapInputError("--scheduler: not supported by the table2 preset (use --workers)")
    if args.time_limit is not None and not args.time_limit > 0:
        raise MatapInputError(f"--time-limit: must be > 0, got {args.time_limit}")
    if args.workers is not None and args.workers < 1:
        raise MatapInputError(f"--workers: must be >= 1, got {args.workers}")
    if args.limit_instances is not None and args.limit_instances < 1:
        raise MatapInputError(f"--limit-instances: must be >= 1, got {args.limit_instances}")
    methods = _methods(args)
    redo = frozenset(_redo(args))
    out = Path(args.out or "reports/table2")
    out.mkdir(parents=True, exist_ok=True)
    from .header import command_line

    command = getattr(args, "command_line", None) or command_line()  # exactly what ran

    # instances: {set label: {instance name: path}}
    from .runner import instance_key

    sets: dict[str, dict[str, Path]] = {}
    if args.instances:
        d = Path(args.instances)
        if not d.is_dir():
            raise MatapInputError(f"--instances: {str(d)!r} is not a folder")
        files = sorted([*d.glob("*.json"), *d.glob("*.json.gz")])
        if not files:
            raise MatapInputError(f"--instances: no .json instance files in {str(d)!r}")
        if args.limit_instances:
            files = files[: args.limit_instances]
        sets[f"instances of {d}"] = {instance_key(p): p for p in files}
    else:
        cache = Path(args.instance_cache)
        for s in instance_sets():
            sets[f"{s.tickets} tickets"] = {instance_key(p): p
                                           for p in s.generate(cache, args.limit_instances)}

    from .store import ResultStore

    def dropped(r: dict) -> bool:
        return r["method"] in redo and (args.objective is None
                                        or r["objective"] == args.objective)

    with ResultStore(out, COLUMNS, KEY, valid=_complete, drop=dropped) as results:
        return _run_rows(args, out, sets, methods, command, results)


def _redo(args: Any) -> list[str]:
    """``--redo M1,M2``: the methods whose stored rows (every instance, variance and threshold;
    every objective, or only that of ``--objective``) are dropped before the run, so the run
    computes them again where it runs them and the report no longer shows them where it does
    not (e.g. a renamed method)."""
    from .suite import name_list

    text = getattr(args, "redo", None)
    return [] if text is None else name_list(text, "--redo")


def _run_rows(args: Any, out: Path, sets: dict[str, dict[str, Path]],
              methods: dict[str, list[str]], command: str, results: Any) -> int:
    """The rows of :func:`run` not yet in ``results`` (a locked ResultStore), then the report."""
    results.refuse_other_settings(
        ((k, {"truth_seed": truth_seed(k[0], args.seed)}) for k in results.rows
         if k[0] in {n for files in sets.values() for n in files}),
        hint="rerun with the --seed it was made with, or choose another --out")
    groups: list[Group] = []
    total = 0
    for files in sets.values():
        for name, path in files.items():
            for obj, ms in methods.items():
                for m in ms:
                    for var in VARIANCES:
                        todo, h = [], None
                        for t in THRESHOLDS:
                            total += 1
                            r = results.get((name, m, obj, var, threshold_label(t)))
                            if r is None:
                                todo.append(t)
                            elif r.get("hindsight") and not r.get("error"):
                                h = float(r["hindsight"])
                        if todo:
                            groups.append(Group(name, str(path), m, obj, var, tuple(todo),
                                                args.seed, args.time_limit, h))
    workers = args.workers or min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    # the best plan known on the true times, per (instance, objective, variance) of this run
    best = _best_known(out / "best.csv", sets, methods, args.seed, workers,
                       not args.no_progress)
    groups = [replace(g, best_known=best.get((g.instance, g.objective, g.variance)))
              for g in groups]
    groups = _batched_hindsight(groups)
    bar = _bar(total, total - sum(len(g.thresholds) for g in groups), not args.no_progress)
    try:
        for rows in _execute(groups, workers):
            for r in rows:
                results.add(_text(r))
            bar.update(len(rows))
            bar.set_postfix_str(f"{rows[0]['method']} {rows[0]['instance']}", refresh=False)
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    # the report covers every method run on these instances so far (a later `--methods policy`
    # run adds its tables beside the rules')
    names = {n for files in sets.values() for n in files}
    labels = {threshold_label(t) for t in THRESHOLDS}
    rows = [r for k, r in results.rows.items()
            if k[0] in names and k[3] in VARIANCES and k[4] in labels]
    rows = [{**r, "best_known": best.get((r["instance"], r["objective"], r["variance"]), "")}
            for r in rows]
    rules = rule_check(sets, out / "rules.csv")
    path = write_report(out, sets, rows, rules, command=command, wall_s=wall,
                        workers=workers, limit=args.limit_instances)
    print(f"wrote {path} ({len(rows)} rows)")
    return 0


def _best_known(path: Path, sets: dict[str, dict[str, Path]], methods: dict[str, list[str]],
                seed: int, workers: int, progress: bool) -> dict[tuple[str, str, str], float]:
    """``best.csv``: :func:`best_known_value` of every (instance, objective, variance) of the
    run, computed where missing (rows appended as they finish, so a rerun resumes)."""
    from .store import ResultStore

    with ResultStore(path.parent, ["instance", "objective", "variance", "seed", "best_known"],
                     ("instance", "objective", "variance", "seed"), name=path.name,
                     valid=lambda r: r["best_known"] != "") as store:
        have = {(r["instance"], r["objective"], r["variance"]): float(r["best_known"])
                for r in store.rows.values() if r["seed"] == str(seed)}
        todo = [(name, str(p), obj, var) for files in sets.values() for name, p in files.items()
                for obj in methods for var in VARIANCES if (name, obj, var) not in have]
        from matap.pool import pool_map

        from .runner import _bar as bar_of

        bar = bar_of(len(todo), 0, "best known", progress)
        args = [(p, obj, var, seed) for _, p, obj, var in todo]
        it = (zip(todo, map(lambda a: best_known_value(*a), args), strict=True) if workers <= 1
              else _ordered(pool_map(_best_job, [(k, a) for k, a in zip(todo, args, strict=True)],
                                     workers)))
        for (name, _, obj, var), v in it:
            have[(name, obj, var)] = v
            store.add(_text({"instance": name, "objective": obj, "variance": var, "seed": seed,
                             "best_known": v}))
            bar.update(1)
        bar.close()
    return have


def _best_job(key: tuple, args: tuple) -> tuple[tuple, float]:
    return key, best_known_value(*args)


def _ordered(it):
    yield from it


def _bar(total: int, initial: int, enabled: bool):
    from .runner import _bar as bar

    return bar(total, initial, "table2", enabled)


# ---------------------------------------------------------------------------- rule check
def rule_check(sets: dict[str, dict[str, Path]], path: Path) -> list[dict[str, Any]]:
    """FCFS, SPT and LPT on the estimates of every instance, both objectives (``rules.csv``,
    a ResultStore table: rows of other instances stay); reused from ``path`` where present."""
    from matap import methods as registry
    from matap.instance import Instance

    from .store import ResultStore

    rows = []
    with ResultStore(path.parent, ["set", "instance", "method", "objective", "value"],
                     ("instance", "method", "objective"), name=path.name,
                     valid=lambda r: r["value"] != "") as store:
        for label, files in sets.items():
            for name, p in files.items():
                inst = None
                for obj in OBJECTIVES:
                    for m in ("fcfs", "spt", "lpt"):
                        r = store.get((name, m, obj))
                        if r is None:
                            inst = inst or Instance.load(p)
                            r = store.add(_text({"set": label, "instance": name, "method": m,
                                                 "objective": obj,
                                                 "value": registry.solve(m, inst, obj).value}))
                        rows.append({**r, "set": label})
    return rows


# ---------------------------------------------------------------------------- report
def _f(x: Any) -> float | None:
    if x is None or x == "":
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def summarize(rows: Sequence[dict[str, Any]]) -> dict[tuple, dict[str, float]]:
    """Mean regret (%) and mean re-plans per (method, objective, tickets, variance, threshold)
    over the rows without error; ``n`` counts them, ``failed`` the rows with an error."""
    acc: dict[tuple, dict[str, list]] = defaultdict(lambda: {"regret": [], "replans": [],
                                                             "failed": [], "regret_best": []})
    best: dict[tuple, float] = {}  # min of best_known and every method's hindsight
    for r in rows:
        k = (r["instance"], r["objective"], r["variance"])
        for v in (_f(r.get("best_known")), _f(r.get("hindsight"))):
            if v is not None and not r.get("error"):
                best[k] = min(best.get(k, v), v)
    for r in rows:
        k = (r["method"], r["objective"], int(r["tickets"]) if r.get("tickets") else 0,
             r["variance"], str(r["threshold"]))
        if r.get("error") or _f(r.get("regret")) is None:
            acc[k]["failed"].append(1)
            continue
        acc[k]["regret"].append(_f(r["regret"]))
        acc[k]["replans"].append(_f(r["replans"]))
        b = best.get((r["instance"], r["objective"], r["variance"]))
        if _f(r.get("best_known")) is not None and b and _f(r.get("realized")) is not None:
            acc[k]["regret_best"].append(100 * (_f(r["realized"]) - b) / b)
    return {k: {"n": len(v["regret"]), "failed": len(v["failed"]),
                "regret": float(np.mean(v["regret"])) if v["regret"] else float("nan"),
                "replans": float(np.mean(v["replans"])) if v["replans"] else float("nan"),
                "n_best": len(v["regret_best"]),
                "regret_best": (float(np.mean(v["regret_best"])) if v["regret_best"]
                                else float("nan"))}
            for k, v in acc.items()}


def _cell_best(s: dict[str, float] | None) -> str:
    if s is None or not s.get("n_best"):
        return "-"
    return f"{s['regret_best']:.2f}%"


def _cell(s: dict[str, float] | None) -> str:
    if s is None or not s["n"]:
        return "-"
    return f"{s['regret']:.2f}% ({s['replans']:.0f})"


def write_report(out: Path, sets: dict[str, dict[str, Path]], rows: list[dict[str, Any]],
                 rules: list[dict[str, Any]], *, command: str, wall_s: float = 0.0,
                 workers: int = 1, limit: int | None = None) -> Path:
    """``report.md`` (and ``regret.png``) from the rows of ``results.csv``."""
    summ = summarize(rows)
    labels = [threshold_label(t) for t in THRESHOLDS]
    heads = ["once" if t == "once" else f"{t} min" for t in labels]
    n_inst = {label: len(files) for label, files in sets.items()}
    from .header import command_log, report_header

    lines = report_header("matap bench: table2", command, commands=command_log(out, command))
    counts = ", ".join(f"{k}: {v}" for k, v in n_inst.items())
    lines += [
        "The paper's Table 2 (section 5.4): mean regret of executing a plan under uncertainty, "
        "against looking into the future (the same method given the true times), planning "
        "once and re-planning when a completion deviates from the plan by more than the "
        "threshold; in brackets the mean number of re-plans (rounded). Regret = 100 (realized "
        "- hindsight) / hindsight per instance, then averaged. True times: one draw per "
        "(instance, variance) by `matap.uncertainty.realize` (docs/datacenter.md), "
        "shared by every method, objective and threshold. Re-planning model and the fate of "
        "moving agents: docs/replanning.md.",
        "",
        "Two hindsights. The paper's (row `ours`): the same method on the true times; a "
        "heuristic's hindsight can be beaten by executing its own plan, so this regret can be "
        "negative. Row `ours vs best known`: against the best plan we know on the true times, "
        f"the smaller of `ls` ({BEST_ITERATIONS} iterations) on the true instance (`best.csv`) "
        "and every "
        "method's hindsight in this table (the same reference for every method).",
        "",
        f"Instances: {counts} (data-center generator, 8/8/3/2 agents)"
        + (f"; capped at {limit} per set by `--limit-instances` (the paper uses 128)."
           if limit else "."),
        "The paper's figures are those of its learned policy; ours are the methods named in "
        "each table (by default the best dispatching rule per objective and the shipped "
        "policy `policy`, greedy non-delay decoding).",
        "",
    ]
    for (method, obj) in sorted({(k[0], k[1]) for k in summ}, key=lambda x: (x[1], x[0])):
        lines += [f"## {'C_max' if obj == 'cmax' else 'C_sum'}, method `{method}`", ""]
        lines.append("| tickets | | n | " + " | ".join(f"low: {h}" for h in heads) + " | "
                     + " | ".join(f"high: {h}" for h in heads) + " |")
        lines.append("| --- | --- | --- |" + " --- |" * (2 * len(heads)))
        for tickets in sorted({k[2] for k in summ if k[0] == method and k[1] == obj}):
            cells = [summ.get((method, obj, tickets, v, t)) for v in VARIANCES for t in labels]
            n = min((c["n"] for c in cells if c), default=0)
            failed = sum(c["failed"] for c in cells if c)
            lines.append(f"| {tickets} | ours | {n}" + (f" ({failed} failed)" if failed else "")
                         + " | " + " | ".join(_cell(c) for c in cells) + " |")
            nb = min((c.get("n_best", 0) for c in cells if c), default=0)
            if nb:
                lines.append(f"| {tickets} | ours vs best known | {nb} | "
                             + " | ".join(_cell_best(c) for c in cells) + " |")
            paper = [PAPER_TABLE2.get((obj, tickets, v)) for v in VARIANCES]
            if all(paper):
                pc = [f"{r:.2f}% ({k})" for p in paper for r, k in p]
                lines.append(f"| {tickets} | paper | 128 | " + " | ".join(pc) + " |")
        lines.append("")
    # trend check, as in the paper: regret falls and re-plans rise with a lower threshold
    lines += ["## Trend", ""]
    for (method, obj, tickets, var) in sorted({k[:4] for k in summ}):
        seq = [summ.get((method, obj, tickets, var, t)) for t in labels]
        if not all(s and s["n"] for s in seq):
            continue
        reg = [s["regret"] for s in seq]
        rep = [s["replans"] for s in seq]
        falls = all(b <= a + 1e-9 for a, b in zip(reg, reg[1:], strict=False))
        rises = all(b >= a - 1e-9 for a, b in zip(rep, rep[1:], strict=False))
        lines.append(f"- `{method}` {obj}, {tickets} tickets, {var} variance: regret "
                     + " -> ".join(f"{x:.2f}" for x in reg) + " %"
                     + (" (falls at every step)" if falls else " (not monotone)")
                     + "; re-plans " + " -> ".join(f"{x:.1f}" for x in rep)
                     + (" (rise)" if rises else " (not monotone)"))
    lines.append("")
    lines += _rules_section(rules)
    total_sim = sum(_f(r.get("time_s")) or 0.0 for r in rows)
    lines += ["## Time", "",
              f"Simulation time (sum over rows, hindsight solves not included): {total_sim:.0f} s;"
              f" this run's wall time: {wall_s:.0f} s with {workers} worker process(es) on the "
              "project's shared 2-core CPU (rows resumed from an earlier run cost nothing).", ""]
    chart = _chart(out, summ)
    if chart:
        lines += [f"![regret against threshold]({chart.name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _rules_section(rules: list[dict[str, Any]]) -> list[str]:
    """Which rule is best per objective on the estimates (mean change against FCFS, wins)."""
    by: dict[tuple[str, str, str], dict[str, float]] = defaultdict(dict)
    for r in rules:
        by[(r["set"], r["instance"], r["objective"])][r["method"]] = float(r["value"])
    out = ["## Which rule is best (deterministic, on the estimates)", "",
           "| instances | objective | SPT vs FCFS | LPT vs FCFS | best rule (instances won) |",
           "| --- | --- | --- | --- | --- |"]
    for label in sorted({k[0] for k in by}, key=lambda s: (len(s), s)):
        for obj in OBJECTIVES:
            vals = [v for k, v in by.items() if k[0] == label and k[2] == obj]
            if not vals:
                continue
            ch = {m: float(np.mean([100 * (v[m] - v["fcfs"]) / v["fcfs"] for v in vals]))
                  for m in ("spt", "lpt")}
            wins = {m: sum(v[m] <= min(v.values()) + 1e-9 for v in vals)
                    for m in ("fcfs", "spt", "lpt")}
            best = max(wins, key=lambda m: wins[m])
            out.append(f"| {label} | {obj} | {ch['spt']:+.2f}% | {ch['lpt']:+.2f}% | "
                       f"{best.upper()} ({wins[best]}/{len(vals)}) |")
    out.append("")
    return out


def _chart(out: Path, summ: dict[tuple, dict[str, float]]) -> Path | None:
    """Mean regret against threshold, one line per (method, objective, tickets, variance)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception:  # pragma: no cover - matplotlib is a dependency
        return None
    labels = [threshold_label(t) for t in THRESHOLDS]
    combos = sorted({(k[0], k[1]) for k in summ})
    if not combos:
        return None
    fig, axes = plt.subplots(1, len(combos), figsize=(5.5 * len(combos), 4), squeeze=False)
    for ax, (method, obj) in zip(axes[0], combos, strict=True):
        for (m, o, tickets, var) in sorted({k[:4] for k in summ}):
            if (m, o) != (method, obj):
                continue
            ys = [summ.get((m, o, tickets, var, t), {}).get("regret", float("nan"))
                  for t in labels]
            ax.plot(range(len(labels)), ys, marker="o",
                    linestyle="-" if var == "high" else "--", label=f"{tickets} t, {var}")
        ax.set_xticks(range(len(labels)), ["once"] + [f"{t} min" for t in labels[1:]])
        ax.set_title(f"{method}, {obj}")
        ax.set_ylabel("mean regret (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "regret.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
