"""Feature layout 2 (the rules' priority positions, agent indices, slack to the start):
its features carry exactly what the ``-nd`` rules decide by, the one-column path gives the
full features' values, and widening a layout-1 network changes no plan."""

from __future__ import annotations

import random

import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from matap import methods as registry  # noqa: E402
from matap.datacenter import generate  # noqa: E402
from matap.learned.env import BatchedEnv  # noqa: E402
from matap.learned.features import n_features, observe  # noqa: E402
from matap.learned.model import PolicyNet, make_config  # noqa: E402
from matap.learned.rollout import construct, nondelay_set  # noqa: E402
from matap.learned.train import widen_features  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _instances(seed: int) -> list:
    rnd = random.Random(seed)
    return [generate(n, agents=ag, seed=rnd.randrange(10**6)) for n, ag in (
        (3, AG), (6, AG), (9, {"DR": 3, "HW": 2, "WR": 2, "WS": 1}), (14, None))]


def _seqs(plans) -> list:
    return [[[int(x) for x in q] for q in p.sequences] for p in plans]


@pytest.mark.parametrize("rule", ["fcfs", "spt", "lpt"])
def test_rank_features_and_join_agents_rebuild_the_nondelay_rules(rule: str) -> None:
    """Taking, in the non-delay set, the task with the smallest position feature of ``rule``
    and the env's ``join_agents`` rebuilds the plan of ``rule-nd`` (``matap.heuristics.rules``,
    an independent implementation on ``matap.mdp.State``) on every instance."""
    col = {"fcfs": 1, "spt": 2, "lpt": 3}[rule]
    for seed in range(3):
        insts = _instances(seed)
        env = BatchedEnv(insts, safe=True)
        while not env.all_done:
            obs = observe(env, at=False, version=2)
            pos = obs.task_x[:, :, n_features(env.S, 1)["task"] + col]
            nd = nondelay_set(env, obs.valid)
            t = pos.masked_fill(~nd, float("inf")).argmin(dim=1)
            env.step(t, env.join_agents(t))
        want = [registry.solve(f"{rule}-nd", i, "cmax").plan for i in insts]
        assert _seqs(env.plans()) == _seqs(want)


def test_layout2_column_features_equal_the_full_features() -> None:
    """``at_column`` of layout 2 (slack and "there by the start" included) gives the values of
    ``at_x[rows, :, t]`` for any task at every step."""
    insts = _instances(7)
    env = BatchedEnv(insts, repeat=2, safe=True)
    g = torch.Generator().manual_seed(0)
    rows = torch.arange(env.B)
    while not env.all_done:
        full, lazy = observe(env, version=2), observe(env, at=False, version=2)
        w = n_features(env.S, 2)
        assert full.task_x.shape[2] == w["task"] and full.agent_x.shape[2] == w["agent"]
        assert full.at_x.shape[3] == w["at"]
        assert torch.equal(full.task_x, lazy.task_x) and torch.equal(full.agent_x, lazy.agent_x)
        for _ in range(3):
            t = torch.randint(0, env.T, (env.B,), generator=g)
            assert torch.equal(lazy.at_column(t), full.at_x[rows, :, t])
        t = torch.rand(env.B, env.T, generator=g).masked_fill(~full.valid, -1.0).argmax(dim=1)
        env.step(t, env.earliest_agents(t))


@pytest.mark.parametrize("nondelay", [False, True])
def test_widened_network_builds_the_same_plans(nondelay: bool) -> None:
    """A layout-1 network (random weights, then its input weights perturbed so that no input is
    unused) widened to layout 2 builds the same plans, greedy and sampled: the new inputs'
    weights are 0."""
    torch.manual_seed(3)
    model = PolicyNet(make_config("tiny", n_skills=4)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    wide = widen_features(model, 2)
    assert wide.cfg.features == 2 and model.cfg.features == 1
    insts = _instances(11)
    for greedy in (True, False):
        a = construct(model, insts, greedy=greedy, nondelay=nondelay, seed=5).plans()
        b = construct(wide, insts, greedy=greedy, nondelay=nondelay, seed=5).plans()
        assert _seqs(a) == _seqs(b)
    with pytest.raises(ValueError):
        widen_features(wide, 1)
