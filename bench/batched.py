"""Batched jobs for the runner: methods that solve many instances in one call.

A method may declare a *batch solve*: an attribute ``solve_batch`` on its solve function, with
the shape::

    solve_batch(instances, objective, *, time_limit=None, seed=0, OPTION=...) -> list[Result]

(one result per instance, in order, each plan the one ``solve`` would give on that instance
alone, and each ``time_s`` the call's wall time shared out over its instances). The learned
policies do (``policy``, ``policy-sample``: :func:`matap.learned.inference.solve_many`), since
their cost is dominated by one batched network pass per construction step.

:func:`split_batched` takes such jobs out of a job list, grouped by (method, objective,
time limit, seed, options); :func:`run_batched` runs each group in chunks of ``CHUNK``
instances in this process (a killed run loses at most one chunk) and gives the runner the same
rows and plan documents as :func:`bench.runner.run_job` would, re-scored by the evaluator.
The ``time_s`` of a row is the wall time of its chunk's whole call (model loading, checks and
evaluation included) divided by the chunk's size.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.plan import evaluate

from .runner import Job, error_row, result_row

CHUNK = 64  # instances per batch call


def batch_function(method: str):
    """The batch solve that method ``method`` declares, or None (also for unknown methods: their
    error is recorded by the one-job path)."""
    from matap import methods as registry

    try:
        fn = registry.method(method).function
    except MatapInputError:
        return None
    return getattr(fn, "solve_batch", None)


def split_batched(jobs: list[Job]) -> tuple[list[list[Job]], list[Job]]:
    """(groups of jobs to run batched, the other jobs), each in the given order."""
    groups: dict[tuple, list[Job]] = {}
    rest: list[Job] = []
    cache: dict[str, Any] = {}
    for j in jobs:
        if j.method not in cache:
            cache[j.method] = batch_function(j.method)
        if cache[j.method] is None:
            rest.append(j)
        else:
            groups.setdefault((j.method, j.objective, j.time_limit, j.seed, j.options), []).append(j)
    return list(groups.values()), rest


def _rescore(job: Job, inst: Instance, res) -> None:
    """What :func:`matap.methods.solve` does to a result: the evaluator's value and the plan's
    metadata (an infeasible plan is the method's error)."""
    res.method = job.method
    res.objective = job.objective
    if res.plan is not None:
        sch = evaluate(inst, res.plan)
        if not sch.feasible:
            raise RuntimeError(f"method {job.method} returned an infeasible plan: {sch.reason}")
        res.value = sch.objective(job.objective)
        res.plan = res.plan.with_meta(
            method=job.method, objective=job.objective, status=str(res.status),
            value=res.value, bound=res.bound, time_s=round(res.time_s, 6), seed=job.seed)


def run_batched(groups: list[list[Job]], instances: dict[str, Instance],
                chunk: int = CHUNK) -> Iterator[tuple[dict[str, Any], dict | None]]:
    """(row, plan document) of every job of ``groups`` (module docstring)."""
    from matap import methods as registry

    for group in groups:
        j0 = group[0]
        batch = batch_function(j0.method)
        for c in range(0, len(group), chunk):
            jobs = group[c : c + chunk]
            insts = [instances[j.instance] for j in jobs]
            t0 = time.perf_counter()
            try:
                registry.check_options(j0.method, dict(j0.options))
                results = batch(insts, j0.objective, time_limit=j0.time_limit, seed=j0.seed,
                                **dict(j0.options))
                if len(results) != len(jobs):
                    raise RuntimeError(f"{j0.method} batch solve returned {len(results)} "
                                       f"results for {len(jobs)} instances")
                for j, inst, r in zip(jobs, insts, results, strict=True):
                    _rescore(j, inst, r)
            except Exception as e:  # recorded, not raised, as in run_job
                share = (time.perf_counter() - t0) / len(jobs)
                for j, inst in zip(jobs, insts, strict=True):
                    yield error_row(j, inst, e, share), None
                continue
            share = (time.perf_counter() - t0) / len(jobs)
            for j, inst, r in zip(jobs, insts, results, strict=True):
                r.time_s = share
                if r.plan is not None:
                    r.plan = r.plan.with_meta(time_s=round(share, 6))
                yield result_row(j, inst, r)
