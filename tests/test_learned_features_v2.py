"""Feature layouts 2 and 3. Layout 2 (the rules' priority positions, agent indices, slack to
the start): its features carry exactly what the ``-nd`` rules decide by, the one-column path
gives the full features' values, and widening a layout-1 network changes no plan. Layout 3
(remaining work of the ticket, remaining load per skill): its values equal a direct
computation from the tasks not yet placed at every step, and widening a layout-2 network
changes no plan. Layout 4 (where the makespan is heading): equal to the numpy MDP's
earliest starts and makespan at every step; widening a layout-3 network changes no plan.
Layout 5 (instance and fleet size): equal to counts taken from the instance file at every step;
widening a layout-3 network to it changes no plan."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from matap import methods as registry  # noqa: E402
from matap.datacenter import generate  # noqa: E402
from matap.heuristics._tickets import tickets  # noqa: E402
from matap.learned.env import CLIP_LOAD, BatchedEnv  # noqa: E402
from matap.learned.features import feature_layout, n_features, observe, tt_features  # noqa: E402
from matap.learned.model import PolicyNet, make_config  # noqa: E402
from matap.learned.rollout import construct, nondelay_set  # noqa: E402
from matap.learned.train import deepen, widen_features  # noqa: E402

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


def test_deepened_network_builds_the_same_plans_and_its_new_layers_train() -> None:
    """A network given two more backbone layers (``deepen``: gates 0) builds the same plans,
    greedy and sampled, and one gradient step moves the new layers' gates."""
    torch.manual_seed(4)
    model = PolicyNet(make_config("tiny", n_skills=4)).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    deep = deepen(model, 3, seed=1)
    assert deep.cfg.layers == 3 and model.cfg.layers == 1 and len(deep.layers) == 3
    insts = _instances(12)
    for greedy in (True, False):
        a = construct(model, insts, greedy=greedy, nondelay=True, seed=6).plans()
        b = construct(deep, insts, greedy=greedy, nondelay=True, seed=6).plans()
        assert _seqs(a) == _seqs(b)
    env = BatchedEnv(insts[:2], safe=True)
    obs = observe(env, version=deep.cfg.features)
    ht, ha = deep.backbone(obs.task_x, obs.agent_x, obs.at_x, tt_features(env), obs.task_mask,
                           obs.agent_mask, generator=torch.Generator().manual_seed(0))
    (ht.square().sum() + ha.square().sum()).backward()
    assert float(deep.layers[2].alpha1.grad.abs()) > 0
    with pytest.raises(ValueError):
        deepen(deep, 2)


def _instances3(seed: int) -> list:
    """Instances of three shapes for the layout-3 checks."""
    rnd = random.Random(seed)
    return [generate(n, agents=ag, seed=rnd.randrange(10**6)) for n, ag in (
        (3, AG), (7, {"DR": 3, "HW": 2, "WR": 2, "WS": 1}), (12, None))]


def _expected(inst, placed: set[int]) -> tuple[np.ndarray, np.ndarray]:
    """Layout 3's task and agent extras of ``inst`` after the tasks ``placed``, computed task
    by task (an oracle independent of the batched tensors)."""
    dur = inst.duration
    scale = float(dur.mean()) if inst.n_tasks and dur.mean() > 0 else 1.0
    tk = tickets(inst)
    left = [0.0 if u in placed else float(dur[u]) for u in range(inst.n_tasks)]
    load = []
    for s in range(inst.n_skills):
        tot = sum(left[u] for u in range(inst.n_tasks) if inst.required[u, s])
        load.append(math.log1p(tot / max(len(inst.agents_of_skill[s]), 1) / scale))
    task = np.zeros((inst.n_tasks, 2))
    for u in range(inst.n_tasks):
        g = tk.groups[tk.ticket_of[u]]
        task[u, 0] = min(sum(left[v] for v in g) / scale, CLIP_LOAD)
        task[u, 1] = max(load[s] for s in range(inst.n_skills) if inst.required[u, s])
    agent = np.array([load[s] for s in inst.agent_skill])
    return task, agent


