"""Execution under uncertainty and re-planning (matap.simulate, matap simulate).

Oracles used here are independent of the simulator's own bookkeeping: the physical checks are
re-derived from the true instance and the executed times (not from the simulator's queues), the
set of tasks of each re-planning instance from the executed start times, hand-computed times for
a turned-back agent, and an exact hindsight (enum) that no execution can beat.
"""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest
from conftest import base_doc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from matap import datacenter as dc
from matap import methods as registry
from matap.cli import main
from matap.errors import MatapInputError
from matap.heuristics.replanning import stable_rule_solver
from matap.instance import Instance
from matap.plan import Plan, evaluate
from matap.randgen import random_instance
from matap.simulate import (
    Arrival,
    check_execution,
    parse_arrivals,
    release_times,
    simulate,
)
from matap.uncertainty import Spread, realize


def sim(est, true, method, objective, **kw):
    """simulate() with method ``method`` by name (the rules keep the whole tickets' priorities)."""
    solver, future = registry.replanning_solvers(method, est)
    return simulate(est, true, solver, objective, hindsight=kw.pop("hindsight", future), **kw)

ZERO = Spread(0.0, 0.0, 0.0, 0.0)
SMALL = {"DR": 3, "HW": 3, "WR": 1, "WS": 1}
TOL = 1e-6


@pytest.fixture(scope="module")
def dc8() -> Instance:
    return dc.generate(8, agents=SMALL, seed=11)


@pytest.fixture(scope="module")
def dc12() -> Instance:
    return dc.generate(12, agents=SMALL, seed=5)


# ---------------------------------------------------------------------------- independent checks
def assert_physical(true: Instance, res, release: np.ndarray | None = None) -> None:
    """Executed times obey true durations and each agent's true transfers; one agent per skill."""
    T = true.n_tasks
    assert not np.isnan(res.start).any() and not np.isnan(res.end).any()
    np.testing.assert_allclose(res.end - res.start, true.duration, atol=TOL)
    skills_seen = np.zeros((T, true.n_skills), dtype=int)
    for a, seq in enumerate(res.sequences):
        s = true.agent_skill[a]
        t_free = true.ready[a]
        prev = None
        for v in seq:
            skills_seen[v, s] += 1
            leg = true.initial_transfer[a, v] if prev is None else true.agent_transfer(a)[prev, v]
            assert res.start[v] >= t_free + leg - TOL, (true.agent_ids[a], true.task_ids[v])
            t_free, prev = res.end[v], v
    np.testing.assert_array_equal(skills_seen, true.required.astype(int))
    # precedence: the linked agent goes straight from u to v
    for s in range(true.n_skills):
        for u in np.flatnonzero(true.succ[s] >= 0):
            v = true.succ[s, u]
            a = next(a for a, q in enumerate(res.sequences) if true.agent_skill[a] == s and u in q)
            q = res.sequences[a]
            assert q.index(v) == q.index(u) + 1
    assert np.all(res.start >= res.decided_at - TOL)  # nothing before the plan that decided it
    if release is not None:
        assert np.all(res.start >= release - TOL)


def unstarted_at(res, tau: float) -> bool:
    """Some task had not started at tau (from the executed times)."""
    return bool(np.any(~((res.start < tau) | (res.end <= tau))))


# ---------------------------------------------------------------------------- zero variance
@pytest.mark.parametrize("method,objective", [("fcfs", "cmax"), ("spt", "csum"),
                                              ("lpt", "cmax"), ("greedy", "csum")])
def test_zero_variance_gives_zero_regret_and_no_replan(dc12, method, objective):
    true = realize(dc12, ZERO, 0)
    assert np.array_equal(true.duration, dc12.duration)
    plan = registry.solve(method, dc12, objective).plan
    sch = evaluate(dc12, plan)
    for threshold in (None, 0.0, 7.5):
        r = sim(dc12, true, method, objective, threshold=threshold)
        assert r.n_replans == 0 and r.regret == 0.0
        assert r.realized == pytest.approx(sch.objective(objective), abs=1e-9)
        np.testing.assert_allclose(r.start, sch.start, atol=1e-9)
        assert all(abs(c.deviation) <= 1e-9 for c in r.completions)
        assert len(r.completions) == dc12.n_tasks


