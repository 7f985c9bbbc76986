"""Training from scratch for a few steps on tiny instances, checkpoints, resume, the CLI, and
inference with a checkpoint (fast: seconds)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)  # the CPU is shared; small tensors gain nothing from threads

from matap.datacenter import generate  # noqa: E402
from matap.errors import MatapInputError  # noqa: E402
from matap.heuristics import rules  # noqa: E402
from matap.learned.env import BatchedEnv  # noqa: E402
from matap.learned.inference import solve_many  # noqa: E402
from matap.learned.model import PolicyNet, make_config  # noqa: E402
from matap.learned.train import PlanTargets, TrainConfig, imitation_loss, load_model, train  # noqa: E402
from matap.plan import Plan, evaluate  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _cfg(**kw) -> TrainConfig:
    base = dict(objective="csum", model="tiny", tickets=2, agents=AG, teacher="rule",
                instances=6, epochs=2, batch=4, val=2, val_every=2, ckpt_every=1, threads=1)
    base.update(kw)
    return TrainConfig(**base)


def _replay(insts, plans, seed: int, restrict=None) -> BatchedEnv:
    """Replay ``plans`` through a batched env, each step a random task consistent with the plan
    (and inside ``restrict(env, valid)`` when given), asserting that every unfinished row always
    has one; the finished env."""
    env = BatchedEnv(insts)
    tgt = PlanTargets(env, plans)
    gen = torch.Generator().manual_seed(seed)
    while not env.all_done:
        valid = env.valid_tasks()
        cons = tgt.consistent(valid)
        if restrict is not None:
            cons &= restrict(env, valid)
        assert bool(cons[~env.done].any(1).all())  # the plan is always reachable
        w = cons.float()
        w[w.sum(1) == 0, 0] = 1
        t = torch.multinomial(w, 1, generator=gen).squeeze(1)
        live = ~env.done
        env.step(t, tgt.agents(t))
        tgt.advance(t, live)
    return env


def test_plan_targets_replay_reproduces_the_teacher_plan() -> None:
    insts = [generate(4, agents=AG, seed=s) for s in range(3)]
    plans = [rules.solve_rule(i, "csum", "spt").plan for i in insts]
    env = _replay(insts, plans, seed=0)
    for p, q, inst in zip(env.plans(), plans, insts, strict=True):
        assert [list(a) for a in p.sequences] == [list(a) for a in q.sequences]
        assert evaluate(inst, p).csum == pytest.approx(evaluate(inst, q).csum)


def test_imitation_loss_decreases_on_one_batch() -> None:
    torch.manual_seed(0)
    insts = [generate(3, agents=AG, seed=s) for s in range(4)]
    plans = [rules.solve_rule(i, "csum", "spt").plan for i in insts]
    m = PolicyNet(make_config("tiny"))
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    losses = []
    for k in range(12):
        gen = torch.Generator().manual_seed(k % 3)
        loss, _ = imitation_loss(m, insts, plans, gen, 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-3:]) < np.mean(losses[:3])


def test_train_checkpoint_resume_and_inference(tmp_path) -> None:
    out = tmp_path / "run"
    cfg = _cfg(self_rounds=1, self_instances=2, samples=3, round_steps=1, polish_time=0.02)
    path = train(cfg, out, progress=False, log=lambda m: None, command=["test"])
    ck = torch.load(path, weights_only=False)
    assert ck["command"] == ["test"]
    assert ck["model_config"]["layers"] == 1 and "optimizer" in ck and "scheduler" in ck
    assert ck["state"]["step"] == 3 + 1  # ceil(2 * 6 / 4) imitation steps + 1 round step
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [r["phase"] for r in rows] == ["imitation"] * 3 + ["self"]
    assert any(r["val_change_pct"] for r in rows)
    assert (out / "best.pt").exists()
    # resume with more rounds continues where it stopped (no new imitation step)
    cfg2 = _cfg(self_rounds=2, self_instances=2, samples=3, round_steps=1)
    train(cfg2, out, resume=True, progress=False, log=lambda m: None)
    ck2 = torch.load(out / "last.pt", weights_only=False)
    assert ck2["state"]["step"] == 5 and ck2["state"]["round"] == 2
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [r["phase"] for r in rows][-1] == "self" and len(rows) == 5
    # inference with this checkpoint: feasible plans, batched == one by one (exact plans)
    model, _ = load_model(path)
    assert isinstance(model, PolicyNet)
    insts = [generate(3, agents=AG, seed=50 + s) for s in range(3)]
    res = solve_many(insts, "csum", checkpoint=path)
    res_s = solve_many(insts, "csum", checkpoint=path, samples=4)
    for inst, r, rs in zip(insts, res, res_s, strict=True):
        assert r.status == "feasible" and evaluate(inst, r.plan).feasible
        assert rs.value <= r.value + 1e-9  # the greedy plan is one of the candidates
    for samples in (None, 4):
        batch = solve_many(insts, "csum", checkpoint=path, samples=samples)
        alone = [solve_many([i], "csum", checkpoint=path, samples=samples)[0] for i in insts]
        assert _seqs(batch) == _seqs(alone)
    with pytest.raises(MatapInputError):
        solve_many(insts, "csum", checkpoint=tmp_path / "missing.pt")


def test_init_grows_the_layers_and_refuses_to_drop_any(tmp_path) -> None:
    """``--init`` into a run with more backbone layers starts from the same function (its log
    says so, the checkpoint has the new depth); one with fewer layers is refused (one line)."""
    small = train(_cfg(epochs=1), tmp_path / "a", progress=False, log=lambda m: None)
    logs: list[str] = []
    deep = train(_cfg(epochs=1, init=str(small), model_overrides={"layers": 3}),
                 tmp_path / "b", progress=False, log=logs.append)
    assert any("layers 1 -> 3" in m for m in logs)
    assert torch.load(deep, weights_only=False)["model_config"]["layers"] == 3
    with pytest.raises(MatapInputError, match="model configuration"):
        train(_cfg(epochs=1, init=str(deep), model_overrides={"layers": 2}), tmp_path / "c",
              progress=False, log=lambda m: None)


def test_average_checkpoints_mean_interpolation_and_mismatch(tmp_path) -> None:
    """The soup of two runs is their parameters' mean, ``lam`` 0 gives the base back, the
    result loads and solves, and a member of another architecture is refused."""
    from matap.learned.train import average_checkpoints

    a = train(_cfg(epochs=1), tmp_path / "a", progress=False, log=lambda m: None)
    b = train(_cfg(epochs=1, lr=3e-3, seed=5), tmp_path / "b", progress=False,
              log=lambda m: None)
    sa, sb = (torch.load(p, weights_only=False)["state_dict"] for p in (a, b))
    mean = average_checkpoints(a, [b], tmp_path / "soup.pt")
    sm = torch.load(mean, weights_only=False)["state_dict"]
    assert any(not torch.equal(sa[k], sb[k]) for k in sa)
    for k in sa:
        assert torch.allclose(sm[k], (sa[k] + sb[k]) / 2, atol=1e-6)
    s0 = torch.load(average_checkpoints(a, [b], tmp_path / "s0.pt", lam=0.0),
                    weights_only=False)["state_dict"]
    assert all(torch.equal(s0[k], sa[k]) for k in sa)
    insts = [generate(3, agents=AG, seed=70 + s) for s in range(2)]
    for r, inst in zip(solve_many(insts, "csum", checkpoint=mean), insts, strict=True):
        assert evaluate(inst, r.plan).feasible
    other = train(_cfg(epochs=1, model_overrides={"layers": 2}), tmp_path / "c",
                  progress=False, log=lambda m: None)
    with pytest.raises(MatapInputError, match="model_config"):
        average_checkpoints(a, [other], tmp_path / "bad.pt")
    from matap.bench.studies import run as run_study
    from matap.bench.studies.soup import main as soup_main

    for member in (other, tmp_path / "missing.pt"):
        argv = ["--base", str(a), "--out", str(tmp_path / "x.pt"), str(member)]
        assert run_study(lambda argv=argv: soup_main(argv), "soup") == 2
    assert not (tmp_path / "x.pt").exists()


def _seqs(results) -> list[list[list[int]]]:
    """The task sequence of every agent of every result (exact comparison of plans)."""
    return [[[int(t) for t in q] for q in r.plan.sequences] for r in results]


def test_train_cli_runs_and_rejects_bad_flags(tmp_path, capsys) -> None:
    from matap.cli import main

    out = tmp_path / "cli"
    ship = tmp_path / "ship.pt"
    base = ["train", "--objective", "cmax", "--out", str(out), "--model", "tiny", "--tickets",
            "2", "--agents", "DR=2,HW=2,WR=1,WS=1", "--teacher", "rule", "--instances", "4",
            "--epochs", "1", "--batch", "4", "--val", "1", "--threads", "1", "--no-progress"]
    assert main(base + ["--ship", str(ship)]) == 0
    ck = torch.load(out / "last.pt", weights_only=False)
    assert ck["objective"] == "cmax" and "optimizer" in ck
    assert json.loads((out / "config.json").read_text())["teacher"] == "rule"
    slim = torch.load(ship, weights_only=False)
    assert "optimizer" not in slim and slim["objective"] == "cmax"
    from matap.learned.features import feature_layout

    assert slim["feature_layout"] == ck["feature_layout"] == feature_layout(4)
    assert ship.stat().st_size < (out / "last.pt").stat().st_size
    capsys.readouterr()
    from matap.commands.train import TEACHERS as CLI_TEACHERS
    from matap.learned.train import TEACHERS

    assert CLI_TEACHERS == TEACHERS  # the command's early check knows every teacher
    from matap.commands.train import REGRET_LOSSES as CLI_LOSSES
    from matap.learned.train import REGRET_LOSSES

    assert CLI_LOSSES == REGRET_LOSSES
    from matap.commands.train import REGRET_TEACHERS as CLI_REGRET
    from matap.learned.train import REGRET_TEACHERS

    assert CLI_REGRET == REGRET_TEACHERS
    from matap.commands.train import POLICY_TEACHERS as CLI_POLICY
    from matap.learned.train import POLICY_TEACHERS

    assert CLI_POLICY == POLICY_TEACHERS
    from matap.commands.train import MAX_TRAIN_SEEDS as CLI_MAX
    from matap.learned.train import MAX_TRAIN_SEEDS

    assert CLI_MAX == MAX_TRAIN_SEEDS
    for flag, value in (("--teacher", "oracle"), ("--model", "huge"), ("--batch", "0"),
                        ("--features", "6"), ("--focus", "0.5"), ("--lookahead-width", "-1"),
                        ("--focus-weight", "3")):
        assert main(base + [flag, value]) == 2
        err = capsys.readouterr().err
        assert flag in err and "Traceback" not in err and err.count("\n") == 1
    for extra in (["--teacher", "lookahead-nd", "--focus", "2"],  # focus out of [0, 1]
                  ["--teacher", "lookahead-nd", "--focus-weight", "0"],  # weight not > 0
                  ["--teacher", "lookahead-nd", "--nondelay", "--follow"]):  # no --init
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert extra[2] in err or "--init" in err
        assert "Traceback" not in err and err.count("\n") == 1
    # the subprocess path prints the same one line and exits 2
    r = subprocess.run([sys.executable, "-m", "matap", *base, "--objective", "cpu"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "objective" in r.stderr and "Traceback" not in r.stderr


def test_checkpoint_for_another_objective_or_layout_is_rejected(tmp_path, capsys) -> None:
    """One line naming the objective / the feature layout, exit 2; an old checkpoint without
    the layout entry (the shipped ones) loads when its input widths match this layout."""
    from matap.cli import main
    from matap.learned.features import feature_layout
    from matap.learned.inference import default_checkpoint

    inst_path = tmp_path / "i.json"
    generate(3, agents=AG, seed=4).save(inst_path)
    base = ["solve", str(inst_path), "--method", "policy", "--objective", "cmax"]
    ck = torch.load(default_checkpoint("csum"), weights_only=False)
    assert "feature_layout" not in ck  # a checkpoint of the earlier format
    capsys.readouterr()
    assert main(base + ["--checkpoint", str(default_checkpoint("csum"))]) == 2
    err = capsys.readouterr().err
    assert "objective" in err and "csum" in err and err.count("\n") == 1
    assert "Traceback" not in err
    assert main(base + ["--checkpoint", str(default_checkpoint("cmax"))]) == 0  # legacy loads
    capsys.readouterr()
    other = dict(ck, objective="cmax", feature_layout="matap-features/0 agent=6")
    torch.save(other, tmp_path / "old.pt")
    assert main(base + ["--checkpoint", str(tmp_path / "old.pt")]) == 2
    err = capsys.readouterr().err
    assert "feature layout" in err and "matap-features/0" in err and err.count("\n") == 1
    sd = dict(ck["state_dict"])  # legacy checkpoint whose widths are not this layout's
    sd["task_in.weight"] = torch.zeros(sd["task_in.weight"].shape[0], 3)
    torch.save(dict(ck, objective="cmax", state_dict=sd), tmp_path / "legacy.pt")
    assert main(base + ["--checkpoint", str(tmp_path / "legacy.pt")]) == 2
    err = capsys.readouterr().err
    assert "feature layout" in err and "task=3" in err and feature_layout(4) in err
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    assert main(base + ["--checkpoint", str(tmp_path / "junk.pt")]) == 2
    err = capsys.readouterr().err
    assert "not a policy checkpoint" in err and err.count("\n") == 1


def test_curriculum_shapes_and_best_ls_teacher() -> None:
    """A curriculum mixes sizes and agent counts by seed; ``best+ls`` is no worse than every
    constructive method it starts from (each solved independently through the registry)."""
    from matap import methods
    from matap.learned.train import CONSTRUCTIVE, make_instances, shape_of, teacher_plan

    small = {"DR": 1, "HW": 1, "WR": 1, "WS": 1}
    insts = make_instances(range(10, 16), [3, 5], [AG, small])
    for s, inst in zip(range(10, 16), insts, strict=True):
        t, ag = shape_of([3, 5], [AG, small], s)
        ref = generate(t, agents=ag, seed=s)
        assert inst.n_agents == sum(ag.values()) and inst.n_tasks == ref.n_tasks
    assert {i.n_agents for i in insts} == {6, 4}
    for inst in insts[:3]:
        for obj in ("cmax", "csum"):
            plan, val = teacher_plan(inst, obj, "best+ls", 0.05)
            assert evaluate(inst, plan).objective(obj) == pytest.approx(val)
            best = min(methods.solve(m, inst, obj).value for m in CONSTRUCTIVE)
            assert val <= best + 1e-9


@pytest.mark.parametrize("rule", ["fcfs-nd", "spt-nd", "lpt-nd"])
def test_nondelay_replay_of_a_nondelay_rule_stays_in_the_nondelay_set(rule: str) -> None:
    """The plans of the ``-nd`` readings (the ``best-nd`` teacher) can be replayed inside the
    non-delay set: whichever consistent task of that set the replay takes, the set keeps a
    consistent task until the plan is rebuilt exactly (what ``--nondelay`` imitation needs)."""
    from matap import methods as registry
    from matap.learned.rollout import nondelay_set

    insts = [generate(n, agents=ag, seed=s) for n, ag, s in (
        (4, AG, 1), (6, AG, 2), (8, {"DR": 3, "HW": 2, "WR": 1, "WS": 1}, 3), (10, None, 4))]
    plans = [registry.solve(rule, i, "cmax").plan for i in insts]
    for seed in range(3):
        env = _replay(insts, plans, seed=seed, restrict=nondelay_set)
        for p, q in zip(env.plans(), plans, strict=True):
            assert [list(a) for a in p.sequences] == [list(a) for a in q.sequences]


def test_nondelay_training_runs_with_the_best_nd_teacher(tmp_path) -> None:
    """``--nondelay --teacher best-nd``: the teacher is the best of the ``-nd`` readings, the
    loss has samples on every step, and the checkpoint records the decoding."""
    from matap import methods as registry
    from matap.learned.train import teacher_plan

    inst = generate(3, agents=AG, seed=5)
    plan, val = teacher_plan(inst, "cmax", "best-nd", 0.0)
    best = min(registry.solve(m, inst, "cmax").value for m in ("fcfs-nd", "spt-nd", "lpt-nd"))
    assert val == pytest.approx(best)
    assert evaluate(inst, plan).feasible
    path = train(_cfg(objective="cmax", teacher="best-nd", nondelay=True), tmp_path / "run",
                 progress=False)
    model, ck = load_model(path)
    assert ck["train_config"]["nondelay"] is True
    rows = list(csv.DictReader((tmp_path / "run" / "log.csv").open()))
    assert rows and all(float(r["loss"]) > 0 for r in rows)


def test_follow_replay_matches_the_rules_agents_where_set_valued_replay_does_not() -> None:
    """``follow``: a ``best-nd`` plan replayed in its rule's order (:func:`first_in_order`)
    rebuilds the plan, and at every step the plan's agents are the ``join`` agents of the state
    (so the agent targets are what the rule chose there). Replayed in a random consistent order
    instead, some plan agents differ from the state's ``join`` agents (why ``follow`` exists)."""
    from matap.learned.rollout import nondelay_set
    from matap.learned.train import first_in_order, follow_order, teacher_plan_nd

    insts = [generate(n, seed=s) for n, s in ((12, 1), (16, 2), (20, 3))]
    out = [teacher_plan_nd(i, obj) for i, obj in zip(insts, ("cmax", "csum", "cmax"), strict=True)]
    plans, rules_ = [o[0] for o in out], [o[2] for o in out]
    mismatches = {}
    for follow in (rules_, None):
        env = BatchedEnv(insts)
        tgt = PlanTargets(env, plans)
        order = follow_order(env, follow)
        gen = torch.Generator().manual_seed(0)
        n = 0
        while not env.all_done:
            valid = env.valid_tasks()
            cons = first_in_order(env, tgt.consistent(valid) & nondelay_set(env, valid), order)
            live = ~env.done
            assert bool(cons[live].any(1).all())
            if follow is not None:
                assert bool((cons.sum(1) <= 1).all())
            w = cons.float()
            w[w.sum(1) == 0, 0] = 1
            t = torch.multinomial(w, 1, generator=gen).squeeze(1)
            ta = tgt.agents(t)
            n += int(((env.join_agents(t) != ta) & live[:, None]).any(1).sum())
            env.step(t, ta)
            tgt.advance(t, live)
        assert [[list(a) for a in p.sequences] for p in env.plans()] == \
            [[list(a) for a in q.sequences] for q in plans]
        mismatches[follow is not None] = n
    assert mismatches[True] == 0 and mismatches[False] > 0


