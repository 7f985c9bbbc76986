"""The PuLP model (CBC and HiGHS): names, windows, status mapping, circular waits."""

from __future__ import annotations

import numpy as np
import pulp
import pytest
from helpers import base_doc
from hypothesis import given, settings
from hypothesis import strategies as st

from matap.formulations import _common as C
from matap.formulations import enum, mip
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance

SOLVERS = {"cbc": mip.solve_cbc, "highs": mip.solve_highs}


def _circular_doc(zero: bool = True) -> dict:
    """Two agents of two skills, two tasks needing both: A0 t0,t1 with B0 t1,t0 is a circular
    wait, and with zero times no time constraint excludes it."""
    z = 0.0 if zero else 1.0
    return {
        "format": "matap-instance/1", "name": "circ", "skills": ["A", "B"],
        "agents": [{"id": "A0", "skill": "A"}, {"id": "B0", "skill": "B"}],
        "tasks": [{"id": "t0", "duration": z, "skills": ["A", "B"]},
                  {"id": "t1", "duration": z, "skills": ["A", "B"]}],
        "transfer": {"A": [[0, 0], [0, 0]], "B": [[0, 0], [0, 0]]},
        "initial_transfer": {"A0": [0, 0], "B0": [0, 0]},
    }


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("objective", ["cmax", "csum"])
def test_hand_instance_matches_enum(solver: str, objective: str) -> None:
    inst = Instance.from_dict(base_doc())
    ref = enum.solve(inst, objective)
    r = SOLVERS[solver](inst, objective)
    assert r.status == "optimal"
    assert r.value == pytest.approx(ref.value)
    assert r.bound == pytest.approx(ref.value, abs=1e-6)
    assert evaluate(inst, r.plan).objective(objective) == pytest.approx(r.value)


def test_export_names_read_like_the_paper(tmp_path) -> None:
    inst = Instance.from_dict(base_doc())
    path = tmp_path / "m.lp"
    mip.export_lp(inst, "cmax", str(path))
    text = path.read_text()
    # the DR chain L -> P is an arc of DR0 (DR1 is bound to Q by its `next`)
    assert "x_DR0_L_P" in text and "x_DR1_start_Q" in text
    for prefix in ("a_L:", "c_P_HW:", "d_DR_L_P:", "e_DR1_Q:", "p_DR0_start:", "cmax_Q:"):
        assert prefix in text, prefix
    assert any(line.startswith("b_") for line in text.splitlines())
    # no arc for a pair that the agent's skill does not link: HW0 never goes to L
    assert "x_HW0_start_L" not in text


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]))
def test_windows_contain_every_optimal_schedule(seed: int, objective: str) -> None:
    """Earliest starts and completion caps (the big-M data) never cut off an optimal plan."""
    inst = random_instance(seed, n_tasks=(2, 5))
    ref = enum.solve(inst, objective)
    if ref.plan is None:
        return
    td = C.TimeData.of(inst)
    arcs = C.arc_structure(inst)
    es = C.earliest_starts(inst, arcs, td)
    cap = C.completion_caps(inst, objective, td, es, C.tails(inst, td, arcs), ref.value)
    sch = evaluate(inst, ref.plan)
    assert np.all(sch.start >= es - 1e-9)
    assert np.all(sch.end <= cap + 1e-9)
    # and the safe horizon bounds every completion of every feasible plan
    assert sch.end.max(initial=0) <= C.safe_horizon(inst, td) + 1e-9


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("objective", ["cmax", "csum"])
def test_zero_times_no_circular_wait(solver: str, objective: str) -> None:
    inst = Instance.from_dict(_circular_doc())
    for pc in (True, False):
        r = SOLVERS[solver](inst, objective, precheck=pc)
        assert r.status == "optimal"
        assert evaluate(inst, r.plan).feasible
        assert r.value == pytest.approx(0.0)
    m = mip.build(inst, objective, upper_bound=False)
    assert m.info["order_rows"] > 0  # the ranks are what excludes the cycle