# ---------------------------------------------------------------------------- physics
@pytest.mark.parametrize("variance", ["low", "high"])
@pytest.mark.parametrize("threshold", [None, 0.0, 5.0])
def test_executed_schedule_respects_true_times(dc12, variance, threshold):
    true = realize(dc12, variance, 3)
    for method, objective in (("lpt", "cmax"), ("spt", "csum")):
        r = sim(dc12, true, method, objective, threshold=threshold)
        assert_physical(true, r)
        assert check_execution(true, r, replan_times=[p.time for p in r.replans]) == []
        # never better than equation (1) on the executed sequences, which realized is judged by
        eq1 = evaluate(true, Plan.from_lists(r.sequences))
        assert eq1.feasible and r.realized >= eq1.objective(objective) - 1e-6
        assert np.all(eq1.start <= r.start + TOL)


def test_check_execution_catches_violations(dc8):
    true = realize(dc8, "high", 1)
    r = sim(dc8, true, "lpt", "cmax", threshold=0.0)
    assert check_execution(true, r) == []
    v = int(np.argmax(r.start))  # the last task: move it earlier than its agents can be there
    bad = dataclasses.replace(r, start=r.start.copy(), end=r.end.copy())
    bad.start[v] -= 1.0
    bad.end[v] -= 1.0
    assert check_execution(true, bad)
    bad2 = dataclasses.replace(r, end=r.end + 0.5)
    assert any("duration" in m for m in check_execution(true, bad2))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), threshold=st.sampled_from([None, 0.0, 0.5, 2.0]),
       method=st.sampled_from(["fcfs", "spt", "lpt", "greedy"]),
       objective=st.sampled_from(["cmax", "csum"]))
def test_random_instances_every_shape(seed, threshold, method, objective):
    """Chains on several skills, initial next, agent-specific transfers, zero times: the
    execution stays physical and every re-planning instance is a valid matap-instance/1 whose
    tasks are exactly those not started at its time."""
    est = random_instance(seed, n_tasks=(3, 8))
    true = realize(est, "high", seed)
    if registry.solve("fcfs", est, objective).plan is None:
        return  # no feasible plan at all (random instances may have none)
    r = sim(est, true, method, objective, threshold=threshold, keep_instances=True)
    assert_physical(true, r)
    assert len(r.meta["_instances"]) == r.n_replans + 1
    for inst in r.meta["_instances"][1:]:
        tau = inst.meta["replan"]["time"]
        again = Instance.from_dict(inst.to_dict())
        assert again.n_tasks == inst.n_tasks
        expect = {est.task_ids[v] for v in range(est.n_tasks)
                  if not (r.start[v] < tau or r.end[v] <= tau)}
        assert set(inst.task_ids) == expect
        assert np.all(inst.ready >= tau - TOL)
        # a chain in progress: the linked agent's next is the chain's next task
        for s in range(est.n_skills):
            for u in np.flatnonzero(est.succ[s] >= 0):
                v = est.task_ids[est.succ[s, u]]
                if v in inst.task_index and est.task_ids[u] not in inst.task_index:
                    bound = [a for a in inst.agents_of_skill[s] if inst.next_task[a] >= 0
                             and inst.task_ids[inst.next_task[a]] == v]
                    assert len(bound) == 1


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), threshold=st.sampled_from([None, 0.0, 1.0]))
def test_exact_hindsight_is_never_beaten(seed, threshold):
    """With an exact method, hindsight is the optimum of the true instance, and any execution
    (physical, so no better than eq. (1) on the true times) has regret >= 0."""
    est = random_instance(seed, n_tasks=(3, 5))
    true = realize(est, "high", seed + 1)
    if registry.solve("fcfs", est, "csum").plan is None:
        return
    r = sim(est, true, "enum", "csum", threshold=threshold)
    assert r.realized >= r.hindsight - 1e-6
    assert_physical(true, r)


# ---------------------------------------------------------------------------- thresholds
def test_threshold_zero_replans_at_every_deviation(dc12):
    true = realize(dc12, "high", 7)
    r = sim(dc12, true, "spt", "csum", threshold=0.0)
    times = {p.time for p in r.replans}
    assert r.n_replans > 0
    for c in r.completions:
        if abs(c.deviation) > 1e-9 and unstarted_at(r, c.time):
            assert c.time in times, c
    # and only at deviations
    for p in r.replans:
        assert any(c.time == p.time and abs(c.deviation) > 1e-9 for c in r.completions)


