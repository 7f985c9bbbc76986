"""The fast inference path (cached task-task edges, agent-task features built only for backbone
passes, masks skipped where every node is real, in-place attention, transposed edges shared by
the layers, the env's one-shot transition) gives exactly what a straightforward computation
gives: the same features and the same plans, on random instances of mixed shapes."""

from __future__ import annotations

import random
from types import SimpleNamespace

import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from matap.datacenter import generate  # noqa: E402
from matap.learned.env import BatchedEnv  # noqa: E402
from matap.learned.features import observe, tt_features  # noqa: E402
from matap.learned.inference import get_model  # noqa: E402
from matap.learned.model import PolicyNet, agent_log_probs, make_config  # noqa: E402
from matap.learned.rng import STREAM_IDS, row_keys, uniform  # noqa: E402
from matap.learned.rollout import construct  # noqa: E402
from matap.mdp import FeasibilityUnknown, InfeasibleInstance, State  # noqa: E402
from matap.randgen import random_instance  # noqa: E402


def _instances(seed: int, n_random: int = 6) -> list:
    """Random instances of mixed shapes (chains on one or several skills, 1-4 agents per
    skill, padding) that have a feasible plan, plus data-center instances."""
    rnd = random.Random(seed)
    out = []
    while len(out) < n_random:
        inst = random_instance(rnd.randrange(10**6), n_tasks=(2, 10), n_skills=4,
                               agents_per_skill=(1, 4), chain_skills=rnd.choice(["one", "any"]))
        try:
            State(inst, safe=True)
        except (InfeasibleInstance, FeasibilityUnknown):
            continue
        out.append(inst)
    out += [generate(n, seed=rnd.randrange(10**6), agents=ag) for n, ag in (
        (4, {"DR": 2, "HW": 1, "WR": 1, "WS": 1}), (9, None), (15, None))]
    rnd.shuffle(out)
    return out


def _reference_construct(model: PolicyNet, instances: list, k: int, seed: int = 0) -> BatchedEnv:
    """Greedy construction computed the plain way: every feature every step (``at_x`` in full),
    the backbone on the gathered task-task *features* (no cache of edge embeddings or biases),
    autograd on (so the attention takes its out-of-place path and builds no shared transposed
    edges), the agent-task features of the chosen task read from the full tensor."""
    env = BatchedEnv(instances, safe=True)
    keys = row_keys(instances, seed, 1, 0, env.device)
    tt = tt_features(env)
    t_idx, a_idx = torch.arange(env.T), torch.arange(env.A)
    step, ht, ha = 0, None, None
    with torch.enable_grad():
        while not env.all_done:
            obs = observe(env)
            if step % k == 0:
                ids = (uniform(keys, step, STREAM_IDS, 2 * t_idx),
                       uniform(keys, step, STREAM_IDS, 2 * a_idx + 1))
                ht, ha = model.encode(obs, tt, env.inst_of, cache=None, ids=ids)
            t = model.task_logits(ht, obs).argmax(dim=1)
            cm = env.agent_choice_mask(t)
            plain = SimpleNamespace(at_x=obs.at_x, agent_x=obs.agent_x)  # no at_column
            al = model.agent_logits(ha, ht, plain, t)
            a = agent_log_probs(al, cm).argmax(dim=2)
            env.step(t, torch.where(cm.any(dim=2), a, -1))
            step += 1
    return env


def _seqs(env: BatchedEnv) -> list:
    return [[[int(x) for x in q] for q in p.sequences] for p in env.plans()]


@pytest.mark.parametrize("seed", [0, 1])
def test_features_for_one_column_equal_the_full_features(seed: int) -> None:
    """``observe(at=False)`` gives the same task and agent features as the full observation,
    and ``Obs.at_column(t)`` the same values as ``at_x[rows, :, t]``, for any task (valid or
    not) at every step of random constructions."""
    insts = _instances(100 + seed)
    env = BatchedEnv(insts, repeat=2, safe=True)
    g = torch.Generator().manual_seed(seed)
    rows = torch.arange(env.B)
    while not env.all_done:
        full, lazy = observe(env), observe(env, at=False)
        assert lazy.at_x is None
        assert torch.equal(full.task_x, lazy.task_x) and torch.equal(full.agent_x, lazy.agent_x)
        assert torch.equal(full.valid, lazy.valid)
        for _ in range(3):
            t = torch.randint(0, env.T, (env.B,), generator=g)
            assert torch.equal(lazy.at_column(t), full.at_x[rows, :, t])
            assert torch.equal(full.at_column(t), full.at_x[rows, :, t])
        valid = full.valid
        score = torch.rand(env.B, env.T, generator=g).masked_fill(~valid, -1.0)
        t = score.argmax(dim=1)
        env.step(t, env.earliest_agents(t))


@pytest.mark.parametrize("objective", ["csum", "cmax"])
@pytest.mark.parametrize("k", [1, 2, 3])
def test_fast_construction_equals_the_plain_computation(objective: str, k: int) -> None:
    """The shipped policies, greedy, re-encoding every k steps: the plans of
    :func:`construct` (batched, and one instance at a time, where no mask is needed) are
    exactly those of the plain reference computation."""
    model = get_model(None, objective)
    insts = _instances(7 * k + (objective == "cmax"))
    ref = _seqs(_reference_construct(model, insts, k))
    with torch.inference_mode():
        fast = _seqs(construct(model, insts, reencode=k))
        alone = [_seqs(construct(model, [i], reencode=k))[0] for i in insts]
    assert fast == ref
    assert alone == ref


def test_fast_backbone_equals_the_plain_backbone_bit_for_bit() -> None:
    """One backbone pass of a random (untrained: ReZero scalars set away from 0) network on a
    padded batch: the cached / in-place / mask-skipping path gives exactly the tensors of the
    plain path (gathered features, autograd on)."""
    torch.manual_seed(3)
    model = PolicyNet(make_config("cpu")).eval()
    with torch.no_grad():
        for layer in model.layers:
            layer.alpha1.fill_(0.7)
            layer.alpha2.fill_(0.4)
    for insts in (_instances(5), [generate(12, seed=44)]):  # padded batch; one instance
        env = BatchedEnv(insts, safe=True)
        obs, tt = observe(env), tt_features(env)
        ids = (torch.rand(env.B, env.T), torch.rand(env.B, env.A))
        with torch.enable_grad():
            ref = model.encode(obs, tt, env.inst_of, cache=None, ids=ids)
        with torch.inference_mode():
            fast = model.encode(obs, tt, env.inst_of, cache=model.tt_cache(tt), ids=ids)
        assert all(torch.equal(a.detach(), b) for a, b in zip(ref, fast, strict=True))