@pytest.mark.parametrize("solver", SOLVERS)
def test_model_itself_proves_infeasibility(solver: str) -> None:
    """Without the completability pre-check the MIP (or its arc structure) says infeasible."""
    from matap.mdp import InfeasibleInstance, State

    found = 0
    for seed in range(400):
        inst = random_instance(seed, n_tasks=(3, 5), chain_skills="several", p_link=0.9,
                               p_next=0.6, agents_per_skill=(1, 2))
        try:
            State(inst, safe=True)
            continue
        except InfeasibleInstance:
            pass
        r = SOLVERS[solver](inst, "cmax", precheck=False)
        assert r.status == "infeasible" and r.plan is None
        assert r.meta.get("source") != "completability search"
        found += 1
        if found == 2:
            break
    assert found == 2


@pytest.mark.parametrize("solver", SOLVERS)
def test_time_limited_run_reports_feasible_and_a_valid_bound(solver: str) -> None:
    """Whatever the machine's speed (1 s may find everything or nothing): the status, value and
    bound agree with each other and with an independent feasible plan (greedy's value bounds
    the optimum from above, so no valid lower bound exceeds it)."""
    from matap.heuristics.greedy import solve as greedy

    inst = random_instance(5, n_tasks=16, n_skills=3, agents_per_skill=2)
    r = SOLVERS[solver](inst, "csum", time_limit=1.0)
    g = greedy(inst, "csum").value
    assert r.status in ("feasible", "optimal", "unknown")
    if r.plan is None:
        assert r.status == "unknown" and r.value is None
    else:
        sch = evaluate(inst, r.plan)
        assert sch.feasible and sch.objective("csum") == pytest.approx(r.value)
    if r.bound is not None:
        assert r.bound <= g + 1e-6
        if r.value is not None:
            assert r.bound <= r.value + 1e-6
    if r.status == "optimal":
        assert r.bound is not None and r.bound == pytest.approx(r.value)
    elif r.status == "feasible" and r.bound is not None:
        assert r.bound < r.value - 1e-6  # PuLP's "Optimal" for an incumbent is not trusted


def test_cbc_crash_is_retried_once_without_warm_start(monkeypatch) -> None:
    inst = random_instance(2, n_tasks=5, n_skills=2, agents_per_skill=2)
    real, calls = mip._run_cbc, []

    def crash_once(m, time_limit, seed, threads, warm):
        calls.append(warm)
        if len(calls) == 1:
            raise pulp.PulpSolverError("Pulp: Error while executing cbc (signal 11)")
        return real(m, time_limit, seed, threads, warm)

    monkeypatch.setattr(mip, "_run_cbc", crash_once)
    r = mip.solve_cbc(inst, "cmax", time_limit=60)
    assert calls == [True, False] and r.meta["cbc_crashes"] == 1
    assert r.value == pytest.approx(enum.solve(inst, "cmax").value)


def test_cbc_crashing_twice_is_an_error_row_not_a_traceback(monkeypatch, tmp_path) -> None:
    from matap.bench.runner import Job, run_job

    inst = random_instance(2, n_tasks=5, n_skills=2, agents_per_skill=2)

    def crash(*a, **k):
        raise pulp.PulpSolverError("Pulp: Error while executing cbc")

    monkeypatch.setattr(mip, "_run_cbc", crash)
    with pytest.raises(RuntimeError, match="CBC failed twice"):
        mip.solve_cbc(inst, "cmax", time_limit=5)
    row, plan = run_job(Job("x", "mip", "cmax", 5.0), inst)
    assert plan is None and row["status"] == "unknown" and "CBC failed twice" in row["error"]


def test_short_limits_get_no_warm_start(monkeypatch) -> None:
    """The bundled CBC can segfault with -mips and a short -sec: no warm start below the
    threshold, a warm start above it."""
    inst = random_instance(2, n_tasks=5, n_skills=2, agents_per_skill=2)
    seen = []
    real = mip._run_cbc
    monkeypatch.setattr(mip, "_run_cbc", lambda m, tl, s, th, warm: seen.append(warm) or
                        real(m, tl, s, th, warm))
    mip.solve_cbc(inst, "cmax", time_limit=mip.WARM_START_MIN_TIME / 2)
    mip.solve_cbc(inst, "cmax", time_limit=mip.WARM_START_MIN_TIME * 20)
    assert seen == [False, True]


