"""The benchmark runner: (instance, method, objective) jobs -> ``results.csv`` and ``plans/``.

Contract (shared/spec/cli.md): one row per job with the columns ``instance, method, objective,
value, bound, status, time_s`` (extra columns follow them), every scored plan under
``plans/INSTANCE.METHOD.OBJECTIVE.json``. Rows are appended and flushed as jobs finish, so a
killed run loses at most the jobs in flight, and a rerun with the same arguments skips every job
already in ``results.csv``.

Jobs go to a pluggable executor: a local process pool (``workers`` processes; 1 runs in this
process), or a Dask distributed scheduler (``scheduler="tcp://host:8786"``, or a
``distributed.Client``). Instances travel with the job (no shared file system needed); plans
come back with the result and are written here.
"""

from __future__ import annotations

import csv
import os
import time
import traceback
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matap.errors import MatapInputError
from matap.instance import Instance

COLUMNS = ["instance", "method", "objective", "value", "bound", "status", "time_s",
           "n_tasks", "n_agents", "time_limit", "seed", "error"]


@dataclass(frozen=True)
class Job:
    """One method run: ``instance`` is the instance's name (file name without ``.json``)."""

    instance: str
    method: str
    objective: str
    time_limit: float | None = None
    seed: int = 0
    options: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.instance, self.method, self.objective)


def instance_key(path: str | Path) -> str:
    """INSTANCE of the contract: the file name without ``.json`` (or ``.json.gz``)."""
    name = Path(path).name
    for suffix in (".json.gz", ".json"):
        if name.endswith(suffix):
            return name[: -len(suffix)]
    return name


def run_job(job: Job, inst: Instance) -> tuple[dict[str, Any], dict | None]:
    """Run one job (in a worker); returns its results row and its plan document (or None).

    A method that fails is recorded as status ``unknown`` with the error's last line.
    """
    from matap import methods as registry

    row: dict[str, Any] = {
        "instance": job.instance, "method": job.method, "objective": job.objective,
        "value": "", "bound": "", "status": "unknown", "time_s": "",
        "n_tasks": inst.n_tasks, "n_agents": inst.n_agents,
        "time_limit": "" if job.time_limit is None else job.time_limit, "seed": job.seed,
        "error": "",
    }
    t0 = time.perf_counter()
    try:
        res = registry.solve(job.method, inst, job.objective, time_limit=job.time_limit,
                             seed=job.seed, **dict(job.options))
    except Exception as e:  # recorded, not raised: one failing method must not stop a sweep
        row["time_s"] = round(time.perf_counter() - t0, 6)
        last = traceback.format_exception_only(type(e), e)[-1].strip()
        row["error"] = last.replace("\n", " ")[:300]
        return row, None
    row.update(
        value="" if res.value is None else res.value,
        bound="" if res.bound is None else res.bound,
        status=res.status,
        time_s=round(res.time_s, 6),
    )
    plan_doc = res.plan.to_dict(inst) if res.plan is not None else None
    return row, plan_doc


def read_results(path: Path) -> list[dict[str, str]]:
    """Rows of an existing ``results.csv`` (a truncated last line is dropped)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return [r for r in rows if r.get("time_s") not in (None, "") or r.get("error")]


@dataclass
class Runner:
    """Runs jobs into ``out`` (``results.csv``, ``plans/``), resuming what is done."""

    out: Path
    workers: int = 1
    scheduler: Any = None
    progress: bool = True
    redo: frozenset[str] = frozenset()  # methods whose rows are dropped and computed again
    done: dict[tuple[str, str, str], dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "plans").mkdir(exist_ok=True)
        self.csv_path = self.out / "results.csv"
        rows = read_results(self.csv_path)
        kept = [r for r in rows if r["method"] not in self.redo]
        self.done = {(r["instance"], r["method"], r["objective"]): r for r in kept}
        if rows or not self.csv_path.exists() or len(kept) < len(rows):
            self._rewrite(kept)  # drops a torn last line of an interrupted run

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        tmp = self.csv_path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow(r)
        tmp.replace(self.csv_path)

    def _append(self, row: dict[str, Any], plan: dict | None) -> None:
        if plan is not None:
            from matap.jsonio import write_json

            write_json(plan, self.out / "plans" / f"{row['instance']}.{row['method']}."
                                                   f"{row['objective']}.json")
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore").writerow(row)
            f.flush()
            os.fsync(f.fileno())
        self.done[(row["instance"], row["method"], row["objective"])] = {
            k: str(v) for k, v in row.items()
        }

    def run(self, jobs: Iterable[Job], instances: dict[str, Instance],
            desc: str = "bench") -> list[dict[str, str]]:
        """Run the jobs not yet in ``results.csv``; returns the rows of all ``jobs``."""
        jobs = list(jobs)
        missing = sorted({j.instance for j in jobs} - set(instances))
        if missing:
            raise MatapInputError(f"instances: no instance named {missing[0]!r}")
        todo = [j for j in jobs if j.key not in self.done]
        bar = _bar(len(jobs), len(jobs) - len(todo), desc, self.progress)
        try:
            for row, plan in self._execute(todo, instances):
                self._append(row, plan)
                bar.update(1)
                bar.set_postfix_str(f"{row['method']} {row['instance']}", refresh=False)
        finally:
            bar.close()
        return [self.done[j.key] for j in jobs if j.key in self.done]

    def _execute(self, todo: list[Job], instances: dict[str, Instance]) -> Iterator[tuple]:
        if not todo:
            return
        if self.scheduler is not None:
            yield from _dask_execute(self.scheduler, todo, instances)
        elif self.workers <= 1:
            for job in todo:
                yield run_job(job, instances[job.instance])
        else:
            yield from pool_map(run_job, [(j, instances[j.instance]) for j in todo], self.workers)


def pool_map(fn, arg_tuples: list[tuple], workers: int) -> Iterator:
    """``fn(*args)`` for each tuple in a process pool, results in completion order, with at most
    2 jobs per worker queued (so an interrupt loses little)."""
    with ProcessPoolExecutor(max_workers=workers) as pool:
        it = iter(arg_tuples)
        pending = set()
        for args in it:
            pending.add(pool.submit(fn, *args))
            if len(pending) >= 2 * workers:
                break
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()
                nxt = next(it, None)
                if nxt is not None:
                    pending.add(pool.submit(fn, *nxt))


def _dask_execute(scheduler: Any, todo: list[Job], instances: dict[str, Instance]):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise MatapInputError(
            "--scheduler: Dask distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler) if own else scheduler
    except OSError as e:
        raise MatapInputError(f"--scheduler: cannot reach {scheduler!r} ({e})") from None
    try:
        scattered = {name: client.scatter(instances[name], broadcast=False)
                     for name in sorted({j.instance for j in todo})}
        futs = [client.submit(run_job, j, scattered[j.instance], pure=False) for j in todo]
        for fut in as_completed(futs):
            yield fut.result()
    finally:
        if own:
            client.close()


class _NoBar:
    def update(self, n: int) -> None: ...
    def set_postfix_str(self, s: str, refresh: bool = True) -> None: ...
    def close(self) -> None: ...


def _bar(total: int, initial: int, desc: str, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="job", dynamic_ncols=True,
                disable=None)