def test_load_features_equal_a_direct_computation_at_every_step() -> None:
    """On a padded batch (instances of different sizes, each twice), at every step of a random
    construction, the layout-3 columns equal :func:`_expected` on each row's real tasks and
    agents, and are 0 on padding."""
    insts = _instances3(4)
    env = BatchedEnv(insts, repeat=2, safe=True)
    g = torch.Generator().manual_seed(1)
    w2, w3 = n_features(env.S, 2), n_features(env.S, 3)
    assert w3["task"] - w2["task"] == 2 and w3["agent"] - w2["agent"] == 1
    assert w3["at"] == w2["at"]
    placed: list[set[int]] = [set() for _ in range(env.B)]
    while True:
        obs = observe(env, at=False, version=3)
        tx, ax = obs.task_x[:, :, w2["task"]:].double(), obs.agent_x[:, :, w2["agent"]:].double()
        for b in range(env.B):
            inst = insts[b // 2]
            task, agent = _expected(inst, placed[b])
            T, A = inst.n_tasks, inst.n_agents
            assert np.allclose(tx[b, :T].numpy(), task, atol=1e-5)
            assert np.allclose(ax[b, :A, 0].numpy(), agent, atol=1e-5)
            assert not tx[b, T:].any() and not ax[b, A:].any()
        if env.all_done:
            break
        t = torch.rand(env.B, env.T, generator=g).masked_fill(~obs.valid, -1.0).argmax(dim=1)
        live = ~env.done
        for b in torch.nonzero(live).flatten().tolist():
            placed[b].add(int(t[b]))
        env.step(t, env.earliest_agents(t))


@pytest.mark.parametrize("nondelay", [False, True])
@pytest.mark.parametrize(("old", "new", "seed"), [(2, 3, 5), (3, 4, 6), (3, 5, 7)])
def test_widened_network_of_layout_2_or_3_builds_the_same_plans(old: int, new: int, seed: int,
                                                                nondelay: bool) -> None:
    """A layout-2 (layout-3) network (random weights, perturbed so that no input is unused)
    widened to layout 3 (4) builds the same plans, greedy and sampled, and its layout
    signature names the new layout."""
    torch.manual_seed(seed)
    cfg = make_config("tiny", n_skills=4)
    model = PolicyNet(type(cfg)(**{**cfg.to_dict(), "features": old})).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.3 * torch.randn_like(p))
    wide = widen_features(model, new)
    assert wide.cfg.features == new
    assert feature_layout(4, new).startswith(f"matap-features/{new} ")
    insts = _instances3(seed + 4)
    for greedy in (True, False):
        a = construct(model, insts, greedy=greedy, nondelay=nondelay, seed=seed - 3).plans()
        b = construct(wide, insts, greedy=greedy, nondelay=nondelay, seed=seed - 3).plans()
        assert _seqs(a) == _seqs(b)


def _expected4(state, placed: set[int]) -> np.ndarray:
    """Layout 4's task extras from the numpy MDP ``state`` (its earliest starts by
    :func:`matap.heuristics.rules.skill_earliest`, its ``max_ready``), task by task."""
    from matap.heuristics.rules import skill_earliest
    from matap.learned.features import CLIP

    inst = state.inst
    dur = inst.duration
    scale = float(dur.mean()) if inst.n_tasks and dur.mean() > 0 else 1.0
    tk = tickets(inst)
    E = np.max([skill_earliest(state, s) for s in range(inst.n_skills)], axis=0)
    tref = float(state.ready.min())  # the row's reference time: its earliest ready agent
    E = np.where(np.isfinite(E), E, tref + CLIP * scale)
    left = [0.0 if u in placed else float(dur[u]) for u in range(inst.n_tasks)]
    lb = np.array([E[u] + sum(left[v] for v in tk.groups[tk.ticket_of[u]])
                   for u in range(inst.n_tasks)])
    live = [u for u in range(inst.n_tasks) if u not in placed]
    top = max(lb[live]) if live else 0.0
    out = np.zeros((inst.n_tasks, 2))
    for u in live:
        out[u, 0] = np.clip((lb[u] - state.max_ready) / scale, -CLIP, CLIP)
        out[u, 1] = np.clip((lb[u] - top) / scale, -CLIP, 0.0)
    return out