def test_follow_replays_a_sampled_construction_in_its_own_order() -> None:
    """``follow`` with a construction's own task order (self-improvement samples): the replay
    takes exactly the sampled steps, so the plan's agents are the ones sampled in that state."""
    from matap.learned.model import PolicyNet, make_config
    from matap.learned.rollout import construct, nondelay_set
    from matap.learned.train import first_in_order, follow_order

    torch.manual_seed(0)
    model = PolicyNet(make_config("tiny", n_skills=4)).eval()
    insts = [generate(n, agents=AG, seed=s) for n, s in ((5, 1), (7, 2))] + [generate(12, seed=3)]
    built = construct(model, insts, greedy=False, seed=2, nondelay=True)
    steps = [built.actions(b) for b in range(built.B)]
    plans = built.plans()
    env = BatchedEnv(insts)
    tgt = PlanTargets(env, plans)
    order = follow_order(env, [[t for t, _ in a] for a in steps])
    k = 0
    while not env.all_done:
        valid = env.valid_tasks()
        cons = first_in_order(env, tgt.consistent(valid) & nondelay_set(env, valid), order)
        t = cons.float().argmax(dim=1)
        live = ~env.done
        for b in range(env.B):
            if bool(live[b]):
                assert int(cons[b].sum()) == 1
                task, agents = steps[b][k]
                assert int(t[b]) == task
                assert tuple(int(x) for x in tgt.agents(t)[b] if x >= 0) == agents
        env.step(t, tgt.agents(t))
        tgt.advance(t, live)
        k += 1


