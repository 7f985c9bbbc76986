"""The MDP: rewards add up to the evaluator's objectives, the valid-action conditions, and the
dead-end-safe mode (claim E5) checked against exhaustive search."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
from conftest import EXAMPLES, base_doc
from hypothesis import given, settings
from hypothesis import strategies as st

from matap.bench.studies.e5_sweep import explore, good_tasks, run, sweep_kwargs
from matap.feasibility import ChainStructure
from matap.instance import Instance
from matap.mdp import DeadEnd, InfeasibleInstance, State, objective_from_rewards, rollout
from matap.plan import evaluate
from matap.randgen import random_instance

instances = st.builds(
    lambda seed, n, zero: random_instance(seed, n_tasks=(1, n), zero_times=zero),
    st.integers(0, 10**6), st.integers(1, 9), st.sampled_from([False, False, True]),
)


def _random_rollout(state: State, rng: random.Random) -> State:
    def choose(s: State):
        t = rng.choice(np.flatnonzero(s.valid_tasks()).tolist())
        return t, [rng.choice(c.tolist()) for c in s.skill_candidates(t)]

    return rollout(state, choose)


@settings(max_examples=300, deadline=None)
@given(inst=instances, seed=st.integers(0, 10**6))
def test_rewards_match_evaluator_and_safe_mode_never_dead_ends(inst, seed):
    try:
        s = State(inst, safe=True)
    except InfeasibleInstance:
        return
    _random_rollout(s, random.Random(seed))
    sch = evaluate(inst, s.plan())
    assert sch.feasible, sch.reason
    for obj in ("csum", "cmax"):
        assert objective_from_rewards(inst, s.rewards[obj], obj) == pytest.approx(sch.objective(obj))
    # the MDP's completion times are the evaluator's
    z = {t: None for t in range(inst.n_tasks)}
    for (t, _), r in zip(s.actions, s.rewards["csum"], strict=True):
        z[t] = -r
    assert np.allclose([z[t] for t in range(inst.n_tasks)], sch.end)


@settings(max_examples=200, deadline=None)
@given(inst=instances, seed=st.integers(0, 10**6))
def test_valid_actions_satisfy_the_four_conditions(inst, seed):
    s = State(inst, safe=False)
    rng = random.Random(seed)
    while not s.done:
        valid = s.plain_valid_tasks()
        for t in range(inst.n_tasks):
            cands = s.skill_candidates(t) if s.remaining[t] else []
            # a task is valid iff it is remaining, has no remaining predecessor, every skill has
            # a candidate; candidates obey conditions 2 and 3
            expect = (bool(s.remaining[t]) and all(
                inst.pred[sk, t] < 0 or not s.remaining[inst.pred[sk, t]]
                for sk in range(inst.n_skills)) and all(len(c) for c in cands))
            assert valid[t] == expect
            for sk, c in zip(inst.task_skills[t], cands, strict=True) if s.remaining[t] else []:
                forced = [a for a in inst.agents_of_skill[sk] if s.bound[a] == t]
                assert c.tolist() == (forced or [a for a in inst.agents_of_skill[sk] if s.bound[a] < 0])
        if not valid.any():
            return  # a dead end of the plain mask (E5)
        t = rng.choice(np.flatnonzero(valid).tolist())
        agents = [rng.choice(c.tolist()) for c in s.skill_candidates(t)]
        assert s.is_valid(t, agents)
        s.step(t, agents)


def test_invalid_actions_are_refused():
    inst = Instance.from_dict(base_doc())
    s = State(inst)
    with pytest.raises(ValueError):
        s.step(1, [0, 2])  # P before its DR predecessor L
    with pytest.raises(ValueError):
        s.step(2, [0, 2])  # Q must take DR1 (its next)
    with pytest.raises(ValueError):
        s.step(0, [1])  # DR1 is bound to Q
    z = s.step(0, [0])
    assert z == 5 and s.bound[0] == 1
    with pytest.raises(ValueError):
        s.step(2, [0, 2])  # DR0 is now bound to P


def test_transition_follows_eq_3_to_5():
    inst = Instance.from_dict(base_doc())
    s = State(inst)
    s.step(2, [1, 2])  # Q with DR1, HW0: max(2+3, 1+6) + 5 = 12
    assert s.ready[1] == s.ready[2] == 12 and s.pos[1] == s.pos[2] == 2
    assert s.avail[2, 1] == 12 + 7  # eq. (4): transfers now from Q (E2)
    assert s.rewards["csum"][-1] == -12 and s.rewards["cmax"][-1] == -(12 - 2)


COUNTEREXAMPLE = EXAMPLES / "e5-counterexample.json"


def test_counterexample_dead_ends_with_the_plain_mask_only():
    inst = Instance.load(COUNTEREXAMPLE)
    plain = State(inst, safe=False)
    assert plain.plain_valid_tasks().tolist() == [False, True, True]  # B and C
    plain.step(2, [1])  # C first
    assert not plain.plain_valid_tasks().any() and not plain.done
    safe = State(inst, safe=True)
    assert safe.valid_tasks().tolist() == [False, True, False]  # only B keeps a completion
    with pytest.raises(DeadEnd):
        rollout(State(inst, safe=False), lambda s: (2, [1]) if s.remaining[2] else (0, [0, 1]))


def test_counterexample_is_minimal_in_tasks_and_agents():
    inst = Instance.load(COUNTEREXAMPLE)
    r = explore(inst)
    assert r.feasible and r.dead_states == 1 and r.safe_mismatches == 0
    assert (inst.n_tasks, inst.n_agents) == (3, 2)


def test_infeasible_instance_is_detected():
    """A, B, C need X and Y; X: A -> B, Y: C -> B; one agent per skill: whichever of A, C goes
    first binds its agent to B, and the other one can never start."""
    d = json.loads(COUNTEREXAMPLE.read_text())
    for t in d["tasks"]:
        t["skills"] = ["X", "Y"]
    d["precedence"] = [{"skill": "X", "before": "A", "after": "B"},
                       {"skill": "Y", "before": "C", "after": "B"}]
    inst = Instance.from_dict(d)
    assert not explore(inst).feasible
    with pytest.raises(InfeasibleInstance):
        State(inst, safe=True)


def test_single_linked_skill_is_trivially_safe():
    inst = Instance.from_dict(base_doc())
    assert ChainStructure(inst).trivially_safe


def _check_e5(summary: dict, *, expect_dead_ends: bool = True) -> None:
    """The E5 sweep's verdict: the safe mode is exact, dead ends need >= 2 linked skills, and
    (where the sampled instances include one) E5 is false."""
    assert summary["safe_mode_mismatches"] == 0
    for k, b in summary["by_linked_skills"].items():
        if int(k) <= 1:
            assert b["with_dead_ends"] == 0
    if expect_dead_ends:
        assert summary["instances_with_dead_ends"] >= 1  # E5 is false


def test_e5_sweep_subset():
    """8 instances of the E5 sweep (seeds 19..26: two with dead ends, none of the slow ones)."""
    _check_e5(run(8, start=19, verbose=False))


@pytest.mark.slow
def test_e5_sweep_first_60():
    """The first 60 instances of the E5 sweep (about 40 s, 3 seeds take most of it)."""
    _check_e5(run(60, verbose=False))


@pytest.mark.slow
def test_e5_sweep_full():
    _check_e5(run(500, verbose=False), expect_dead_ends=False)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), pick=st.integers(0, 10**6))
def test_safe_mask_is_exact_along_safe_rollouts(seed, pick):
    """In every state of a safe rollout (witness kept up to date), the safe mask offers exactly
    the tasks after which the exhaustive oracle finds a completion."""
    inst = random_instance(seed, n_tasks=(3, 6), n_skills=(2, 3), chain_skills="several",
                           p_link=0.7, p_multi=0.8, agents_per_skill=(1, 2))
    try:
        s = State(inst, safe=True)
    except InfeasibleInstance:
        assert not explore(inst).feasible
        return
    rng = random.Random(pick)
    memo: dict = {}
    while not s.done:
        offered = set(np.flatnonzero(s.valid_tasks()).tolist())
        assert offered == good_tasks(s, memo)
        t = rng.choice(sorted(offered))
        s.step(t, [rng.choice(c.tolist()) for c in s.skill_candidates(t)])


def test_sweep_shapes_cover_both_chain_modes():
    modes = {sweep_kwargs(s)["chain_skills"] for s in range(6)}
    assert modes == {"one", "several"}
