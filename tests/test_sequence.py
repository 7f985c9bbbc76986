"""``seq-exact`` and ``seq-ls``: the methods for single-agent sequencing instances.

Oracles: the exhaustive search ``enum`` and the brute force of ``tests/oracles.py`` on small
random instances of the form (one agent per skill, tasks of one skill each; chains, ``next``,
ready times, agent transfers, real-valued times); on the TSPLIB imports the published optimal
tour length and the importer's own latency of the node order (``importers.latency``), which
is independent of matap's evaluator.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import brute_force_optimum

from matap import methods
from matap.cli import main
from matap.errors import MatapInputError
from matap.formulations import importers, trp
from matap.heuristics import sequence
from matap.instance import Instance
from matap.plan import evaluate
from matap.randgen import random_instance

EXT = Path("/work/shared/benchmarks/external")
if not EXT.exists():
    EXT = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "external"


def _seq_instance(seed: int, n: tuple[int, int] = (1, 7), integer: bool = True) -> Instance:
    return random_instance(seed, n_tasks=n, agents_per_skill=1, p_multi=0.0, integer=integer)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_seq_exact_equals_enum(seed: int, objective: str, integer: bool) -> None:
    inst = _seq_instance(seed, integer=integer)
    ref = methods.solve("enum", inst, objective)
    r = methods.solve("seq-exact", inst, objective, seed=seed)
    assert ref.status == "optimal"  # instances of this form always have a plan
    assert r.status == "optimal"
    assert r.value == pytest.approx(ref.value, rel=1e-9, abs=1e-9)
    assert r.bound == pytest.approx(r.value, rel=1e-9, abs=1e-9)
    assert evaluate(inst, r.plan).feasible


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_seq_exact_equals_brute_force(seed: int, objective: str) -> None:
    inst = _seq_instance(seed, n=(1, 6))
    r = methods.solve("seq-exact", inst, objective)
    assert r.value == pytest.approx(brute_force_optimum(inst, objective), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_walk_bound_is_at_most_the_optimum(seed: int, objective: str, integer: bool) -> None:
    inst = _seq_instance(seed, n=(2, 8), integer=integer)
    ref = methods.solve("enum", inst, objective)
    for p in sequence.sequencing_problems(inst):
        c, w = trp.arc_costs(p), trp.weights(p.size, objective)
        order, _ = sequence.search(p, objective, starts=1)
        ub = trp._path_cost(c, w, [v + 1 for v in order])
        for lam_seed in range(3):  # any multipliers give a valid bound, the tuned ones too
            lam = np.random.default_rng(lam_seed).normal(0, 5, p.size + 1) * (lam_seed > 0)
            lam[0] = 0.0
            tab = trp.walk_tables(c, w, lam)
            assert tab[0][0, 0] + lam[1:].sum() <= ub + 1e-7
        lb, _ = trp.walk_bound(c, w, ub)
        assert lb <= ub + 1e-7
    r = methods.solve("seq-exact", inst, objective)
    walk = r.meta.get("walk_bound")
    if walk is not None:  # one agent: its bound plus nothing else
        assert walk <= ref.value + 1e-7


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]), st.booleans())
def test_seq_ls_feasible_and_never_below_the_optimum(seed: int, objective: str, integer: bool) -> None:
    inst = _seq_instance(seed, n=(1, 8), integer=integer)
    ref = methods.solve("enum", inst, objective)
    r = methods.solve("seq-ls", inst, objective, seed=seed, starts=2)  # the registry re-scores it
    assert evaluate(inst, r.plan).feasible
    assert r.value >= ref.value - 1e-9
    assert r.status == "feasible"


def test_seq_ls_is_reproducible_without_a_time_limit() -> None:
    inst = _seq_instance(7, n=(8, 8))
    a = methods.solve("seq-ls", inst, "csum", seed=3, starts=2)
    b = methods.solve("seq-ls", inst, "csum", seed=3, starts=2)
    assert [s.tolist() for s in a.plan.sequences] == [s.tolist() for s in b.plan.sequences]


def test_segment_data_match_the_evaluator() -> None:
    """The O(1) concatenation data of every segment (forward and reversed) against a direct
    computation of the same block order."""
    inst = _seq_instance(11, n=(7, 7), integer=False)
    rng = np.random.default_rng(0)
    for p in sequence.sequencing_problems(inst):
        bl = sequence._Blocks(p)
        seq = np.r_[0, rng.permutation(np.arange(1, bl.nb + 1)), bl.nb + 1]
        s = sequence._Seq(bl, seq)
        for a in range(1, bl.nb + 1):
            for b in range(a, bl.nb + 1):
                for rev in (False, True):
                    elems = seq[a:b + 1].tolist()[::-1] if rev else seq[a:b + 1].tolist()
                    t, tot, w, prev = 0.0, 0.0, 0, None
                    for e in elems:
                        for v in bl.chains[e - 1]:
                            t += (0.0 if prev is None else p.transfer[prev, v]) + p.duration[v]
                            tot += t
                            w += 1
                            prev = v
                    D, C, W, *_ = (s.rev if rev else s.seg)(np.array([a]), np.array([b]))
                    assert (D[0], C[0], W[0]) == pytest.approx((t, tot, w))


def _tsplib(name: str) -> Instance:
    return Instance.from_dict(importers.from_tsplib(EXT / "mlp-tsplib" / f"{name}.tsp", closing=True))


@pytest.mark.skipif(not EXT.exists(), reason="shared/benchmarks/external not present")
def test_tsplib_semantics_burma14() -> None:
    """csum of the plan (RET last) is the minimum latency with the return, as the importer's own
    latency of the node order computes it; cmax is TSPLIB's optimal tour length 3323."""
    inst = _tsplib("burma14")
    data = importers.read_tsplib(EXT / "mlp-tsplib" / "burma14.tsp")
    r = methods.solve("seq-exact", inst, "csum", time_limit=60)
    assert r.status == "optimal"
    order = r.plan.sequences[0].tolist()
    assert inst.task_ids[order[-1]] == "RET"
    nodes = [0] + [int(inst.task_ids[v][1:]) - 1 for v in order[:-1]]
    assert r.value == pytest.approx(importers.latency(data["distance"], nodes, closing=True))
    c = methods.solve("seq-exact", inst, "cmax", time_limit=60)
    assert c.status == "optimal" and c.value == pytest.approx(3323)
    ls = methods.solve("seq-ls", inst, "csum", starts=2)
    assert ls.value >= r.value - 1e-9


