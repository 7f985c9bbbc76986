"""The one registry of methods: name -> solve function, used by ``matap solve``, ``matap bench``,
``matap simulate``, the public :func:`matap.solve` and the tests alike.

The method contract
-------------------
A method is a function of the :class:`SolveFunction` shape::

    def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
              OPTION: TYPE = DEFAULT, ...) -> matap.result.Result

* **options** are its other keyword-only parameters, and nothing else: the registry rejects
  any option the function does not name (a ``**kwargs`` catch-all declares nothing), with one
  line naming the option (:func:`check_options`; exit 2 from the CLI).
* **time_limit** is the wall-clock budget of the whole call in seconds, model building and
  start heuristics included. A method that searches (exact models, ``enum``, ``ls``, ``pilot``) stops
  when it is spent and returns the best plan found so far (status ``feasible``, or
  ``unknown`` without a plan); a budget already spent before the search starts leaves the
  solver a token :data:`MIN_SOLVER_TIME`, not a minimum search time. Single-pass
  constructions (the rules, ``greedy``, ``policy``, ``policy-sample``: one batched pass)
  do not look at it. ``None`` means the method's own default: run to its natural end (exact models: until
  proven; constructions: one pass), except ``ls``, an anytime search without one, which
  then searches 2 seconds. The registry reports ``time_s`` = the wall-clock time of the
  whole call.
* **seed** fixes everything random in the method.
* the returned plan is re-scored by :func:`matap.plan.evaluate` (the single judge); an
  infeasible plan is the method's error (``RuntimeError``), never a result.

Where methods come from (:func:`get`): the built-in table :data:`METHODS` (``name ->
"module:function"``, imported only when used, so that commands not using the learned model
never import torch); any ``"package.module:function"`` given as the name (a plug-in used
without installing anything); and the entry points of the group ``matap.methods`` of installed
packages (``name = "package.module:function"``; built-in names win). Adding a built-in method
means one new module and one line in :data:`METHODS`.
"""

from __future__ import annotations

import importlib
import inspect
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any, Protocol

from matap.commands._common import MAX_TIME_LIMIT, seed_arg
from matap.enums import Objective, Status, as_objective
from matap.errors import MatapInputError, OptionError
from matap.instance import Instance
from matap.plan import Plan, evaluate
from matap.result import Result

__all__ = [
    "ALIASES",
    "ENTRY_POINT_GROUP",
    "METHODS",
    "Method",
    "Objective",
    "PlanSolver",
    "SolveFunction",
    "Status",
    "available",
    "check_options",
    "check_time_limit",
    "get",
    "method",
    "replanning_solvers",
    "solve",
    "solver",
]

ENTRY_POINT_GROUP = "matap.methods"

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
    "pilot": "matap.heuristics.pilot:solve",  # rollout of the -nd rule over every candidate
    "ls": "matap.heuristics.local_search:solve",
    # exact models (formulations/)
    "enum": "matap.formulations.enum:solve",
    "bnb": "matap.formulations.bnb:solve",  # branch and bound with state dominance
    "cpsat": "matap.formulations.cpsat:solve",
    "mip": "matap.formulations.mip:solve_cbc",
    "mip-highs": "matap.formulations.mip:solve_highs",
    "lns": "matap.formulations.lns:solve",  # CP-SAT repairs windows of an incumbent (anytime)
    "pooled": "matap.formulations.pooled:solve",  # CP-SAT, one pool per skill (a relaxation)
    # single-agent sequencing only (every task one skill, one agent per skill: TSPLIB imports)
    "seq-exact": "matap.formulations.trp:solve",  # bounded DP with a Lagrangian walk bound
    "seq-ls": "matap.heuristics.sequence:solve",  # GILS-RVND local search on blocks
    # learned policy (learned/): imports torch
    # (non-delay decoding, the -nd checkpoints; the paper's action space is policy-paper)
    "policy": "matap.learned.inference:solve_greedy",
    "policy-sample": "matap.learned.inference:solve_sample",
    "policy-pilot": "matap.learned.pilot:solve",  # policy's plan + a rollout along its order
    "policy-paper": "matap.learned.inference:solve_greedy_paper",
    "policy-paper-sample": "matap.learned.inference:solve_sample_paper",
}

#: other names of built-in methods (``alias -> name``): the same function, options and plans;
#: results and plans are labelled with the name asked for. ``policy-nd`` / ``policy-nd-sample``
#: were the names of ``policy`` / ``policy-sample`` before session 9 (stored results, scripts).
ALIASES = {"policy-nd": "policy", "policy-nd-sample": "policy-sample"}

#: the parameters every method has; the others are its options
COMMON = ("time_limit", "seed")

#: seconds a solver is given when the time limit is already spent before its search starts
#: (CBC, HiGHS and CP-SAT take a positive limit; their start-up itself is not bounded)
MIN_SOLVER_TIME = 0.01


class SolveFunction(Protocol):
    """What a method is (see the module docstring for the meaning of each argument)."""

    def __call__(self, inst: Instance, objective: str, *, time_limit: float | None = None,
                 seed: int = 0) -> Result: ...


