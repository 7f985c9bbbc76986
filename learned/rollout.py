"""Batched construction with a policy network: greedy (arg max) or sampled decoding."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from matap.instance import Instance

from .env import BatchedEnv
from .features import Obs, observe, tt_features
from .model import MASKED, PolicyNet, agent_log_probs
from .rng import SKILL_STRIDE, STREAM_AGENT, STREAM_IDS, STREAM_TASK, gumbel, row_keys, uniform

#: tolerance (time units) of "the smallest earliest start" in the non-delay set
ND_TOL = 1e-6
#: the default ``reencode_tasks`` of :func:`construct` with the ``join`` agent rule (the
#: ``-nd`` checkpoints): chosen by measurement, ``reports/policy-nd-timing.md`` (quality within
#: the noise at 40, 100 and 200 tickets, about 3x fewer pass seconds at 200 tickets)
REENCODE_TASKS = 16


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
              agent_rule: str | None = None, lazy: bool = True,
              reencode_tasks: int | None = None,
              forced: torch.Tensor | None = None,
              trace: list | None = None) -> BatchedEnv:
    """Build one plan per row (``repeat`` rows per instance) with ``model``; returns the
    finished env (``env.plans()``, ``env.objective(...)``).

    The backbone is re-run every ``reencode`` steps (default: the model's configuration); the
    decoder always sees the current features. Masks come from the env, so every row ends with a
    feasible plan (safe mode). Sampling divides the logits by ``temperature``. The agent-task
    features are built in full only for a backbone pass; the decoder reads the chosen task's
    column (:meth:`matap.learned.features.Obs.at_column`: the same values).

    ``reencode_tasks`` R (0: off; None: :data:`REENCODE_TASKS` with the ``join`` agent rule,
    else 0; the agent head reads stale agent embeddings badly, ``reports/policy-timing.md``):
    the interval grows with the size of what is left. After a row's scheduled pass, its next
    one comes ``max(k, r // R)`` steps later, where r is the number of tasks the row had left
    at that pass. So a pass changes the picture by at most about 1 / R of the remaining tasks,
    and large instances get fewer passes. While ``r < (k + 1) R`` the interval is k: an
    instance of fewer than ``(k + 1) R`` tasks gets the plain schedule. Each row keeps its own
    schedule, which depends on its own state alone; the inputs of a row's pass are kept until
    the row runs it.

    ``agent_rule``: who picks the agents, ``model`` (the agent head) or ``join``
    (:meth:`BatchedEnv.join_agents`, the agents of the ``-nd`` rules); None: the network's
    configuration (``ModelConfig.agents``).

    ``lazy`` (with the ``join`` rule): a scheduled backbone pass runs only on the rows that
    have a real choice (two or more allowed tasks) before the next one, when the first such
    choice comes; the embeddings a choice reads are those of the same pass as with ``lazy``
    False, so the plans are the same (``tests/test_learned_inference.py``), in less time
    where many choices are forced (``reports/policy-nd-timing.md``).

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

    ``forced`` (B, L) long: row b takes task ``forced[b, i]`` at step i where it is >= 0 (it
    must be one the row may take then: valid, and in the non-delay set with ``nondelay``), and
    decodes as usual from its first -1 on (the agents still come from the agent rule). The
    backbone schedule and the random numbers are those of an unforced row, so a row forced
    along the plan that it would build itself builds that plan (a prefix's completion by the
    policy: :mod:`.lookahead`). Only with the ``join`` agent rule. ``trace``: a list that
    receives, step by step, the (B, T) task logits the rows chose from (masked as decoded).
    """
    k = max(1, int(reencode or model.cfg.reencode))
    agent_rule = agent_rule or model.cfg.agents
    env = BatchedEnv(instances, repeat=repeat, safe=True, device=device)
    if forced is not None:
        if agent_rule != "join":
            raise ValueError("forced steps need the join agent rule")
        forced = torch.as_tensor(forced, dtype=torch.long, device=env.device)
        if forced.dim() != 2 or forced.shape[0] != env.B:
            raise ValueError(f"forced must have shape ({env.B}, L), got {tuple(forced.shape)}")
    keys = row_keys(instances, seed, repeat, key_offset, env.device)
    tt = tt_features(env)
    dv = env.device
    t_idx = torch.arange(env.T, device=dv)
    a_idx = torch.arange(env.A, device=dv)
    sa_idx = (torch.arange(env.S, device=dv)[:, None] * SKILL_STRIDE + a_idx[None, :]).view(-1)
    # lazy passes: with the join rule the network only ranks tasks, so a row whose choice is
    # forced (one task allowed) never reads its embeddings; a scheduled pass is run, on the
    # rows that need it, the first time one of them has a real choice (same inputs, so the
    # same plans as running every scheduled pass at once)
    lazy = lazy and agent_rule == "join"
    step = 0
    ht = torch.zeros(env.B, env.T, model.cfg.dim, device=dv)
    ha = None
    pend = None  # (observation, ids) of each row's last scheduled pass
    fresh = torch.zeros(env.B, dtype=torch.bool, device=dv)  # rows with that pass's embeddings
    R = int((REENCODE_TASKS if agent_rule == "join" else 0) if reencode_tasks is None
            else reencode_tasks)
    if R < 0:
        raise ValueError(f"reencode_tasks must be >= 0, got {reencode_tasks}")
    due = torch.zeros(env.B, dtype=torch.long, device=dv)  # each row's next scheduled step
    with torch.inference_mode():
        cache = model.tt_cache(tt)
        while not env.all_done:
            sched = due <= step  # (step 0: every row)
            enc = bool(sched.any())
            # the agent-task features: only for a backbone pass
            obs = observe(env, at=enc, version=model.cfg.features)
            if enc:
                ids = None
                if model.cfg.random_ids:
                    ids = (uniform(keys, step, STREAM_IDS, 2 * t_idx),
                           uniform(keys, step, STREAM_IDS, 2 * a_idx + 1))
                pend = (obs, ids) if bool(sched.all()) else _merge(pend, (obs, ids), sched)
                fresh &= ~sched
                gap = torch.clamp(obs.task_mask.sum(1) // R, min=k) if R else k
                due = torch.where(sched, step + gap, due)
            ok = nondelay_set(env, obs.valid, obs.est) if nondelay else obs.valid
            need = ~fresh & ((ok.sum(1) > 1) if lazy else torch.ones_like(fresh))
            fm = None
            if forced is not None and step < forced.shape[1]:
                f = forced[:, step]
                fm = (f >= 0) & ~env.done
                if trace is None:  # a forced row reads no embeddings (with a trace it does)
                    need &= ~fm
            if bool(need.any()):
                rows = None if bool(need.all()) else need.nonzero().squeeze(1)
                ht_r, ha_r = _encode_rows(model, pend, tt, env.inst_of, cache, rows)
                if rows is None:
                    ht, ha = ht_r, ha_r
                else:
                    ht[rows] = ht_r
                    if ha is None:
                        ha = ha_r.new_zeros(env.B, *ha_r.shape[1:])
                    ha[rows] = ha_r  # (read by the agent head only)
                fresh |= need
            tl = model.task_logits(ht, obs)
            if nondelay:
                tl = tl.masked_fill(~ok, MASKED)
            if trace is not None:
                trace.append(tl)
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
            if fm is not None and bool(fm.any()):
                t = torch.where(fm, f, t)
                if not bool(ok[env.rows[fm], t[fm]].all()):
                    raise ValueError(f"forced: a task that may not be taken at step {step}")
                agents = torch.where(fm[:, None], env.join_agents(t), agents)
            env.step(t, agents)
            step += 1
    return env


def _merge(pend: tuple, new: tuple, rows: torch.Tensor) -> tuple:
    """The pending pass inputs with those of ``new`` on the (B,) bool ``rows`` (both from
    scheduled steps, so both carry the agent-task features and the earliest starts)."""
    (o, ids), (n, nids) = pend, new

    def pick(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return torch.where(rows.view(-1, *([1] * (a.dim() - 1))), b, a)

    obs = Obs(pick(o.task_x, n.task_x), pick(o.agent_x, n.agent_x), pick(o.at_x, n.at_x),
              pick(o.task_mask, n.task_mask), n.agent_mask, pick(o.valid, n.valid), None,
              pick(o.est, n.est), n.version)
    return obs, None if nids is None else (pick(ids[0], nids[0]), pick(ids[1], nids[1]))


def _encode_rows(model: PolicyNet, pend: tuple, tt_static: torch.Tensor, inst_of: torch.Tensor,
                 cache: tuple, rows: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """The backbone pass of the observation and ids ``pend`` on ``rows`` only (None: every
    row): each row's embeddings depend on that row's inputs alone."""
    obs, ids = pend
    if rows is None:
        return model.encode(obs, tt_static, inst_of, cache=cache, ids=ids)
    sub = Obs(obs.task_x[rows], obs.agent_x[rows], obs.at_x[rows], obs.task_mask[rows],
              obs.agent_mask[rows], obs.valid[rows], None,
              None if obs.est is None else obs.est[rows], obs.version)
    ids_r = None if ids is None else (ids[0][rows], ids[1][rows])
    return model.encode(sub, tt_static, inst_of[rows], cache=cache, ids=ids_r)
