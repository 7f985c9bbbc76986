"""``bnb`` (branch and bound with state dominance) against independent oracles: exhaustive
search (``enum``, every plan through the evaluator), CP-SAT's proven optima on data-center
instances, and brute force for the scheduling bounds it prunes with."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import brute_force_optimum

from matap import datacenter, methods
from matap.formulations import bnb, cpsat, enum
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance_dict

AGENTS = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _inst(seed: int, **kw) -> Instance:
    return Instance.from_dict(random_instance_dict(seed, **kw))


def _dc(n: int, seed: int) -> Instance:
    return datacenter.generate(n, agents=dict(AGENTS), seed=seed,
                               params=datacenter.profile("spec"))


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-6 * max(1.0, abs(b))


def _schedules(mach, jobs):
    """Every assignment of jobs to agents and every order on each agent: yields the start
    (free time plus entry) and completion of each job."""
    m, n = len(mach), len(jobs)
    for assign in itertools.product(range(m), repeat=n):
        per = [[j for j in range(n) if assign[j] == a] for a in range(m)]
        for orders in itertools.product(*[itertools.permutations(q) for q in per]):
            S = [0.0] * n
            Cc = [0.0] * n
            for a, order in enumerate(orders):
                t = mach[a]
                for j in order:
                    p, sig = jobs[j][0], jobs[j][1]
                    S[j] = t + sig
                    t += p
                    Cc[j] = t
            yield S, Cc


_jobs = st.lists(st.tuples(st.floats(0.5, 9.0), st.floats(0.0, 3.0), st.integers(1, 3)),
                 min_size=1, max_size=5)
_mach = st.lists(st.floats(0.0, 6.0), min_size=1, max_size=3)


@settings(max_examples=80, deadline=None)
@given(_jobs, _mach)
def test_spt_list_schedule_is_optimal_with_availability_times(jobs, mach) -> None:
    """The fact the bounds rest on: SPT to the agent free first minimises sum C (and so sum
    of starts, the entries being part of the lengths) on identical agents free at different
    times."""
    jobs = [(max(p, s), s, w) for p, s, w in jobs]  # the entry is part of the length
    best_c = min(sum(Cc) for _S, Cc in _schedules(mach, jobs))
    best_s = min(sum(S) for S, _C in _schedules(mach, jobs))
    order = sorted(jobs)
    got_c = bnb._spt_sum(sorted(mach), [(p, s) for p, s, _w in order])
    got_s = bnb._spt_sum(sorted(mach), [(p, s) for p, s, _w in order], starts=True)
    assert _close(got_c, best_c)
    assert _close(got_s, best_s)


@settings(max_examples=80, deadline=None)
@given(_jobs, _mach)
def test_weighted_start_bounds_are_below_brute_force(jobs, mach) -> None:
    """Both bounds on sum_j w_j S_j of the block bound (levels of SPT schedules, and Eastman,
    Even and Isaacs' bound) are at most the best schedule's value."""
    jobs = sorted((max(p, s), s, w) for p, s, w in jobs)
    best = min(sum(w * S[j] for j, (_p, _s, w) in enumerate(jobs))
               for S, _C in _schedules(mach, jobs))
    lev = sum(bnb._spt_sum(sorted(mach), [(p, s) for p, s, w in jobs if w >= k], starts=True)
              for k in range(1, 4))
    assert lev <= best + 1e-6 * max(1.0, best)
    assert bnb._eei(sorted(mach), jobs) <= best + 1e-6 * max(1.0, best)
    if len(mach) == 2:  # the dynamic programme is exact for two agents
        assert _close(bnb._two_agent_dp(sorted(mach), jobs), best)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 12.0), st.floats(0.0, 6.0)), min_size=1, max_size=6),
       st.floats(0.0, 5.0))
def test_srpt_bound_is_below_every_sequence(jobs, t0) -> None:
    """The one-agent bound (preemptive SRPT with release times) is at most the best
    non-preemptive sequence."""
    best = float("inf")
    for order in itertools.permutations(range(len(jobs))):
        t, tot = t0, 0.0
        for j in order:
            t = max(t, jobs[j][0]) + jobs[j][1]
            tot += t
        best = min(best, tot)
    assert bnb._srpt_sum(t0, sorted(jobs)) <= best + 1e-6 * max(1.0, best)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_bnb_finds_the_exhaustive_optimum(seed: int, objective: str, tickets: bool) -> None:
    inst = _inst(seed, n_tasks=(1, 6), group_size=3 if tickets else None,
                 integer=bool(seed % 2))
    ref = enum.solve(inst, objective)
    got = bnb.solve(inst, objective)
    if ref.value is None:
        assert got.status == "infeasible"
        return
    assert got.status == "optimal"
    assert _close(got.value, ref.value)
    assert _close(float(evaluate(inst, got.plan).objective(objective)), ref.value)
    assert got.meta["root_bound"] <= ref.value + 1e-6 * max(1.0, ref.value)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_bnb_matches_brute_force_without_dominance_or_start(seed: int, objective: str) -> None:
    """The cuts change no optimum: plain branch and bound from no incumbent agrees, and both
    agree with every plan of the instance judged by the evaluator."""
    inst = _inst(seed, n_tasks=(1, 4), agents_per_skill=(1, 2))
    ref = brute_force_optimum(inst, objective)
    for kw in ({}, {"dominance": False}, {"start": False}, {"memo_limit": 3}):
        got = bnb.solve(inst, objective, **kw)
        if ref is None:
            assert got.status == "infeasible", kw
        else:
            assert got.status == "optimal" and _close(got.value, ref), kw


@pytest.mark.parametrize("n,seed", [(3, 0), (4, 1), (5, 2), (6, 0)])
@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_bnb_agrees_with_cpsat_on_data_center_instances(n: int, seed: int,
                                                        objective: str) -> None:
    inst = _dc(n, seed)
    ref = cpsat.solve(inst, objective, time_limit=60)
    got = bnb.solve(inst, objective, time_limit=60)
    if ref.status == "optimal" and got.status == "optimal":
        assert _close(got.value, ref.value)
    else:  # a time limit bounds the run, never the verdict: both bounds stay valid
        assert got.bound <= ref.value + 1e-6 * ref.value
        assert ref.bound <= got.value + 1e-6 * got.value


def test_bnb_bound_along_the_optimal_construction_stays_below_the_optimum() -> None:
    """At every node on the way to an optimal plan the lower bound is at most the optimum."""
    inst = _dc(5, 1)
    res = bnb.solve(inst, "csum")
    srch = bnb._Search(inst, "csum")
    placed, free, pos, bound, cost = srch.root()
    sch = evaluate(inst, res.plan)
    order = sorted(range(inst.n_tasks), key=lambda v: (float(sch.start[v]), v))
    for v in order:
        assert srch.lower_bound(placed, free, pos, bound, cost) <= res.value + 1e-6 * res.value
        agents = [a for a in range(inst.n_agents) if v in res.plan.sequences[a].tolist()]
        z = float(sch.end[v])
        for a in agents:
            free[a], pos[a] = z, v
            bound[a] = srch.succ[v][srch.skill[a]]
        placed |= 1 << v
        cost += z
    assert _close(cost, res.value)


def test_a_time_limited_run_returns_a_plan_and_a_valid_bound() -> None:
    inst = _dc(9, 1)
    res = methods.solve("bnb", inst, "csum", time_limit=0.5)
    assert res.plan is not None and res.status in ("feasible", "optimal")
    assert res.bound <= res.value
    ref = cpsat.solve(inst, "csum", time_limit=5)
    assert res.bound <= ref.value + 1e-6 * ref.value


@pytest.mark.parametrize("n,seed", [(6, 1), (7, 1), (7, 2)])
def test_dominance_keeps_the_optimum_on_data_center_instances(n: int, seed: int) -> None:
    """The dominance cuts against plain branch and bound (no store, no start plan), on
    instances where the store cuts most of the tree."""
    inst = _dc(n, seed)
    got = bnb.solve(inst, "csum", time_limit=120)
    ref = bnb.solve(inst, "csum", dominance=False, start=False, time_limit=120)
    assert got.status == ref.status == "optimal"
    assert _close(got.value, ref.value)
    assert got.meta["cut_dominated"] > 0


def test_a_state_is_dominated_only_by_one_no_later_and_no_worse() -> None:
    inst = _dc(3, 0)
    srch = bnb._Search(inst, "csum")
    placed, free, pos, bound, cost = srch.root()
    free = [f + 5.0 for f in free]
    assert not srch._dominated(placed, free, pos, bound, cost)  # stored
    assert srch._dominated(placed, free, pos, bound, cost)  # the same state again
    later = list(free)
    later[0] += 1.0
    assert srch._dominated(placed, later, pos, bound, cost)
    assert srch._dominated(placed, free, pos, bound, cost + 1.0)
    earlier = list(free)
    earlier[0] -= 1.0
    assert not srch._dominated(placed, earlier, pos, bound, cost + 1.0)  # earlier for agent 0
    assert not srch._dominated(placed, free, pos, bound, cost - 1.0)  # cheaper so far
    moved = list(pos)
    moved[0] = 0
    assert not srch._dominated(placed, later, moved, bound, cost)  # elsewhere: another key
    # twins: swapping the states of two interchangeable agents gives the same state
    a, b = [g for g in srch.groups if len(g) > 1][0][:2]
    f2 = list(free)
    f2[a], f2[b] = free[a] + 2.0, free[b] + 3.0
    assert not srch._dominated(placed, f2, pos, bound, cost - 2.0)
    f3 = list(f2)
    f3[a], f3[b] = f2[b], f2[a]
    assert srch._dominated(placed, f3, pos, bound, cost - 2.0)
