"""Keeping sets (``matap.learned.keep``, ``matap train --keep-sets``): checked against an
independent oracle (the numpy MDP ``matap.mdp.State`` with the ``-nd`` rules' own non-delay
candidates, ``join`` agents and ``decode_nondelay``, scored by the evaluator), on random
data-center instances; the teacher's task is in every set; the set-valued loss is the
one-task loss where every set is a singleton and never above it otherwise; a run trains."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from matap.datacenter import generate  # noqa: E402
from matap.heuristics.rules import (  # noqa: E402
    decode_nondelay,
    join_agents,
    nondelay_candidates,
    priority_order,
)
from matap.learned.keep import keep_sets, replay_order  # noqa: E402
from matap.learned.train import (  # noqa: E402
    TrainConfig,
    imitation_loss,
    keep_entry,
    teacher_order,
    teacher_plan_nd,
    train,
)
from matap.mdp import State  # noqa: E402
from matap.plan import Plan, evaluate  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _instance(seed: int, tickets: int):
    return generate(tickets, agents=AG, seed=seed)


def _random_order(inst, seed: int) -> list[int]:
    """A random non-delay construction order (a random priority list, decoded non-delay)."""
    rng = np.random.default_rng(seed)
    st_ = State(inst, safe=True)
    decode_nondelay(st_, rng.permutation(inst.n_tasks))
    return [t for t, _ in st_.actions]


def _oracle(inst, order: list[int], objective: str) -> list[list[int]]:
    """The keeping sets by the numpy MDP (module docstring)."""
    value = evaluate(inst, _replay(inst, order)).objective(objective)
    out = []
    state = State(inst, safe=True)
    for t in order:
        keep = []
        for c in nondelay_candidates(state).tolist():
            s2 = state.copy()
            s2.step(c, join_agents(s2, c))
            decode_nondelay(s2, order)
            if evaluate(inst, s2.plan()).objective(objective) <= value + 1e-6:
                keep.append(c)
        out.append(sorted(keep))
        state.step(t, join_agents(state, t))
    return out


def _replay(inst, order: list[int]) -> Plan:
    state = State(inst, safe=True)
    for t in order:
        state.step(t, join_agents(state, t))
    return state.plan()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), tickets=st.integers(2, 6),
       objective=st.sampled_from(["cmax", "csum"]))
def test_keep_sets_match_the_numpy_oracle(seed: int, tickets: int, objective: str) -> None:
    inst = _instance(seed, tickets)
    order = _random_order(inst, seed)
    ks, value = keep_sets(inst, order, objective, max_rows=7)  # several chunks
    assert value == pytest.approx(evaluate(inst, _replay(inst, order)).objective(objective))
    assert ks == _oracle(inst, order, objective)
    assert all(t in k for t, k in zip(order, ks, strict=True))


def test_replay_order_rejects_a_task_outside_the_nondelay_set() -> None:
    inst = _instance(3, 5)
    order = _random_order(inst, 3)
    sets, _ = replay_order(inst, order, "cmax")
    i = next(i for i, s in enumerate(sets) if len(s) < len(set(order[i:])))
    bad = next(t for t in order[i:] if t not in sets[i])
    with pytest.raises(ValueError, match="non-delay set"):
        replay_order(inst, order[:i] + [bad] + [t for t in order[i:] if t != bad], "cmax")


def test_a_rule_entry_replays_in_its_rules_order() -> None:
    """teacher_order of a best-nd entry (a rule to follow, no order) is that rule's own
    non-delay order, and keep_entry finds its value again."""
    inst = _instance(11, 6)
    plan, val, follow = teacher_plan_nd(inst, "cmax")
    d = {"seed": 11, "value": val, "sequences": [list(map(int, q)) for q in plan.sequences],
         "follow": follow}
    st_ = State(inst, safe=True)
    decode_nondelay(st_, priority_order(inst, follow.removesuffix("-nd"))[0])
    assert teacher_order(inst, d) == [t for t, _ in st_.actions]
    e = keep_entry(inst, d, "cmax")
    assert e["keep"] is not None and len(e["keep"]) == inst.n_tasks
    assert keep_entry(inst, dict(d, value=val + 1.0), "cmax")["keep"] is None
    no_order = {k: v for k, v in d.items() if k != "follow"}  # e.g. an ls plan: no order
    assert keep_entry(inst, no_order, "cmax")["keep"] is None


def _loss(model, insts, plans, follow, keep):
    gen = torch.Generator().manual_seed(5)
    return imitation_loss(model, insts, plans, gen, 2, nondelay=True, follow=follow,
                          keep=keep)


def _noisy_tiny_model():
    """A tiny join-agent network on layout 3 with perturbed weights (seeded)."""
    from matap.learned.model import PolicyNet, make_config

    torch.manual_seed(0)
    model = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join")).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model


def test_the_set_loss_is_the_one_task_loss_on_singletons_and_never_above_it() -> None:
    model = _noisy_tiny_model()
    insts = [_instance(s, 6) for s in (21, 22, 23)]
    orders = [_random_order(i, k) for k, i in enumerate(insts)]
    plans = [_replay(i, o) for i, o in zip(insts, orders, strict=True)]
    base, _ = _loss(model, insts, plans, orders, None)
    single = [[[t] for t in o] for o in orders]
    same, _ = _loss(model, insts, plans, orders, single)
    assert float(same.detach()) == pytest.approx(float(base.detach()), rel=1e-6)
    ks = [keep_sets(i, o, "cmax")[0] for i, o in zip(insts, orders, strict=True)]
    assert any(len(k) > 1 for kk in ks for k in kk)
    with_sets, _ = _loss(model, insts, plans, orders, ks)
    assert float(with_sets.detach()) <= float(base.detach()) + 1e-9
    with pytest.raises(ValueError, match="follow its order"):
        _loss(model, insts, plans, None, ks)


def test_a_keep_sets_run_trains_and_caches_its_sets(tmp_path) -> None:
    cfg = TrainConfig(objective="cmax", model="tiny", tickets=4, agents=AG, teacher="best-nd",
                      instances=4, epochs=2, batch=2, val=2, val_every=2, threads=1,
                      nondelay=True, follow=True, keep_sets=True,
                      model_overrides={"features": 3, "agents": "join"})
    train(cfg, tmp_path / "run", progress=False, log=lambda *_: None)
    rows = [json.loads(x) for x in (tmp_path / "run" / "keep.jsonl").read_text().splitlines()]
    data = [json.loads(x) for x in (tmp_path / "run" / "teacher.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in rows) == sorted(d["seed"] for d in data)
    assert all(r["keep"] is not None for r in rows)


def test_keep_sets_without_follow_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    from matap.cli import main

    base = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--keep-sets", "--teacher", "best-nd"]
    for extra in ([], ["--nondelay"], ["--follow"]):
        assert main([*base, *extra, "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert "--keep-sets" in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), objective=st.sampled_from(["cmax", "csum"]))
def test_improve_order_is_a_steepest_descent_over_the_oracles_completions(seed: int,
                                                                         objective: str
                                                                         ) -> None:
    """One pass of improve_order reaches the best value of the numpy oracle's completions
    when that beats the order (else it keeps the order), its order replays to its value, and
    more passes never get worse."""
    from matap.learned.keep import improve_order

    inst = _instance(seed, 6)
    order = _random_order(inst, seed)
    v0 = evaluate(inst, _replay(inst, order)).objective(objective)
    best = v0
    state = State(inst, safe=True)
    for t in order:
        for c in nondelay_candidates(state).tolist():
            s2 = state.copy()
            s2.step(c, join_agents(s2, c))
            decode_nondelay(s2, order)
            best = min(best, evaluate(inst, s2.plan()).objective(objective))
        state.step(t, join_agents(state, t))
    o1, v1, k1 = improve_order(inst, order, objective, passes=1, max_rows=5)
    assert v1 == pytest.approx(best) and (k1 == 1) == (best < v0 - 1e-9)
    assert evaluate(inst, _replay(inst, o1)).objective(objective) == pytest.approx(v1)
    o4, v4, _ = improve_order(inst, order, objective, passes=4)
    assert v4 <= v1 + 1e-9
    assert evaluate(inst, _replay(inst, o4)).objective(objective) == pytest.approx(v4)


def test_regret_matrix_is_zero_at_each_steps_best_and_inf_off_the_candidates() -> None:
    from matap.learned.keep import one_task_deviations
    from matap.learned.train import regret_matrix

    inst = _instance(31, 5)
    order = _random_order(inst, 31)
    value, pairs, vals, _ = one_task_deviations(inst, order, "cmax")
    r = regret_matrix(inst.n_tasks, order, value, pairs, vals.tolist())
    sets, _ = replay_order(inst, order, "cmax")
    for i, nd in enumerate(sets):
        assert sorted(np.flatnonzero(np.isfinite(r[i])).tolist()) == nd
        assert r[i][nd].min() == 0.0
        q = {c: x for (j, c), x in zip(pairs, vals.tolist(), strict=True) if j == i}
        q[order[i]] = value
        for c in nd:
            assert r[i, c] == pytest.approx(100 * (q[c] - min(q.values())) / value)


def test_the_regret_loss_is_the_one_task_loss_where_only_the_teachers_task_is_free() -> None:
    """With regret 0 for the order's task and a huge one for every other candidate the soft
    target is the order's task, so the summed loss is the one-task loss (steps with a single
    candidate weigh 0 in one and add -log 1 = 0 in the other); equal regrets weigh nothing;
    a row with regrets must follow its order."""
    model = _noisy_tiny_model()
    insts = [_instance(s, 6) for s in (41, 42, 43)]
    orders = [_random_order(i, k) for k, i in enumerate(insts)]
    plans = [_replay(i, o) for i, o in zip(insts, orders, strict=True)]

    def loss(regret, follow=orders):
        gen = torch.Generator().manual_seed(5)
        return imitation_loss(model, insts, plans, gen, 2, nondelay=True, follow=follow,
                              regret=regret, reduction="sum", depth=torch.tensor([3, 0, 5]))

    base, _ = loss(None)
    hard, flat = [], []
    for inst, o in zip(insts, orders, strict=True):
        sets, _ = replay_order(inst, o, "cmax")
        h = np.full((len(o), inst.n_tasks), np.inf)
        f = h.copy()
        for i, nd in enumerate(sets):
            h[i, nd] = 1e4
            h[i, o[i]] = 0.0
            f[i, nd] = 0.0
        hard.append(h)
        flat.append(f)
    same, _ = loss(hard)
    assert float(base.detach()) > 0
    assert float(same.detach()) == pytest.approx(float(base.detach()), rel=1e-5)
    assert float(loss(flat)[0].detach()) == 0.0
    with pytest.raises(ValueError, match="follow its order"):
        loss(hard, follow=None)


def test_a_regret_run_trains_on_the_policys_own_order_and_its_deviations(tmp_path) -> None:
    """``--teacher regret-nd``: each entry is the --init policy's greedy plan, in its own
    order, with every one-task deviation and the numpy oracle's completion value of it; the
    run trains on them (both losses)."""
    from matap.learned.model import PolicyNet, make_config
    from matap.learned.rollout import construct
    from matap.learned.train import load_model, save_checkpoint

    torch.manual_seed(0)
    model = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join"))
    init = tmp_path / "init.pt"
    save_checkpoint(init, model, TrainConfig(objective="cmax"), {"step": 0}, None, None,
                    ["test"])
    for loss in ("soft", "expected"):
        cfg = TrainConfig(objective="cmax", model="tiny", tickets=4, agents=AG, teacher="regret-nd",
                          instances=2, epochs=2, batch=2, val=1, val_every=1, threads=1,
                          nondelay=True, follow=True, init=str(init), regret_loss=loss,
                          model_overrides={"features": 3, "agents": "join"})
        train(cfg, tmp_path / loss, progress=False, log=lambda *_: None)
        assert (tmp_path / loss / "last.pt").is_file()
    data = [json.loads(x) for x in (tmp_path / "soft" / "teacher.jsonl").read_text().splitlines()]
    net = load_model(init)[0]
    for d in data:
        inst = _instance(d["seed"], 4)
        env = construct(net, [inst], nondelay=True)
        assert d["order"] == [t for t, _ in env.actions(0)]
        assert d["value"] == pytest.approx(float(env.objective("cmax")[0]))
        state = State(inst, safe=True)
        want = []
        for i, t in enumerate(d["order"]):
            for c in nondelay_candidates(state).tolist():
                if c != t:
                    s2 = state.copy()
                    s2.step(c, join_agents(s2, c))
                    decode_nondelay(s2, d["order"])
                    want.append((i, c, evaluate(inst, s2.plan()).objective("cmax")))
            state.step(t, join_agents(state, t))
        got = [(i, c, v) for (i, c), v in zip(d["pairs"], d["vals"], strict=True)]
        assert [(i, c) for i, c, _ in got] == [(i, c) for i, c, _ in want]
        assert [v for *_, v in got] == pytest.approx([v for *_, v in want])


def test_regret_flags_are_one_line_and_exit_2(tmp_path, capsys) -> None:
    from matap.cli import main

    base = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--out", str(tmp_path / "r")]
    nd = ["--nondelay", "--follow", "--init", str(tmp_path / "none.pt")]
    cases = [(["--regret-temp", "0", "--teacher", "regret-nd", *nd], "--regret-temp"),
             (["--regret-loss", "hinge", "--teacher", "regret-nd", *nd], "--regret-loss"),
             (["--regret-loss", "expected", "--teacher", "best-nd"], "--regret"),
             (["--teacher", "regret-nd", "--keep-sets", *nd], "regret-nd"),
             (["--regret-lists", "0", "--teacher", "regret-nd", *nd], "--regret-lists"),
             (["--regret-lists", "2", "--teacher", "regret-pilot", "--nondelay", "--follow"],
              "--regret-lists"),
             (["--regret-list-temp", "-1", "--teacher", "regret-nd", *nd], "--regret-list-temp"),
             (["--teacher", "regret-nd"], "regret-nd")]
    for extra, flag in cases:
        assert main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert flag in err and "Traceback" not in err and err.count("\n") == 1, err
    assert not (tmp_path / "r").exists()


def _regret_init(tmp_path):
    from matap.learned.model import PolicyNet, make_config
    from matap.learned.train import save_checkpoint

    torch.manual_seed(0)
    model = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join"))
    init = tmp_path / "init.pt"
    save_checkpoint(init, model, TrainConfig(objective="cmax"), {"step": 0}, None, None,
                    ["test"])
    return init


def _regret_cfg(init, tickets, **kw) -> TrainConfig:
    base = dict(objective="cmax", model="tiny", tickets=tickets, agents=AG, teacher="regret-nd",
                instances=2, epochs=1, batch=2, val=1, val_every=1, threads=1, nondelay=True,
                follow=True, init=str(init), model_overrides={"features": 3, "agents": "join"})
    return TrainConfig(**{**base, **kw})


def test_a_mixed_run_trains_on_the_other_runs_entries_with_their_own_instances(tmp_path):
    """``--mix-teacher RUN``: RUN's entries join the run's own, each with the instance of
    RUN's curriculum (4 tickets here, the run's own are 3: the same seeds, other instances,
    other regret matrices), and the epochs count every entry."""
    import csv

    from matap.learned.train import mixed_entries

    init = _regret_init(tmp_path)
    train(_regret_cfg(init, 4), tmp_path / "a", progress=False, log=lambda *_: None)
    cfg = _regret_cfg(init, 3, mix_teacher=[str(tmp_path / "a")])
    mixed = mixed_entries(cfg)
    own_a = [json.loads(x) for x in (tmp_path / "a" / "teacher.jsonl").read_text().splitlines()]
    assert [d["seed"] for d in mixed] == [d["seed"] for d in own_a]
    for d, a in zip(mixed, own_a, strict=True):
        assert d["inst"].to_dict() == _instance(a["seed"], 4).to_dict()
        assert d["order"] == a["order"] and d["mix"] == 0
    train(cfg, tmp_path / "b", progress=False, log=lambda *_: None)
    rows = list(csv.DictReader((tmp_path / "b" / "log.csv").open()))
    assert int(rows[-1]["step"]) == 2  # ceil(1 epoch x (2 own + 2 mixed) / batch 2)
    own_b = [json.loads(x) for x in (tmp_path / "b" / "teacher.jsonl").read_text().splitlines()]
    assert {d["seed"] for d in own_b} == {d["seed"] for d in own_a}
    for a, b in zip(own_a, own_b, strict=True):
        assert len(a["order"]) == _instance(a["seed"], 4).n_tasks
        assert len(b["order"]) == _instance(b["seed"], 3).n_tasks < len(a["order"])


def test_mixing_a_different_or_unfinished_run_is_refused(tmp_path, capsys):
    from matap.cli import main
    from matap.errors import MatapInputError
    from matap.learned.train import mixed_entries

    init = _regret_init(tmp_path)
    train(_regret_cfg(init, 4), tmp_path / "a", progress=False, log=lambda *_: None)
    with pytest.raises(MatapInputError, match="teacher"):
        mixed_entries(_regret_cfg(init, 3, teacher="best-nd", mix_teacher=[str(tmp_path / "a")]))
    lines = (tmp_path / "a" / "teacher.jsonl").read_text().splitlines()
    (tmp_path / "a" / "teacher.jsonl").write_text(lines[0] + "\n")
    with pytest.raises(MatapInputError, match="1 of its 2 seeds"):
        mixed_entries(_regret_cfg(init, 3, mix_teacher=[str(tmp_path / "a")]))
    base = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--out", str(tmp_path / "r"), "--nondelay",
            "--follow", "--init", str(init), "--teacher", "regret-nd"]
    for extra in (["--mix-teacher", str(tmp_path / "none")],
                  ["--mix-teacher", str(tmp_path / "a"), "--keep-sets"]):
        assert main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert "--mix-teacher" in err or "regret-nd" in err, err
        assert "Traceback" not in err and err.count("\n") == 1, err
    assert not (tmp_path / "r").exists()


def test_an_instance_offset_moves_the_runs_instances_and_is_checked(tmp_path, capsys):
    """``--instance-offset K``: the entries are those of seeds 1,000,000 + K + i (each the
    instance of its seed), a run mixing that folder in gets the same instances; K + --instances
    over 1,000,000, or K < 0, is one line, exit 2."""
    from matap.cli import main
    from matap.learned.train import TRAIN_SEED0, mixed_entries

    init = _regret_init(tmp_path)
    train(_regret_cfg(init, 4, instance_offset=500), tmp_path / "a", progress=False,
          log=lambda *_: None)
    own = [json.loads(x) for x in (tmp_path / "a" / "teacher.jsonl").read_text().splitlines()]
    assert [d["seed"] for d in own] == [TRAIN_SEED0 + 500, TRAIN_SEED0 + 501]
    for d in own:
        assert len(d["order"]) == _instance(d["seed"], 4).n_tasks
    mixed = mixed_entries(_regret_cfg(init, 3, mix_teacher=[str(tmp_path / "a")]))
    assert [d["seed"] for d in mixed] == [d["seed"] for d in own]
    assert [d["inst"].to_dict() for d in mixed] == [_instance(d["seed"], 4).to_dict()
                                                     for d in own]
    base = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--out", str(tmp_path / "r")]
    for k in ("999999", "-1"):
        assert main([*base, "--instance-offset", k]) == 2
        err = capsys.readouterr().err
        assert "--instance-offset" in err and err.count("\n") == 1, err
    assert not (tmp_path / "r").exists()



def test_a_pilot_regret_run_trains_on_pilots_states_and_values(tmp_path) -> None:
    """``--teacher regret-pilot``: each entry is the ``pilot`` method's plan (the registry's, so
    the same plan and value), in the order pilot took its tasks (which replays it), and at every
    step with two or more candidates every candidate of the step's non-delay set with the value
    of its completion by the rule's list, computed here independently on the state; the taken
    task is a best one of its step, so each regret row is 0 there. The run trains on them."""
    from matap import methods as registry
    from matap.heuristics.pilot import DEFAULT_RULE
    from matap.learned.train import regret_matrix

    tickets = 4
    cfg = TrainConfig(objective="cmax", model="tiny", tickets=tickets, agents=AG,
                      teacher="regret-pilot", instances=3, epochs=2, batch=2, val=1, val_every=1,
                      threads=1, nondelay=True, follow=True, regret_loss="expected",
                      model_overrides={"features": 3, "agents": "join"})
    train(cfg, tmp_path / "run", progress=False, log=lambda *_: None)
    assert (tmp_path / "run" / "last.pt").is_file()
    data = [json.loads(x) for x in (tmp_path / "run" / "teacher.jsonl").read_text().splitlines()]
    assert len(data) == 3
    for d in data:
        inst = _instance(d["seed"], tickets)
        ref = registry.solve("pilot", inst, "cmax")
        assert d["value"] == pytest.approx(ref.value)
        assert replay_order(inst, d["order"], "cmax")[1] == pytest.approx(ref.value)
        lst = priority_order(inst, DEFAULT_RULE["cmax"])[0]
        state = State(inst, safe=True)
        want = []
        for i, t in enumerate(d["order"]):
            cand = nondelay_candidates(state).tolist()
            assert t in cand
            if len(cand) > 1:
                vals = {}
                for c in cand:
                    s2 = state.copy()
                    s2.step(c, join_agents(s2, c))
                    decode_nondelay(s2, lst)
                    vals[c] = evaluate(inst, s2.plan()).objective("cmax")
                assert vals[t] == pytest.approx(min(vals.values()))  # pilot takes a best one
                want += [(i, c, vals[c]) for c in cand]
            state.step(t, join_agents(state, t))
        got = sorted((i, c, v) for (i, c), v in zip(d["pairs"], d["vals"], strict=True))
        want.sort()
        assert want  # every instance here has a step with a choice
        assert [(i, c) for i, c, _ in got] == [(i, c) for i, c, _ in want]
        assert [v for *_, v in got] == pytest.approx([v for *_, v in want])
        r = regret_matrix(inst.n_tasks, d["order"], d["order_value"], d["pairs"], d["vals"])
        assert np.all(r[np.arange(len(d["order"])), d["order"]] == 0.0)


def test_the_pilot_regret_teacher_needs_the_nondelay_order(tmp_path, capsys) -> None:
    from matap.cli import main

    base = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--out", str(tmp_path / "r"),
            "--teacher", "regret-pilot"]
    for extra in ([], ["--nondelay"], ["--nondelay", "--follow", "--keep-sets"]):
        assert main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err
        assert "regret-pilot" in err and "Traceback" not in err and err.count("\n") == 1, err
    assert not (tmp_path / "r").exists()


def _oracle_values(inst, order: list[int], lists: list[list[int]]) -> list[tuple]:
    """Sorted (step, task, value) of every candidate, the own task included, at every step of
    ``order`` with two or more candidates: the mean over ``lists`` of the numpy MDP's
    completion of "``order``'s prefix, the candidate, then ``list``'s priority"."""
    state = State(inst, safe=True)
    want = []
    for i, t in enumerate(order):
        cand = nondelay_candidates(state).tolist()
        if len(cand) > 1:
            for c in cand:
                vs = []
                for lst in lists:
                    s2 = state.copy()
                    s2.step(c, join_agents(s2, c))
                    decode_nondelay(s2, lst)
                    vs.append(evaluate(inst, s2.plan()).objective("cmax"))
                want.append((i, c, float(np.mean(vs))))
        state.step(t, join_agents(state, t))
    return sorted(want)


def _entries(run) -> list[dict]:
    return [json.loads(x) for x in (run / "teacher.jsonl").read_text().splitlines()]


def _assert_entry_values(d: dict, want: list[tuple]) -> None:
    got = sorted((i, c, v) for (i, c), v in zip(d["pairs"], d["vals"], strict=True))
    assert want
    assert [(i, c) for i, c, _ in got] == [(i, c) for i, c, _ in want]
    assert [v for *_, v in got] == pytest.approx([v for *_, v in want])


def test_a_rule_regret_run_values_the_policys_states_by_the_rules_completions(tmp_path) -> None:
    """``--teacher regret-rule``: the --init policy's greedy plan in its own order (as
    ``regret-nd``), and at every step with two or more candidates every candidate, the
    policy's own task included, with the value of its completion by the LPT list, computed
    here independently on the numpy MDP; so each step's best is ``pilot``'s one-step choice."""
    from matap.heuristics.pilot import DEFAULT_RULE
    from matap.learned.rollout import construct
    from matap.learned.train import load_model, regret_matrix

    init = _regret_init(tmp_path)
    train(_regret_cfg(init, 4, teacher="regret-rule", instances=3, regret_loss="expected"),
          tmp_path / "run", progress=False, log=lambda *_: None)
    assert (tmp_path / "run" / "last.pt").is_file()
    data = _entries(tmp_path / "run")
    net = load_model(init)[0]
    assert len(data) == 3
    for d in data:
        inst = _instance(d["seed"], 4)
        env = construct(net, [inst], nondelay=True)
        assert d["order"] == [t for t, _ in env.actions(0)]
        lst = priority_order(inst, DEFAULT_RULE["cmax"])[0]
        want = _oracle_values(inst, d["order"], [lst])
        _assert_entry_values(d, want)
        r = regret_matrix(inst.n_tasks, d["order"], d["order_value"], d["pairs"], d["vals"])
        at = {(i, c): v for i, c, v in want}  # the policy's own task: its rule-completion regret
        for i, t in enumerate(d["order"]):
            row = [v for (j, _), v in at.items() if j == i]
            if row:
                assert r[i, t] == pytest.approx(100.0 * (at[(i, t)] - min(row)) / d["value"])


def test_a_regret_run_with_several_lists_averages_the_completions_of_each(tmp_path) -> None:
    """``--teacher regret-nd --regret-lists 3``: the states are the --init policy's greedy
    plan's; every candidate at a branching step, the policy's own task included, has the mean
    of three completions (numpy MDP, computed here), along the greedy order and along the
    orders of the policy's first two non-delay samples at ``regret_list_temp``."""
    from matap.learned.rollout import construct
    from matap.learned.train import load_model

    init = _regret_init(tmp_path)
    train(_regret_cfg(init, 4, instances=2, regret_lists=3, regret_list_temp=0.5,
                      regret_loss="expected"),
          tmp_path / "run", progress=False, log=lambda *_: None)
    assert (tmp_path / "run" / "last.pt").is_file()
    net = load_model(init)[0]
    for d in _entries(tmp_path / "run"):
        inst = _instance(d["seed"], 4)
        env = construct(net, [inst], nondelay=True)
        assert d["order"] == [t for t, _ in env.actions(0)]
        senv = construct(net, [inst], nondelay=True, greedy=False, repeat=2, key_offset=1,
                         temperature=0.5)
        lists = [d["order"]] + [[t for t, _ in senv.actions(b)] for b in range(2)]
        _assert_entry_values(d, _oracle_values(inst, d["order"], lists))
        assert d["order_value"] == pytest.approx(d["value"])
