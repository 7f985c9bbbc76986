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

import math
import sys
import time
import traceback
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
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


REL_TOL = 1e-6
"""Relative tolerance (of ``max(1, |a|, |b|)``) within which a stored value agrees with its
re-scored plan, and an ``optimal`` row's bound with its value (the solvers call a value
optimal within 1e-6 of their bound)."""


def _number(text: str | None) -> float | None:
    """A stored number: None for an empty cell; raises ValueError unless finite."""
    if text in (None, ""):
        return None
    v = float(text)  # ValueError: not a number
    if not math.isfinite(v):
        raise ValueError(f"not a finite number: {text!r}")
    return v


def _close(a: float, b: float, tol: float = REL_TOL) -> bool:
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def row_problem(row: dict[str, str]) -> str | None:
    """Why a stored row cannot be trusted without its plan, or None when it can.

    A row is consistent when its status is known; its time parses (or it has an error); its
    ``value`` and ``bound`` are empty or finite numbers, the value >= 0 (every time of an
    instance is); a bound is not above the value (every objective is minimised) and equals it
    (within twice :data:`REL_TOL`) when the status is ``optimal``.
    """
    status = row.get("status")
    if status not in ("optimal", "feasible", "infeasible", "unknown", "error"):
        return f"status {status!r} is not a status"
    try:
        time_s = _number(row.get("time_s"))
        value = _number(row.get("value"))
        bound = _number(row.get("bound"))
    except ValueError as e:
        return str(e)
    if time_s is None and not row.get("error"):
        return "no time and no error"
    if value is None:
        return None
    if value < 0:
        return f"value {row['value']} is negative"
    if bound is not None and bound > value and not _close(bound, value):
        return f"bound {row['bound']} is above value {row['value']}"
    if status == "optimal" and bound is not None and not _close(bound, value, 2 * REL_TOL):
        return f"status optimal but bound {row['bound']} != value {row['value']}"
    return None


def _valid_row(row: dict[str, str]) -> bool:
    """A stored row is complete and consistent (:func:`row_problem`); else it is dropped and its
    job computed again."""
    return row_problem(row) is None


def plan_problem(row: dict[str, str], inst: Instance, path: Path) -> str | None:
    """Why the stored plan ``path`` does not back the stored ``row`` of instance ``inst``, or
    None when it does (or when the row has no value, or the plan file is missing: plans may be
    left out, e.g. of git, and such a row is kept as it is).

    The plan backs the row when the file reads as a ``matap-plan/1`` document of this instance
    (its ``instance`` name and its ``meta`` method and objective, where given, are the row's),
    the evaluator (:func:`matap.plan.evaluate`) finds it feasible, and its objective equals the
    row's value within :data:`REL_TOL`.
    """
    if row.get("value", "") == "" or not path.exists():
        return None
    from matap.jsonio import read_json
    from matap.plan import Plan, evaluate

    try:
        doc = read_json(path)
        if not isinstance(doc, dict):
            return "the plan file is not a JSON object"
        name = doc.get("instance")
        if name is not None and name != inst.name:
            return f"the plan is for instance {name!r}"
        meta = doc.get("meta") if isinstance(doc.get("meta"), dict) else {}
        for col in ("method", "objective"):
            if meta.get(col) is not None and str(meta[col]) != row[col]:
                return f"the plan's meta says {col} {meta[col]!r}"
        plan = Plan.from_dict(doc, inst)
        sch = evaluate(inst, plan)
    except Exception as e:  # noqa: BLE001 - a damaged plan is a reason to recompute, not a crash
        return f"the plan file cannot be read ({' '.join(str(e).split())[:200]})"
    if not sch.feasible:
        return f"the plan is infeasible ({sch.reason})"
    scored = float(sch.objective(row["objective"]))
    value = float(row["value"])
    if not _close(scored, value):
        return f"value {row['value']} but its plan scores {format(scored, '.12g')}"
    return None


