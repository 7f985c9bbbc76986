"""The exact `enum` method against brute force over every plan (the evaluator as judge)."""

from __future__ import annotations

import pytest
from conftest import EXAMPLES
from oracles import brute_force_optimum

from matap import methods as registry
from matap.formulations.enum import solve
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance


@pytest.mark.parametrize("seed", range(60))
@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_enum_matches_brute_force(seed, objective):
    inst = random_instance(seed, n_tasks=(2, 4), n_skills=(1, 2), agents_per_skill=(1, 2),
                           chain_skills="several" if seed % 2 else "one")
    best = brute_force_optimum(inst, objective)
    res = solve(inst, objective)
    if best is None:
        assert res.status == "infeasible" and res.plan is None
        return
    assert res.status == "optimal"
    sch = evaluate(inst, res.plan)
    assert sch.feasible
    assert sch.objective(objective) == pytest.approx(best)
    assert res.value == pytest.approx(best) and res.bound == pytest.approx(best)


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_enum_on_counterexample(objective):
    inst = Instance.load(EXAMPLES / "e5-counterexample.json")
    res = registry.solve("enum", inst, objective)
    assert res.status == "optimal"
    assert res.value == pytest.approx(brute_force_optimum(inst, objective))


def test_enum_time_limit_reports_feasible_or_unknown():
    inst = random_instance(7, n_tasks=7, n_skills=2, agents_per_skill=3, zero_times=False)
    res = solve(inst, "csum", node_limit=20)  # a node limit: the same cut on every machine
    opt = solve(inst, "csum")
    assert opt.status == "optimal"
    assert res.status in ("feasible", "unknown")
    if res.bound is not None:
        assert res.bound <= opt.value + 1e-9  # a proven bound never exceeds the optimum
    if res.plan is not None:
        from matap.plan import evaluate

        assert evaluate(inst, res.plan).objective("csum") == pytest.approx(res.value)
        assert res.value >= opt.value - 1e-9
        assert res.bound is None or res.bound <= res.value + 1e-9
    else:
        assert res.status == "unknown" and res.value is None