def test_sample_teacher_is_no_worse_than_best_nd_and_replays_in_its_order(tmp_path) -> None:
    """``sample-nd``: per instance a plan no worse than ``best-nd`` (the evaluator's value), and
    every plan replayed with ``follow`` (its rule or its own task order) rebuilds it exactly;
    a whole run with that teacher trains and checkpoints."""
    from matap.learned.model import PolicyNet, make_config
    from matap.learned.train import (
        make_instances,
        sample_teacher,
        save_checkpoint,
        teacher_plan_nd,
    )

    torch.manual_seed(1)
    model = PolicyNet(make_config("tiny", n_skills=4, features=2, agents="join")).eval()
    cfg = _cfg(objective="cmax", tickets=5, teacher="sample-nd", samples=4, nondelay=True,
               follow=True, model_overrides={"features": 2, "agents": "join"})
    seeds = [1_000_000 + i for i in range(5)]
    data = list(sample_teacher(model, seeds, cfg, chunk=3))
    insts = make_instances(seeds, cfg.tickets, cfg.agents, cfg.profile)
    for d, inst in zip(data, insts, strict=True):
        assert d["value"] <= teacher_plan_nd(inst, "cmax")[1] + 1e-9
        assert ("follow" in d) != ("order" in d)
    plans = [Plan.from_lists(d["sequences"]) for d in data]
    _follow_replay(insts, plans, [d.get("follow", d.get("order")) for d in data])
    init = tmp_path / "init.pt"
    save_checkpoint(init, model, cfg, {"step": 0})
    path = train(_cfg(objective="cmax", tickets=5, teacher="sample-nd", samples=4,
                      nondelay=True, follow=True, init=str(init),
                      model_overrides={"features": 2, "agents": "join"}),
                 tmp_path / "run", progress=False)
    assert load_model(path)[0].cfg.agents == "join"


