"""Batched construction with a policy network: greedy (arg max) or sampled decoding."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from matap.instance import Instance

from .env import BatchedEnv
from .features import observe, tt_features
from .model import MASKED, PolicyNet, agent_log_probs
from .rng import SKILL_STRIDE, STREAM_AGENT, STREAM_IDS, STREAM_TASK, gumbel, row_keys, uniform

#: tolerance (time units) of "the smallest earliest start" in the non-delay set
ND_TOL = 1e-6


def nondelay_set(env: BatchedEnv, valid: torch.Tensor,
                 est: torch.Tensor | None = None) -> torch.Tensor:
    """(B, T) bool: the valid tasks whose earliest start is within :data:`ND_TOL` of the
    smallest earliest start of a valid task in their row (never empty where ``valid`` is not:
    the arg min belongs to it). ``est``: ``env.earliest_start()`` when the caller has it
    (an observation's ``Obs.est``), else computed."""
    es = (env.earliest_start() if est is None else est).masked_fill(~valid, torch.inf)
    return valid & (es <= es.min(dim=1, keepdim=True).values + ND_TOL)


def construct(model: PolicyNet, instances: Sequence[Instance], *, repeat: int = 1,
              greedy: bool = True, seed: int = 0, key_offset: int = 0,
              reencode: int | None = None, device: str | torch.device = "cpu",
              temperature: float = 1.0, nondelay: bool = False,
              agent_rule: str | None = None) -> BatchedEnv:
    """Build one plan per row (``repeat`` rows per instance) with ``model``; returns the
    finished env (``env.plans()``, ``env.objective(...)``).

    The backbone is re-run every ``reencode`` steps (default: the model's configuration); the
    decoder always sees the current features. Masks come from the env, so every row ends with a
    feasible plan (safe mode). Sampling divides the logits by ``temperature``. The agent-task
    features are built in full only for a backbone pass; the decoder reads the chosen task's
    column (:meth:`matap.learned.features.Obs.at_column`: the same values).

    ``agent_rule``: who picks the agents, ``model`` (the agent head) or ``join``
    (:meth:`BatchedEnv.join_agents`, the agents of the ``-nd`` rules); None: the network's
    configuration (``ModelConfig.agents``).

    ``nondelay``: the task is chosen only among the valid tasks whose earliest start (with the
    allowed agent that starts it earliest on every required skill,
    :meth:`BatchedEnv.earliest_start`) is the smallest, up to :data:`ND_TOL` (the non-delay
    set of the ``-nd`` rules); the network still ranks the tasks of that set and picks the
    agents. The features the network sees are unchanged.

    Reproducibility: every random number a row uses (its node ids at every backbone pass, its
    sampled tasks and agents: Gumbel arg max) comes from :mod:`.rng`, keyed by (``seed``, the
    instance's content, the row's sample index ``key_offset + j``) and indexed by the
    construction step and the task / agent index *in its instance*; so the plan of a row does
    not depend on the other instances of the batch, their order or the padding.
    """
    k = max(1, int(reencode or model.cfg.reencode))
    agent_rule = agent_rule or model.cfg.agents
    env = BatchedEnv(instances, repeat=repeat, safe=True, device=device)
    keys = row_keys(instances, seed, repeat, key_offset, env.device)
    tt = tt_features(env)
    dv = env.device
    t_idx = torch.arange(env.T, device=dv)
    a_idx = torch.arange(env.A, device=dv)
    sa_idx = (torch.arange(env.S, device=dv)[:, None] * SKILL_STRIDE + a_idx[None, :]).view(-1)
    step = 0
    ht = ha = None
    with torch.inference_mode():
        cache = model.tt_cache(tt)
        while not env.all_done:
            enc = step % k == 0 or ht is None
            # the agent-task features: only for a backbone pass
            obs = observe(env, at=enc, version=model.cfg.features)
            if enc:
                ids = None
                if model.cfg.random_ids:
                    ids = (uniform(keys, step, STREAM_IDS, 2 * t_idx),
                           uniform(keys, step, STREAM_IDS, 2 * a_idx + 1))
                ht, ha = model.encode(obs, tt, env.inst_of, cache=cache, ids=ids)
            tl = model.task_logits(ht, obs)
            ok = nondelay_set(env, obs.valid, obs.est) if nondelay else obs.valid
            if nondelay:
                tl = tl.masked_fill(~ok, MASKED)
            if greedy:
                t = tl.argmax(dim=1)
            else:
                g = gumbel(keys, step, STREAM_TASK, t_idx)
                t = (torch.log_softmax(tl / temperature, dim=1) + g).masked_fill(
                    ~ok, -torch.inf).argmax(dim=1)
            if agent_rule == "join":
                agents = env.join_agents(t)
            else:
                cm = env.agent_choice_mask(t)
                al = model.agent_logits(ha, ht, obs, t)
                lp = agent_log_probs(al if greedy else al / temperature, cm)  # (B, S, A)
                if not greedy:
                    B, S, A = lp.shape
                    g = gumbel(keys, step, STREAM_AGENT, sa_idx).view(B, S, A)
                    lp = (lp + g).masked_fill(~cm, -torch.inf)
                agents = torch.where(cm.any(dim=2), lp.argmax(dim=2), -1)
            env.step(t, agents)
            step += 1
    return env
