"""Starting plans (``hint``) of the exact models, and the ``lns`` method.

Oracle: the exhaustive search ``enum`` on small random instances. A hint only changes where the
search starts, so every hint must leave the proven optimum unchanged; ``lns`` must return
evaluator-feasible plans, never worse than its start and never better than the optimum.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matap import methods
from matap.cli import main
from matap.errors import MatapInputError
from matap.formulations import _common as C
from matap.formulations import cpsat, enum, lns, mip
from matap.instance import Instance
from matap.plan import Plan, evaluate
from matap.randgen import random_instance, random_instance_dict

HINTS = ["fcfs", "spt", "lpt", "greedy", "ls", "enum", "lns"]


def _small(seed: int, n: tuple[int, int] = (2, 6)) -> Instance:
    return random_instance(seed, n_tasks=n)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]), st.sampled_from(HINTS))
def test_every_hint_leaves_the_cpsat_optimum_unchanged(seed: int, objective: str, hint: str) -> None:
    inst = _small(seed)
    ref = enum.solve(inst, objective)
    if hint in ("ls", "lns"):  # anytime methods: their plan, found in a short time
        res = methods.solve(hint, inst, objective, time_limit=0.3, seed=seed)
        hint = res.plan if res.plan is not None else None
    r = cpsat.solve(inst, objective, hint=hint, workers=1, time_limit=30)
    if ref.status == "infeasible":
        assert r.status == "infeasible" and r.plan is None
        return
    assert r.status == "optimal"
    assert r.value == pytest.approx(ref.value)
    assert evaluate(inst, r.plan).objective(objective) == pytest.approx(r.value)
    assert r.bound <= ref.value + 1e-9


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]), st.sampled_from(["spt", "ls"]))
def test_every_hint_leaves_the_mip_optimum_unchanged(seed: int, objective: str, hint: str) -> None:
    inst = _small(seed, (2, 4))
    ref = enum.solve(inst, objective)
    if hint == "ls":
        res = methods.solve(hint, inst, objective, time_limit=0.3, seed=seed)
        hint = res.plan if res.plan is not None else None
    r = mip.solve_highs(inst, objective, hint=hint, time_limit=30)
    if ref.status == "infeasible":
        assert r.status == "infeasible"
        return
    assert r.status == "optimal"
    assert r.value == pytest.approx(ref.value)
    assert r.bound <= ref.value + 1e-6 * max(1.0, abs(ref.value))


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]))
def test_a_plan_as_hint_and_the_worst_plan_as_hint(seed: int, objective: str) -> None:
    """Any feasible plan may be the hint, even a bad one (the fcfs plan reversed in its agent
    order is not needed: a random feasible plan from the rules is enough)."""
    inst = _small(seed)
    ref = enum.solve(inst, objective)
    if ref.status == "infeasible":
        return
    bad = methods.solve("fcfs", inst, objective).plan
    r = cpsat.solve(inst, objective, hint=bad, workers=1, time_limit=30)
    assert r.status == "optimal" and r.value == pytest.approx(ref.value)
    assert r.meta["hint"] == "fcfs"


def test_bad_hints_are_one_line_errors(tmp_path) -> None:
    inst = _small(3)
    with pytest.raises(MatapInputError, match="hint: unknown method 'nope'"):
        cpsat.solve(inst, "cmax", hint="nope")
    with pytest.raises(MatapInputError, match="hint: unknown method"):
        lns.solve(inst, "cmax", hint="nope")
    other = Instance.from_dict(random_instance_dict(99, n_tasks=5, n_skills=2))
    with pytest.raises(MatapInputError, match="hint:"):
        C.start_plan(inst, "cmax", Plan.from_lists([[] for _ in range(other.n_agents)]))


def test_cli_hint_errors_exit_2(tmp_path, capsys) -> None:
    a = random_instance_dict(5, n_tasks=4)
    b = random_instance_dict(6, n_tasks=4)
    a["name"], b["name"] = "inst-a", "inst-b"
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    plan_b = tmp_path / "plan-b.json"
    assert main(["solve", str(pb), "--method", "spt", "--objective", "cmax", "--out", str(plan_b)]) == 0
    capsys.readouterr()
    for hint, word in ((str(plan_b), "inst-b"), ("nope", "nope")):
        rc = main(["solve", str(pa), "--method", "cpsat", "--objective", "cmax", "--hint", hint])
        err = capsys.readouterr().err.strip()
        assert rc == 2
        assert "--hint" in err and word in err and "\n" not in err
    plan_a = tmp_path / "plan-a.json"
    assert main(["solve", str(pa), "--method", "spt", "--objective", "cmax", "--out", str(plan_a)]) == 0
    assert main(["solve", str(pa), "--method", "cpsat", "--objective", "cmax", "--hint", str(plan_a),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["status"] == "optimal"


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cmax", "csum"]), st.sampled_from([None, "fcfs"]))
def test_lns_is_feasible_and_no_worse_than_its_start(seed: int, objective: str, hint) -> None:
    inst = _small(seed, (3, 8))
    ref = enum.solve(inst, objective, time_limit=20)
    r = methods.solve("lns", inst, objective, time_limit=20, seed=seed, hint=hint, iterations=4,
                      window=3)
    if ref.status == "infeasible":
        assert r.status == "infeasible" and r.plan is None
        return
    sch = evaluate(inst, r.plan)
    assert sch.feasible
    assert r.value == pytest.approx(sch.objective(objective))
    assert r.value <= r.meta["start_value"] + 1e-9
    if ref.status == "optimal":
        assert r.value >= ref.value - 1e-9
        if r.bound is not None:
            assert r.bound <= ref.value + 1e-9


def test_lns_improves_a_poor_start_on_a_ticket_instance() -> None:
    from matap.datacenter import generate

    inst = generate(4, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=1)
    start = methods.solve("fcfs", inst, "csum")
    r = methods.solve("lns", inst, "csum", hint="fcfs", time_limit=30, seed=0, iterations=8)
    opt = cpsat.solve(inst, "csum", workers=1, time_limit=30)
    assert evaluate(inst, r.plan).feasible
    assert r.value <= start.value + 1e-9
    assert r.value >= opt.bound - 1e-6
    assert r.meta["repairs"] >= 1


def test_restricted_arcs_keep_the_incumbent() -> None:
    """The incumbent uses only arcs of its restricted structure, for every window."""
    inst = random_instance(11, n_tasks=7)
    plan = C.upper_bound_plan(inst, "csum")[0]
    full = C.arc_structure(inst)
    rng = np.random.default_rng(0)
    for _ in range(10):
        free = rng.random(inst.n_tasks) < 0.4
        arcs = lns.restricted_arcs(inst, full, plan, free)
        for a, seq in enumerate(plan.sequences):
            s = seq.tolist()
            assert (s[0] if s else C.STOP) in arcs.first[a]
            for u, v in zip(s, s[1:], strict=False):
                assert (u, v) in arcs.arcs[a]
            if s:
                assert s[-1] in arcs.last[a]