def test_other_instances_get_one_line() -> None:
    multi = random_instance(3, n_tasks=(4, 4), agents_per_skill=1, p_multi=1.0, n_skills=(2, 2))
    two = random_instance(3, n_tasks=(4, 4), agents_per_skill=(2, 2), p_multi=0.0, n_skills=(1, 1))
    for name in ("seq-exact", "seq-ls"):
        with pytest.raises(MatapInputError, match=f"needs 2 skills.*{name} applies only") as e:
            methods.solve(name, multi, "csum")
        assert "\n" not in str(e.value)
        with pytest.raises(MatapInputError, match=f"has 2 agents.*{name} applies only"):
            methods.solve(name, two, "cmax")


def test_cli_bad_input_exit_2(tmp_path, capsys) -> None:
    multi = random_instance(3, n_tasks=(4, 4), agents_per_skill=1, p_multi=1.0, n_skills=(2, 2))
    path = tmp_path / "dc.json"
    multi.save(path)
    out = tmp_path / "plan.json"
    for name in ("seq-exact", "seq-ls"):
        rc = main(["solve", str(path), "--method", name, "--objective", "csum", "--out", str(out)])
        err = capsys.readouterr().err
        assert rc == 2
        assert err.count("\n") == 1 and "Traceback" not in err and "single-agent" in err
        assert not out.exists()
    one = _seq_instance(5, n=(5, 5))
    p1 = tmp_path / "seq.json"
    one.save(p1)
    assert main(["solve", str(p1), "--method", "seq-exact", "--objective", "csum", "--out", str(out)]) == 0
    assert out.exists()
    with pytest.raises(MatapInputError, match="starts"):
        methods.solve("seq-ls", one, "csum", starts=0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.sampled_from(["cmax", "csum"]))
def test_a_closing_task_is_last_for_greedy_and_the_optimum(seed: int, objective: str) -> None:
    """A task whose transfers out exceed the file order's objective (how the TSPLIB imports
    model RET) is flagged by must_be_last, greedy does it last, and so does every optimum."""
    doc = random_instance(seed, n_tasks=(3, 7), agents_per_skill=1, p_multi=0.0, n_skills=(1, 1),
                          p_link=0.0, p_next=0.0).to_dict()
    T = len(doc["tasks"])
    base = Instance.from_dict(doc)
    p = sequence.sequencing_problems(base)[0]
    big = p.value(list(range(T)), objective) + 1.0
    for s in doc["transfer"]:
        for v in range(T - 1):
            doc["transfer"][s][T - 1][v] = big
    for a in doc.get("agent_transfer", {}) or {}:
        for v in range(T - 1):
            doc["agent_transfer"][a][T - 1][v] = big
    inst = Instance.from_dict(doc)
    flagged = sequence.must_be_last(inst, objective)
    assert flagged.tolist() == [False] * (T - 1) + [True]
    g = methods.solve("greedy", inst, objective)
    assert g.plan.sequences[0].tolist()[-1] == T - 1
    ref = methods.solve("enum", inst, objective)
    assert ref.plan.sequences[0].tolist()[-1] == T - 1
    assert g.value >= ref.value - 1e-9


def test_must_be_last_is_empty_off_the_form() -> None:
    from matap.datacenter import generate

    for seed in range(4):
        inst = generate(6, seed=seed)
        assert not sequence.must_be_last(inst, "csum").any()


@pytest.mark.skipif(not EXT.exists(), reason="shared/benchmarks/external not present")
def test_external_study_plans_the_sequencing_methods_and_redoes_a_method(tmp_path, monkeypatch) -> None:
    from matap.bench.studies import external

    planned = external.plan_runs(10, 15, 8, 17)
    seq = [r for r in planned if r["method"].startswith("seq-")]
    assert seq and all(r["fmt"] == "tsplib" for r in seq)  # never on Vallada-Ruiz (several agents)
    assert all(r["time_limit"] == 60 for r in seq if r["method"] == "seq-exact"
               and r["set"] == "tsp+mlp" and r["objective"] == "csum")
    assert {r["instance"] for r in seq if r["set"] == "tsp+mlp" and r["objective"] == "csum"} >= \
        set(external.MLP_OPT)
    args = ["--only", "I_6_2_S_1-9_1", "--heuristics", "greedy", "--mip-max-tasks", "0",
            "--small-limit", "5", "--csv", str(tmp_path / "r.csv"), "--out", str(tmp_path / "r.md")]
    assert external.main(args) == 0
    calls: list[tuple] = []
    run_one = external.run_one
    monkeypatch.setattr(external, "run_one", lambda r: calls.append(external._key(r)) or run_one(r))
    assert external.main(args) == 0 and calls == []
    assert external.main([*args, "--redo", "greedy"]) == 0
    assert calls == [("I_6_2_S_1-9_1", "cmax", "greedy")]