def read_results(path: Path) -> list[dict[str, str]]:
    """The complete, consistent rows of an existing ``results.csv`` (torn, damaged or
    inconsistent rows left out; read as CSV, so quoted newlines are one row)."""
    from .store import read_table

    return [r for r in read_table(path) if _valid_row(r)]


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
    redo_objectives: tuple[str, ...] = ("cmax", "csum")  # ... of these objectives only
    done: dict[tuple[str, str, str], dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from .store import ResultStore

        self.out = Path(self.out)
        self.store = ResultStore(self.out, COLUMNS, ("instance", "method", "objective"),
                                 valid=_valid_row,
                                 drop=lambda r: (r["method"] in self.redo
                                                 and r["objective"] in self.redo_objectives)
                                 or not self._has_plan(r))
        try:
            (self.out / "plans").mkdir(exist_ok=True)
        except OSError as e:
            self.store.close()
            raise MatapInputError(f"cannot write {str(self.out / 'plans')!r}: "
                                  f"{e.strerror or e}") from None
        self.csv_path = self.store.path
        self.done = self.store.rows
        self._verified: set[tuple[str, str, str]] = set()
        self._drop_redo_plans()

    def _drop_redo_plans(self) -> None:
        """Remove the plan files of the ``redo`` methods, whose rows the store dropped (a method
        that does not run again, e.g. a renamed one, leaves no orphan plans behind)."""
        for m in self.redo:
            for obj in self.redo_objectives:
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

    def verify(self, jobs: Iterable[Job], instances: dict[str, Instance]) -> int:
        """Re-score the stored rows of ``jobs`` before they are reused; returns how many were
        dropped.

        A stored row with a value is kept only when its plan backs it (:func:`plan_problem`:
        the plan re-scored by the evaluator against ``instances[job.instance]`` gives the
        stored value, for this instance, method and objective); a row whose plan file is
        missing is kept (plans may be left out); rows without a value (``infeasible``,
        ``unknown``, failures) are kept as they are. Dropped rows leave ``results.csv`` at once
        (rewritten atomically), so their jobs run again; one warning line on stderr names the
        first of them. Each row is checked once per runner.
        """
        bad: dict[tuple[str, str, str], str] = {}
        for j in jobs:
            row = self.done.get(j.key)
            if row is None or j.key in self._verified or j.instance not in instances:
                continue
            why = plan_problem(row, instances[j.instance], self.plan_path(row))
            if why is None:
                self._verified.add(j.key)
            else:
                bad[j.key] = why
        if bad:
            self.store.discard(bad)
            (inst, m, o), why = next(iter(bad.items()))
            sys.stderr.write(f"matap bench: warning: {str(self.csv_path)!r}: {len(bad)} stored "
                             f"row(s) not backed by their plans are computed again (first: "
                             f"{inst!r} {m} {o}: {why})\n")
        return len(bad)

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
        """Run the jobs not yet in ``results.csv``; returns the rows of all ``jobs``, one per
        (instance, method, objective) (a job given twice runs once: its first mention counts).

        Stored rows are re-scored first (:meth:`verify`); those not backed by their plans run
        again. An interrupt (``KeyboardInterrupt``) or a kill stores no row for the jobs in flight.
        """
        first: dict[tuple[str, str, str], Job] = {}
        for j in jobs:
            first.setdefault(j.key, j)  # each (instance, method, objective) once
        jobs = list(first.values())
        missing = sorted({j.instance for j in jobs} - set(instances))
        if missing:
            raise MatapInputError(f"instances: no instance named {missing[0]!r}")
        self.verify(jobs, instances)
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


def connect_scheduler(scheduler: Any):
    """A Dask ``Client`` for ``scheduler`` (an address like ``tcp://host:8786``, or a Client,
    returned as it is); one line naming ``--scheduler`` when Dask is missing, the address is
    malformed or the scheduler cannot be reached (10 s)."""
    try:
        from distributed import Client
    except ImportError:
        raise MatapInputError(
            "--scheduler: Dask distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    if isinstance(scheduler, Client):
        return scheduler
    if isinstance(scheduler, str) and not scheduler.startswith(("tcp://", "tls://", "inproc://",
                                                                "ws://", "wss://", "ucx://")):
        raise MatapInputError(f"--scheduler: expected an address like tcp://host:8786, "
                              f"got {scheduler!r}")
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, ValueError, TypeError) as e:
        raise MatapInputError(f"--scheduler: cannot reach {scheduler!r} ({e})") from None


@contextmanager
def scheduler_client(scheduler: Any) -> Iterator[Any]:
    """:func:`connect_scheduler` as a context (closed at the end); None stays None. The
    ``bench`` command connects before its output folder is touched, so an unreachable
    scheduler leaves nothing behind."""
    if scheduler is None:
        yield None
        return
    client = connect_scheduler(scheduler)
    try:
        yield client
    finally:
        if client is not scheduler:
            client.close()


def _dask_execute(scheduler: Any, todo: list[Job], instances: dict[str, Instance]):
    from distributed import as_completed

    client = connect_scheduler(scheduler)
    own = client is not scheduler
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
