"""The linear-rule study's rule (bench/studies/linear_rule.py): at the weights of a rule's
priority position it is that rule's non-delay reading, plan for plan (the registry's ``-nd``
methods as the oracle), so the features it reads and the decoding it uses are those of the
rules; the strategy never reports a worse rule than its start."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("torch")

from matap import methods as registry  # noqa: E402
from matap.bench.studies.linear_rule import feature_names, rule_values, rule_weights, tune  # noqa: E402
from matap.datacenter import generate  # noqa: E402
from matap.plan import evaluate  # noqa: E402

AGENTS = [{"DR": 2, "HW": 2, "WR": 1, "WS": 1}, {"DR": 3, "HW": 2, "WR": 2, "WS": 1},
          {"DR": 8, "HW": 8, "WR": 3, "WS": 2}]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), tickets=st.integers(1, 8), ag=st.sampled_from(AGENTS),
       version=st.sampled_from([2, 3, 4, 5]), objective=st.sampled_from(["cmax", "csum"]))
def test_the_rule_weights_give_the_rules_nondelay_plans(seed, tickets, ag, version, objective):
    insts = [generate(tickets, agents=dict(ag), seed=seed), generate(tickets, agents=dict(ag),
                                                                     seed=seed + 1)]
    F = len(feature_names(insts[0].n_skills, version))
    W = np.stack([rule_weights(r, F) for r in ("fcfs", "spt", "lpt")])
    vals, plans = rule_values(insts, W, objective, version=version, plans=True)
    for i, inst in enumerate(insts):
        for p, rule in enumerate(("fcfs", "spt", "lpt")):
            ref = registry.solve(f"{rule}-nd", inst, objective)
            plan = plans[i * 3 + p]
            assert [list(map(int, q)) for q in plan.sequences] == \
                [list(map(int, q)) for q in ref.plan.sequences], (rule, i)
            assert vals[p, i] == pytest.approx(ref.value)
            assert evaluate(inst, plan).objective(objective) == pytest.approx(vals[p, i])


def test_tuning_keeps_the_best_rule_seen():
    train = [generate(6, agents=dict(AGENTS[0]), seed=s) for s in range(4)]
    f = np.array([registry.solve("fcfs", i, "cmax").value for i in train])
    lpt = np.array([registry.solve("lpt-nd", i, "cmax").value for i in train])
    w, wv, curve = tune(train, f, gens=3, pop=4, sigma=0.3, seed=1)
    start = 100 * np.mean(lpt / f - 1)
    assert curve[0] == pytest.approx(start)
    assert wv <= start + 1e-9 and curve == sorted(curve, reverse=True)
    got = rule_values(train, w)[0]
    assert 100 * np.mean(got / f - 1) == pytest.approx(wv)