def test_opt_nd_teacher_is_the_best_nondelay_plan_and_replays_in_its_order(tmp_path) -> None:
    """``opt-nd``: on small instances the best non-delay plan (the search's value, never worse
    than ``best-nd``, better on some), replayed with ``follow`` in its own construction order
    inside the non-delay set, rebuilds it exactly with the plan's agents; above the size limit
    it is ``best-nd``; a whole run with that teacher trains."""
    from matap.heuristics.nd_search import best_nondelay
    from matap.learned.train import (
        OPT_ND_MAX_TASKS,
        teacher_plan_nd,
        teacher_plan_opt_nd,
    )

    insts = [generate(n, agents=AG, seed=s) for n, s in ((4, 11), (5, 12), (6, 13), (6, 14))]
    data, better = [], 0
    for inst in insts:
        plan, val, extra = teacher_plan_opt_nd(inst, "csum")
        base = teacher_plan_nd(inst, "csum")[1]
        assert val == pytest.approx(best_nondelay(inst, "csum").value) and val <= base + 1e-9
        assert val == pytest.approx(evaluate(inst, plan).csum)
        better += val < base - 1e-9
        data.append((plan, extra))
    assert better >= 1  # the search finds plans the rules miss
    _follow_replay(insts, [p for p, _ in data], [e.get("follow", e.get("order")) for _, e in data],
                   join=True)
    big = generate(14, seed=3)
    assert big.n_tasks > OPT_ND_MAX_TASKS
    assert teacher_plan_opt_nd(big, "cmax")[1] == pytest.approx(teacher_plan_nd(big, "cmax")[1])
    path = train(_cfg(objective="csum", tickets=4, teacher="opt-nd", nondelay=True, follow=True,
                      model_overrides={"features": 2, "agents": "join"}), tmp_path / "run",
                 progress=False)
    rows = list(csv.DictReader((tmp_path / "run" / "log.csv").open()))
    assert load_model(path)[1]["train_config"]["teacher"] == "opt-nd" and rows


