"""The policy network: regrouped attention equals the naive one, masks are respected, compaction
and caching leave the outputs unchanged, ReZero starts as the identity."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)  # the CPU is shared; small tensors gain nothing from threads

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from matap.datacenter import generate  # noqa: E402
from matap.learned.env import BatchedEnv  # noqa: E402
from matap.learned.features import n_features, observe, tt_features  # noqa: E402
from matap.learned.model import MixedAttention, PolicyNet, make_config  # noqa: E402
from matap.learned.rollout import construct  # noqa: E402
from matap.plan import evaluate  # noqa: E402


@settings(max_examples=15, deadline=None)
@given(B=st.integers(1, 3), N=st.integers(1, 6), M=st.integers(1, 6),
       heads=st.sampled_from([1, 2, 4]), e=st.integers(1, 5), seed=st.integers(0, 10_000))
def test_regrouped_attention_equals_naive(B, N, M, heads, e, seed) -> None:
    torch.manual_seed(seed)
    D = 4 * heads
    naive = MixedAttention(D, heads, e, "naive").double()
    reg = MixedAttention(D, heads, e, "regrouped").double()
    reg.load_state_dict(naive.state_dict())
    x, y = torch.randn(B, N, D, dtype=torch.double), torch.randn(B, M, D, dtype=torch.double)
    z = torch.randn(B, N, M, e, dtype=torch.double)
    mask = torch.rand(B, N) < 0.7
    mask[:, 0] = True
    for zz in (z, None):
        o1 = naive.attend(naive.project(x), naive.project(y), zz, mask)
        o2 = reg.attend(reg.project(x), reg.project(y), zz, mask)
        assert torch.allclose(o1, o2, atol=1e-9)
    # the cached edge bias is the same term
    s1 = reg.scores(reg.project(x)[0], reg.project(y)[1], z)
    s2 = reg.scores(reg.project(x)[0], reg.project(y)[1], z, reg.edge_bias(z))
    assert torch.allclose(s1, s2)


def test_masked_sources_do_not_matter() -> None:
    torch.manual_seed(0)
    att = MixedAttention(8, 2, 3, "regrouped")
    x, y, z = torch.randn(2, 5, 8), torch.randn(2, 4, 8), torch.randn(2, 5, 4, 3)
    mask = torch.tensor([[1, 1, 0, 1, 0], [1, 0, 0, 0, 0]], dtype=torch.bool)
    o1 = att.attend(att.project(x), att.project(y), z, mask)
    x2, z2 = x.clone(), z.clone()
    x2[~mask] = 100.0
    z2[~mask] = -7.0
    o2 = att.attend(att.project(x2), att.project(y), z2, mask)
    assert torch.allclose(o1, o2, atol=1e-5)


def _obs(n_inst: int = 2):
    insts = [generate(5, seed=s) for s in range(n_inst)]
    env = BatchedEnv(insts)
    return insts, env, observe(env), tt_features(env)


def test_feature_shapes_follow_the_spec() -> None:
    insts, env, obs, tt = _obs()
    nf = n_features(env.S)
    assert obs.task_x.shape == (env.B, env.T, nf["task"])
    assert obs.agent_x.shape == (env.B, env.A, nf["agent"])
    assert obs.at_x.shape == (env.B, env.A, env.T, nf["at"])
    assert tt.shape == (len(insts), env.T, env.T, nf["tt"])
    inst = insts[0]
    T = inst.n_tasks
    # the successor indicator on DR reproduces the instance's chains
    dr = inst.skills.index("DR")
    succ = tt[0, :T, :T, env.S + dr].numpy()
    for u in range(T):
        v = inst.succ[dr, u]
        assert succ[u].sum() == (1 if v >= 0 else 0)
        if v >= 0:
            assert succ[u, v] == 1


def test_rezero_layers_start_as_identity_and_compaction_is_exact() -> None:
    torch.manual_seed(1)
    cfg = make_config("tiny", random_ids=False)
    m = PolicyNet(cfg).eval()
    insts, env, obs, tt = _obs()
    # take a few steps so that some tasks are removed
    for _ in range(3):
        v = env.valid_tasks()
        t = v.float().argmax(1)
        env.step(t, env.earliest_agents(t))
    obs = observe(env)
    with torch.no_grad():
        ht, ha = m.encode(obs, tt, env.inst_of)
        ht2, ha2 = m.encode(obs, tt, env.inst_of, cache=m.tt_cache(tt))
        # full (uncompacted) backbone gives the same embeddings on the remaining tasks
        ttx = tt[env.inst_of]
        htf, haf = m.backbone(obs.task_x, obs.agent_x, obs.at_x, ttx, obs.task_mask, obs.agent_mask)
    keep = obs.task_mask
    assert torch.allclose(ht[keep], htf[keep], atol=1e-5)
    assert torch.allclose(ha, haf, atol=1e-5)
    assert torch.allclose(ht2, ht, atol=1e-5) and torch.allclose(ha2, ha, atol=1e-5)
    # ReZero: with alpha = 0 the backbone output is the input embedding
    h0 = m.node_shared(torch.relu(m.task_in(obs.task_x)))
    assert torch.allclose(htf, h0, atol=1e-6)


@pytest.mark.parametrize("greedy", [True, False])
def test_untrained_policy_builds_feasible_plans(greedy: bool) -> None:
    torch.manual_seed(2)
    m = PolicyNet(make_config("tiny", reencode=2)).eval()
    insts = [generate(6, seed=s, agents={"DR": 3, "HW": 2, "WR": 1, "WS": 1}) for s in range(3)]
    env = construct(m, insts, repeat=2, greedy=greedy, seed=0)
    plans = env.plans()
    vals = env.objective("csum").numpy()
    for b, p in enumerate(plans):
        sch = evaluate(insts[b // 2], p)
        assert sch.feasible
        assert sch.csum == pytest.approx(vals[b])
    # the rows of one instance differ (random ids per row), but a run is reproducible: the same
    # seed gives the same rows, greedy or sampled
    again = construct(m, insts, repeat=2, greedy=greedy, seed=0)
    np.testing.assert_array_equal(again.objective("csum").numpy(), vals)
    assert [[list(map(int, s)) for s in p.sequences] for p in again.plans()] == \
        [[list(map(int, s)) for s in p.sequences] for p in plans]
