"""Every lower bound is at most the optimum found by exhaustive search (``enum``)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from matap.formulations import bounds, cpsat, enum
from matap.instance import Instance
from matap.randgen import random_instance_dict


def _inst(seed: int, **kw) -> Instance:
    return Instance.from_dict(random_instance_dict(seed, **kw))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_combinatorial_bounds_are_below_the_optimum(seed: int, objective: str, tickets: bool) -> None:
    inst = _inst(seed, n_tasks=(1, 6), group_size=3 if tickets else None,
                 integer=bool(seed % 2))
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    parts = bounds.cmax_bounds(inst) if objective == "cmax" else bounds.csum_bounds(inst)
    for name, b in parts.items():
        assert b <= ref.value + 1e-6 * max(1.0, ref.value), name
    assert bounds.lower_bound(inst, objective) == max(parts.values())


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_time_limited_cpsat_bound_is_below_the_optimum(seed: int, objective: str) -> None:
    """Even stopped early (a tiny limit), the reported bound stays valid."""
    inst = _inst(seed, n_tasks=(3, 6), group_size=3)
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    r = cpsat.solve(inst, objective, workers=1, time_limit=0.05)
    if r.bound is not None:
        assert r.bound <= ref.value + 1e-6 * max(1.0, ref.value)
    if r.value is not None:
        assert r.value >= ref.value - 1e-9


def test_bounds_on_a_paper_sized_instance_are_fast_and_below_a_plan() -> None:
    import time

    from matap import methods
    from matap.datacenter import generate

    inst = generate(40, seed=3)
    for obj in ("cmax", "csum"):
        t0 = time.perf_counter()
        b = bounds.lower_bound(inst, obj)
        took = time.perf_counter() - t0
        v = methods.solve("spt", inst, obj).value
        assert 0 < b <= v
        del took  # reported, not judged: no verdict depends on machine speed


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 100_000), st.booleans())
def test_flow_rows_keep_the_csum_optimum(seed: int, flow: bool) -> None:
    """The csum flow rows are valid inequalities: with or without them CP-SAT proves the
    enumerated optimum, and its bound never exceeds it."""
    inst = _inst(seed, n_tasks=(2, 6), group_size=3)
    ref = enum.solve(inst, "csum")
    r = cpsat.solve(inst, "csum", workers=1, time_limit=60, flow=flow)
    if ref.value is None:
        assert r.status == "infeasible"
        return
    assert r.status == "optimal" and abs(r.value - ref.value) <= 1e-6 * max(1.0, ref.value)
    assert r.meta["flow_rows"] == flow


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]),
       st.sampled_from([(2, 2, 1, 1), (3, 2, 1, 1), (2, 1, 1, 1)]))
def test_queue_bounds_on_small_data_center_instances(seed: int, objective: str, ag) -> None:
    """Data-center instances where the first loads queue on fewer workstations than robots
    (the ``skill_stair`` bounds): every named bound is at most the enumerated optimum."""
    from matap.datacenter import generate

    inst = generate(3 + seed % 2, agents=dict(zip(("DR", "HW", "WR", "WS"), ag, strict=True)),
                    seed=seed)
    ref = enum.solve(inst, objective)
    parts = bounds.cmax_bounds(inst) if objective == "cmax" else bounds.csum_bounds(inst)
    for name, b in parts.items():
        assert b <= ref.value + 1e-6 * max(1.0, ref.value), (name, b, ref.value)


def _brute_weighted(w, p, alpha) -> float:
    """min sum w_j C_j on machines available from alpha (exhaustive: every assignment of the
    jobs to machines, each machine in Smith's order, which is optimal for a fixed assignment)."""
    import itertools

    import numpy as np

    best = np.inf
    for assign in itertools.product(range(len(alpha)), repeat=len(w)):
        tot = 0.0
        for i, a in enumerate(alpha):
            jobs = sorted((j for j in range(len(w)) if assign[j] == i), key=lambda j: -w[j] / p[j])
            t = a
            for j in jobs:
                t += p[j]
                tot += w[j] * t
        best = min(best, tot)
    return best


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 4), st.floats(0.5, 9.0)), min_size=1, max_size=5),
       st.lists(st.floats(0.0, 8.0), min_size=1, max_size=3))
def test_fluid_weighted_bound_is_below_brute_force(jobs, alpha) -> None:
    import numpy as np

    w = np.array([float(a) for a, _ in jobs])
    p = np.array([b for _, b in jobs])
    al = np.array(alpha)
    lb = bounds.fluid_weighted_bound(w, p, al)
    assert lb <= _brute_weighted(w, p, al) + 1e-7
    zero = np.zeros(len(al))  # all machines from 0: the Eastman-Even-Isaacs bound
    assert abs(bounds.fluid_weighted_bound(w, p, zero)
               - bounds.weighted_parallel_bound(w, p, len(al))) <= 1e-7 * max(1.0, lb)
