"""matap-lib: the versioned benchmark library with best-known solutions and bounds.

Layout (``benchmarks/matap-lib/<version>/`` at the repository root; ``README.md`` there)::

    <set>/instances/NAME.json.gz      matap-instance/1 (gzip: read transparently by every tool)
    <set>/plans/NAME.OBJECTIVE.json   matap-plan/1, the best plan known for that objective
    <set>/bks.csv                     instance,objective,value,bound,status,method,time_s,date

``value`` is the evaluator's objective of the stored plan, ``bound`` the best proven lower bound
(an exact model's proven bound or a combinatorial bound of :mod:`matap.formulations.bounds`),
``status`` ``proven`` when they meet, else ``open``; ``method``/``time_s`` found the value.

``matap bench bks [--instances DIR] [--methods M,..] [--objective O] [--time-limit S]``
(:func:`run`) first checks every row (the plan exists, is feasible, and scores the claimed value;
the bound does not exceed it): a row that fails is named and the command stops with exit 2,
changing nothing. It then runs the methods and accepts a new value only when the evaluator
confirms it is lower, and a new bound only from a method that reports a proven bound, and writes
``reports/bks/`` (``results.csv``: the latest run of each method per instance and objective, a
:class:`~matap.bench.store.ResultStore` table committed run by run, the folder locked while a
command writes; ``report.md``: per set and method the mean gap to the best known, and the mean
gap of the best known to the best bound).

``python -m matap.bench.bks build`` generates a library version from :func:`library_sets`.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.plan import Plan, evaluate

if TYPE_CHECKING:
    from .store import ResultStore

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "benchmarks" / "matap-lib"
VERSION = "v1"
COLUMNS = ["instance", "objective", "value", "bound", "status", "method", "time_s", "date"]
OBJECTIVES = ("cmax", "csum")
DEFAULT_METHODS = ("fcfs", "spt", "lpt", "greedy", "ls", "lns", "cpsat")
REL_TOL = 1e-6  # a stored value must match its plan's score to this relative tolerance


@dataclass(frozen=True)
class SetSpec:
    """One set of the library: instances ``(tickets, seed)`` with one agent configuration."""

    name: str
    agents: tuple[tuple[str, int], ...]
    members: tuple[tuple[int, int], ...]  # (tickets, seed)


def _ag(dr: int, hw: int, wr: int, ws: int) -> tuple[tuple[str, int], ...]:
    return (("DR", dr), ("HW", hw), ("WR", wr), ("WS", ws))


TABLE1 = ((40, (8, 8, 3, 2)), (20, (8, 8, 3, 2)), (60, (8, 8, 3, 2)), (80, (8, 8, 3, 2)),
          (100, (8, 8, 3, 2)), (200, (8, 8, 3, 2)), (40, (10, 10, 3, 2)), (40, (6, 6, 2, 2)),
          (40, (4, 4, 2, 1)))


def library_sets() -> list[SetSpec]:
    """The sets of v1: ``small`` (4-7 tickets) and ``medium`` (8-12 tickets), 2/2/1/1 agents,
    two seeds per size; the nine Table-1 configurations (same seeds as the ``table1`` bench
    preset: 20000 + 1000 tickets + sum of the agents, 8 instances each)."""
    small = SetSpec("small", _ag(2, 2, 1, 1), tuple((n, s) for n in range(4, 8) for s in (0, 1)))
    medium = SetSpec("medium", _ag(2, 2, 1, 1), tuple((n, s) for n in range(8, 13) for s in (0, 1)))
    out = [small, medium]
    for tickets, ag in TABLE1:
        seed0 = 20_000 + 1000 * tickets + sum(ag)
        out.append(SetSpec(f"t1-{tickets}t-{'x'.join(map(str, ag))}", _ag(*ag),
                           tuple((tickets, seed0 + k) for k in range(8))))
    return out


# ---------------------------------------------------------------------- bks rows
@dataclass(frozen=True)
class Row:
    instance: str
    objective: str
    value: float
    bound: float | None
    status: str
    method: str
    time_s: float
    date: str
    line: int = 0  # line in bks.csv (0: not read from a file)


def _num(x: float | None) -> str:
    if x is None:
        return ""
    return f"{x:.10g}"


def read_bks(path: Path) -> list[Row]:
    """The rows of a ``bks.csv`` (empty list when the file does not exist).

    Raises :class:`MatapInputError` naming the line of a malformed row.
    """
    if not path.exists():
        return []
    rows = []
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        if rd.fieldnames != COLUMNS:
            raise MatapInputError(f"{path}: header must be {','.join(COLUMNS)}, got {rd.fieldnames}")
        for k, r in enumerate(rd, start=2):
            try:
                b = r["bound"].strip()
                row = Row(r["instance"], r["objective"], float(r["value"]),
                          float(b) if b else None, r["status"], r["method"], float(r["time_s"] or 0),
                          r["date"], k)
            except (TypeError, ValueError) as e:
                raise MatapInputError(f"{path}:{k}: malformed row ({e})") from None
            if row.objective not in OBJECTIVES or row.status not in ("proven", "open"):
                raise MatapInputError(f"{path}:{k}: objective must be cmax|csum and status "
                                      f"proven|open, got {row.objective!r}, {row.status!r}")
            rows.append(row)
    return rows


def write_bks(path: Path, rows: Iterable[Row]) -> None:
    """Write the rows sorted by instance and objective (atomically)."""
    rows = sorted(rows, key=lambda r: (r.instance, r.objective))
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([r.instance, r.objective, _num(r.value), _num(r.bound), r.status, r.method,
                        f"{r.time_s:.3f}", r.date])
    os.replace(tmp, path)


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= REL_TOL * max(1.0, abs(a), abs(b))


def status_of(value: float, bound: float | None) -> str:
    return "proven" if bound is not None and _close(value, bound) else "open"


def instance_path(set_dir: Path, name: str) -> Path:
    return set_dir / "instances" / f"{name}.json.gz"


def plan_path(set_dir: Path, name: str, objective: str) -> Path:
    return set_dir / "plans" / f"{name}.{objective}.json"


def instance_names(set_dir: Path) -> list[str]:
    d = set_dir / "instances"
    if not d.is_dir():
        raise MatapInputError(f"{set_dir}: not a matap-lib set (no instances/ folder)")
    return sorted(p.name[: -len(".json.gz")] for p in d.glob("*.json.gz"))


def verify_row(set_dir: Path, row: Row, inst: Instance | None = None) -> Instance:
    """Check one row against its stored plan; returns the instance.

    Raises
    ------
    MatapInputError
        Naming ``bks.csv:LINE`` and the row: no instance or plan file, an infeasible plan, a
        value the plan does not score, a bound above the value, a wrong status.
    """
    where = f"{set_dir / 'bks.csv'}:{row.line} ({row.instance}, {row.objective})"
    ip = instance_path(set_dir, row.instance)
    if inst is None:
        if not ip.exists():
            raise MatapInputError(f"{where}: no instance file {ip}")
        inst = Instance.load(ip)
    pp = plan_path(set_dir, row.instance, row.objective)
    if not pp.exists():
        raise MatapInputError(f"{where}: no plan {pp} supports the value {row.value:g}")
    plan = Plan.load(pp, inst)
    sch = evaluate(inst, plan)
    if not sch.feasible:
        raise MatapInputError(f"{where}: the plan {pp.name} is infeasible ({sch.reason})")
    got = float(sch.objective(row.objective))
    if not _close(got, row.value):
        raise MatapInputError(f"{where}: value {row.value:g} claimed, its plan {pp.name} scores "
                              f"{got:g}; refused")
    if row.bound is not None and row.bound > row.value and not _close(row.bound, row.value):
        raise MatapInputError(f"{where}: bound {row.bound:g} above the value {row.value:g}; refused")
    if row.status != status_of(row.value, row.bound):
        raise MatapInputError(f"{where}: status {row.status!r} but value {row.value:g} and bound "
                              f"{_num(row.bound) or '-'}; refused")
    return inst


def verify_set(set_dir: Path) -> list[Row]:
    """Every row of the set checked (:func:`verify_row`); returns the rows."""
    rows = read_bks(set_dir / "bks.csv")
    seen = set()
    for r in rows:
        key = (r.instance, r.objective)
        if key in seen:
            raise MatapInputError(f"{set_dir / 'bks.csv'}:{r.line}: duplicate row {key}")
        seen.add(key)
        verify_row(set_dir, r)
    return rows


# ---------------------------------------------------------------------- improving
@dataclass
class Run:
    set: str
    instance: str
    method: str
    objective: str
    value: float | None
    bound: float | None
    status: str
    time_s: float


def _today() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d")


def improve_instance(set_dir: Path, name: str, objective: str, methods: Sequence[str],
                     time_limit: float | None, seed: int, rows: dict, runs: list[Run],
                     from_best: bool = False) -> None:
    """Run ``methods`` on one instance; update ``rows[(name, objective)]`` and the plan file
    when the evaluator confirms a lower value, and the bound when a method proves a higher
    one (or the combinatorial bound is higher). ``from_best``: a method that takes a ``hint``
    starts from the stored best plan."""
    from matap import methods as registry
    from matap.formulations import bounds
    from matap.jsonio import write_json

    inst = Instance.load(instance_path(set_dir, name))
    key = (name, objective)
    row: Row | None = rows.get(key)
    lb = float(bounds.lower_bound(inst, objective))
    if row is None or row.bound is None or lb > row.bound:
        if row is not None:
            b = min(lb, row.value)  # a bound above a confirmed value is rounding noise
            row = replace(row, bound=b, status=status_of(row.value, b))
    for m in methods:
        if row is not None and row.status == "proven":
            break
        opts = {}
        if from_best and row is not None and "hint" in registry.method(m).options:
            opts["hint"] = Plan.load(plan_path(set_dir, name, objective), inst)
        t0 = time.perf_counter()
        res = registry.solve(m, inst, objective, time_limit=time_limit, seed=seed, **opts)
        dt = time.perf_counter() - t0
        runs.append(Run(set_dir.name, name, m, objective, res.value, res.bound, res.status, dt))
        if res.plan is None:
            continue
        sch = evaluate(inst, res.plan)  # the single judge, again: nothing unconfirmed is kept
        if not sch.feasible:
            continue
        v = float(sch.objective(objective))
        bnd = row.bound if row is not None else lb
        if res.bound is not None and math.isfinite(res.bound) and res.status != "infeasible":
            nb = min(float(res.bound), v)
            if bnd is None or nb > bnd:
                bnd = nb
        if row is None or v < row.value and not _close(v, row.value):
            pp = plan_path(set_dir, name, objective)
            pp.parent.mkdir(parents=True, exist_ok=True)
            plan = Plan(res.plan.sequences, {"method": m, "objective": objective, "value": v,
                                             "seed": seed})
            write_json(plan.to_dict(inst), pp, indent=None)
            bnd = None if bnd is None else min(bnd, v)
            row = Row(name, objective, v, bnd, status_of(v, bnd), m, round(dt, 3), _today())
        elif bnd is not None and (row.bound is None or bnd > row.bound):
            bnd = min(bnd, row.value)
            row = replace(row, bound=bnd, status=status_of(row.value, bnd))
    if row is not None:
        rows[key] = row


def improve_set(set_dir: Path, methods: Sequence[str], objectives: Sequence[str],
                time_limit: float | None, seed: int = 0, limit: int | None = None,
                progress: bool = True, runs: list[Run] | None = None,
                store: ResultStore | None = None, from_best: bool = False) -> list[Run]:
    """Verify the set, then try to improve every (instance, objective); ``bks.csv`` is
    rewritten after each instance (an interrupted run keeps what it confirmed), and the
    instance's runs are committed to ``store`` (``results.csv``) when one is given."""
    rows = {(r.instance, r.objective): r for r in verify_set(set_dir)}
    names = instance_names(set_dir)[:limit] if limit else instance_names(set_dir)
    runs = [] if runs is None else runs
    jobs = [(n, o) for n in names for o in objectives]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), desc=f"bks {set_dir.name}", unit="row", dynamic_ncols=True,
                   file=sys.stderr)
    for n, o in jobs:
        done = len(runs)
        improve_instance(set_dir, n, o, methods, time_limit, seed, rows, runs, from_best)
        write_bks(set_dir / "bks.csv", rows.values())
        for r in runs[done:] if store is not None else ():
            store.add(run_row(r))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return runs


