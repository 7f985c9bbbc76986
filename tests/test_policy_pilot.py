"""``policy-pilot`` (learned/pilot.py): the policy's own order, replayed as a priority list,
rebuilds the policy's plan (so width 1 is ``policy`` and the rollout starts from its value),
the plan is never worse than the policy's, scored as the evaluator scores it, and the same
whatever the time limit leaves it to be (never worse than the policy either)."""

from __future__ import annotations

import pytest
from helpers import sequences
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("torch")

from matap import methods as registry  # noqa: E402
from matap.datacenter import generate  # noqa: E402
from matap.plan import evaluate  # noqa: E402

AGENTS = [{"DR": 2, "HW": 2, "WR": 1, "WS": 1}, {"DR": 3, "HW": 2, "WR": 2, "WS": 1},
          {"DR": 8, "HW": 8, "WR": 3, "WS": 2}]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 100_000), tickets=st.integers(1, 10), ag=st.sampled_from(AGENTS),
       objective=st.sampled_from(["cmax", "csum"]), width=st.sampled_from([None, 1, 2, 3]))
def test_policy_pilot_is_never_worse_than_the_policy(seed, tickets, ag, objective, width):
    inst = generate(tickets, agents=dict(ag), seed=seed)
    pol = registry.solve("policy", inst, objective)
    res = registry.solve("policy-pilot", inst, objective, width=width)
    assert res.status == "feasible"
    assert evaluate(inst, res.plan).objective(objective) == pytest.approx(res.value)
    assert res.meta["policy_value"] == pytest.approx(pol.value)
    assert res.value <= pol.value + 1e-9
    if width == 1:
        assert sequences(res.plan) == sequences(pol.plan) and res.meta["completions"] == 0


def test_policy_pilot_rollout_starts_from_the_policys_plan_and_stops_at_its_limit():
    from matap.heuristics.pilot import rollout
    from matap.learned.inference import solve_many
    from matap.mdp import State

    inst = generate(20, agents=dict(AGENTS[2]), seed=11)
    orders: dict = {}
    pol = solve_many([inst], "cmax", nondelay=True, orders=orders)[0]
    final, stats = rollout(State(inst, safe=True), orders[0], "cmax", width=1)
    assert sequences(final.plan()) == sequences(pol.plan) and stats["completions"] == 0
    _, stats = rollout(State(inst, safe=True), orders[0], "cmax", width=2)
    assert stats["base_value"] == pytest.approx(pol.value)
    cut = registry.solve("policy-pilot", inst, "cmax", time_limit=1e-6)
    assert cut.meta["stopped"] and cut.value <= pol.value + 1e-9
    assert evaluate(inst, cut.plan).objective("cmax") == pytest.approx(cut.value)


def test_policy_pilot_refuses_a_bad_width_and_a_checkpoint_of_the_other_objective(tmp_path):
    from matap.errors import MatapInputError
    from matap.learned.inference import default_checkpoint

    inst = generate(2, agents=dict(AGENTS[0]), seed=0)
    with pytest.raises(ValueError, match="width"):
        registry.solve("policy-pilot", inst, "cmax", width=0)
    with pytest.raises(MatapInputError, match="csum"):
        registry.solve("policy-pilot", inst, "cmax",
                       checkpoint=str(default_checkpoint("csum", True)))