@pytest.mark.parametrize("threshold", [2.0, 7.5])
def test_replans_exactly_when_deviation_exceeds_threshold(dc12, threshold):
    true = realize(dc12, "high", 8)
    r = sim(dc12, true, "lpt", "cmax", threshold=threshold)
    times = {p.time for p in r.replans}
    for c in r.completions:
        if abs(c.deviation) > threshold + 1e-9 and unstarted_at(r, c.time):
            assert c.time in times
    for p in r.replans:
        assert max(abs(c.deviation) for c in r.completions if c.time == p.time) > threshold


def test_lower_threshold_never_fewer_first_replans(dc12):
    """A huge threshold is planning once; a threshold of 0 re-plans at the first deviation."""
    true = realize(dc12, "high", 9)
    once = sim(dc12, true, "lpt", "cmax", threshold=None)
    huge = sim(dc12, true, "lpt", "cmax", threshold=1e9)
    assert huge.n_replans == 0 and huge.realized == once.realized
    np.testing.assert_array_equal(huge.start, once.start)
    zero = sim(dc12, true, "lpt", "cmax", threshold=0.0)
    first_dev = min(c.time for c in once.completions if abs(c.deviation) > 1e-9)
    assert zero.replans[0].time == first_dev


def test_plan_once_predictions_are_the_plan(dc8):
    true = realize(dc8, "high", 2)
    plan = registry.solve("spt", dc8, "csum").plan
    pred = evaluate(dc8, plan).end
    r = sim(dc8, true, "spt", "csum", threshold=None)
    for c in r.completions:
        assert c.predicted == pytest.approx(pred[c.task])
    # plan once: each agent does exactly its planned sequence
    assert [list(map(int, s)) for s in plan.sequences] == r.sequences
    # ... and, with no re-plan, the executed times are eq. (1) on the true times, exactly
    on_true = evaluate(true, plan)
    np.testing.assert_allclose(r.start, on_true.start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.end, on_true.end, rtol=0, atol=1e-9)
    assert r.realized == pytest.approx(on_true.objective("csum"), rel=1e-12)


# ---------------------------------------------------------------------------- turned back
def _two_agents() -> tuple[Instance, Instance]:
    """One skill, agents a and b; A, W, V short, B long; all legs 4 (initial legs 0)."""
    doc = {
        "format": "matap-instance/1", "name": "turn", "skills": ["R"],
        "agents": [{"id": "a", "skill": "R"}, {"id": "b", "skill": "R"}],
        "tasks": [{"id": "A", "duration": 1.0, "skills": ["R"]},
                  {"id": "B", "duration": 3.0, "skills": ["R"]},
                  {"id": "W", "duration": 1.0, "skills": ["R"]},
                  {"id": "V", "duration": 1.0, "skills": ["R"]}],
        "transfer": {"R": [[0 if i == j else 4 for j in range(4)] for i in range(4)]},
        "initial_transfer": {"a": [0, 0, 0, 0], "b": [0, 0, 0, 0]},
    }
    est = Instance.from_dict(doc)
    d2 = copy.deepcopy(doc)
    d2["tasks"][1]["duration"] = 3.5  # B overruns by 0.5 -> re-plan at 3.5
    return est, Instance.from_dict(d2)


def _scripted(second: list[list[str]]):
    """Plan a: A, W, V and b: B first; at the re-plan the given sequences (by task id)."""
    calls = []

    def solve(inst: Instance, objective: str) -> Plan:
        calls.append(inst)
        seqs = [["A", "W", "V"], ["B"]] if len(calls) == 1 else second
        return Plan.from_lists([[inst.task_index[t] for t in s] for s in seqs])

    return solve, calls