def set_dirs(path: Path) -> list[Path]:
    """One set folder, or every set folder of a library version."""
    if (path / "instances").is_dir():
        return [path]
    out = sorted(p for p in path.iterdir() if (p / "instances").is_dir()) if path.is_dir() else []
    if not out:
        raise MatapInputError(f"--instances: {path} is neither a matap-lib set nor a version folder")
    return out


# ---------------------------------------------------------------------- report
def _gap(v: float, ref: float) -> float:
    return 100.0 * (v - ref) / ref if ref else 0.0


RUN_COLUMNS = ["set", "instance", "method", "objective", "value", "bound", "status", "time_s"]


RUN_KEY = ("set", "instance", "method", "objective")


def run_row(r: Run) -> dict[str, str]:
    """A run as a row of ``results.csv``."""
    return {"set": r.set, "instance": r.instance, "method": r.method, "objective": r.objective,
            "value": _num(r.value), "bound": _num(r.bound), "status": r.status,
            "time_s": f"{r.time_s:.3f}"}


def stored_runs(store: ResultStore) -> list[Run]:
    """The runs of ``results.csv`` (the latest per set, instance, method and objective),
    sorted by set, instance, objective and method."""
    runs = [Run(r["set"], r["instance"], r["method"], r["objective"],
                float(r["value"]) if r["value"] else None,
                float(r["bound"]) if r["bound"] else None, r["status"], float(r["time_s"]))
            for r in store.rows.values()]
    return sorted(runs, key=lambda r: (r.set, r.instance, r.objective, r.method))