class PlanSolver(Protocol):
    """A method with its settings bound: ``(instance, objective) -> Plan`` (what
    :func:`matap.simulate.simulate` plans and re-plans with)."""

    def __call__(self, inst: Instance, objective: str) -> Plan: ...


@dataclass(frozen=True)
class Method:
    """A resolved method: its name, where it comes from and the options it declares
    (``option name -> default``, in signature order)."""

    name: str
    target: str
    function: SolveFunction
    options: Mapping[str, Any]


def _entry_points() -> dict[str, str]:
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _target(name: str) -> str:
    if name in METHODS:
        return METHODS[name]
    if name in ALIASES:
        return METHODS[ALIASES[name]]
    if ":" in name:
        return name
    eps = _entry_points()
    if name in eps:
        return eps[name]
    known = ", ".join([*METHODS, *sorted(set(eps) - set(METHODS))])
    raise MatapInputError(f"method: unknown method {name!r} (known: {known}; or a plug-in "
                          f"'package.module:function')")


def _declared_options(fn: Callable[..., Any], target: str) -> dict[str, Any]:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return {}
    kinds = {p.name: p.kind for p in params}
    for common in COMMON:
        if kinds.get(common) not in (inspect.Parameter.KEYWORD_ONLY, None):
            raise MatapInputError(f"method: {target} takes {common} positionally; a method takes "
                                  f"(inst, objective, *, time_limit=None, seed=0, ...)")
    return {p.name: p.default for p in params
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name not in COMMON}


@cache
def _resolve(target: str) -> tuple[SolveFunction, dict[str, Any]]:
    mod, sep, attr = target.partition(":")
    if not sep or not mod or not attr:
        raise MatapInputError(f"method: {target!r} is not 'package.module:function'")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as e:
        raise MatapInputError(f"method: {target!r} is not available ({e})") from None
    except Exception as e:  # noqa: BLE001 - a broken plug-in module: one line, not a traceback
        msg = " ".join(str(e).split())[:200]
        raise MatapInputError(f"method: {target!r} failed to import ({type(e).__name__}: {msg})") \
            from None
    fn: Any = module
    for part in attr.split("."):
        fn = getattr(fn, part, None)
        if fn is None:
            raise MatapInputError(f"method: {target!r} is not available ({attr} missing in {mod})")
    if not callable(fn):
        raise MatapInputError(f"method: {target!r} is not callable")
    return fn, _declared_options(fn, target)


def method(name: str) -> Method:
    """The method ``name`` resolved: a built-in name, ``"package.module:function"`` or an entry
    point of the group ``matap.methods``.

    Raises
    ------
    MatapInputError
        Unknown method, or one whose module is not installed / does not define the function.
    """
    if not isinstance(name, str) or not name:
        raise MatapInputError(f"method: must be a method name, got {name!r}")
    target = _target(name)
    fn, options = _resolve(target)
    return Method(name, target, fn, dict(options))


def get(name: str) -> SolveFunction:
    """The solve function of method ``name`` (see :func:`method`)."""
    return method(name).function


def available() -> list[str]:
    """Built-in and entry-point methods whose modules import."""
    out = []
    for name in [*METHODS, *sorted(set(_entry_points()) - set(METHODS))]:
        try:
            get(name)
        except MatapInputError:
            continue
        out.append(name)
    return out


def check_options(name: str, options: Mapping[str, Any]) -> Method:
    """Method ``name`` resolved, after checking that it declares every key of ``options``.

    Raises
    ------
    OptionError
        (a MatapInputError) One line naming the first unknown option and the options the
        method has.
    """
    m = method(name)
    for key in options:
        if key not in m.options:
            raise OptionError(name, key, tuple(m.options))
    return m


def check_time_limit(time_limit: float | None) -> float | None:
    """``time_limit`` as a float (None stays None); MatapInputError naming the value unless it
    is a number >= 0."""
    if time_limit is None:
        return None
    if isinstance(time_limit, (bool, str)):
        raise MatapInputError(f"time_limit: must be a number of seconds, got {time_limit!r}")
    try:
        t = float(time_limit)
    except (TypeError, ValueError):
        raise MatapInputError(f"time_limit: must be a number of seconds, got {time_limit!r}") from None
    if not math.isfinite(t) or t < 0 or t > MAX_TIME_LIMIT:
        raise MatapInputError(f"time_limit: must be a finite number of seconds in 0 .. "
                              f"{MAX_TIME_LIMIT:g} (None: no limit), got {time_limit!r}")
    return t


#: relative tolerance of "a bound not above the value" and "optimal: bound = value"
BOUND_TOL = 1e-6


