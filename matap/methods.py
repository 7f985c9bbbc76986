"""The one registry of methods: name -> solve function, used by ``matap solve``, ``matap bench``
and the tests alike.

Every entry is ``"module:function"``, imported only when the method is used (so that commands
not using the learned model never import torch). A solve function has the signature::

    solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          **options) -> matap.result.Result

and returns a plan built through the MDP or checked by the evaluator. Adding a method means one
new module and one line here.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.mdp import check_objective
from matap.plan import evaluate
from matap.result import Result

METHODS: dict[str, str] = {
    # the paper's dispatching rules and stronger constructive baselines (heuristics/)
    "fcfs": "matap.heuristics.rules:solve_fcfs",
    "spt": "matap.heuristics.rules:solve_spt",
    "lpt": "matap.heuristics.rules:solve_lpt",
    "fcfs-append": "matap.heuristics.rules:solve_fcfs_append",
    "spt-append": "matap.heuristics.rules:solve_spt_append",
    "lpt-append": "matap.heuristics.rules:solve_lpt_append",
    "fcfs-nd": "matap.heuristics.rules:solve_fcfs_nd",
    "spt-nd": "matap.heuristics.rules:solve_spt_nd",
    "lpt-nd": "matap.heuristics.rules:solve_lpt_nd",
    "greedy": "matap.heuristics.greedy:solve",
    "ls": "matap.heuristics.local_search:solve",
    # exact models (formulations/)
    "enum": "matap.formulations.enum:solve",
    "cpsat": "matap.formulations.cpsat:solve",
    "mip": "matap.formulations.mip:solve_cbc",
    "mip-highs": "matap.formulations.mip:solve_highs",
    # learned policy (learned/): imports torch
    "policy": "matap.learned.inference:solve_greedy",
    "policy-sample": "matap.learned.inference:solve_sample",
}


def get(name: str) -> Callable[..., Result]:
    """The solve function of method ``name``.

    Raises
    ------
    MatapInputError
        Unknown method, or a method whose module is not installed / not built yet.
    """
    if name not in METHODS:
        raise MatapInputError(f"method: unknown method {name!r} (known: {', '.join(METHODS)})")
    mod, fn = METHODS[name].split(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as e:
        raise MatapInputError(f"method: {name!r} is not available ({e})") from None
    try:
        return getattr(module, fn)
    except AttributeError:
        raise MatapInputError(f"method: {name!r} is not available ({METHODS[name]} missing)") from None


def available() -> list[str]:
    """Methods whose modules import."""
    out = []
    for name in METHODS:
        try:
            get(name)
        except MatapInputError:
            continue
        out.append(name)
    return out


def solve(
    name: str,
    inst: Instance,
    objective: str,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    **options,
) -> Result:
    """Run method ``name`` and re-score its plan with the evaluator (the single judge).

    The returned ``value`` is always the evaluator's; a plan the evaluator rejects is an error
    of the method and raises ``RuntimeError``.
    """
    check_objective(objective)
    fn = get(name)
    t0 = time.perf_counter()
    res = fn(inst, objective, time_limit=time_limit, seed=seed, **options)
    elapsed = time.perf_counter() - t0
    if not res.time_s:
        res.time_s = elapsed
    res.method = name
    if res.plan is not None:
        sch = evaluate(inst, res.plan)
        if not sch.feasible:
            raise RuntimeError(f"method {name} returned an infeasible plan: {sch.reason}")
        res.value = sch.objective(objective)
        res.plan = res.plan.with_meta(
            method=name, objective=objective, status=res.status, value=res.value,
            bound=res.bound, time_s=round(res.time_s, 6), seed=seed,
        )
    return res
