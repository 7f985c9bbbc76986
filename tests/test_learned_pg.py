"""Phase 3 of training, the policy gradient (``--pg-steps``): the advantage, the weighted loss
it rests on, a run from the command line (checkpoints, resume, bad flags), and that it learns:
on fixed tiny instances a few steps lower the mean sampled objective (fast: seconds)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from matap.datacenter import generate  # noqa: E402
from matap.learned.model import PolicyNet, make_config  # noqa: E402
from matap.learned.rollout import construct  # noqa: E402
from matap.learned.train import (  # noqa: E402
    PG_SEED0,
    TrainConfig,
    imitation_loss,
    load_model,
    pg_advantage,
    save_checkpoint,
)

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _model(seed: int) -> PolicyNet:
    torch.manual_seed(seed)
    model = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join")).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model


def test_pg_advantage_signs_scale_and_ties() -> None:
    v = torch.tensor([[10.0, 12.0, 14.0], [5.0, 5.0, 5.0], [3.0, 1.0, 2.0]],
                     dtype=torch.float64)
    a = pg_advantage(v)
    assert a[0].tolist() == pytest.approx([2 / (2 + 0.012), 0.0, -2 / (2 + 0.012)])
    assert a[1].tolist() == [0.0, 0.0, 0.0]  # every sample ties: no push
    assert float(a[2, 2]) == pytest.approx(0.0)
    assert a[2, 1] > a[2, 2] > a[2, 0]  # lower value, higher advantage
    # scale-free: multiplying every value by 100 leaves the advantages
    assert torch.allclose(pg_advantage(100 * v), a)
    assert torch.allclose(a.sum(1), torch.zeros(3, dtype=torch.float64), atol=1e-12)


def test_row_weight_multiplies_each_rows_steps() -> None:
    """``row_weight``: ones give the plain loss; a weight on one row alone scales that row's
    part of the sum, the divisor staying the unweighted count (so the loss is linear in the
    weights); ``temperature`` 1 is the default distribution and another one changes it."""
    model = _model(4).train()
    insts = [generate(4, agents=AG, seed=s) for s in range(4)]
    env = construct(model, insts, repeat=2, greedy=False, nondelay=True, seed=3)
    plans = env.plans()
    orders = [[t for t, _ in env.actions(b)] for b in range(env.B)]
    rows = [x for x in insts for _ in range(2)]

    def loss(w=None, temperature=1.0):
        g = torch.Generator().manual_seed(0)  # the same replay depths every call
        lo, st = imitation_loss(model, rows, plans, g, 2, nondelay=True, follow=orders,
                                row_weight=w, temperature=temperature)
        return float(lo.detach()), st

    base, st = loss()
    assert st["samples"] > 0
    assert loss(torch.ones(8))[0] == pytest.approx(base)
    assert loss(torch.full((8,), -2.0))[0] == pytest.approx(-2 * base)
    # linear: the parts of the rows add up to the whole
    parts = [loss(torch.eye(8)[b])[0] for b in range(8)]
    assert sum(parts) == pytest.approx(base, rel=1e-5)
    assert loss(temperature=1.0)[0] == pytest.approx(base)
    assert loss(temperature=0.5)[0] != pytest.approx(base)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_whole_sample_windows_add_up_to_the_samples_log_likelihood(k: int) -> None:
    """``depth`` windows at 0, k, 2k, ... with ``reduction="sum"`` add up, row by row, to the
    negative log-likelihood of each sample under ``construct``'s own decoding (the task logits
    it traces when forced along the sample's order, the backbone re-run every k steps; no
    random ids, so both paths see the same network): two code paths, one number."""
    torch.manual_seed(2)
    model = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join",
                                  random_ids=False, reencode=k)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    insts = [generate(n, agents=AG, seed=40 + n) for n in (3, 4, 5)]
    env = construct(model, insts, repeat=2, greedy=False, nondelay=True, seed=9,
                    reencode_tasks=0)
    orders = [[t for t, _ in env.actions(b)] for b in range(env.B)]
    rows = [x for x in insts for _ in range(2)]
    L = max(map(len, orders))
    forced = torch.full((env.B, L), -1, dtype=torch.long)
    for b, o in enumerate(orders):
        forced[b, : len(o)] = torch.as_tensor(o)
    trace: list = []
    again = construct(model, rows, greedy=True, nondelay=True, forced=forced, trace=trace,
                      reencode_tasks=0)
    assert [[t for t, _ in again.actions(b)] for b in range(env.B)] == orders
    oracle = torch.zeros(env.B, dtype=torch.float64)
    for i, tl in enumerate(trace):
        lp = torch.log_softmax(tl.double(), dim=1)
        for b, o in enumerate(orders):
            if i < len(o):
                oracle[b] -= lp[b, o[i]]
    gen = torch.Generator().manual_seed(0)
    for b in range(env.B):
        w = torch.eye(env.B)[b]
        total, steps = 0.0, 0
        for d0 in range(0, L, k):
            lo, st = imitation_loss(model, rows, env.plans(), gen, k, nondelay=True,
                                    follow=orders, row_weight=w,
                                    depth=torch.full((env.B,), d0), reduction="sum")
            total += float(lo.detach())
            steps += st["samples"]
        assert steps == sum(map(len, orders))  # every step of every row, once
        assert total == pytest.approx(float(oracle[b]), rel=1e-4, abs=1e-4)
    assert float(oracle.min()) > 0  # the samples had real choices
    with pytest.raises(ValueError, match="reduction"):
        imitation_loss(model, rows, env.plans(), gen, k, reduction="max")


def _run(tmp_path, name: str, *extra: str) -> int:
    from matap.cli import main

    init = tmp_path / "init.pt"
    if not init.exists():
        cfg = TrainConfig(objective="cmax", model="tiny", tickets=3, agents=AG, nondelay=True,
                          model_overrides={"features": 3, "agents": "join"})
        save_checkpoint(init, _model(1), cfg, {"step": 0})
    return main(["train", "--objective", "cmax", "--out", str(tmp_path / name), "--model",
                 "tiny", "--features", "3", "--agent-choice", "join", "--nondelay",
                 "--init", str(init), "--tickets", "3,4", "--agents", "DR=2,HW=2,WR=1,WS=1",
                 "--instances", "0", "--pg-instances", "3", "--pg-samples", "4",
                 "--pg-windows", "2", "--lr", "1e-3", "--val", "2", "--val-every", "2",
                 "--threads", "1", "--no-progress", *extra])


def test_pg_run_checkpoints_resumes_and_reproduces(tmp_path, capsys) -> None:
    assert _run(tmp_path, "a", "--pg-steps", "3") == 0
    ck = torch.load(tmp_path / "a" / "last.pt", weights_only=False)
    assert ck["state"]["pg_step"] == 3 and ck["state"]["step"] == 3
    assert ck["train_config"]["pg_steps"] == 3
    rows = list(csv.DictReader((tmp_path / "a" / "log.csv").open()))
    assert [r["phase"] for r in rows] == ["pg"] * 3
    assert rows[1]["val_change_pct"] and rows[2]["val_change_pct"]  # every 2 and at the end
    assert (tmp_path / "a" / "best.pt").exists()
    init = load_model(tmp_path / "init.pt")[0].state_dict()
    sd = ck["state_dict"]
    assert any(not torch.equal(sd[k], init[k]) for k in sd)  # it trained
    # the same command gives the same weights; a resume continues to the new step count
    assert _run(tmp_path, "b", "--pg-steps", "3") == 0
    sd_b = torch.load(tmp_path / "b" / "last.pt", weights_only=False)["state_dict"]
    assert all(torch.equal(sd[k], sd_b[k]) for k in sd)
    assert _run(tmp_path, "a", "--pg-steps", "4", "--resume") == 0
    ck2 = torch.load(tmp_path / "a" / "last.pt", weights_only=False)
    assert ck2["state"]["pg_step"] == 4
    # --pg-windows 0: every step of each sample; it trains, and differs from windows
    assert _run(tmp_path, "c", "--pg-steps", "2", "--pg-windows", "0") == 0
    sd_c = torch.load(tmp_path / "c" / "last.pt", weights_only=False)["state_dict"]
    assert any(not torch.equal(sd_c[k], init[k]) for k in sd_c)
    rows_c = list(csv.DictReader((tmp_path / "c" / "log.csv").open()))
    assert all(np.isfinite(float(r["loss"])) for r in rows_c)
    capsys.readouterr()
    for extra, flag in ((["--pg-samples", "1"], "--pg-samples"),
                        (["--pg-windows", "-1"], "--pg-windows"),
                        (["--pg-steps", "-1"], "--pg-steps"),
                        (["--pg-instances", "0"], "--pg-instances"),
                        (["--pg-steps", "0"], "--instances")):  # nothing would train
        assert _run(tmp_path, "bad", *extra) == 2
        err = capsys.readouterr().err
        assert flag in err and "Traceback" not in err and err.count("\n") == 1


def test_pg_steps_lower_the_mean_sampled_objective() -> None:
    """The estimator points the right way: on 4 fixed instances, 25 steps of the phase's
    update (samples, advantages, weighted loss) lower the mean objective of fresh samples of
    the same instances (an independent measure: the env's makespans, other sample keys)."""
    model = _model(7)
    insts = [generate(5, agents=AG, seed=PG_SEED0 + s) for s in range(4)]
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(0)

    def mean_sampled(seed: int) -> float:
        model.eval()
        env = construct(model, insts, repeat=32, greedy=False, nondelay=True, seed=seed)
        return float(env.objective("cmax").mean())

    before = np.mean([mean_sampled(1000 + s) for s in range(3)])
    for k in range(25):
        model.eval()
        env = construct(model, insts, repeat=8, greedy=False, nondelay=True, seed=k)
        adv = pg_advantage(env.objective("cmax").view(4, 8).double())
        orders = [[t for t, _ in env.actions(b)] for b in range(env.B)]
        model.train()
        opt.zero_grad()
        for _ in range(2):
            lo, _ = imitation_loss(model, [x for x in insts for _ in range(8)], env.plans(),
                                   gen, 2, nondelay=True, follow=orders,
                                   row_weight=adv.view(-1).float())
            (lo / 2).backward()
        opt.step()
    after = np.mean([mean_sampled(1000 + s) for s in range(3)])
    assert after < before


def test_train_init_missing_or_unreadable_is_one_line(tmp_path, capsys) -> None:
    """``--init`` naming no file, or a file that is not a checkpoint: one line naming the
    flag, exit 2 (it was an internal error, exit 1)."""
    from matap.cli import main

    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    for init in (str(tmp_path / "none.pt"), str(bad)):
        assert main(["train", "--objective", "cmax", "--out", str(tmp_path / "run"),
                     "--model", "tiny", "--tickets", "3", "--agents", "DR=2,HW=2,WR=1,WS=1",
                     "--instances", "0", "--pg-steps", "1", "--init", init, "--threads", "1",
                     "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "--init" in err and init in err and "Traceback" not in err
        assert err.strip().count("\n") == 0
