"""The shipped checkpoints load and give feasible plans; the CLI path works end to end; torch
stays out of every other command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)  # the CPU is shared; small tensors gain nothing from threads

from matap import methods as registry  # noqa: E402
from matap.datacenter import generate  # noqa: E402
from matap.learned.inference import default_checkpoint, get_model, solve_many  # noqa: E402
from matap.plan import evaluate  # noqa: E402


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_shipped_checkpoint_loads_and_is_small(objective: str) -> None:
    path = default_checkpoint(objective)
    assert path.is_file(), f"missing shipped checkpoint {path}"
    assert path.stat().st_size < 5 * 2**20
    ck = torch.load(path, weights_only=False)
    assert ck["objective"] == objective
    assert "optimizer" not in ck and "train" in " ".join(ck["command"])
    model = get_model(None, objective)
    assert model.cfg.n_skills == 4


def test_candidate_checkpoints_load_and_give_feasible_plans() -> None:
    """Every file of ``learned/candidates`` (weights the model card measures, kept to measure
    them again) is a small slim checkpoint of the objective its name starts with, saying how
    it was made, and builds feasible plans whose stated value the evaluator confirms."""
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "learned" / "candidates"
    files = sorted(folder.glob("*.pt"))
    assert files
    insts = [generate(5, seed=41), generate(3, seed=42, agents={"DR": 2, "HW": 2, "WR": 1,
                                                                "WS": 1})]
    for f in files:
        objective = f.name.split("-")[0]
        ck = torch.load(f, weights_only=False)
        assert ck["objective"] == objective and "optimizer" not in ck, f.name
        assert f.stat().st_size < 5 * 2**20 and ck["command"]  # how it was made
        for inst, r in zip(insts, solve_many(insts, objective, checkpoint=str(f), nondelay=True),
                           strict=True):
            sched = evaluate(inst, r.plan)
            assert sched.feasible and sched.objective(objective) == pytest.approx(r.value)


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_nondelay_methods_use_the_nondelay_checkpoint_where_one_is_shipped(objective: str) -> None:
    """``policy`` (and its old name ``policy-nd``) takes ``<objective>-nd.pt`` (trained with
    ``--nondelay``) when it is shipped, the plain checkpoint otherwise; ``policy-paper`` always
    the plain one; the result names it."""
    nd = default_checkpoint(objective, nondelay=True)
    plain = default_checkpoint(objective)
    if nd != plain:
        ck = torch.load(nd, weights_only=False)
        assert ck["objective"] == objective and "optimizer" not in ck
        assert nd.stat().st_size < 5 * 2**20
        assert "--nondelay" in ck["command"]
    inst = generate(4, seed=2)
    assert registry.solve("policy", inst, objective).meta["checkpoint"] == str(nd)
    assert registry.solve("policy-nd", inst, objective).meta["checkpoint"] == str(nd)
    assert registry.solve("policy-paper", inst, objective).meta["checkpoint"] == str(plain)
    assert "non-delay" in registry.solve("policy", inst, objective).meta["decoding"]
    assert "non-delay" not in registry.solve("policy-paper", inst, objective).meta["decoding"]


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_shipped_policy_gives_feasible_plans(objective: str) -> None:
    insts = [generate(6, seed=31 + s) for s in range(2)]
    insts.append(generate(5, seed=3, agents={"DR": 2, "HW": 1, "WR": 1, "WS": 1}))
    for method in ("policy", "policy-sample", "policy-paper", "policy-paper-sample"):
        for inst in insts:
            res = registry.solve(method, inst, objective, samples=3)
            sch = evaluate(inst, res.plan)
            assert res.status == "feasible" and sch.feasible
            assert res.value == pytest.approx(sch.objective(objective))
    batch = solve_many(insts, objective)
    assert len(batch) == len(insts)
    assert all(evaluate(i, r.plan).feasible for i, r in zip(insts, batch, strict=True))
    again = solve_many(insts, objective)  # same seed, same batch: the same plans
    assert [r.value for r in again] == [r.value for r in batch]


def test_cli_policy_end_to_end(tmp_path) -> None:
    inst_path = tmp_path / "i.json"
    generate(5, seed=9).save(inst_path)
    out = tmp_path / "plan.json"
    r = subprocess.run([sys.executable, "-m", "matap", "solve", str(inst_path), "--method",
                        "policy", "--objective", "csum", "--json", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "feasible" and doc["value"] > 0
    from matap.instance import Instance
    from matap.plan import Plan

    inst = Instance.load(inst_path)
    assert evaluate(inst, Plan.load(out, inst)).csum == pytest.approx(doc["value"])


def test_other_commands_do_not_import_torch(tmp_path) -> None:
    inst_path = tmp_path / "i.json"
    generate(3, seed=1).save(inst_path)
    code = (
        "import sys\n"
        "from matap.cli import main\n"
        f"main(['solve', {str(inst_path)!r}, '--method', 'spt', '--objective', 'csum'])\n"
        f"main(['validate', {str(inst_path)!r}])\n"
        "assert 'torch' not in sys.modules, 'torch imported'\n"
        "print('ok')\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip().endswith("ok"), r.stderr


def test_infeasible_and_non_trivially_safe_instances() -> None:
    from matap.mdp import InfeasibleInstance, State
    from matap.randgen import random_instance

    kw = dict(n_tasks=(4, 7), n_skills=4, agents_per_skill=1, p_link=0.9,
              chain_skills="several", p_multi=0.8)
    infeasible, unsafe = None, []
    for s in range(400):
        inst = random_instance(s, **kw)
        try:
            st = State(inst)
        except InfeasibleInstance:
            infeasible = infeasible or inst
            continue
        if not st.chains.trivially_safe:
            unsafe.append(inst)
        if infeasible is not None and len(unsafe) >= 3:
            break
    assert infeasible is not None and unsafe
    res = solve_many([infeasible, *unsafe], "cmax")
    assert res[0].status == "infeasible" and res[0].plan is None
    for inst, r in zip(unsafe, res[1:], strict=True):  # the mirror State's safe mask is used
        assert r.status == "feasible" and evaluate(inst, r.plan).feasible


def _seqs(results) -> list[list[list[int]]]:
    """The task sequence of every agent of every result (exact comparison of plans)."""
    return [[[int(t) for t in q] for q in r.plan.sequences] for r in results]


def _mixed_instances(seed: int) -> list:
    """8 random instances of mixed shapes (2 to 9 tasks, 1 to 4 agents per skill, chains on one
    or several skills) with a feasible plan, and 3 data-center instances, shuffled."""
    import random

    from matap.mdp import FeasibilityUnknown, InfeasibleInstance, State
    from matap.randgen import random_instance

    rnd = random.Random(seed)
    insts = []
    while len(insts) < 8:
        inst = random_instance(rnd.randrange(10**6), n_tasks=(2, 9), n_skills=4,
                               agents_per_skill=(1, 4), chain_skills=rnd.choice(["one", "any"]))
        try:
            State(inst, safe=True)
        except (InfeasibleInstance, FeasibilityUnknown):
            continue
        insts.append(inst)
    insts += [generate(n, seed=rnd.randrange(10**6), agents=ag) for n, ag in (
        (3, {"DR": 2, "HW": 1, "WR": 1, "WS": 1}), (8, None), (5, {"DR": 4, "HW": 3, "WR": 2,
                                                                     "WS": 1}))]
    rnd.shuffle(insts)
    return insts


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_plans_do_not_depend_on_the_batch(objective: str) -> None:
    """A plan is a function of (instance, seed, checkpoint): batched, one by one, the batch
    reversed and split into small chunks give exactly the same task/agent sequences, for greedy
    decoding and for sampling, on random instances of mixed shapes (padding: 2 to 9 tasks, 1
    to 4 agents per skill, chains on one or several skills, initial ``next``, agent-specific
    transfers, integer times with ties) and data-center instances of several sizes."""
    insts = _mixed_instances(1234)
    for samples in (None, 3):
        kw = dict(samples=samples, seed=7)
        batch = solve_many(insts, objective, **kw)
        alone = [solve_many([i], objective, **kw)[0] for i in insts]
        rev = solve_many(insts[::-1], objective, **kw)[::-1]
        chunks = solve_many(insts, objective, max_rows=2 * (samples or 1), **kw)
        assert _seqs(batch) == _seqs(alone) == _seqs(rev) == _seqs(chunks)
        assert [r.value for r in batch] == [r.value for r in alone]
    # the seed is an input: another seed changes the random ids, hence (here) some sample
    other = solve_many(insts, objective, samples=3, seed=8)
    assert _seqs(other) != _seqs(solve_many(insts, objective, samples=3, seed=7))


def test_bench_runner_batches_policy_jobs(tmp_path) -> None:
    """``matap bench``'s runner sends the policy jobs of one method and objective through one
    batched call: the same plans and values as one job at a time, every time a share of the
    batch, rows for the other methods as before, and a rerun skips them all."""
    from matap.bench.batched import split_batched
    from matap.bench.runner import Job, Runner, run_job

    insts = {f"i{k}": generate(n, seed=70 + k) for k, n in enumerate((4, 9, 6, 12))}
    jobs = [Job(name, m, "cmax") for name in insts for m in ("policy", "spt")]
    jobs += [Job(name, "policy-sample", "csum", options=(("samples", 2),)) for name in insts]
    groups, rest = split_batched(jobs)
    assert [len(g) for g in groups] == [4, 4] and [j.method for j in rest] == ["spt"] * 4
    rows = Runner(tmp_path / "b", progress=False).run(jobs, insts)
    assert len(rows) == len(jobs)
    by = {(r["instance"], r["method"], r["objective"]): r for r in rows}
    for j in jobs:
        alone, plan = run_job(j, insts[j.instance])
        r = by[j.key]
        assert r["status"] == "feasible" and float(r["value"]) == pytest.approx(alone["value"])
        doc = json.loads((tmp_path / "b" / "plans" / f"{j.instance}.{j.method}.{j.objective}"
                          ".json").read_text())
        assert doc["sequences"] == plan["sequences"]  # the same plan, task by task
    for m in ("policy", "policy-sample"):  # the batch's time shared out: equal shares
        assert len({by[(n, m, o)]["time_s"] for n in insts for o in ("cmax", "csum")
                    if (n, m, o) in by}) == 1
    again = Runner(tmp_path / "b", progress=False)
    assert len(again.done) == len(jobs)


def _seqs_of(plan) -> list[list[int]]:
    return [list(map(int, s)) for s in plan.sequences]


def _nondelay_instances():
    import random

    from matap.mdp import FeasibilityUnknown, InfeasibleInstance, State
    from matap.randgen import random_instance

    rnd = random.Random(99)
    insts = []
    while len(insts) < 6:
        inst = random_instance(rnd.randrange(10**6), n_tasks=(3, 9), n_skills=4,
                               agents_per_skill=(1, 3), chain_skills=rnd.choice(["one", "any"]))
        try:
            State(inst, safe=True)
        except (InfeasibleInstance, FeasibilityUnknown):
            continue
        insts.append(inst)
    return insts + [generate(6, seed=11), generate(10, seed=12, agents={"DR": 3, "HW": 2,
                                                                         "WR": 1, "WS": 1})]


@pytest.mark.parametrize("objective", ["csum", "cmax"])
@pytest.mark.parametrize("greedy", [True, False])
def test_nondelay_decoding_takes_an_earliest_task_every_step(objective: str, greedy: bool) -> None:
    """``policy-nd``: replayed through the sequential MDP (``matap.mdp.State``, an independent
    implementation), every task the construction took starts, with its earliest agents, no
    later than any other valid task could (the non-delay set), greedy and sampled; the plan is
    feasible and the same whatever the batch."""
    from matap.learned.rollout import ND_TOL, construct
    from matap.mdp import State

    insts = _nondelay_instances()
    model = get_model(None, objective)
    env = construct(model, insts, greedy=greedy, seed=3, nondelay=True)
    plain = construct(model, insts, greedy=greedy, seed=3)
    differs = 0
    for b, inst in enumerate(insts):
        st = State(inst, safe=True)
        for t, agents in env.actions(b):
            starts = {int(u): st.completion_time(int(u), st.earliest_agents(int(u)))
                      - float(inst.duration[u]) for u in np.flatnonzero(st.valid_tasks())}
            assert starts[int(t)] <= min(starts.values()) + ND_TOL
            st.step(int(t), agents)
        assert st.done
        assert evaluate(inst, env.plans()[b]).feasible
        differs += _seqs_of(env.plans()[b]) != _seqs_of(plain.plans()[b])
    assert differs  # the mask is not a no-op on these instances
    alone = [construct(model, [i], greedy=greedy, seed=3, nondelay=True).plans()[0] for i in insts]
    assert [_seqs_of(p) for p in alone] == [_seqs_of(p) for p in env.plans()]


def test_policy_methods_are_registered_and_batched() -> None:
    """``policy`` / ``policy-sample``, their old names ``policy-nd`` / ``policy-nd-sample`` and
    ``policy-paper`` / ``policy-paper-sample`` run through the registry (one instance), name
    themselves in the result, and their batch solve gives the same plans and values; the old
    names give exactly the plans of the new ones."""
    from matap.learned.inference import (
        solve_greedy_batch,
        solve_greedy_paper_batch,
        solve_sample_batch,
        solve_sample_paper_batch,
    )

    insts = [generate(4, seed=s) for s in (1, 2, 3)]
    vals = {}
    for method, batch in (("policy", solve_greedy_batch), ("policy-sample", solve_sample_batch),
                          ("policy-nd", solve_greedy_batch),
                          ("policy-nd-sample", solve_sample_batch),
                          ("policy-paper", solve_greedy_paper_batch),
                          ("policy-paper-sample", solve_sample_paper_batch)):
        one = [registry.solve(method, i, "csum", samples=2) if method.endswith("sample")
               else registry.solve(method, i, "csum") for i in insts]
        kw = {"samples": 2} if method.endswith("sample") else {}
        many = batch(insts, "csum", **kw)
        assert [r.method for r in one] == [method] * 3
        assert [r.value for r in one] == [r.value for r in many]
        assert all(evaluate(i, r.plan).feasible for i, r in zip(insts, one, strict=True))
        vals[method] = [_seqs_of(r.plan) for r in one]
    assert vals["policy-nd"] == vals["policy"]
    assert vals["policy-nd-sample"] == vals["policy-sample"]


# the C_sum checkpoint takes the same code path; slow (about a minute), kept out of the default run
@pytest.mark.parametrize("objective", [pytest.param("csum", marks=pytest.mark.slow), "cmax"])
def test_lazy_backbone_passes_give_the_same_plans(objective: str) -> None:
    """With the ``join`` agent rule the backbone runs only on the rows with a real choice, when
    the first one comes (``construct(lazy=True)``, the default): the same plans as running every
    scheduled pass on every row, greedy and sampled, non-delay and not, re-encoding every 1, 2
    and 3 steps, and with the interval growing with the tasks left (``reencode_tasks``: each
    row on its own schedule); and batched, one by one and reversed still agree (the rows a lazy
    pass runs on depend on the batch)."""
    from matap.learned.rollout import construct

    insts = _mixed_instances(4321) + [generate(30, seed=99)]
    model = get_model(None, objective, nondelay=True)
    assert model.cfg.agents == "join"

    def seqs(env) -> list:
        return [[[int(t) for t in q] for q in p.sequences] for p in env.plans()]

    for nondelay in (True, False):
        for greedy, k, R in ((True, 1, 0), (True, 2, 0), (False, 2, 0), (True, 3, 0),
                             (True, 2, 4), (False, 2, 4), (True, 1, 16)):
            kw = dict(greedy=greedy, nondelay=nondelay, reencode=k, seed=3,
                      repeat=1 if greedy else 2, reencode_tasks=R)
            eager = seqs(construct(model, insts, lazy=False, **kw))
            lazy = seqs(construct(model, insts, **kw))
            assert lazy == eager, (nondelay, greedy, k, R)
            alone = [s for i in insts for s in seqs(construct(model, [i], **kw))]
            rev = seqs(construct(model, insts[::-1], **kw))
            r = kw["repeat"]
            rev = [s for j in range(len(insts) - 1, -1, -1) for s in rev[j * r:(j + 1) * r]]
            assert alone == eager and rev == eager, (nondelay, greedy, k, R)


@pytest.mark.parametrize("k,R", [(2, 0), (2, 8), (1, 5), (3, 6)])
def test_reencode_tasks_schedule(monkeypatch, k: int, R: int) -> None:
    """``reencode_tasks`` R: after a pass with r tasks left the next one comes max(k, r // R)
    steps later (one task per step on one instance); checked against the sequence computed
    from that rule, on the inputs each pass reads."""
    from matap.learned import rollout

    inst = generate(12, seed=7)
    model = get_model(None, "csum", nondelay=True)
    seen = []
    real = rollout._encode_rows

    def spy(model, pend, *a, **kw):
        seen.append(int(pend[0].task_mask.sum()))
        return real(model, pend, *a, **kw)

    monkeypatch.setattr(rollout, "_encode_rows", spy)
    rollout.construct(model, [inst], nondelay=True, reencode=k, reencode_tasks=R, lazy=False)
    N, want, s = inst.n_tasks, [], 0
    while s < N:
        want.append(N - s)
        s += max(k, (N - s) // R) if R else k
    assert seen == want
    if R:
        assert len(want) < len(range(0, N, k))  # the rule did lengthen some intervals


def test_reencode_tasks_with_the_agent_head_is_batch_independent() -> None:
    """With the model's agent head (the plain checkpoints) and an explicit ``reencode_tasks``
    the rows run their passes at different steps; each row's agent embeddings must still be
    its own latest pass's: batched, alone and reversed give the same plans."""
    from matap.learned.rollout import construct

    insts = _mixed_instances(99) + [generate(20, seed=5)]
    model = get_model(None, "cmax")
    assert model.cfg.agents == "model"

    def seqs(env) -> list:
        return [[[int(t) for t in q] for q in p.sequences] for p in env.plans()]

    kw = dict(reencode=1, reencode_tasks=3, seed=2)
    many = seqs(construct(model, insts, **kw))
    alone = [s for i in insts for s in seqs(construct(model, [i], **kw))]
    rev = seqs(construct(model, insts[::-1], **kw))[::-1]
    assert alone == many and rev == many
