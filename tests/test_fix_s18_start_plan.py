"""The anytime exact methods never return a plan worse than the starting plan they built
(audit B1: ``mip-highs`` returned 914.76 with its own start at 763.21), and HiGHS gets that
start as its first solution."""

from __future__ import annotations

import json
import subprocess
import sys

import pulp
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matap import methods
from matap.datacenter import generate
from matap.formulations import cpsat, mip
from matap.plan import evaluate
from matap.randgen import random_instance

TOL = 1e-9


def _check_never_worse(res, inst, objective: str) -> None:
    """The result has a plan, scored as the evaluator scores it, no worse than the start."""
    assert res.plan is not None, res
    sch = evaluate(inst, res.plan)
    assert sch.feasible, sch.reason
    assert res.value == pytest.approx(float(sch.objective(objective)), rel=1e-12, abs=1e-9)
    start = res.meta["upper_bound"]
    assert start is not None
    assert res.value <= start + TOL * max(1.0, abs(start)), (res.value, start, res.meta)
    if res.bound is not None:
        assert res.bound <= res.value + TOL * max(1.0, abs(res.value))


def test_reproducer_mip_highs_c6_csum() -> None:
    """The audit's case: 6 tickets, DR=2,HW=2,WR=1,WS=1, seed 8, csum, 1 s."""
    inst = generate(6, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=8)
    for name in ("mip-highs", "mip"):
        res = methods.solve(name, inst, "csum", time_limit=1.0)
        _check_never_worse(res, inst, "csum")


def test_reproducer_from_the_command_line(tmp_path) -> None:
    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "matap", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)

    r = run("generate", "--tickets", "6", "--agents", "DR=2,HW=2,WR=1,WS=1", "--seed", "8",
            "--out", "c6.json")
    assert r.returncode == 0, r.stderr
    r = run("solve", "c6.json", "--method", "mip-highs", "--objective", "csum",
            "--time-limit", "1", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["value"] <= out["meta"]["upper_bound"] + 1e-9
    assert out["meta"]["warm_start"] is True


@pytest.mark.parametrize("method", ["mip-highs", "mip"])
@pytest.mark.parametrize("objective", ["csum", "cmax"])
@pytest.mark.parametrize("seed", [1, 5, 8])
@pytest.mark.parametrize("time_limit", [0.2, 1.0])
def test_short_time_limit_never_worse_than_start(method: str, objective: str, seed: int,
                                                 time_limit: float) -> None:
    """Data-center instances with a time limit too short to prove anything (before the fix,
    HiGHS returned a worse incumbent at 1 s on seeds 1 and 8 for csum)."""
    inst = generate(6, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed)
    res = methods.solve(method, inst, objective, time_limit=time_limit, seed=seed)
    _check_never_worse(res, inst, objective)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), objective=st.sampled_from(["csum", "cmax"]),
       method=st.sampled_from(["mip-highs", "mip"]))
def test_random_instances_never_worse_than_start(seed: int, objective: str, method: str) -> None:
    inst = random_instance(seed, n_tasks=(4, 9), n_skills=(1, 3), agents_per_skill=(1, 3))
    res = methods.solve(method, inst, objective, time_limit=0.1, seed=seed % 100)
    if res.status == "infeasible":
        assert res.plan is None
        return
    _check_never_worse(res, inst, objective)


def test_highs_receives_the_start_as_its_first_solution() -> None:
    """With a limit too short for HiGHS to find a plan of its own it still reports one (the
    start, passed by ``setSolution``), instead of no solution."""
    inst = generate(10, agents={"DR": 3, "HW": 2, "WR": 2, "WS": 1}, seed=4)
    for objective in ("csum", "cmax"):
        res = mip.solve_highs(inst, objective, time_limit=0.01)
        assert res.meta["warm_start"] is True
        assert res.meta["sol_status"] in (pulp.LpSolutionOptimal,
                                          pulp.LpSolutionIntegerFeasible), res.meta
        _check_never_worse(res, inst, objective)


def test_highs_without_a_start_sets_none() -> None:
    inst = generate(3, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=2)
    res = mip.solve_highs(inst, "csum", precheck=False)
    assert res.meta["warm_start"] is False
    assert res.status == "optimal"


def test_mip_keeps_the_start_when_the_solver_says_infeasible(monkeypatch) -> None:
    """A model the solver calls infeasible (tolerance trouble) still has its start plan."""
    inst = generate(4, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=3)

    def fake_cbc(m, *a, **k) -> str:
        m.prob.assignStatus(pulp.LpStatusInfeasible, pulp.LpSolutionInfeasible)
        return ""

    monkeypatch.setattr(mip, "_run_cbc", fake_cbc)
    res = mip.solve_cbc(inst, "csum", time_limit=1.0)
    assert res.status == "feasible"
    assert res.meta["solver_said"] == "infeasible"
    _check_never_worse(res, inst, "csum")


def test_cpsat_keeps_the_start_when_the_solver_says_infeasible(monkeypatch) -> None:
    from ortools.sat.python import cp_model

    import matap.interrupts

    inst = generate(4, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=3)
    monkeypatch.setattr(matap.interrupts, "cpsat_solve", lambda *a, **k: cp_model.INFEASIBLE)
    res = cpsat.solve(inst, "csum", time_limit=1.0)
    assert res.plan is not None and res.status == "feasible"
    assert res.meta["solver_said"] == "infeasible"
    assert evaluate(inst, res.plan).feasible


@pytest.mark.parametrize("method", ["cpsat", "bnb", "lns", "ls", "pooled"])
@pytest.mark.parametrize("seed", [1, 8])
def test_other_anytime_methods_never_worse_than_the_fast_start(method: str, seed: int) -> None:
    """Every anytime method starts from (at least) the best fast method's plan; a tiny limit
    never leaves it with something worse."""
    from matap.formulations import _common as C

    inst = generate(6, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed)
    for objective in ("csum", "cmax"):
        _, start, _ = C.upper_bound_plan(inst, objective)
        res = methods.solve(method, inst, objective, time_limit=0.2, seed=seed)
        assert res.plan is not None
        value = float(evaluate(inst, res.plan).objective(objective))
        assert res.value == pytest.approx(value, rel=1e-12, abs=1e-9)
        # lns starts from ls's plan (its hint), which starts from the fast methods' plans
        assert value <= start + TOL * max(1.0, start), (method, objective, value, start)
