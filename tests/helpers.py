"""Helpers shared by the tests, importable from any test module (``from helpers import ...``):
a small hand-made instance whose schedule is computed by hand in the tests, the command line in a
subprocess with its one-line-error check, tiny generated instances for bench runs."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "matap" / "examples"


def base_doc() -> dict:
    """Two skills, three agents, three tasks; a DR chain L -> P and an initial `next`."""
    return copy.deepcopy({
        "format": "matap-instance/1",
        "name": "hand",
        "time_unit": "min",
        "skills": ["DR", "HW"],
        "agents": [
            {"id": "DR0", "skill": "DR", "ready": 0.0, "next": None},
            {"id": "DR1", "skill": "DR", "ready": 2.0, "next": "Q"},
            {"id": "HW0", "skill": "HW", "ready": 1.0, "next": None},
        ],
        "tasks": [
            {"id": "L", "duration": 4.0, "skills": ["DR"], "ticket": "k0", "kind": "load"},
            {"id": "P", "duration": 10.0, "skills": ["DR", "HW"], "ticket": "k0", "kind": "process"},
            {"id": "Q", "duration": 5.0, "skills": ["DR", "HW"], "ticket": "k1", "kind": "process"},
        ],
        "transfer": {
            "DR": [[0, 3, 6], [3, 0, 2], [6, 2, 0]],
            "HW": [[0, 1, 1], [1, 0, 7], [1, 7, 0]],
        },
        "initial_transfer": {"DR0": [1, 5, 5], "DR1": [2, 4, 3], "HW0": [9, 2, 6]},
        "precedence": [{"skill": "DR", "before": "L", "after": "P"}],
        "meta": {},
    })


def matap(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m matap ARGS`` in a subprocess (so that an escaping exception is seen); the
    timeout bounds a test's running time, never its verdict."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "matap", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def assert_one_line_error(r: subprocess.CompletedProcess, *names: str) -> None:
    """Exit 2, exactly one non-empty line on stderr naming each of ``names``, no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(lines) == 1, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr
    for n in names:
        assert n in lines[0], (n, lines[0])


def tiny_instances(d: Path, n: int = 3) -> Path:
    """``n`` generated 3-ticket instances on 2/2/1/1 (seeds 0.., named s0, s1, ...) in ``d``."""
    from matap import datacenter as dc

    d.mkdir(parents=True, exist_ok=True)
    for seed in range(n):
        dc.generate(3, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed,
                    name=f"s{seed}").save(d / f"s{seed}.json")
    return d


def sequences(plan) -> list[list[int]]:
    """Every agent's task sequence of ``plan`` as plain ints (to compare two plans exactly)."""
    return [list(map(int, q)) for q in plan.sequences]
