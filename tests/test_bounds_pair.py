"""The exact two-agent block bound and the bound row of the CP-SAT model (issue 15, session 3).

Oracles: brute force over every split and order of the jobs, exhaustive search (``enum``).
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from matap.formulations import bounds, cpsat, enum
from matap.instance import Instance
from matap.randgen import random_instance_dict


def _brute_two(w, p, alpha) -> float:
    """min sum w_j C_j on two machines available from alpha: every split, every order."""
    best = np.inf
    n = len(w)
    for split in itertools.product((0, 1), repeat=n):
        tot = 0.0
        for i in (0, 1):
            jobs = [j for j in range(n) if split[j] == i]
            best_i = np.inf
            for perm in itertools.permutations(jobs):
                t, c = alpha[i], 0.0
                for j in perm:
                    t += p[j]
                    c += w[j] * t
                best_i = min(best_i, c)
            tot += best_i
        best = min(best, tot)
    return float(best)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 4), st.integers(1, 900)), min_size=1, max_size=6),
       st.tuples(st.integers(0, 500), st.integers(0, 500)))
def test_two_agent_bound_is_exact_on_two_decimal_data(jobs, alpha) -> None:
    w = np.array([float(a) for a, _ in jobs])
    p = np.array([b / 100 for _, b in jobs])
    al = np.array([a / 100 for a in alpha])
    lb = bounds.two_agent_block_bound(w, p, al)
    ref = _brute_two(w, p, np.sort(al))
    assert abs(lb - ref) <= 1e-6 * max(1.0, ref)
    assert lb >= bounds.fluid_weighted_bound(w, p, al) - 1e-6 * max(1.0, lb)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 4), st.floats(0.01, 9.0)), min_size=1, max_size=6),
       st.tuples(st.floats(0.0, 8.0), st.floats(0.0, 8.0)), st.integers(1, 50))
def test_two_agent_bound_on_a_coarse_grid_stays_below(jobs, alpha, steps) -> None:
    """Real lengths, a grid of a few steps: rounded down, never above the optimum."""
    w = np.array([float(a) for a, _ in jobs])
    p = np.array([b for _, b in jobs])
    al = np.array(alpha)
    lb = bounds.two_agent_block_bound(w, p, al, max_steps=steps)
    assert lb <= _brute_two(w, p, np.sort(al)) + 1e-7


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_pair_bound_on_small_data_center_instances(seed: int, objective: str) -> None:
    """Two robots, one workstation: every named bound (``skill_pair`` included) is at most
    the enumerated optimum."""
    from matap.datacenter import generate

    inst = generate(3 + seed % 2, agents={"DR": 2, "HW": 2 - seed % 2, "WR": 1, "WS": 1},
                    seed=seed)
    ref = enum.solve(inst, objective)
    parts = bounds.cmax_bounds(inst) if objective == "cmax" else bounds.csum_bounds(inst)
    for name, b in parts.items():
        assert b <= ref.value + 1e-6 * max(1.0, ref.value), (name, b, ref.value)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_bound_row_keeps_the_optimum(seed: int, objective: str, datacenter: bool) -> None:
    """With the combinatorial bound stated in the model, CP-SAT proves the enumerated optimum
    (random instances with chains, and small data-center instances)."""
    if datacenter:
        from matap.datacenter import generate

        inst = generate(2 + seed % 3, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=seed)
    else:
        inst = Instance.from_dict(random_instance_dict(seed, n_tasks=(2, 6), group_size=3))
    ref = enum.solve(inst, objective)
    r = cpsat.solve(inst, objective, workers=1, time_limit=60, bounds=True)
    if ref.value is None:
        assert r.status == "infeasible"
        return
    assert r.status == "optimal" and abs(r.value - ref.value) <= 1e-6 * max(1.0, ref.value)
    assert r.bound <= ref.value + 1e-6 * max(1.0, ref.value)
    if r.meta["exact_scaling"]:
        lb = bounds.lower_bound(inst, objective)
        assert r.meta["lower_bound_scaled"] is None or (
            r.meta["lower_bound_scaled"] <= lb * r.meta["scale"] + 1e-6)


def test_bound_row_needs_exact_scaling() -> None:
    """On rounded-down data a bound of the true data is not stated (it need not hold there)."""
    inst = Instance.from_dict(random_instance_dict(7, n_tasks=(4, 5), integer=False,
                                                   zero_times=False))
    m = cpsat.build(inst, "csum", max_digits=1, lower_bound=bounds.lower_bound(inst, "csum"))
    assert m.exact is False and m.info["lower_bound_scaled"] is None
    m2 = cpsat.build(inst, "csum", max_digits=1)
    assert m2.info["lower_bound_scaled"] is None


def test_params_are_checked() -> None:
    import pytest

    from matap.errors import MatapInputError

    inst = Instance.from_dict(random_instance_dict(3, n_tasks=(3, 4)))
    with pytest.raises(MatapInputError, match="no_such_parameter"):
        cpsat.solve(inst, "cmax", workers=1, params={"no_such_parameter": 1})
    r = cpsat.solve(inst, "cmax", workers=1, params={"linearization_level": 2})
    assert r.status == enum.solve(inst, "cmax").status


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_lockstep_agents_keep_the_optimum(seed: int, objective: str, lockstep: bool) -> None:
    """One WR and one WS serve the same tasks: tying their arcs leaves the enumerated optimum,
    and every feasible plan found (enum's, the heuristics') has them in the same order."""
    from matap import methods
    from matap.datacenter import generate
    from matap.plan import evaluate

    inst = generate(2 + seed % 3, agents={"DR": 1 + seed % 2, "HW": 1, "WR": 1, "WS": 1},
                    seed=seed)
    pairs = cpsat.lockstep_pairs(inst)
    assert pairs == [(inst.agent_ids.index("WR0"), inst.agent_ids.index("WS0"))]
    ref = enum.solve(inst, objective)
    r = cpsat.solve(inst, objective, workers=1, time_limit=60, lockstep=lockstep)
    assert r.status == "optimal" and abs(r.value - ref.value) <= 1e-6 * max(1.0, ref.value)
    assert r.meta["lockstep_pairs"] == (1 if lockstep else 0)
    for plan in (ref.plan, r.plan, methods.solve("spt", inst, objective).plan):
        assert evaluate(inst, plan).feasible
        for a, b in pairs:
            assert plan.sequences[a].tolist() == plan.sequences[b].tolist()


def test_lockstep_needs_sole_agents_with_the_same_tasks() -> None:
    from matap.datacenter import generate

    assert cpsat.lockstep_pairs(generate(3, agents={"DR": 2, "HW": 2, "WR": 2, "WS": 1},
                                         seed=1)) == []
    inst = Instance.from_dict(random_instance_dict(5, n_tasks=(4, 6)))
    for a, b in cpsat.lockstep_pairs(inst):
        sa, sb = int(inst.agent_skill[a]), int(inst.agent_skill[b])
        assert (inst.required[:, sa] == inst.required[:, sb]).all()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_route_bound_is_below_the_optimum(seed: int, objective: str, dc: bool) -> None:
    """The exact block routing of one skill (``skill_route``), on random instances with chains
    and on data-center instances with one or two robots: at most the enumerated optimum, and
    never below the bound it extends."""
    from matap.datacenter import generate

    if dc:
        inst = generate(2 + seed % 3, agents={"DR": 1 + seed % 2, "HW": 1 + seed % 2,
                                              "WR": 1, "WS": 1}, seed=seed)
    else:
        inst = Instance.from_dict(random_instance_dict(seed, n_tasks=(2, 6), group_size=3,
                                                       integer=bool(seed % 2)))
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    parts = bounds.cmax_bounds(inst) if objective == "cmax" else bounds.csum_bounds(inst)
    tol = 1e-6 * max(1.0, ref.value)
    assert parts["skill_route"] <= ref.value + tol
    assert parts["skill_route"] >= parts["skill_stair" if objective == "cmax" else "skill_pair"]
    if dc:
        from matap.formulations._arcs import TimeData

        s = inst.skills.index("DR")
        assert bounds.route_bound(inst, s, TimeData.of(inst), objective) is not None


def _weighted_entries(inst, seqs, ld, td) -> float:
    """sum over the blocks of ld's skill of k_J (entry transfer - cheapest entry) in a plan."""
    from matap.formulations._arcs import blocks

    blks = {b[0]: len(b) for b in blocks(inst, ld.skill)}
    pos = {int(t): k for k, t in enumerate(ld.tasks.tolist())}
    total = 0.0
    for a in inst.agents_of_skill[ld.skill].tolist():
        prev = None
        for v in seqs[a]:
            if v in blks:
                d = float(td.init[a, v]) if prev is None else float(td.trans[a][prev, v])
                total += blks[v] * (d - float(ld.busy[pos[v]] - td.duration[v]))
            prev = v
    return total


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000))
def test_entry_excess_is_below_every_plans_excess(seed: int) -> None:
    """Against every feasible plan of a tiny instance with chains (tests/oracles.all_plans):
    the assignment's weighted entry excess is at most the plan's own."""
    from oracles import all_plans

    from matap.formulations._arcs import TimeData
    from matap.plan import Plan, evaluate

    inst = Instance.from_dict(random_instance_dict(seed, n_tasks=(2, 3 + seed % 2),
                                                   group_size=2))
    td = TimeData.of(inst)
    loads = [ld for ld in bounds._data(inst)[3] if len(ld.block_w)]
    excess = {ld.skill: bounds.entry_excess(inst, ld, td) for ld in loads}
    for seqs in all_plans(inst):
        if not evaluate(inst, Plan.from_lists(seqs)).feasible:
            continue
        for ld in loads:
            assert _weighted_entries(inst, seqs, ld, td) >= excess[ld.skill] - 1e-6


def test_entry_bound_lifts_the_pair_bound_on_data_center_instances() -> None:
    """On small data-center instances (2 robots) ``skill_entry`` is above ``skill_pair`` on
    some seeds, and at most the enumerated optimum on all."""
    from matap.datacenter import generate

    lifted = 0
    for seed in range(12):
        inst = generate(3, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=seed)
        parts = bounds.csum_bounds(inst)
        opt = enum.solve(inst, "csum").value
        assert parts["skill_entry"] <= opt + 1e-6 * max(1.0, opt), seed
        lifted += parts["skill_entry"] > parts["skill_pair"] + 1e-6
    assert lifted >= 1