def test_critical_features_equal_a_direct_computation_at_every_step() -> None:
    """On a padded batch (instances of different sizes, each twice), at every step of a random
    construction, the layout-4 columns equal :func:`_expected4` (the numpy MDP stepped along
    the same actions) on each row's real tasks, and are 0 on padding."""
    from matap.mdp import State

    insts = _instances3(6)
    env = BatchedEnv(insts, repeat=2, safe=True)
    states = [State(insts[b // 2], safe=True) for b in range(env.B)]
    g = torch.Generator().manual_seed(2)
    w3, w4 = n_features(env.S, 3), n_features(env.S, 4)
    assert w4["task"] - w3["task"] == 2 and w4["agent"] == w3["agent"] and w4["at"] == w3["at"]
    placed: list[set[int]] = [set() for _ in range(env.B)]
    seen_crit = False
    while True:
        obs = observe(env, at=False, version=4)
        tx = obs.task_x[:, :, w3["task"]:].double()
        for b in range(env.B):
            T = insts[b // 2].n_tasks
            exp = _expected4(states[b], placed[b])
            assert np.allclose(tx[b, :T].numpy(), exp, atol=1e-4)
            assert not tx[b, T:].any()
            seen_crit |= bool((exp[:, 1] < 0).any())
        if env.all_done:
            break
        t = torch.rand(env.B, env.T, generator=g).masked_fill(~obs.valid, -1.0).argmax(dim=1)
        ag = env.earliest_agents(t)
        live = ~env.done
        for b in torch.nonzero(live).flatten().tolist():
            placed[b].add(int(t[b]))
            states[b].step(int(t[b]), [int(a) for a in ag[b].tolist() if a >= 0])
        env.step(t, ag)
    assert seen_crit  # the second column is not constant


def _expected5(inst, placed: set[int]) -> tuple[np.ndarray, np.ndarray]:
    """Layout 5's task and agent extras of ``inst`` after the tasks ``placed``, counted from
    the instance (an oracle independent of the batched tensors)."""
    n_of = [int((inst.agent_skill == s).sum()) for s in range(inst.n_skills)]
    left = inst.n_tasks - len(placed)
    tf = np.array([[math.log1p(left), math.log(min(n_of[s] for s in inst.task_skills[u]))]
                   for u in range(inst.n_tasks)]).reshape(inst.n_tasks, 2)
    af = np.array([[math.log(n_of[int(s)])] for s in inst.agent_skill])
    return tf, af


def test_count_features_equal_the_instance_counts_at_every_step() -> None:
    """On a padded batch of three fleets and sizes, at every step of a random construction,
    the layout-5 columns equal :func:`_expected5` on the real tasks and agents and are 0 on
    padding; the fleets differ, so the agent column is not constant over the batch."""
    insts = _instances3(8)
    env = BatchedEnv(insts, repeat=2, safe=True)
    g = torch.Generator().manual_seed(3)
    w4, w5 = n_features(env.S, 4), n_features(env.S, 5)
    assert (w5["task"] - w4["task"], w5["agent"] - w4["agent"], w5["at"]) == (2, 1, w4["at"])
    placed: list[set[int]] = [set() for _ in range(env.B)]
    while True:
        obs = observe(env, at=False, version=5)
        tx = obs.task_x[:, :, w4["task"]:].double().numpy()
        ax = obs.agent_x[:, :, w4["agent"]:].double().numpy()
        for b in range(env.B):
            inst = insts[b // 2]
            T, A = inst.n_tasks, inst.n_agents
            et, ea = _expected5(inst, placed[b])
            assert np.allclose(tx[b, :T], et, atol=1e-5)
            assert np.allclose(ax[b, :A], ea, atol=1e-5)
            assert not tx[b, T:].any() and not ax[b, A:].any()
        if env.all_done:
            break
        t = torch.rand(env.B, env.T, generator=g).masked_fill(~obs.valid, -1.0).argmax(dim=1)
        for b in torch.nonzero(~env.done).flatten().tolist():
            placed[b].add(int(t[b]))
        env.step(t, env.earliest_agents(t))
    assert len({round(float(v), 5) for v in ax[:, :, 0].flatten()}) > 2