def test_no_incumbent_is_unknown_with_the_bound(monkeypatch) -> None:
    """CBC stopped before any solution, and no starting plan: status unknown, no value, no
    traceback."""
    inst = random_instance(2, n_tasks=5, n_skills=2, agents_per_skill=2)

    def nothing(m, time_limit, seed, threads, warm):
        m.prob.status, m.prob.sol_status = pulp.LpStatusNotSolved, pulp.LpSolutionNoSolutionFound
        return "Result - Stopped on time limit\n\nLower bound:  3.5\n"

    monkeypatch.setattr(mip, "_run_cbc", nothing)
    r = mip.solve_cbc(inst, "cmax", time_limit=5, precheck=False)
    assert r.status == "unknown" and r.plan is None and r.value is None
    assert r.bound == pytest.approx(3.5)


def test_cbc_log_parsing() -> None:
    log = ("Cbc0010I After 100 nodes\nResult - Stopped on time limit\n\nObjective value:"
           "                421.00000000\nLower bound:                    244.553\nGap:   0.42\n")
    assert mip._cbc_bound(log) == (244.553, 421.0, "Stopped on time limit")
    log2 = "Result - Optimal solution found\n\nObjective value:                63.00000000\n"
    assert mip._cbc_bound(log2) == (63.0, 63.0, "Optimal solution found")
    assert mip._cbc_bound("garbage")[0] is None


def test_symmetry_rows_keep_the_optimum() -> None:
    doc = base_doc()
    doc["agents"].append({"id": "HW1", "skill": "HW", "ready": 1.0, "next": None})
    doc["initial_transfer"]["HW1"] = doc["initial_transfer"]["HW0"]
    inst = Instance.from_dict(doc)
    assert C.twin_classes(inst) == [[2, 3]]
    m = mip.build(inst, "csum")
    assert m.info["symmetry_rows"] == 1
    a = mip.solve_highs(inst, "csum", symmetry=True)
    b = mip.solve_highs(inst, "csum", symmetry=False)
    assert a.value == pytest.approx(b.value) == pytest.approx(enum.solve(inst, "csum").value)


@pytest.mark.parametrize("method", ["mip", "mip-highs", "cpsat"])
def test_cli_solve_json_prints_one_object(method: str, tmp_path, capfd) -> None:
    import json

    from matap.cli import main

    inst_path = tmp_path / "tiny.json"
    Instance.from_dict(base_doc()).save(inst_path)
    plan_path = tmp_path / "plan.json"
    rc = main(["solve", str(inst_path), "--method", method, "--objective", "csum", "--json",
               "--out", str(plan_path)])
    out = capfd.readouterr().out  # file-descriptor level: a C library's banner would show
    assert rc == 0
    lines = out.strip().splitlines()
    assert len(lines) == 1, out
    res = json.loads(lines[0])
    assert res["status"] == "optimal" and res["value"] == pytest.approx(49.0)
    assert res["bound"] == pytest.approx(49.0, abs=1e-6) and res["plan"] == str(plan_path)


def test_cli_export(tmp_path, capsys) -> None:
    from matap.cli import main

    inst_path = tmp_path / "tiny.json"
    Instance.from_dict(base_doc()).save(inst_path)
    for fmt in ("lp", "mps"):
        out = tmp_path / f"m.{fmt}"
        assert main(["export", str(inst_path), "--objective", "csum", "--format", fmt,
                     "--out", str(out)]) == 0
        text = out.read_text()
        assert "x_DR0_L_P" in text and "d_DR_L_P" in text
    import subprocess
    import sys

    for bad in (["--objective", "nope"], ["--objective", "cmax", "--format", "xls"]):
        # a real subprocess: an escaping exception would show here (capsys never sees one)
        r = subprocess.run([sys.executable, "-m", "matap", "export", str(inst_path), *bad,
                            "--out", str(tmp_path / "bad.lp")], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "bad.lp").exists()