def open_runs(out: Path) -> ResultStore:
    """``out/results.csv`` as a locked ResultStore (``out`` is held until it is closed)."""
    from .store import ResultStore

    return ResultStore(out, RUN_COLUMNS, RUN_KEY,
                       valid=lambda r: r["time_s"] != "" and r["status"] != "")


def write_report(out: Path, dirs: Sequence[Path], runs: Sequence[Run], command: str) -> Path:
    """``report.md`` (gaps per set and method) of ``runs`` (:func:`stored_runs`: every run in
    ``results.csv``), under the commands that made them (``commands.txt``) and the machine."""
    from .header import machine_line

    out.mkdir(parents=True, exist_ok=True)
    log = out / "commands.txt"  # every command whose runs the tables show, in order
    cmds = log.read_text().splitlines() if log.exists() else []
    if command not in cmds:
        cmds.append(command)
        log.write_text("\n".join(cmds) + "\n")
    lines = ["# matap-lib: best known values and bounds", "",
             "Produced by (in this order, each on the sets it names; `results.csv` keeps the "
             "latest run of each method per instance and objective):", "",
             *[f"- `{c}`" for c in cmds], "", machine_line(), "",
             "Gap to best known = 100 (value - best known) / best known, mean over the set's "
             "instances where the method returned a plan; best known vs bound = 100 (best "
             "known - best bound) / best known. Times are wall-clock on a shared 2-core machine "
             "(pessimistic).", ""]
    rank = {m: k for k, m in enumerate(DEFAULT_METHODS)}
    methods = sorted(dict.fromkeys(r.method for r in runs), key=lambda m: (rank.get(m, 99), m))
    for obj in OBJECTIVES:
        table = []
        for d in dirs:
            rows = {r.instance: r for r in read_bks(d / "bks.csv") if r.objective == obj}
            if not rows:
                continue
            gaps_b = [100.0 * (r.value - r.bound) / r.value if r.bound is not None and r.value
                      else float("nan") for r in rows.values()]
            proven = sum(r.status == "proven" for r in rows.values())
            cells = [d.name, str(len(rows)), f"{proven}/{len(rows)}",
                     _fmt(sum(gaps_b) / len(gaps_b) if gaps_b else float("nan"))]
            for m in methods:
                g = [_gap(r.value, rows[r.instance].value) for r in runs
                     if r.set == d.name and r.method == m and r.objective == obj
                     and r.value is not None and r.instance in rows]
                cells.append(_fmt(sum(g) / len(g)) if g else "-")
            table.append(cells)
        if not table:
            continue
        lines += [f"## Objective `{obj}`", "",
                  "| set | instances | proven | best known vs bound, % | "
                  + " | ".join(f"{m} gap %" for m in methods) + " |",
                  "| --- | --- | --- | --- | " + " | ".join("---" for _ in methods) + " |"]
        lines += ["| " + " | ".join(c) + " |" for c in table]
        lines.append("")
    lines += ["Raw rows: `results.csv` (the runs of the commands above); the library itself: "
              "`benchmarks/matap-lib/v1/*/bks.csv`.", ""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p


def _fmt(x: float) -> str:
    return "-" if x != x else f"{abs(x) if abs(x) < 5e-3 else x:.2f}"


# ---------------------------------------------------------------------- commands
def run(args) -> int:
    """``matap bench bks``: verify the library, try to improve it, write the report."""
    from matap import methods as registry
    from matap.commands._common import positive_float

    positive_float("--time-limit", args.time_limit)
    path = Path(args.instances) if args.instances else LIB / VERSION
    dirs = set_dirs(path)
    methods = list(DEFAULT_METHODS) if args.methods is None else [
        m for m in args.methods.split(",") if m]  # --methods "": the bounds only
    for m in methods:
        if m not in registry.METHODS and m not in registry.ALIASES:
            raise MatapInputError(f"--methods: unknown method {m!r}")
    objectives = [args.objective] if args.objective else list(OBJECTIVES)
    for o in objectives:
        if o not in OBJECTIVES:
            raise MatapInputError(f"--objective: must be cmax or csum, got {o!r}")
    for d in dirs:  # refuse before running anything
        verify_set(d)
    out = Path(args.out) if args.out else ROOT / "reports" / "bks"
    cmd = "matap bench bks" + "".join(
        f" {k} {v if v != '' else chr(34) * 2}" for k, v in (
            ("--instances", args.instances), ("--methods", args.methods),
            ("--objective", args.objective), ("--time-limit", args.time_limit),
            ("--limit-instances", args.limit_instances),
            ("--seed", args.seed or None)) if v is not None) + (
        " --from-best" if getattr(args, "from_best", False) else "")
    # the report covers the whole library version the sets belong to (a run on one set keeps
    # the others' rows in the tables)
    shown = set_dirs(path.parent) if (path / "instances").is_dir() else dirs
    runs: list[Run] = []
    with open_runs(out) as store:
        for d in dirs:
            improve_set(d, methods, objectives, args.time_limit, seed=args.seed,
                        limit=args.limit_instances, progress=not args.no_progress, runs=runs,
                        store=store, from_best=getattr(args, "from_best", False))
        p = write_report(out, shown, stored_runs(store), cmd)
    print(f"bks: {len(runs)} runs over {len(dirs)} sets; report {p}")
    return 0


PROFILE = "paper"  # the generator profile of v1 (matap.datacenter.PROFILES), pinned


def build(version_dir: Path, sets: Sequence[SetSpec], progress: bool = True,
          profile_name: str = PROFILE) -> None:
    """Write the instances of ``sets`` with the generator profile ``profile_name`` (existing
    files are kept: a version is fixed once made)."""
    from matap.datacenter import generate_dict, profile
    from matap.jsonio import write_json

    params = profile(profile_name)
    for spec in sets:
        d = version_dir / spec.name / "instances"
        d.mkdir(parents=True, exist_ok=True)
        for tickets, seed in spec.members:
            doc = generate_dict(tickets, agents=dict(spec.agents), seed=seed, params=params)
            p = d / f"{doc['name']}.json.gz"
            if not p.exists():
                write_json(doc, p, indent=None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m matap.bench.bks", description=__doc__.split("\n")[0])
    ap.add_argument("action", choices=["build"], help="build: write the instances of a version")
    ap.add_argument("--version", default=VERSION)
    ap.add_argument("--sets", default=None, help="comma-separated set names (default: all)")
    a = ap.parse_args(argv)
    sets = library_sets()
    if a.sets:
        want = set(a.sets.split(","))
        sets = [s for s in sets if s.name in want]
    build(LIB / a.version, sets)
    return 0


if __name__ == "__main__":
    sys.exit(main())
