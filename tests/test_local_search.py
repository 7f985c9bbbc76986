"""The local search (heuristics/local_search.py): exact representation of any plan, incremental
decoding equal to full decoding, feasibility of every accepted move, budgets and seeds."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_rules import _check_result, counterexample

from matap.cli import main
from matap.heuristics import local_search as ls
from matap.heuristics.greedy import solve as greedy_solve
from matap.heuristics.rules import RULES, priority_order, solve_rule
from matap.instance import Instance
from matap.mdp import InfeasibleInstance, State
from matap.plan import Plan, evaluate
from matap.randgen import random_instance

OBJECTIVES = ("cmax", "csum")
SLOW_OK = [HealthCheck.too_slow]


def random_feasible_plan(inst: Instance, rng: np.random.Generator) -> Plan:
    """A random feasible plan: random valid actions of the safe MDP."""
    state = State(inst, safe=True)
    while not state.done:
        t = int(rng.choice(np.flatnonzero(state.valid_tasks())))
        agents = [int(rng.choice(c)) for c in state.skill_candidates(t)]
        state.step(t, agents)
    return state.plan()


def _same_plan(p: Plan, q: Plan) -> bool:
    return all(np.array_equal(a, b) for a, b in zip(p.sequences, q.sequences, strict=True))


@settings(max_examples=60, deadline=None, suppress_health_check=SLOW_OK)
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several"]))
def test_any_feasible_plan_is_represented_exactly(seed, chains):
    """(order, pref) of a plan decodes back to the same plan, through both back-ends."""
    inst = random_instance(seed, n_tasks=(1, 9), chain_skills=chains)
    try:
        plan = random_feasible_plan(inst, np.random.default_rng(seed))
    except InfeasibleInstance:
        return
    order, pref = ls.plan_to_solution(inst, plan)
    for lean in (True, False):
        sol = ls.Decoder(inst, "csum", lean=lean).full(order, pref)
        assert _same_plan(sol.plan(), plan)
        assert sol.value == pytest.approx(evaluate(inst, plan).csum)


@settings(max_examples=60, deadline=None, suppress_health_check=SLOW_OK)
@given(seed=st.integers(0, 10**6))
def test_lean_decoder_takes_the_mdp_actions(seed):
    """On trivially safe instances the pure-Python replica decodes like matap.mdp.State."""
    inst = random_instance(seed, n_tasks=(1, 10), chain_skills="one")
    try:
        lean, mdp = ls.Decoder(inst, "cmax"), ls.Decoder(inst, "cmax", lean=False)
    except InfeasibleInstance:
        return
    assert lean.lean and not mdp.lean
    rng = np.random.default_rng(seed)
    T, S = inst.n_tasks, inst.n_skills
    for _ in range(5):
        order = rng.permutation(T)
        pref = np.full((T, S), -1, dtype=np.int64)
        for t in range(T):
            for s in inst.task_skills[t].tolist():
                if rng.random() < 0.5:
                    pref[t, s] = int(rng.choice(inst.agents_of_skill[s]))
        a, b = lean.full(order, pref), mdp.full(order, pref)
        assert a.state.actions == b.state.st.actions
        assert a.value == pytest.approx(b.value) and a.second == pytest.approx(b.second)


@settings(max_examples=30, deadline=None, suppress_health_check=SLOW_OK)
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several"]),
       objective=st.sampled_from(OBJECTIVES))
def test_incremental_decode_equals_full_decode(seed, chains, objective):
    inst = random_instance(seed, n_tasks=(3, 12), chain_skills=chains)
    try:
        srch = ls._Search(inst, objective, seed, check=False)
    except InfeasibleInstance:
        return
    order, _ = priority_order(inst, "spt")
    sol = srch.dec.full(order, np.full((inst.n_tasks, inst.n_skills), -1, dtype=np.int64))
    for _ in range(40):
        cand = srch.candidate(sol, np.inf)
        if cand is False:
            continue
        full = srch.dec.full(cand.order, cand.pref)
        assert _same_plan(cand.plan(), full.plan())
        assert cand.value == full.value and cand.second == full.second
        assert cand.pickpos == full.pickpos and cand.step_of == full.step_of
        assert np.array_equal(cand.agent, full.agent)
        if srch.rng.random() < 0.5:
            sol = cand


@settings(max_examples=40, deadline=None, suppress_health_check=SLOW_OK)
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several"]),
       objective=st.sampled_from(OBJECTIVES))
def test_solve_feasible_and_no_worse_than_its_starts(seed, chains, objective):
    """``check=True`` judges every accepted solution with the evaluator (raises otherwise)."""
    inst = random_instance(seed, n_tasks=(1, 10), chain_skills=chains, p_link=0.6)
    res = ls.solve(inst, objective, iterations=80, seed=seed, check=True, restart_after=20)
    _check_result(inst, res, objective)
    if res.status == "feasible":
        starts = [solve_rule(inst, objective, r).value for r in RULES]
        starts.append(greedy_solve(inst, objective).value)
        assert res.value <= min(starts) + 1e-9


@settings(max_examples=30, deadline=None, suppress_health_check=SLOW_OK)
@given(seed=st.integers(0, 10**6), objective=st.sampled_from(OBJECTIVES))
def test_polish_never_worsens_a_plan(seed, objective):
    inst = random_instance(seed, n_tasks=(2, 10), chain_skills="several")
    try:
        plan = random_feasible_plan(inst, np.random.default_rng(seed))
    except InfeasibleInstance:
        return
    before = evaluate(inst, plan).objective(objective)
    out = ls.polish(inst, plan, objective, iterations=60, seed=seed, check=True)
    sch = evaluate(inst, out)
    assert sch.feasible and sch.objective(objective) <= before + 1e-9


def test_polish_rejects_an_infeasible_plan():
    inst = counterexample()
    bad = Plan.from_lists([[0, 1, 2], [0, 1, 2], []])  # breaks the Y chain C -> B
    with pytest.raises(ValueError):
        ls.polish(inst, bad, "cmax", iterations=5)


def test_seeded_and_deterministic_with_iterations():
    inst = random_instance(11, n_tasks=10, chain_skills="one")
    a = ls.solve(inst, "csum", iterations=150, seed=4)
    b = ls.solve(inst, "csum", iterations=150, seed=4)
    assert _same_plan(a.plan, b.plan) and a.value == b.value
    assert a.meta["iterations"] == 150


def test_time_budget_is_respected():
    inst = random_instance(5, n_tasks=12, chain_skills="one", p_link=0.3)
    t0 = time.perf_counter()
    res = ls.solve(inst, "cmax", time_limit=0.3)
    # the search stops at its deadline; the slack only absorbs a loaded machine (a search that
    # ignored its budget would run on: no time limit bounds ls otherwise)
    assert time.perf_counter() - t0 < 0.3 + 30
    assert res.meta["iterations"] > 0 and res.time_s < 0.3 + 30


def test_improves_a_bad_plan_on_parallel_machines():
    """From the LPT plan (bad for C_sum) polishing reaches the SPT optimum of P || sum C_j."""
    from test_rules import parallel_machines

    inst = parallel_machines([5, 1, 4, 2, 3, 6], 2)
    lpt = solve_rule(inst, "csum", "lpt")
    spt = solve_rule(inst, "csum", "spt")
    assert spt.value < lpt.value
    out = ls.polish(inst, lpt.plan, "csum", iterations=2000, seed=0)
    assert evaluate(inst, out).csum == pytest.approx(spt.value)


@pytest.mark.parametrize("objective", OBJECTIVES)
def test_counterexamples(objective):
    inst = counterexample()
    _check_result(inst, ls.solve(inst, objective, iterations=50, check=True), objective)
    res = ls.solve(counterexample(n_y=1), objective, iterations=50)
    assert res.status == "infeasible" and res.plan is None


def test_cli_solve_then_evaluate(tmp_path, capsys):
    inst = random_instance(8, n_tasks=8)
    ipath, ppath = tmp_path / "inst.json", tmp_path / "p.json"
    inst.save(ipath)
    assert main(["solve", str(ipath), "--method", "ls", "--objective", "csum",
                 "--time-limit", "0.2", "--json", "--out", str(ppath)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "ls" and out["status"] == "feasible"
    assert main(["evaluate", str(ipath), str(ppath), "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["feasible"] and ev["csum"] == pytest.approx(out["value"])


@pytest.mark.parametrize("method", ["fcfs", "spt", "lpt", "greedy", "ls"])
@pytest.mark.parametrize("objective", OBJECTIVES)
def test_every_method_on_a_datacenter_instance(method, objective):
    """Through the registry, which re-scores the plan with the evaluator (and raises on an
    infeasible one)."""
    datacenter = pytest.importorskip("matap.datacenter")
    from matap import methods as registry

    inst = datacenter.generate(8, seed=2)
    opts = {"iterations": 150, "check": True} if method == "ls" else {}
    res = registry.solve(method, inst, objective, seed=1, **opts)
    assert res.status == "feasible"
    assert res.value == pytest.approx(evaluate(inst, res.plan).objective(objective))
    if method == "ls":
        assert res.value <= res.meta["start_value"] + 1e-9


def test_start_from_another_method():
    inst = random_instance(21, n_tasks=7, chain_skills="several")
    try:
        State(inst)
    except InfeasibleInstance:
        pytest.skip("instance without a plan")
    res = ls.solve(inst, "cmax", iterations=50, start="lpt", check=True)
    assert res.meta["start"].startswith("lpt")
    assert res.value <= solve_rule(inst, "cmax", "lpt").value + 1e-9
