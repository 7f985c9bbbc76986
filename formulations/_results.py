"""Small result and numeric helpers of the exact models."""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Iterator

from matap.instance import Instance
from matap.plan import Plan, evaluate
from matap.result import Result


def trivial_result(method: str, inst: Instance, objective: str, t0: float) -> Result | None:
    """The result for an instance without tasks (the empty plan is optimal), else None."""
    if inst.n_tasks:
        return None
    plan = Plan.from_lists([[] for _ in range(inst.n_agents)])
    v = float(evaluate(inst, plan).objective(objective))
    return Result(method, objective, plan, v, v, "optimal", time.perf_counter() - t0)


def infeasible_result(method: str, objective: str, t0: float, **meta) -> Result:
    return Result(method, objective, None, None, None, "infeasible", time.perf_counter() - t0,
                  dict(meta))


@contextlib.contextmanager
def quiet_stdout(active: bool = True) -> Iterator[None]:
    """Silence file descriptor 1 (C libraries print banners there, which would break
    ``--json``)."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as dn:
            os.dup2(dn.fileno(), 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def close(a: float, b: float, tol: float = 1e-6) -> bool:
    return abs(a - b) <= tol * max(1.0, abs(a), abs(b))


def ceil_tol(x: float, tol: float = 1e-9) -> float:
    """ceil(x) that does not round 3.0000000001 up to 4."""
    return float(math.ceil(x - tol * max(1.0, abs(x))))