def test_moving_agent_turned_back_pays_its_way_back():
    est, true = _two_agents()
    solve, calls = _scripted([["V"], ["W"]])
    r = simulate(est, true, solve, "cmax", threshold=0.0, hindsight=False)
    assert [p.time for p in r.replans] == [3.5]
    # the re-planning instance: a left A at 1 toward W (leg 4): 2.5 elapsed, 1.5 left
    inst = calls[1]
    assert inst.task_ids == ("W", "V")
    np.testing.assert_allclose(inst.ready, [3.5, 3.5])
    np.testing.assert_allclose(inst.initial_transfer[0], [1.5, 2.5 + 4.0])
    np.testing.assert_allclose(inst.initial_transfer[1], [4.0, 4.0])
    # executed, by hand: a back at A's place at 6, at V at 10; b idle at B from 3.5, W at 7.5
    ix = est.task_index
    assert r.start[ix["V"]] == pytest.approx(10.0) and r.start[ix["W"]] == pytest.approx(7.5)
    assert r.sequences == [[ix["A"], ix["V"]], [ix["B"], ix["W"]]]
    assert r.replans[0].diverted == 1
    assert_physical(true, r)
    # equation (1) on these sequences would start V at 1 + 4 = 5: the turn-back costs 5
    assert evaluate(true, Plan.from_lists(r.sequences)).start[ix["V"]] == pytest.approx(5.0)


def test_moving_agent_kept_on_its_leg_arrives_as_planned():
    est, true = _two_agents()
    solve, _ = _scripted([["W", "V"], []])
    r = simulate(est, true, solve, "cmax", threshold=0.0, hindsight=False)
    ix = est.task_index
    assert r.start[ix["W"]] == pytest.approx(5.0) and r.start[ix["V"]] == pytest.approx(10.0)
    assert r.replans[0].diverted == 0


def test_busy_agent_ready_is_its_estimated_completion():
    """A re-plan while b is still on B (est. 3, true 6) sees b free at 3 clipped to tau."""
    est, _ = _two_agents()
    d = est.to_dict()
    d["tasks"][0]["duration"] = 2.0  # A overruns by 1: re-plan at 2 while B runs
    d["tasks"][1]["duration"] = 6.0
    true = Instance.from_dict(d)
    solve, calls = _scripted([["W", "V"], []])
    r = simulate(est, true, solve, "cmax", threshold=0.5, hindsight=False)
    # A ends at 2 (planned 1): re-plan; B ends at 6 (the re-plan assumed 3): re-plan again,
    # since W, reached by a at 2 + 4 = 6, has not started yet
    assert [p.time for p in r.replans] == [2.0, 6.0]
    assert calls[1].ready[1] == pytest.approx(3.0)  # start 0 + estimated 3
    b_done = next(c for c in r.completions if c.task == est.task_index["B"])
    assert b_done.predicted == pytest.approx(3.0) and b_done.replan
    third = calls[2]  # at 6: a has arrived at W (transfer 0), b idle at B's place
    np.testing.assert_allclose(third.ready, [6.0, 6.0])
    assert third.initial_transfer[0, third.task_index["W"]] == 0.0
    np.testing.assert_allclose(third.initial_transfer[1], [4.0, 4.0])
    assert r.start[est.task_index["W"]] == pytest.approx(6.0)
    assert_physical(true, r)


# ---------------------------------------------------------------------------- stable rules
@pytest.mark.parametrize("rule", ["fcfs", "spt", "lpt"])
def test_stable_rule_is_the_rule_on_whole_tickets(dc12, rule):
    a = stable_rule_solver(rule, dc12)(dc12, "cmax")
    b = registry.solve(rule, dc12, "cmax").plan
    assert [s.tolist() for s in a.sequences] == [s.tolist() for s in b.sequences]


# ---------------------------------------------------------------------------- arrivals
def test_arrivals_are_scheduled(dc12):
    labels = sorted({t for t in dc12.tickets if t is not None})
    arrivals = parse_arrivals([{"time": 30.0, "ticket": labels[2]},
                               {"time": 30.0, "ticket": labels[5]},
                               {"time": 75.5, "ticket": labels[7]},
                               {"time": 5000, "ticket": labels[9]}], dc12)
    release = release_times(dc12, arrivals)
    held = release > 0
    assert held.sum() == sum(t in {labels[i] for i in (2, 5, 7, 9)} for t in dc12.tickets)
    for variance, threshold in ((ZERO, None), ("high", None), ("high", 5.0)):
        true = realize(dc12, variance, 4)
        r = sim(dc12, true, "spt", "csum", threshold=threshold, arrivals=arrivals)
        assert_physical(true, r, release)
        arr = [p for p in r.replans if p.reason == "arrival"]
        assert [p.time for p in arr] == [30.0, 75.5, 5000.0]
        assert np.all(r.decided_at[held] >= release[held])  # planned after release only
        assert np.all(r.start[release == 5000] >= 5000)
        if threshold is None:
            assert r.n_replans == 3
        assert check_execution(true, r, release) == []


