"""Plug-in methods (docs/plugins.md): by module path and through the entry-point group
``matap.methods`` of an installed package. The example code is the one in the docs."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import matap
from matap.errors import OptionError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "matap" / "examples" / "e5-counterexample.json"


def doc_blocks() -> tuple[str, str]:
    text = (ROOT / "docs" / "plugins.md").read_text()
    py = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    toml = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    return py, toml


def brute_first(inst: matap.Instance, last: bool) -> float:
    """Independent replay of the rule: the plan the docs' method must return."""
    st = matap.State(inst, safe=True)
    while not st.done:
        ok = [t for t in range(inst.n_tasks) if st.valid_tasks()[t]]
        t = max(ok) if last else min(ok)
        st.step(t, st.earliest_agents(t))
    return matap.evaluate(inst, st.plan()).cmax


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    (src / "matap_first.py").write_text(doc_blocks()[0])
    monkeypatch.syspath_prepend(str(src))
    return src


def test_module_path_plugin(plugin_dir):
    inst = matap.load(EXAMPLE)
    for last in (False, True):
        r = matap.solve(inst, "matap_first:solve", "cmax", last=last)
        assert r.method == "matap_first:solve"
        assert r.value == pytest.approx(brute_first(inst, last))
    with pytest.raises(OptionError, match="'first_only'"):
        matap.solve(inst, "matap_first:solve", "cmax", first_only=True)


