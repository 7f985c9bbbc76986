"""The benchmark runner: (instance, method, objective) jobs -> ``results.csv`` and ``plans/``.

Contract (`matap bench` results.csv): one row per job with the columns ``instance, method, objective,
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

import time
import traceback
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path
from typing import Any

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.pool import pool_map

COLUMNS = ["instance", "method", "objective", "value", "bound", "status", "time_s",
           "n_tasks", "n_agents", "time_limit", "seed", "error", "options", "mode", "end"]
"""``options``: the method options (JSON); ``mode``: ``iterations`` or ``time`` (the budget the
method ran on); ``end``: ``ok``, the commit marker of a complete row (:mod:`matap.bench.store`)."""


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

    t0 = time.perf_counter()
    try:
        res = registry.solve(job.method, inst, job.objective, time_limit=job.time_limit,
                             seed=job.seed, **dict(job.options))
    except Exception as e:  # recorded, not raised: one failing method must not stop a sweep
        return error_row(job, inst, e, time.perf_counter() - t0), None
    return result_row(job, inst, res)


def _base_row(job: Job, inst: Instance) -> dict[str, Any]:
    return {
        "instance": job.instance, "method": job.method, "objective": job.objective,
        "value": "", "bound": "", "status": "unknown", "time_s": "",
        "n_tasks": inst.n_tasks, "n_agents": inst.n_agents,
        **settings_of(job), "mode": mode_of(job), "error": "",
    }


def error_row(job: Job, inst: Instance, e: BaseException, elapsed: float) -> dict[str, Any]:
    """The row of a job whose method raised ``e`` after ``elapsed`` seconds."""
    row = _base_row(job, inst)
    row["time_s"] = round(elapsed, 6)
    last = traceback.format_exception_only(type(e), e)[-1].strip()
    row["error"] = last.replace("\n", " ")[:300]
    return row


def result_row(job: Job, inst: Instance, res) -> tuple[dict[str, Any], dict | None]:
    """The row and plan document of a job from its (re-scored) :class:`matap.result.Result`."""
    row = _base_row(job, inst)
    row.update(
        value="" if res.value is None else res.value,
        bound="" if res.bound is None else res.bound,
        status=res.status,
        time_s=round(res.time_s, 6),
    )
    plan_doc = res.plan.to_dict(inst) if res.plan is not None else None
    return row, plan_doc


def _valid_row(row: dict[str, str]) -> bool:
    """A stored row is complete: a known status and a time (or an error)."""
    if row.get("status") not in ("optimal", "feasible", "infeasible", "unknown", "error"):
        return False
    try:
        float(row.get("time_s") or "nan")
    except ValueError:
        return False
    return row.get("time_s") not in (None, "") or bool(row.get("error"))


def read_results(path: Path) -> list[dict[str, str]]:
    """The complete rows of an existing ``results.csv`` (torn or damaged rows left out)."""
    if not Path(path).exists():
        return []
    from .store import parse_line

    lines = Path(path).read_text(encoding="utf-8", errors="replace").splitlines()
    header = (parse_line(lines[0]) if lines else None) or []
    rows = []
    for line in lines[1:]:
        fields = parse_line(line)
        if fields is None or len(fields) != len(header):
            continue
        r = dict(zip(header, fields, strict=True))
        if ("end" not in r or r["end"] == "ok") and _valid_row(r):
            rows.append(r)
    return rows


def settings_of(job: Job) -> dict[str, str]:
    """The settings a row stores (and a rerun must match): time limit, seed, method options."""
    return {"time_limit": "" if job.time_limit is None else _num(job.time_limit),
            "seed": str(job.seed), "options": _options_text(job.options)}


def mode_of(job: Job) -> str:
    """``iterations`` when the method runs on an iteration budget (reproducible), else ``time``."""
    return "iterations" if any(k == "iterations" for k, _ in job.options) else "time"


def _options_text(options: tuple[tuple[str, Any], ...]) -> str:
    import json

    return json.dumps(dict(sorted(options)), sort_keys=True) if options else ""


def _num(v: Any) -> str:
    return format(float(v), ".12g")


def _normal(name: str, v: Any) -> str:
    """One form for a stored setting and a new one (``10`` and ``10.0`` agree)."""
    if v in (None, ""):
        return ""
    if name == "time_limit":
        try:
            return _num(v)
        except (TypeError, ValueError):
            return str(v)
    if name == "options":
        return v if isinstance(v, str) else _options_text(tuple(v))
    return str(v)


@dataclass
class Runner:
    """Runs jobs into ``out`` (``results.csv``, ``plans/``), resuming what is done.

    The folder is locked while the runner is open (:mod:`matap.bench.store`: a second run into
    the same folder fails naming the pid); rows count only when complete; a stored row whose
    settings (time limit, seed, options) differ from the job's is refused, naming the
    difference and the ``--redo`` that recomputes it. Call :meth:`close` (or use ``with``) to
    release the lock.
    """

    out: Path
    workers: int = 1
    scheduler: Any = None
    progress: bool = True
    redo: frozenset[str] = frozenset()  # methods whose rows (and plans) are dropped, run again
    done: dict[tuple[str, str, str], dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from .store import ResultStore

        self.out = Path(self.out)
        self.store = ResultStore(self.out, COLUMNS, ("instance", "method", "objective"),
                                 valid=_valid_row,
                                 drop=lambda r: r["method"] in self.redo or not self._has_plan(r))
        try:
            (self.out / "plans").mkdir(exist_ok=True)
        except OSError as e:
            self.store.close()
            raise MatapInputError(f"cannot write {str(self.out / 'plans')!r}: "
                                  f"{e.strerror or e}") from None
        self.csv_path = self.store.path
        self.done = self.store.rows
        self._drop_redo_plans()

    def _drop_redo_plans(self) -> None:
        """Remove the plan files of the ``redo`` methods, whose rows the store dropped (a method
        that does not run again, e.g. a renamed one, leaves no orphan plans behind)."""
        for m in self.redo:
            for obj in ("cmax", "csum"):
                for path in (self.out / "plans").glob(f"*.{m}.{obj}.json"):
                    path.unlink(missing_ok=True)

    def plan_path(self, row: dict[str, Any]) -> Path:
        return self.out / "plans" / f"{row['instance']}.{row['method']}.{row['objective']}.json"

    def _has_plan(self, row: dict[str, str]) -> bool:
        """False for a row whose plan file is there but cannot be read (damaged: the job runs
        again). A missing plan keeps its row (plans may be left out, e.g. of git)."""
        path = self.plan_path(row)
        if row.get("value", "") == "" or not path.exists():
            return True
        from matap.jsonio import read_json

        try:
            read_json(path)
        except MatapInputError:
            return False
        return True

    def close(self) -> None:
        """Release the output folder's lock."""
        self.store.close()

    def __enter__(self) -> Runner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _append(self, row: dict[str, Any], plan: dict | None) -> None:
        if plan is not None:  # the plan first: the row is the commit point of the job
            from matap.jsonio import write_json

            write_json(plan, self.plan_path(row))
        self.store.add(row)

    def check_settings(self, jobs: Iterable[Job]) -> None:
        """Refuse stored rows made with other settings than ``jobs`` (one line naming the
        first difference and the ``--redo`` that would recompute them)."""
        from .store import ResultStore

        bad: dict[str, str] = {}
        for j in jobs:
            row = self.done.get(j.key)
            if row is None or j.method in bad:
                continue
            diff = ResultStore.mismatch(row, settings_of(j), _normal)
            if diff is not None:
                bad[j.method] = f"{j.instance} {j.method} {j.objective}: {diff}"
        if bad:
            first = next(iter(bad.values()))
            raise MatapInputError(
                f"results.csv in {str(self.out)!r} holds rows made with other settings ({first}); "
                f"rerun with --redo {','.join(bad)} to recompute them, or choose another --out")

    def run(self, jobs: Iterable[Job], instances: dict[str, Instance],
            desc: str = "bench") -> list[dict[str, str]]:
        """Run the jobs not yet in ``results.csv``; returns the rows of all ``jobs``.

        An interrupt (``KeyboardInterrupt``) or a kill stores no row for the jobs in flight.
        """
        jobs = list(jobs)
        missing = sorted({j.instance for j in jobs} - set(instances))
        if missing:
            raise MatapInputError(f"instances: no instance named {missing[0]!r}")
        self.check_settings(jobs)
        todo = [j for j in jobs if j.key not in self.done]
        bar = _bar(len(jobs), len(jobs) - len(todo), desc, self.progress)
        from .batched import run_batched, split_batched

        groups, todo = split_batched(todo)  # jobs of methods with a batch solve go together
        try:
            for row, plan in chain(run_batched(groups, instances), self._execute(todo, instances)):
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


def _dask_execute(scheduler: Any, todo: list[Job], instances: dict[str, Instance]):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise MatapInputError(
            "--scheduler: Dask distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, str) and not scheduler.startswith(("tcp://", "tls://", "inproc://",
                                                                "ws://", "wss://", "ucx://")):
        raise MatapInputError(f"--scheduler: expected an address like tcp://host:8786, "
                              f"got {scheduler!r}")
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout="10s") if own else scheduler
    except (OSError, ValueError, TypeError) as e:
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