def test_arrivals_input_errors():
    inst = Instance.from_dict(base_doc())
    for doc, key in (({"time": 1}, "list"), ([{"time": 1, "ticket": "nope"}], "ticket"),
                     ([{"time": -1, "ticket": "k0"}], "time"),
                     ([{"time": 1, "ticket": "k0"}, {"time": 2, "ticket": "k0"}], "twice"),
                     ([{"time": 1, "ticket": "k0", "x": 1}], "keys"),
                     ([{"time": 1, "ticket": "k1"}], "next")):
        with pytest.raises(MatapInputError, match=key):
            parse_arrivals(doc, inst)
    assert parse_arrivals([{"time": 2, "ticket": "k0"}], inst) == (Arrival(2.0, "k0"),)


# ---------------------------------------------------------------------------- CLI
def test_cli_simulate_json_out_and_realized(tmp_path, dc8, capsys):
    ip = tmp_path / "i.json"
    dc8.save(ip)
    out, real = tmp_path / "plan.json", tmp_path / "true.json"
    assert main(["simulate", str(ip), "--method", "lpt", "--objective", "cmax", "--variance",
                 "high", "--replan-threshold", "2", "--seed", "3", "--out", str(out),
                 "--realized-out", str(real), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("realized", "hindsight", "regret", "replans"):
        assert k in d
    assert d["regret"] == pytest.approx(100 * (d["realized"] - d["hindsight"]) / d["hindsight"],
                                        abs=1e-4)
    true = Instance.load(real)
    assert true.meta["realized"]["variance"] == "high"
    plan = Plan.load(out, dc8)
    sched = plan.meta["schedule"]
    assert set(sched) == set(dc8.task_ids)
    end = np.array([sched[t][1] for t in dc8.task_ids])
    assert d["realized"] == pytest.approx(max(end.max(), true.ready.max()), abs=1e-5)
    sch = evaluate(true, plan)  # the executed sequences are a feasible plan of the truth
    assert sch.feasible and np.all(sch.end <= end + 1e-6)
    # the same true times from the file give the same run
    assert main(["simulate", str(ip), "--method", "lpt", "--objective", "cmax", "--truth",
                 str(real), "--replan-threshold", "2", "--seed", "3", "--json"]) == 0
    d2 = json.loads(capsys.readouterr().out)
    assert d2["realized"] == d["realized"] and d2["replans"] == d["replans"]
    # plan once and arrivals
    ap = tmp_path / "arr.json"
    ap.write_text(json.dumps([{"time": 20, "ticket": dc8.tickets[0]}]))
    assert main(["simulate", str(ip), "--method", "spt", "--objective", "csum", "--plan-once",
                 "--arrivals", str(ap), "--json"]) == 0
    d3 = json.loads(capsys.readouterr().out)
    assert d3["replans"] == 1 and d3["replans_arrival"] == 1 and d3["threshold"] is None


@pytest.mark.parametrize("extra", [["--method", "nope"], ["--variance", "mid"],
                                   ["--replan-threshold", "-1"], ["--objective", "sum"],
                                   ["--plan-once", "--replan-threshold", "3"],
                                   ["--arrivals", "MISSING"], ["--truth", "MISSING"]])
def test_cli_simulate_bad_input_exit_2(tmp_path, dc8, capsys, extra):
    ip = tmp_path / "i.json"
    dc8.save(ip)
    args = {"--method": "lpt", "--objective": "cmax"}
    rest = list(extra)
    for k in list(args):
        if k in rest:
            continue
        rest += [k, args[k]]
    rest = [str(tmp_path / "missing.json") if x == "MISSING" else x for x in rest]
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(["simulate", str(ip), *rest]))
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1 and "Traceback" not in err
