"""Reliability promises (issue 14), tested on the real command line in subprocesses.

The error promise of shared/spec/cli.md: bad input of any kind gives exactly one line on stderr,
exit status 2, no traceback, and nothing partial left behind.
"""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import base_doc

TIMEOUT = 120  # bounds a test's running time, never its verdict


def matap(*args: str, cwd: Path, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    """``python -m matap ARGS`` in a subprocess (so that an escaping exception is seen)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "matap", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def assert_one_line_error(r: subprocess.CompletedProcess, *names: str) -> None:
    """Exit 2, exactly one non-empty line on stderr naming each of ``names``, no traceback."""
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(lines) == 1, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    for n in names:
        assert n in lines[0], (n, lines[0])


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """A folder with a valid instance ``i.json`` and a plan ``p.json`` for it."""
    _write(tmp_path / "i.json", base_doc())
    r = matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "p.json",
              cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return tmp_path


def _instance_text_with_duration(text: str) -> str:
    doc = json.dumps(base_doc())
    i = doc.index('"duration": ') + len('"duration": ')
    j = doc.index(",", i)
    return doc[:i] + text + doc[j:]


# ---------------------------------------------------------------- bad input files
@pytest.mark.parametrize("text, key", [
    ("1e300", "tasks[0].duration"),
    ("1.7e308", "tasks[0].duration"),
    ("1e400", "tasks[0].duration"),
    ("9" * 330, "tasks[0].duration"),
    ("9" * 5000, "tasks[0].duration"),
    ("NaN", "tasks[0].duration"),
    ("1000000001", "tasks[0].duration"),
])
def test_extreme_numbers_are_rejected_naming_the_key(work: Path, text: str, key: str):
    (work / "x.json").write_text(_instance_text_with_duration(text))
    for cmd in (["validate", "x.json"], ["solve", "x.json", "--method", "greedy", "--objective",
                                         "cmax", "--json"]):
        r = matap(*cmd, cwd=work)
        assert_one_line_error(r, key)
        assert "Infinity" not in r.stdout and "NaN" not in r.stdout


def test_the_largest_time_value_is_accepted_and_solved_exactly(work: Path):
    doc = base_doc()
    doc["tasks"][0]["duration"] = 1e9
    _write(work / "x.json", doc)
    r = matap("solve", "x.json", "--method", "greedy", "--objective", "cmax", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["value"] >= 1e9 and out["status"] == "feasible"


def test_gzip_with_corrupt_middle_bytes(work: Path):
    raw = bytearray(gzip.compress(json.dumps(base_doc()).encode()))
    for k in range(len(raw) // 2, len(raw) // 2 + 16):
        raw[k] ^= 0x5A
    (work / "c.json.gz").write_bytes(bytes(raw))
    assert_one_line_error(matap("validate", "c.json.gz", cwd=work), "c.json.gz")


@pytest.mark.parametrize("coord", ["nan", "inf", "1e308", "-1e308"])
def test_tsplib_bad_coordinates(work: Path, coord: str):
    (work / "t.tsp").write_text(
        "NAME: t\nTYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n"
        f"1 0 0\n2 {coord} 1\n3 2 2\nEOF\n")
    r = matap("import", "tsplib", "t.tsp", "--out", "o.json", cwd=work)
    assert_one_line_error(r, "t.tsp")
    assert not (work / "o.json").exists()


@pytest.mark.parametrize("num", ["9" * 330, "1000000001"])
def test_vallada_ruiz_huge_time(work: Path, num: str):
    (work / "v.txt").write_text(f"2 1 0\n1\n0 {num}\n0 3\nSSD\nM0\n0 1\n1 0\n")
    r = matap("import", "vallada-ruiz", "v.txt", "--out", "o.json", cwd=work)
    assert_one_line_error(r, "v.txt")
    assert not (work / "o.json").exists()


# ---------------------------------------------------------------- reproducible local search
def test_ls_iteration_mode_ignores_the_clock():
    """With ``iterations`` the time limit is ignored: a limit far too short for any machine still
    gives the full iteration count and the same plan bit for bit."""
    from matap.heuristics import local_search as ls
    from matap.randgen import random_instance

    inst = random_instance(11, n_tasks=10, chain_skills="one")
    a = ls.solve(inst, "cmax", iterations=150, seed=4, time_limit=1e-9)
    b = ls.solve(inst, "cmax", iterations=150, seed=4, time_limit=1e-9)
    assert a.meta["iterations"] == b.meta["iterations"] == 150
    assert a.plan.to_dict(inst) == b.plan.to_dict(inst) and a.value == b.value
