"""Test-only methods: a deliberately slow rule, to interrupt a benchmark mid-run."""

from __future__ import annotations

import time

from matap.heuristics.rules import solve_fcfs


def slow_fcfs(inst, objective, *, time_limit=None, seed=0, **kw):
    time.sleep(0.4)
    return solve_fcfs(inst, objective, time_limit=time_limit, seed=seed, **kw)


def wait_fcfs(inst, objective, *, time_limit=None, seed=0, **kw):
    """fcfs after waiting (up to 600 s, longer than any test's own timeouts together, so that the
    job is still in flight whenever the test acts, however loaded the machine): writes
    ``$MATAP_TEST_MARKERS/started-PID`` first, so that a test knows the job is in flight without
    guessing how fast the machine is. The tests end it (SIGINT or SIGKILL)."""
    import os
    from pathlib import Path

    d = os.environ.get("MATAP_TEST_MARKERS")
    if d:
        Path(d, f"started-{os.getpid()}").write_text("")
    t_end = time.monotonic() + 600
    while time.monotonic() < t_end:
        time.sleep(0.05)
    return solve_fcfs(inst, objective, time_limit=time_limit, seed=seed, **kw)


def boom(inst, objective, *, time_limit=None, seed=0, **kw):
    """A method that always fails."""
    raise RuntimeError("boom: this method always fails")