def _follow_replay(insts, plans, follow, join: bool = False) -> None:
    """Replay ``plans`` with ``follow`` (a rule name or a task order per plan) inside the
    non-delay set, asserting that every live row always has a target and that the replay
    rebuilds each plan exactly (``join``: and that the plan's agents are the state's ``join``
    agents at every step)."""
    from matap.learned.rollout import nondelay_set
    from matap.learned.train import first_in_order, follow_order

    env = BatchedEnv(insts)
    tgt = PlanTargets(env, plans)
    order = follow_order(env, follow)
    while not env.all_done:
        valid = env.valid_tasks()
        cons = first_in_order(env, tgt.consistent(valid) & nondelay_set(env, valid), order)
        live = ~env.done
        assert bool(cons[live].any(1).all())
        t = cons.float().argmax(dim=1)
        if join:
            assert torch.equal(tgt.agents(t)[live], env.join_agents(t)[live])
        env.step(t, tgt.agents(t))
        tgt.advance(t, live)
    assert [[list(a) for a in p.sequences] for p in env.plans()] == \
        [[list(a) for a in q.sequences] for q in plans]


def test_learning_curves_evaluates_a_nondelay_start_with_the_mask(tmp_path) -> None:
    """``learning_curves.init_change`` (step 0 of a fine-tuning run's curve) decodes the
    starting checkpoint as the run does: with the non-delay mask for a ``--nondelay`` run."""
    from dataclasses import asdict

    from matap.bench.studies.learning_curves import init_change
    from matap.learned.train import VAL_SEED0, evaluate_policy, fcfs_value, make_instances

    path = train(_cfg(objective="cmax", teacher="best-nd", nondelay=True), tmp_path / "run",
                 progress=False)
    cfg = asdict(_cfg(objective="cmax", tickets=6, val=4, nondelay=True, init=str(path)))
    insts = make_instances([VAL_SEED0 + i for i in range(4)], 6, AG, "paper")
    f = np.array([fcfs_value(i, "cmax") for i in insts])
    model, _ = load_model(path)
    nd = evaluate_policy(model, insts, "cmax", f, nondelay=True)
    plain = evaluate_policy(model, insts, "cmax", f, nondelay=False)
    assert nd != pytest.approx(plain)  # the decodings differ here, so the test can tell
    assert init_change(cfg) == pytest.approx(nd)
    assert init_change({**cfg, "nondelay": False}) == pytest.approx(plain)
    # --init-as: a run whose init file has been replaced since reads the file given instead
    assert init_change({**cfg, "init": str(tmp_path / "gone.pt")}, str(path)) == \
        pytest.approx(nd)