def _check_result(name: str, res: Result) -> None:
    """A method's claims that the evaluator cannot re-score, checked (the method's own value
    was replaced by the evaluator's before this): a status other than ``infeasible`` /
    ``unknown`` needs a plan and ``infeasible`` none; a bound is a finite number, not above
    the value (within :data:`BOUND_TOL`), equal to it when the status is ``optimal``. Raises
    ``RuntimeError`` naming the method (a method's fault: a stored failure in ``bench``)."""
    st = str(res.status)
    if res.plan is None:
        if st in ("optimal", "feasible"):
            raise RuntimeError(f"method {name} returned status {st} without a plan")
        res.value = None
    elif st == "infeasible":
        raise RuntimeError(f"method {name} returned a feasible plan with status infeasible")
    if res.bound is None:
        return
    try:
        b = float(res.bound)
    except (TypeError, ValueError):
        raise RuntimeError(f"method {name} returned a bound that is not a number: "
                           f"{res.bound!r}") from None
    if not math.isfinite(b):
        raise RuntimeError(f"method {name} returned a bound that is not finite: {res.bound!r}")
    res.bound = b
    if res.value is not None:
        tol = BOUND_TOL * max(1.0, abs(res.value))
        if b > res.value + tol:
            raise RuntimeError(f"method {name} returned bound {b:.12g} above its plan's value "
                               f"{res.value:.12g}")
        if st == "optimal" and b < res.value - tol:
            raise RuntimeError(f"method {name} returned status optimal with bound {b:.12g} "
                               f"below its plan's value {res.value:.12g}")


def solve(
    name: str,
    inst: Instance,
    objective: str,
    *,
    time_limit: float | None = None,
    seed: int = 0,
    **options: Any,
) -> Result:
    """Run method ``name`` and re-score its plan with the evaluator (the single judge).

    ``options`` must be options the method declares (:func:`check_options`). The returned
    ``value`` is always the evaluator's (None without a plan), ``time_s`` the wall-clock time of
    the method's call (model building included), ``status`` a :class:`Status` and
    ``objective`` an :class:`Objective`. What the evaluator cannot re-score is checked
    (:func:`_check_result`): a plan the evaluator rejects, a status that contradicts the plan,
    a bound that is not finite or lies above the value, a method that is not a Result or calls
    ``sys.exit`` are errors of the method and raise ``RuntimeError``. ``time_limit`` and
    ``seed`` are checked as on the command line (MatapInputError).
    """
    objective = as_objective(objective)
    time_limit = check_time_limit(time_limit)
    seed = seed_arg("seed", seed)
    if not isinstance(inst, Instance):
        raise MatapInputError(f"instance: expected a matap Instance (matap.load), got "
                              f"{type(inst).__name__}")
    fn = check_options(name, options).function
    t0 = time.perf_counter()
    try:
        res = fn(inst, objective, time_limit=time_limit, seed=seed, **options)
    except SystemExit as e:  # a method must not end the process (a plug-in's sys.exit)
        raise RuntimeError(f"method {name} called sys.exit({e.code!r})") from None
    if not isinstance(res, Result):
        raise RuntimeError(f"method {name} returned {type(res).__name__}, not a Result")
    res.time_s = time.perf_counter() - t0
    res.method = name
    res.objective = objective
    res.status = Status(res.status)
    if res.plan is not None:
        sch = evaluate(inst, res.plan)
        if not sch.feasible:
            raise RuntimeError(f"method {name} returned an infeasible plan: {sch.reason}")
        res.value = sch.objective(objective)
    _check_result(name, res)
    if res.plan is not None:
        res.plan = res.plan.with_meta(
            method=name, objective=str(objective), status=str(res.status), value=res.value,
            bound=res.bound, time_s=round(res.time_s, 6), seed=seed,
        )
    return res


def solver(name: str, *, time_limit: float | None = None, seed: int = 0,
           **options: Any) -> PlanSolver:
    """Method ``name`` with its settings bound, as a :class:`PlanSolver` (e.g. for
    :func:`matap.simulate.simulate`); the method and options are checked now. The solver raises
    ``RuntimeError`` when the method returns no plan."""
    check_options(name, options)
    time_limit = check_time_limit(time_limit)

    def plan(inst: Instance, objective: str) -> Plan:
        res = solve(name, inst, objective, time_limit=time_limit, seed=seed, **options)
        if res.plan is None:
            raise RuntimeError(f"method {name} returned no plan ({res.status})")
        return res.plan

    plan.__name__ = name
    return plan


def replanning_solvers(name: str, reference: Instance, *, stable_tickets: bool = True,
                       time_limit: float | None = None, seed: int = 0,
                       **options: Any) -> tuple[PlanSolver, PlanSolver]:
    """The two solvers :func:`matap.simulate.simulate` needs for method ``name``: the one that
    plans and re-plans the estimates ``reference``, and the hindsight one (the method on the
    true times).

    Both are :func:`solver` ``(name, ...)``, except that with ``stable_tickets`` the rules
    ``fcfs``, ``spt`` and ``lpt`` re-plan with the priorities of the whole tickets of
    ``reference`` (:func:`matap.heuristics.replanning.stable_rule_solver`,
    docs/replanning.md); their hindsight stays the plain rule.
    """
    from matap.heuristics.replanning import STABLE_RULES, stable_rule_solver

    plain = solver(name, time_limit=time_limit, seed=seed, **options)
    if stable_tickets and name in STABLE_RULES:
        return stable_rule_solver(name, reference), plain
    return plain, plain
