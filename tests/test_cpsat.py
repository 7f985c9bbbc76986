"""The CP-SAT model: integer scaling and what its bound means, options, anytime behaviour."""

from __future__ import annotations

import os

import numpy as np
import pytest
from helpers import base_doc
from hypothesis import given, settings
from hypothesis import strategies as st

from matap.formulations import _common as C
from matap.formulations import cpsat, enum
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance, random_instance_dict


def test_hand_instance_optimal_both_objectives() -> None:
    inst = Instance.from_dict(base_doc())
    for obj in ("cmax", "csum"):
        r = cpsat.solve(inst, obj)
        assert r.status == "optimal"
        assert r.value == pytest.approx(enum.solve(inst, obj).value)
        assert r.meta["exact_scaling"] and r.meta["scale"] == 1


def test_choose_scale() -> None:
    def td(vals):
        a = np.asarray(vals, float)
        return C.TimeData(a, np.zeros(1), np.zeros((1, len(a))), (np.zeros((len(a), len(a))),))

    assert cpsat.choose_scale(td([1, 2, 3]), 100) == (1, True)
    assert cpsat.choose_scale(td([1.5, 2.25]), 100) == (100, True)
    assert cpsat.choose_scale(td([6.29, 50.51, 3.1]), 100) == (100, True)
    assert cpsat.choose_scale(td([1 / 3]), 100) == (1000, False)
    assert cpsat.choose_scale(td([1 / 3]), 100, max_digits=1) == (10, False)


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]))
def test_rounded_down_data_give_a_valid_bound(seed: int, objective: str) -> None:
    """With arbitrary real times the model rounds down: bound <= optimum <= value."""
    inst = Instance.from_dict(random_instance_dict(seed, n_tasks=(2, 5), integer=False,
                                                   zero_times=False))
    ref = enum.solve(inst, objective)
    r = cpsat.solve(inst, objective, workers=1, max_digits=1)
    assert r.status == ref.status or (ref.status == "optimal" and r.status == "feasible")
    if ref.value is None:
        return
    assert r.meta["exact_scaling"] is False and r.meta["scale"] == 10
    assert r.bound <= ref.value + 1e-9
    assert r.value >= ref.value - 1e-9
    assert evaluate(inst, r.plan).objective(objective) == pytest.approx(r.value)
    # one decimal kept: the rounding error per task is below 0.1 times its waits
    if r.status == "optimal":
        assert r.value == pytest.approx(ref.value)


def test_two_decimal_data_are_exact() -> None:
    doc = random_instance_dict(3, n_tasks=5, integer=False, zero_times=False)
    for t in doc["tasks"]:
        t["duration"] = round(t["duration"], 2)
    for k in ("transfer", "initial_transfer", "agent_transfer"):
        for key, val in (doc.get(k) or {}).items():
            doc[k][key] = np.round(np.asarray(val), 2).tolist()
    for a in doc["agents"]:
        a["ready"] = round(a["ready"], 2)
    inst = Instance.from_dict(doc)
    for obj in ("cmax", "csum"):
        r = cpsat.solve(inst, obj, workers=1)
        assert r.meta["exact_scaling"] and r.meta["scale"] == 100
        assert r.status == "optimal"
        assert r.value == pytest.approx(enum.solve(inst, obj).value)


def test_zero_times_exclude_circular_waits() -> None:
    found = 0
    for seed in range(60):
        inst = random_instance(seed, zero_times=True, n_tasks=(3, 6), chain_skills="several")
        for pc in (True, False):
            r = cpsat.solve(inst, "csum", workers=1, precheck=pc)
            if r.plan is not None:
                assert evaluate(inst, r.plan).feasible
                assert r.value == pytest.approx(0.0)
                found += pc
    assert found > 10


def test_default_workers_and_options() -> None:
    inst = random_instance(11, n_tasks=6)
    r = cpsat.solve(inst, "cmax")
    cores = os.cpu_count() or 1
    assert r.meta["workers"] == (max(cores, cpsat.CMAX_MIN_WORKERS) if cores > 1 else 1)
    assert cpsat.solve(inst, "csum").meta["workers"] == cores
    r1 = cpsat.solve(inst, "cmax", workers=1, symmetry=False, no_overlap=False,
                     cumulative=False)
    assert r1.meta["workers"] == 1
    assert r1.value == pytest.approx(r.value)
    assert r.meta["hint"] is not None


def test_symmetry_breaking_for_twins() -> None:
    doc = base_doc()
    doc["agents"].append({"id": "HW1", "skill": "HW", "ready": 1.0, "next": None})
    doc["initial_transfer"]["HW1"] = doc["initial_transfer"]["HW0"]
    inst = Instance.from_dict(doc)
    cpm = cpsat.build(inst, "csum")
    assert cpm.info["symmetry_rows"] == 1
    for obj in ("cmax", "csum"):
        a = cpsat.solve(inst, obj, workers=1)
        b = cpsat.solve(inst, obj, workers=1, symmetry=False)
        assert a.value == pytest.approx(b.value) == pytest.approx(enum.solve(inst, obj).value)