def test_small_gaps_study_gaps_by_size_and_bad_input(tmp_path, capsys) -> None:
    """The small-gaps study: every gap of a trained checkpoint's plans to the proven optima is
    >= 0 and its mean matches the printed line; the optima are cached (a second call reads
    the file); ``--n 0``, a missing checkpoint and a damaged cache are one line, exit 2."""
    from matap.bench.studies import run as run_study
    from matap.bench.studies.small_gaps import TICKETS, gaps_by_size
    from matap.bench.studies.small_gaps import main as sg_main

    ck = train(_cfg(epochs=1, objective="cmax"), tmp_path / "a", progress=False,
               log=lambda m: None)
    size, rows = gaps_by_size([str(ck)], "cmax", n=1, cpsat_time=10.0, cache=tmp_path)
    cache = tmp_path / "small_optima_cmax_1_10s.json"
    assert cache.is_file() and len(json.loads(cache.read_text())) == len(size)
    assert set(size.tolist()) <= set(TICKETS) and len(size) >= 3
    (_, gap, _), = rows
    assert (gap >= -1e-6).all()
    argv = ["--n", "1", "--cpsat-time", "10", "--cache", str(tmp_path), str(ck), str(ck)]
    assert run_study(lambda: sg_main(argv), "small_gaps") == 0
    out = capsys.readouterr().out.splitlines()
    assert f"| {gap.mean():5.2f} |" in out[1] and out[2].endswith("| 0 0")
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "small_optima_cmax_1_10s.json").write_text("{torn")
    for bad in (["--n", "0", str(ck)], ["--cache", str(tmp_path), "--n", "1", "--cpsat-time",
                                        "10", str(tmp_path / "missing.pt")],
                ["--cache", str(damaged), "--n", "1", "--cpsat-time", "10", str(ck)]):
        assert run_study(lambda bad=bad: sg_main(bad), "small_gaps") == 2
