"""Forced construction steps, the one-step lookahead (``matap.learned.lookahead``) and the
``lookahead-nd`` teacher: a row forced along the plan it would build rebuilds it, the lookahead
is never worse than the greedy plan and its plan replays to its value, the teacher's entries
replay in their own order, and a run with that teacher and ``--focus`` trains."""

from __future__ import annotations

import random

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from matap.datacenter import generate  # noqa: E402
from matap.learned.lookahead import deviations, improve  # noqa: E402
from matap.learned.model import PolicyNet, make_config  # noqa: E402
from matap.learned.rollout import construct  # noqa: E402
from matap.learned.train import (  # noqa: E402
    TrainConfig,
    imitation_loss,
    load_model,
    lookahead_teacher,
    make_instances,
    save_checkpoint,
    teacher_plan_opt_nd,
    train,
)
from matap.plan import Plan, evaluate  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _model(seed: int, features: int = 2) -> PolicyNet:
    torch.manual_seed(seed)
    model = PolicyNet(make_config("tiny", n_skills=4, features=features, agents="join")).eval()
    with torch.no_grad():  # random weights with a real preference between tasks
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    return model


#: the shapes of :func:`_instances`: tickets and agents (None: the generator's default)
SHAPES = ((4, AG), (7, {"DR": 3, "HW": 2, "WR": 2, "WS": 1}), (10, None))


def _instances(seed: int) -> list:
    """One data-center instance per shape of :data:`SHAPES`, seeds drawn from ``seed``."""
    seeds = random.Random(seed).sample(range(10**6), len(SHAPES))
    return [generate(n, agents=ag, seed=s) for (n, ag), s in zip(SHAPES, seeds, strict=True)]


def _seqs(plans) -> list:
    return [[[int(x) for x in q] for q in p.sequences] for p in plans]


@pytest.mark.parametrize("trace", [False, True])
def test_forcing_a_row_along_its_own_plan_rebuilds_it(trace: bool) -> None:
    """Each instance's greedy and sampled non-delay plans, forced in full or for a prefix only
    (the rest decoded), give the same plans: the forced steps change neither the backbone
    schedule nor the random numbers. With a trace, the greedy arg max of every traced step is
    the greedy plan's task."""
    model = _model(2)
    for greedy in (True, False):
        insts = _instances(3)
        ref = construct(model, insts, greedy=greedy, nondelay=True, seed=4)
        orders = [[t for t, _ in ref.actions(b)] for b in range(ref.B)]
        L = max(map(len, orders))
        for cut in (None, 3):
            forced = torch.full((len(insts), L), -1, dtype=torch.long)
            for b, o in enumerate(orders):
                k = len(o) if cut is None else min(cut, len(o))
                forced[b, :k] = torch.tensor(o[:k])
            tr: list | None = [] if trace else None
            env = construct(model, insts, greedy=greedy, nondelay=True, seed=4, forced=forced,
                            trace=tr)
            assert _seqs(env.plans()) == _seqs(ref.plans())
            if trace and greedy:
                for i, tl in enumerate(tr):
                    for b, o in enumerate(orders):
                        if i < len(o):
                            assert int(tl[b].argmax()) == o[i]


def test_forcing_a_task_that_may_not_be_taken_is_refused() -> None:
    """A task forced a second time (no longer valid) or a forced table of the wrong shape is
    refused."""
    model = _model(2)
    inst = generate(5, agents=AG, seed=8)
    first = construct(model, [inst], nondelay=True).actions(0)[0][0]
    with pytest.raises(ValueError, match="forced"):
        construct(model, [inst], nondelay=True, forced=torch.tensor([[first, first]]))
    with pytest.raises(ValueError, match="forced"):
        construct(model, [inst, inst], nondelay=True, forced=torch.tensor([[first]]))


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_lookahead_is_never_worse_than_greedy_and_replays_to_its_value(objective: str) -> None:
    """On random instances the lookahead's value is at most the greedy plan's, equals the
    evaluator's value of its plan, and the plan forced along its order is the same plan; with
    no pass it is the greedy plan, and its deviations from the network's greedy choices are
    exactly empty then."""
    model = _model(5)
    for inst in _instances(6) + _instances(7):
        g = construct(model, [inst], nondelay=True)
        gv = float(g.objective(objective)[0])
        r = improve(model, inst, objective, passes=3, width=0)
        assert r.greedy_value == pytest.approx(gv)
        assert r.value <= gv + 1e-9
        plan = r.env.plans()[0]
        assert evaluate(inst, plan).objective(objective) == pytest.approx(r.value)
        assert [t for t, _ in r.env.actions(0)] == r.order
        assert (r.improved == 0) == (r.value >= gv - 1e-9)
        z = improve(model, inst, objective, passes=0)
        assert z.value == pytest.approx(gv) and z.improved == 0
        assert deviations(model, inst, z.order) == []
        assert r.focus == deviations(model, inst, r.order)
        if r.improved:
            assert r.focus


