"""The one MDP contract (matap.mdp.ConstructionMDP): every implementation, driven with the same
random action sequences, agrees with the reference matap.mdp.State on masks, agent candidates,
earliest agents, completion times, objectives and the final plan (judged by the evaluator).

Implementations: the reference State (plain and safe), a row of the batched torch environment
(learned/env.py; skipped without torch), and the pure-Python replica of local search
(heuristics/decoder.py; the plain transition, so in safe mode only where the plain mask
cannot dead-end).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from matap.datacenter import generate
from matap.mdp import ConstructionMDP, InfeasibleInstance, State, _chains
from matap.plan import evaluate
from matap.randgen import random_instance


def _batched(inst, safe):
    pytest.importorskip("torch")
    from matap.learned.env import EnvRow

    return EnvRow(inst, safe=safe)


def _lean(inst, safe):
    from matap.heuristics.decoder import lean_state

    if safe and not _chains(inst).trivially_safe:
        return None  # the replica is the plain transition: equal to safe mode only here
    return lean_state(inst)


IMPLEMENTATIONS = {"reference": lambda inst, safe: State(inst, safe=safe), "batched": _batched,
                   "lean": _lean}


def drive(make, inst, safe: bool, seed: int) -> int:
    """Random valid actions on ``make(inst, safe)`` and on the reference; asserts agreement at
    every step; returns the number of steps taken."""
    ref = State(inst, safe=safe)
    impl = make(inst, safe)
    if impl is None:
        return 0
    assert isinstance(impl, ConstructionMDP)
    rng = np.random.default_rng(seed)
    steps = 0
    while True:
        assert impl.done == ref.done
        mask = ref.valid_tasks()
        assert np.array_equal(impl.valid_tasks(), mask)
        if ref.done or not mask.any():
            break  # finished, or a dead end of the plain mode (both agree it is one)
        t = int(rng.choice(np.flatnonzero(mask)))
        cands = ref.skill_candidates(t)
        got = impl.skill_candidates(t)
        assert [sorted(c.tolist()) for c in got] == [sorted(c.tolist()) for c in cands]
        assert tuple(impl.earliest_agents(t)) == ref.earliest_agents(t)
        agents = tuple(int(rng.choice(c)) for c in cands)
        z_ref = ref.step(t, agents)
        assert impl.step(t, agents) == pytest.approx(z_ref, abs=1e-9)
        steps += 1
    for objective in ("cmax", "csum"):
        assert impl.objective_value(objective) == pytest.approx(ref.objective_value(objective),
                                                                abs=1e-9)
    p_impl, p_ref = impl.plan(), ref.plan()
    assert [s.tolist() for s in p_impl.sequences] == [s.tolist() for s in p_ref.sequences]
    if ref.done:
        sch = evaluate(inst, p_impl)
        assert sch.feasible
        assert sch.cmax == pytest.approx(ref.objective_value("cmax"), abs=1e-6)
        assert sch.csum == pytest.approx(ref.objective_value("csum"), abs=1e-6)
    return steps


@pytest.mark.parametrize("name", list(IMPLEMENTATIONS))
@pytest.mark.parametrize("safe", [False, True])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["any", "one"]))
def test_random_instances(name, safe, seed, chains):
    inst = random_instance(seed, chain_skills=chains)
    try:
        State(inst, safe=safe)
    except InfeasibleInstance:
        return
    drive(IMPLEMENTATIONS[name], inst, safe, seed)


@pytest.mark.parametrize("name", list(IMPLEMENTATIONS))
def test_datacenter_instances(name):
    """Whole constructions on generated data-center instances (safe mode, chains)."""
    steps = 0
    for s in range(3):
        inst = generate(6, seed=100 + s)
        steps += drive(IMPLEMENTATIONS[name], inst, True, s)
    assert steps == sum(generate(6, seed=100 + s).n_tasks for s in range(3))
