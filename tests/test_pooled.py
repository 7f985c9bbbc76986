"""The pooled model (``formulations/pooled.py``): its CP-SAT bound, proven or stopped early, is
at most the optimum found by exhaustive search (``enum``), and its plans are feasible and never
below that optimum."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from matap.formulations import bounds, enum, pooled
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance_dict


def _inst(seed: int, **kw) -> Instance:
    return Instance.from_dict(random_instance_dict(seed, **kw))


def _tol(v: float) -> float:
    return 1e-6 * max(1.0, abs(v))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans(), st.booleans())
def test_relaxation_bound_is_below_the_optimum(seed: int, objective: str, tickets: bool,
                                               circuit: bool) -> None:
    """Chains on several skills, initial ``next``, agent-specific transfers, ready times and
    (every other seed) real-valued times: the bound never exceeds the enumerated optimum."""
    inst = _inst(seed, n_tasks=(1, 6), group_size=3 if tickets else None, integer=bool(seed % 2))
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    b, status, meta = pooled.relaxation_bound(inst, objective, time_limit=2.0, circuit=circuit)
    if b is not None:
        assert b <= ref.value + _tol(ref.value), (b, ref.value, status, meta)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_stopped_relaxation_bound_and_ub_windows_stay_valid(seed: int, objective: str) -> None:
    """A tiny time limit and windows narrowed by the optimum itself (``ub``) leave the
    bound valid."""
    inst = _inst(seed, n_tasks=(3, 6), group_size=3)
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    for kw in ({"time_limit": 0.01}, {"time_limit": 2.0, "ub": ref.value, "plan": ref.plan}):
        b, _status, _meta = pooled.relaxation_bound(inst, objective, **kw)
        if b is not None:
            assert b <= ref.value + _tol(ref.value)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]),
       st.sampled_from([0.5, 0.9, 1.0, 1.2]))
def test_probe_below_a_cap(seed: int, objective: str, frac: float) -> None:
    """A probe (only relaxed solutions up to ``cap``): a proof that there is none gives a bound
    at most the optimum; a relaxed solution found is never above the cap."""
    inst = _inst(seed, n_tasks=(2, 6), group_size=3, integer=bool(seed % 2))
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    cap = frac * ref.value
    b, status, meta = pooled.relaxation_bound(inst, objective, time_limit=2.0, cap=cap)
    if b is not None:
        assert b <= ref.value + _tol(ref.value), (b, ref.value, status)
    if status == "above_cap":
        assert b > cap - _tol(cap)
    if "relaxed_value" in meta:
        assert meta["relaxed_value"] <= cap + _tol(cap)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_pooled_method_plans_are_feasible_and_never_below_the_optimum(seed: int,
                                                                      objective: str) -> None:
    inst = _inst(seed, n_tasks=(2, 6), group_size=3, integer=bool(seed % 2))
    ref = enum.solve(inst, objective)
    if ref.value is None:
        return
    r = pooled.solve(inst, objective, time_limit=2.0)
    assert r.plan is not None
    sch = evaluate(inst, r.plan)
    assert sch.feasible
    assert abs(float(sch.objective(objective)) - r.value) <= _tol(r.value)
    assert r.value >= ref.value - _tol(ref.value)
    assert r.bound <= ref.value + _tol(ref.value)
    assert r.bound >= bounds.lower_bound(inst, objective) - _tol(r.bound)
    if r.status == "optimal":
        assert abs(r.value - ref.value) <= _tol(ref.value)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 1000))
def test_pooled_model_is_exact_with_interchangeable_agents(seed: int) -> None:
    """On small data-center instances (the agents of a skill interchangeable, every skill with
    a positive entry cost on a circuit) the solved relaxation is the enumerated optimum, and
    the method's plan reaches it."""
    from matap.datacenter import generate

    inst = generate(2, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}, seed=seed)
    for obj in ("cmax", "csum"):
        ref = enum.solve(inst, obj)
        b, status, _ = pooled.relaxation_bound(inst, obj, time_limit=30.0)
        if status == "optimal":  # a time limit bounds the run, never the verdict
            assert abs(b - ref.value) <= _tol(ref.value), (obj, b, ref.value)
        r = pooled.solve(inst, obj, time_limit=30.0)
        if r.meta.get("cp_status") == "OPTIMAL":
            assert abs(r.value - ref.value) <= _tol(ref.value), (obj, r.value, ref.value)