def test_lookahead_improves_somewhere() -> None:
    """The search is not idle: on a handful of 10-ticket instances at least one greedy plan of
    a random network is strictly improved (each improvement checked by the evaluator above)."""
    model = _model(9)
    insts = [generate(10, agents=AG, seed=s) for s in range(6)]
    assert any(improve(model, i, "cmax", passes=2, width=0).improved for i in insts)


def test_lookahead_teacher_entries_and_a_focused_run(tmp_path) -> None:
    """``lookahead-nd``: every entry is no worse than ``opt-nd`` and than the greedy plan, its
    stored plan has the stored value, a lookahead entry's focus steps lie inside its order; a
    replay to the focus steps trains (``imitation_loss`` with ``focus_p`` 1) and a whole run
    with that teacher and ``focus`` checkpoints."""
    model = _model(3)
    cfg = TrainConfig(objective="cmax", model="tiny", tickets=[6, 3], agents=AG,
                      teacher="lookahead-nd", instances=6, epochs=2, batch=4, val=2,
                      val_every=2, ckpt_every=1, threads=1, nondelay=True, follow=True,
                      lookahead_width=0, lookahead_passes=2, focus=0.5,
                      model_overrides={"features": 2, "agents": "join"})
    seeds = [1_000_000 + i for i in range(6)]
    data = list(lookahead_teacher(model, seeds, cfg))
    insts = make_instances(seeds, cfg.tickets, cfg.agents, cfg.profile)
    for d, inst in zip(data, insts, strict=True):
        assert d["value"] <= teacher_plan_opt_nd(inst, "cmax")[1] + 1e-9
        assert d["value"] <= d["greedy"] + 1e-9
        plan = Plan.from_lists(d["sequences"])
        assert evaluate(inst, plan).objective("cmax") == pytest.approx(d["value"])
        if "focus" in d:
            assert all(0 <= i < len(d["order"]) for i in d["focus"])
    focus = [d.get("focus") for d in data]
    plans = [Plan.from_lists(d["sequences"]) for d in data]
    follow = [d.get("follow", d.get("order")) for d in data]
    gen = torch.Generator().manual_seed(0)
    loss, st = imitation_loss(model.train(), insts, plans, gen, 2, nondelay=True,
                              follow=follow, focus=focus, focus_p=1.0)
    assert torch.isfinite(loss) and st["samples"] > 0
    # every row with focus steps is replayed to one of them, so each decodes at least one (a
    # random network's lookahead may change nothing here: mark a middle step of every plan)
    focus = [f or [inst.n_tasks // 2] for f, inst in zip(focus, insts, strict=True)]
    loss, st = imitation_loss(model, insts, plans, torch.Generator().manual_seed(0), 2,
                              nondelay=True, follow=follow, focus=focus, focus_p=1.0)
    assert st["focus_steps"] >= len(insts)
    # --focus-weight W: the weighted mean (S_other + W S_focus) / (n_other + W n_focus); the
    # same generator seed replays the same rows, so three weights pin both sums
    n, nf = st["samples"], st["focus_steps"]
    vals = {}
    for w in (1.0, 3.0, 10.0):
        lw, sw = imitation_loss(model, insts, plans, torch.Generator().manual_seed(0), 2,
                                nondelay=True, follow=follow, focus=focus, focus_p=1.0,
                                focus_weight=w)
        assert (sw["samples"], sw["focus_steps"]) == (n, nf)
        vals[w] = float(lw.detach())
    assert vals[1.0] == pytest.approx(float(loss.detach()))
    # solve for the two sums from W = 1 and 3, then predict W = 10
    a = np.array([[1.0, 1.0], [1.0, 3.0]])
    b = np.array([vals[1.0] * n, vals[3.0] * (n - nf + 3 * nf)])
    s_other, s_focus = np.linalg.solve(a, b)
    assert vals[10.0] == pytest.approx((s_other + 10 * s_focus) / (n - nf + 10 * nf), rel=1e-4)
    init = tmp_path / "init.pt"
    save_checkpoint(init, model, cfg, {"step": 0})
    cfg2 = TrainConfig(**{**cfg.__dict__, "init": str(init)})
    path = train(cfg2, tmp_path / "run", progress=False)
    assert load_model(path)[0].cfg.agents == "join"
    assert (tmp_path / "run" / "teacher.jsonl").read_text().count("\n") == 6