def test_bad_plugin_names_are_one_line_errors(tmp_path):
    for bad in ("no_such_module_xyz:solve", "json:no_such_function", "nomethodatall"):
        r = subprocess.run([sys.executable, "-m", "matap", "solve", str(EXAMPLE), "--method", bad,
                            "--objective", "cmax"], capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "--method" in r.stderr


def test_installed_entry_point_plugin(tmp_path):
    """pip-installs the docs' example package (offline, into a folder) and runs it by its
    entry-point name from the command line and from bench."""
    py, toml = doc_blocks()
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "matap_first.py").write_text(py)
    (pkg / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools>=68"]\nbuild-backend = "setuptools.build_meta"\n\n'
        '[project]\nname = "matap-first"\nversion = "0.1"\n\n'
        '[tool.setuptools]\npy-modules = ["matap_first"]\n\n' + toml)
    target = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--no-build-isolation", "--no-index", "--target", str(target), str(pkg)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "matap", "solve", str(EXAMPLE), "--method", "first",
                        "--objective", "cmax", "--json"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["method"] == "first"
    assert out["value"] == pytest.approx(brute_first(matap.load(EXAMPLE), False))
    # without the package on the path the name is unknown: the entry point is what found it
    r = subprocess.run([sys.executable, "-m", "matap", "solve", str(EXAMPLE), "--method", "first",
                        "--objective", "cmax"], capture_output=True, text=True)
    assert r.returncode == 2 and "unknown method 'first'" in r.stderr
    # bench takes it too
    inst_dir = tmp_path / "inst"
    inst_dir.mkdir()
    (inst_dir / EXAMPLE.name).write_bytes(EXAMPLE.read_bytes())
    r = subprocess.run([sys.executable, "-m", "matap", "bench", "--instances", str(inst_dir),
                        "--methods", "fcfs,first", "--objective", "cmax", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "out" / "results.csv").read_text()
    assert ",first," in rows


def test_broken_plugin_module_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "matap_broken_plugin.py").write_text("raise RuntimeError('boom')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(matap.MatapInputError, match="failed to import.*boom"):
        matap.solve(matap.load(EXAMPLE), "matap_broken_plugin:solve", "cmax")


def test_solve_warns_when_the_method_found_no_plan_to_write(tmp_path):
    """A method that ends without a plan (status unknown: a time limit hit before any plan):
    exit 0 as for any finished run, ``plan: null`` in the JSON, nothing written at --out or
    --timetable, and one stderr line saying so instead of silence."""
    (tmp_path / "matap_nothing.py").write_text(
        "from matap import Result, Status\n\n\n"
        "def solve(inst, objective, *, time_limit=None, seed=0):\n"
        "    return Result('nothing', objective, None, None, 3.0, Status.UNKNOWN, 0.01)\n")
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out, tt = tmp_path / "p.json", tmp_path / "t.csv"
    for extra in ([], ["--json"]):
        r = subprocess.run([sys.executable, "-m", "matap", "solve", str(EXAMPLE), "--method",
                            "matap_nothing:solve", "--objective", "cmax", "--out", str(out),
                            "--timetable", str(tt), *extra],
                           capture_output=True, text=True, env=env)
        assert r.returncode == 0, r.stderr
        assert not out.exists() and not tt.exists()
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "no plan" in lines[0], r.stderr
        assert f"--out {out}" in lines[0] and f"--timetable {tt}" in lines[0]
        if extra:
            assert json.loads(r.stdout)["plan"] is None
    r = subprocess.run([sys.executable, "-m", "matap", "solve", str(EXAMPLE), "--method",
                        "matap_nothing:solve", "--objective", "cmax"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stderr == ""  # nothing asked to be written: no warning


_LIARS = '''
import sys
import numpy as np
from matap import Result, State, Status

def _plan(inst, objective):
    s = State(inst, safe=True)
    while not s.done:
        t = int(np.flatnonzero(s.valid_tasks())[0])
        s.step(t, s.earliest_agents(t))
    return s.plan(), s.objective_value(objective)

def good(inst, objective, *, time_limit=None, seed=0):
    p, v = _plan(inst, objective)
    return Result("good", objective, p, v + 1000.0, None, Status.FEASIBLE, 0.0)  # value re-scored

def noplan_value(inst, objective, *, time_limit=None, seed=0):
    return Result("x", objective, None, 1.0, 1.0, Status.OPTIMAL, 0.0)

def bound_above(inst, objective, *, time_limit=None, seed=0):
    p, v = _plan(inst, objective)
    return Result("x", objective, p, v, 10 * v + 100, Status.OPTIMAL, 0.0)

def optimal_below(inst, objective, *, time_limit=None, seed=0):
    p, v = _plan(inst, objective)
    return Result("x", objective, p, v, -1e300, Status.OPTIMAL, 0.0)

def nan_bound(inst, objective, *, time_limit=None, seed=0):
    p, v = _plan(inst, objective)
    return Result("x", objective, p, float("nan"), float("nan"), Status.FEASIBLE, 0.0)

def claims_infeasible(inst, objective, *, time_limit=None, seed=0):
    p, v = _plan(inst, objective)
    return Result("x", objective, p, v, None, Status.INFEASIBLE, 0.0)

def exits(inst, objective, *, time_limit=None, seed=0):
    sys.exit(0)

def not_a_result(inst, objective, *, time_limit=None, seed=0):
    return {"value": 1.0}
'''


@pytest.mark.parametrize("fn,why", [
    ("noplan_value", "without a plan"), ("bound_above", "above its plan's value"),
    ("optimal_below", "status optimal with bound"), ("nan_bound", "not finite"),
    ("claims_infeasible", "status infeasible"), ("exits", "sys.exit(0)"),
    ("not_a_result", "not a Result")])
def test_a_plugins_claims_are_checked_not_trusted(tmp_path, monkeypatch, fn, why):
    """The evaluator re-scores a plug-in's plan; what it cannot re-score (a value without a plan,
    a bound, a status) is checked, and a contradiction is the method's error."""
    (tmp_path / "matap_liars.py").write_text(_LIARS)
    monkeypatch.syspath_prepend(str(tmp_path))
    inst = matap.load(EXAMPLE)
    good = matap.solve(inst, "matap_liars:good", "cmax")
    assert good.value == pytest.approx(matap.evaluate(inst, good.plan).cmax)
    with pytest.raises(RuntimeError, match=re.escape(why)):
        matap.solve(inst, f"matap_liars:{fn}", "cmax")


def test_a_lying_plugin_is_a_stored_failure_and_the_bench_goes_on(tmp_path):
    (tmp_path / "matap_liars.py").write_text(_LIARS)
    inst_dir = tmp_path / "inst"
    inst_dir.mkdir()
    (inst_dir / EXAMPLE.name).write_bytes(EXAMPLE.read_bytes())
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "matap", "bench", "--instances", str(inst_dir),
                        "--methods", "fcfs,matap_liars:nan_bound,matap_liars:exits,matap_liars:good",
                        "--objective", "cmax", "--out", str(tmp_path / "out"), "--no-progress"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 1 and "Traceback" not in r.stderr  # failures reported, the run finished
    import csv

    rows = {row["method"]: row for row in csv.DictReader((tmp_path / "out" / "results.csv").open())}
    assert set(rows) == {"fcfs", "matap_liars:nan_bound", "matap_liars:exits", "matap_liars:good"}
    for m in ("matap_liars:nan_bound", "matap_liars:exits"):
        assert rows[m]["status"] == "unknown" and rows[m]["value"] == "" and rows[m]["error"]
    assert (tmp_path / "out" / "report.md").exists()


@pytest.mark.parametrize("kw,what", [
    ({"time_limit": float("inf")}, "time_limit"), ({"time_limit": True}, "time_limit"),
    ({"time_limit": "1"}, "time_limit"), ({"seed": -1}, "seed"), ({"seed": 1.5}, "seed"),
    ({"seed": None}, "seed"), ({"seed": 2**40}, "seed")])
def test_the_api_checks_time_limits_and_seeds_like_the_command_line(kw, what):
    inst = matap.load(EXAMPLE)
    with pytest.raises(matap.MatapInputError, match=what):
        matap.solve(inst, "fcfs", "cmax", **kw)
