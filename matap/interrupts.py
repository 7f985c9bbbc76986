"""Ctrl-C during a solver call that would otherwise swallow it (docs/reliability.md).

OR-Tools' CP-SAT catches SIGINT itself by default: it stops the search and returns the cut-short
result as if the time limit had ended it, so the caller cannot tell an interrupted solve from a
finished one. :func:`cpsat_solve` turns that off and runs the solve in a helper thread while the
main thread waits, so that Ctrl-C reaches Python as ``KeyboardInterrupt``: the search is stopped
(``StopSearch``) and the interrupt is raised again, never returned as a result.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from typing import Any


def cpsat_solve(solver: Any, model: Any, callback: Any = None) -> Any:
    """``solver.Solve(model)`` (with ``callback``, a ``CpSolverSolutionCallback``, when given),
    except that Ctrl-C raises ``KeyboardInterrupt`` (after stopping the search) instead of
    returning the interrupted search's status."""
    solver.parameters.catch_sigint_signal = False
    if callback is not None:
        return run_cancellable(lambda: solver.Solve(model, callback), solver.StopSearch)
    return run_cancellable(lambda: solver.Solve(model), solver.StopSearch)


def run_cancellable(run: Callable[[], Any], cancel: Callable[[], Any]) -> Any:
    """``run()`` in a helper thread while this (main) thread waits; on Ctrl-C the solver is
    stopped, the helper is joined and ``KeyboardInterrupt`` is raised again. Outside the main
    thread (where no signal arrives) ``run()`` is simply called.

    An interrupt is never lost, whatever the machine's load: one that arrives before the helper
    has begun keeps ``run()`` from starting at all, and ``cancel()`` is called again and again
    until the helper has returned, because a solver's stop request can be a no-op before its
    solve has really begun (CP-SAT's ``StopSearch`` does nothing until ``Solve`` has built its
    internal wrapper; HiGHS may reset a cancel on ``run``). At worst the solve's own time limit
    ends it. A second Ctrl-C meanwhile does not cut this clean-up short."""
    if threading.current_thread() is not threading.main_thread():
        return run()
    box: dict[str, Any] = {}
    stop = threading.Event()

    def work() -> None:
        if stop.is_set():  # interrupted before the solver started: do not start it
            return
        try:
            box["value"] = run()
        except BaseException as e:  # re-raised in the caller's thread
            box["error"] = e

    t = threading.Thread(target=work, name="matap-solve", daemon=True)
    try:
        t.start()
        while t.is_alive():
            t.join(0.2)
    except KeyboardInterrupt as e:
        stop.set()
        _stop_until_done(t, cancel)
        raise e
    if "error" in box:
        raise box["error"]
    return box["value"]


def _stop_until_done(t: threading.Thread, cancel: Callable[[], Any]) -> None:
    """Call ``cancel()`` until the helper ``t`` has ended (each call is cheap and a no-op once
    the solver has stopped); further Ctrl-Cs meanwhile are ignored."""
    while True:
        try:
            while t.is_alive():
                try:
                    cancel()
                except Exception:  # a solver that is not (or no longer) running
                    pass
                t.join(0.05)
            return
        except KeyboardInterrupt:
            continue


def highs_solver(**kw: Any) -> Any:
    """``pulp.HiGHS(**kw)`` whose solve Ctrl-C interrupts at once (``cancelSolve``) and raises
    ``KeyboardInterrupt``, instead of running on to the time limit (or, with highspy's own
    handler, returning the cut-short result)."""
    import pulp

    class _HiGHS(pulp.HiGHS):  # type: ignore[misc, valid-type]
        def callSolver(self, lp: Any) -> None:
            h = lp.solverModel
            run_cancellable(h.run, h.cancelSolve)

    return _HiGHS(**kw)


def descendants(pid: int) -> list[int]:
    """The pids of the processes below ``pid`` (Linux: read from /proc; elsewhere none)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    kids = [int(c) for c in f.read().split()]
                out += kids
                todo += kids
        except OSError:
            pass
    return out


def kill_tree(pid: int, *, include_self: bool = True) -> None:
    """SIGKILL the processes below ``pid`` (and ``pid`` itself unless ``include_self`` is
    false), deepest first."""
    procs = ([pid] if include_self else []) + descendants(pid)
    for p in reversed(procs):
        try:
            os.kill(p, signal.SIGKILL)
        except OSError:
            pass
