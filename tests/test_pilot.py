"""The ``pilot`` method (heuristics/pilot.py): never worse than its base rule, a non-delay plan
(so never better than the best non-delay plan the exhaustive search finds), scored as the
evaluator scores it, and equal to a rollout written independently on the learned module's
batched environment (:func:`matap.learned.keep.completions`, its own non-delay reading)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import sequences
from hypothesis import given, settings
from hypothesis import strategies as st

from matap import methods as registry
from matap.datacenter import generate
from matap.heuristics.nd_search import best_nondelay
from matap.heuristics.pilot import DEFAULT_RULE
from matap.heuristics.rules import priority_order
from matap.plan import evaluate

AGENTS = [{"DR": 2, "HW": 2, "WR": 1, "WS": 1}, {"DR": 3, "HW": 2, "WR": 2, "WS": 1},
          {"DR": 8, "HW": 8, "WR": 3, "WS": 2}]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 100_000), tickets=st.integers(1, 9), ag=st.sampled_from(AGENTS),
       objective=st.sampled_from(["cmax", "csum"]),
       rule=st.sampled_from([None, "fcfs", "spt", "lpt"]))
def test_pilot_is_feasible_and_never_worse_than_its_rule(seed, tickets, ag, objective, rule):
    inst = generate(tickets, agents=dict(ag), seed=seed)
    res = registry.solve("pilot", inst, objective, rule=rule)
    base = registry.solve(f"{rule or DEFAULT_RULE[objective]}-nd", inst, objective)
    assert res.status == "feasible"
    assert evaluate(inst, res.plan).objective(objective) == pytest.approx(res.value)
    assert res.meta["base_value"] == pytest.approx(base.value)
    assert res.value <= base.value + 1e-9
    again = registry.solve("pilot", inst, objective, rule=rule)
    assert sequences(again.plan) == sequences(res.plan)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 100_000), tickets=st.integers(1, 5),
       objective=st.sampled_from(["cmax", "csum"]))
def test_pilot_is_a_nondelay_plan_no_better_than_the_best_one(seed, tickets, objective):
    inst = generate(tickets, agents=dict(AGENTS[0]), seed=seed)
    best = best_nondelay(inst, objective)
    assert best.complete
    res = registry.solve("pilot", inst, objective)
    assert res.value >= best.value - 1e-6


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 100_000), tickets=st.integers(2, 8), ag=st.sampled_from(AGENTS),
       objective=st.sampled_from(["cmax", "csum"]), rule=st.sampled_from(["fcfs", "lpt"]))
def test_pilot_equals_a_rollout_on_the_batched_environment(seed, tickets, ag, objective, rule):
    torch = pytest.importorskip("torch")
    from matap.learned.env import BatchedEnv
    from matap.learned.keep import completions
    from matap.learned.rollout import nondelay_set

    inst = generate(tickets, agents=dict(ag), seed=seed)
    order = list(priority_order(inst, rule)[0])
    rank = {t: i for i, t in enumerate(order)}
    env = BatchedEnv([inst], safe=True)
    prefix: list[int] = []
    while not env.all_done:
        nd = nondelay_set(env, env.valid_tasks())[0].nonzero().flatten().tolist()
        nd.sort(key=rank.__getitem__)
        c = nd[0]
        if len(nd) > 1:
            rest = [t for t in order if t not in prefix]
            v = completions(inst, prefix + rest, [(len(prefix), u) for u in nd], objective)
            c = nd[int(np.argmax(v.numpy() <= float(v.min()) + 1e-9))]  # ties: the rule's rank
        prefix.append(c)
        tt = torch.tensor([c])
        env.step(tt, env.join_agents(tt))
    res = registry.solve("pilot", inst, objective, rule=rule)
    assert res.value == pytest.approx(float(env.objective(objective)[0]))
    assert sequences(res.plan) == sequences(env.plans()[0])


def test_pilot_stops_at_its_time_limit_no_worse_than_its_rule():
    inst = generate(20, agents=dict(AGENTS[2]), seed=3)
    base = registry.solve("lpt-nd", inst, "cmax").value
    res = registry.solve("pilot", inst, "cmax", time_limit=0.0)
    assert res.meta["stopped"] and res.meta["steps"] == 1
    assert evaluate(inst, res.plan).objective("cmax") == pytest.approx(res.value)
    assert res.value <= base + 1e-9
    full = registry.solve("pilot", inst, "cmax")
    assert not full.meta["stopped"] and full.meta["steps"] > 1


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 100_000), tickets=st.integers(2, 12), ag=st.sampled_from(AGENTS),
       objective=st.sampled_from(["cmax", "csum"]), width=st.integers(1, 4))
def test_a_narrower_pilot_is_its_rule_at_width_1_and_never_worse_than_it(seed, tickets, ag,
                                                                         objective, width):
    inst = generate(tickets, agents=dict(ag), seed=seed)
    base = registry.solve(f"{DEFAULT_RULE[objective]}-nd", inst, objective)
    res = registry.solve("pilot", inst, objective, width=width)
    assert evaluate(inst, res.plan).objective(objective) == pytest.approx(res.value)
    assert res.value <= base.value + 1e-9
    if width == 1:
        assert sequences(res.plan) == sequences(base.plan) and res.meta["completions"] == 0
    wide = registry.solve("pilot", inst, objective, width=100)
    assert sequences(wide.plan) == sequences(registry.solve("pilot", inst, objective).plan)


def test_pilot_rule_and_width_must_be_known():
    inst = generate(2, agents=dict(AGENTS[0]), seed=0)
    with pytest.raises(ValueError, match="rule"):
        registry.solve("pilot", inst, "cmax", rule="edd")
    for w in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="width"):
            registry.solve("pilot", inst, "cmax", width=w)


def test_pilot_time_limit_is_checked_inside_a_step():
    """A budget spent within a step stops before the next completion, not after the step's
    every candidate (at 150 tickets one step took 5 s past a 0.01 s limit)."""
    inst = generate(20, agents=dict(AGENTS[2]), seed=3)
    base = registry.solve("lpt-nd", inst, "cmax")
    res = registry.solve("pilot", inst, "cmax", time_limit=0.0)
    assert res.meta["stopped"] and res.meta["steps"] == 1 and res.meta["completions"] == 1
    assert sequences(res.plan) == sequences(base.plan) and res.value == pytest.approx(base.value)