def test_anytime_on_a_larger_instance() -> None:
    from matap import datacenter

    inst = datacenter.generate(10, agents={"DR": 3, "HW": 3, "WR": 2, "WS": 1}, seed=1)
    from matap.heuristics.greedy import solve as greedy

    r = cpsat.solve(inst, "csum", time_limit=2.0)
    assert r.status in ("feasible", "optimal")  # the hint is an incumbent on any machine
    assert evaluate(inst, r.plan).objective("csum") == pytest.approx(r.value)
    # whatever 2 s achieve on this machine: a valid bound never exceeds any feasible value
    assert r.bound is not None and 0 < r.bound <= r.value + 1e-6
    assert r.bound <= greedy(inst, "csum").value + 1e-6
    if r.status == "optimal":
        assert r.bound == pytest.approx(r.value)


@pytest.mark.slow
def test_paper_sized_instance_reports_incumbent_and_bound() -> None:
    from matap import datacenter

    inst = datacenter.generate(40, seed=0)  # 8/8/3/2 agents, about 100 tasks
    assert inst.n_agents == 21
    for obj in ("cmax", "csum"):
        r = cpsat.solve(inst, obj, time_limit=30.0)
        assert r.plan is not None and evaluate(inst, r.plan).feasible
        assert r.bound is not None and r.bound <= r.value


def test_canonical_plan_keeps_the_schedule_and_orders_twins() -> None:
    from matap.plan import Plan

    doc = base_doc()
    doc["agents"].append({"id": "HW1", "skill": "HW", "ready": 1.0, "next": None})
    doc["initial_transfer"]["HW1"] = doc["initial_transfer"]["HW0"]
    inst = Instance.from_dict(doc)
    p = Plan.from_lists([[0, 1], [2], [], [2, 1]])  # HW1 works, HW0 idles: breaks the rows
    c = C.canonical_plan(inst, p)
    assert [s.tolist() for s in c.sequences] == [[0, 1], [2], [2, 1], []]
    a, b = evaluate(inst, p), evaluate(inst, c)
    assert a.feasible and b.feasible and a.csum == b.csum and a.cmax == b.cmax


def test_complete_hint_is_the_first_solution() -> None:
    """Every variable is hinted, so CP-SAT can start from the heuristic plan at once."""
    from ortools.sat.python import cp_model

    from matap import datacenter

    inst = datacenter.generate(6, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=2)
    ub, val, _ = C.upper_bound_plan(inst, "csum")
    cpm = cpsat.build(inst, "csum", hint=ub, ub_plan=ub)
    s = cp_model.CpSolver()
    s.parameters.fix_variables_to_their_hinted_value = True
    s.parameters.num_workers = 1
    assert s.Solve(cpm.model) == cp_model.OPTIMAL
    assert s.ObjectiveValue() / cpm.scale == pytest.approx(val)
    hinted = {h for h in cpm.model.Proto().solution_hint.vars}
    assert hinted == set(range(len(cpm.model.Proto().variables)))


@pytest.mark.parametrize("seed", range(4))
def test_cmax_portfolio_keeps_the_optimum(seed: int) -> None:
    """C_max on 2+ workers runs ``CMAX_SUBSOLVERS`` on at least ``CMAX_MIN_WORKERS`` threads;
    one worker, or a ``params`` choice, keeps what was asked; every setting proves enum's
    optimum."""
    inst = random_instance(300 + seed, n_tasks=(4, 6), chain_skills="several", p_link=0.5)
    opt = enum.solve(inst, "cmax").value
    runs = {
        "default": cpsat.solve(inst, "cmax", workers=2),
        "one worker": cpsat.solve(inst, "cmax", workers=1),
        "lp": cpsat.solve(inst, "cmax", workers=2, params={"subsolvers": ["default_lp"]}),
    }
    assert runs["default"].meta["subsolvers"] == list(cpsat.CMAX_SUBSOLVERS)
    assert runs["default"].meta["workers"] == cpsat.CMAX_MIN_WORKERS
    assert runs["one worker"].meta["subsolvers"] is None
    assert runs["one worker"].meta["workers"] == 1
    assert runs["lp"].meta["subsolvers"] == ["default_lp"]
    assert runs["lp"].meta["workers"] == 2
    for name, r in runs.items():
        assert r.status == "optimal", name
        assert r.value == pytest.approx(opt), name
    # C_sum keeps CP-SAT's own portfolio and the workers asked for
    r = cpsat.solve(inst, "csum", workers=2)
    assert r.meta["subsolvers"] is None and r.meta["workers"] == 2
