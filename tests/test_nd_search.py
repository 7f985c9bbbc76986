"""The best non-delay plan (``matap.heuristics.nd_search``) against independent oracles: the
plain enumeration of every non-delay plan (no pruning, its own candidate rule written from the
definition), the optimum over every plan, and the ``-nd`` rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from oracles import brute_force_optimum

from matap import methods
from matap.datacenter import generate
from matap.heuristics.nd_search import best_nondelay
from matap.mdp import FeasibilityUnknown, InfeasibleInstance, State
from matap.plan import evaluate
from matap.randgen import random_instance


def _earliest(state: State, t: int) -> float:
    """Earliest start of task t from the definition: per required skill the smallest avail of
    an agent that may take it (the bound one where one is bound), the latest over the skills."""
    inst = state.inst
    out = 0.0
    for s in inst.task_skills[t].tolist():
        b = int(state.bound_at[s, t])
        if b >= 0:
            out = max(out, float(state.avail[b, t]))
            continue
        free = [a for a in inst.agents_of_skill[s].tolist() if state.bound[a] < 0]
        out = max(out, min((float(state.avail[a, t]) for a in free), default=np.inf))
    return out


def _join(state: State, t: int) -> tuple[int, ...]:
    """The join agents from the definition: the common start y, then per skill the lowest-index
    allowed agent there by y."""
    cands = state.skill_candidates(t)
    y = max(min(float(state.avail[a, t]) for a in c) for c in cands)
    return tuple(min(int(a) for a in c if state.avail[a, t] <= y + 1e-9) for c in cands)


def _all_nondelay_values(inst, objective: str) -> list[float]:
    """The objective of every non-delay plan (exhaustive, no pruning)."""
    # (each leaf is evaluated from its plan, not from the search's running sums)
    out: list[float] = []

    def rec(st: State) -> None:
        if st.done:
            out.append(evaluate(inst, st.plan()).objective(objective))
            return
        valid = np.flatnonzero(st.valid_tasks())
        est = {int(t): _earliest(st, int(t)) for t in valid}
        lo = min(est.values())
        for t, e in est.items():
            if e <= lo + 1e-9:
                nxt = st.copy()
                nxt.step(t, _join(nxt, t))
                rec(nxt)

    rec(State(inst, safe=True))
    return out


def _feasible(inst) -> bool:
    try:
        State(inst, safe=True)
    except (InfeasibleInstance, FeasibilityUnknown):
        return False
    return True


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), objective=st.sampled_from(["csum", "cmax"]),
       kind=st.sampled_from(["one", "any", "dc"]))
def test_search_finds_the_best_of_every_nondelay_plan(seed: int, objective: str,
                                                      kind: str) -> None:
    """Random instances with small integer times and agents ready at 0 (many ties: several
    non-delay plans) and data-center instances of 2-4 tickets (up to about 200 plans)."""
    if kind == "dc":
        inst = generate(2 + seed % 3, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed)
    else:
        inst = random_instance(seed, n_tasks=(3, 7), n_skills=3, agents_per_skill=(1, 3),
                               chain_skills=kind, max_time=3, p_ready=0.0)
    if not _feasible(inst):
        return
    res = best_nondelay(inst, objective)
    values = _all_nondelay_values(inst, objective)
    assert res.complete
    assert res.value == pytest.approx(min(values))
    sch = evaluate(inst, res.plan)
    assert sch.feasible and sch.objective(objective) == pytest.approx(res.value)
    # the plan is non-delay: replaying its order, every task is an earliest valid one
    st_ = State(inst, safe=True)
    for t in res.order:
        valid = np.flatnonzero(st_.valid_tasks())
        assert _earliest(st_, t) <= min(_earliest(st_, int(u)) for u in valid) + 1e-9
        st_.step(t, _join(st_, t))
    assert evaluate(inst, st_.plan()).objective(objective) == pytest.approx(res.value)


@pytest.mark.parametrize("seed", range(6))
def test_never_better_than_the_optimum_never_worse_than_the_rule(seed: int) -> None:
    inst = random_instance(100 + seed, n_tasks=(3, 5), n_skills=2, agents_per_skill=(1, 2),
                           chain_skills="any")
    if not _feasible(inst):
        pytest.skip("no feasible plan")
    for objective, rule in (("csum", "spt-nd"), ("cmax", "lpt-nd")):
        res = best_nondelay(inst, objective)
        opt = brute_force_optimum(inst, objective)
        assert res.value >= opt - 1e-6
        assert res.value <= methods.solve(rule, inst, objective).value + 1e-6


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_node_limit_returns_a_plan_no_worse_than_the_rule(objective: str) -> None:
    inst = generate(8, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=77)
    rule = "spt-nd" if objective == "csum" else "lpt-nd"
    cut = best_nondelay(inst, objective, node_limit=1)
    assert not cut.complete and evaluate(inst, cut.plan).feasible
    assert cut.value == pytest.approx(methods.solve(rule, inst, objective).value)
    more = best_nondelay(inst, objective, node_limit=3000)
    assert more.value <= cut.value + 1e-9
    with pytest.raises(ValueError):
        best_nondelay(inst, objective, node_limit=0)
