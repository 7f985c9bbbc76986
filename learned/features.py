"""The state graph of paper section 4.1 as padded batched tensors, from a :class:`BatchedEnv`.

Times are shifted by the row's reference time ``tref`` (the earliest ready time of its agents)
and divided by the instance's scale (its mean task duration); shifted times are clipped to
[-CLIP, CLIP]. Features (S = number of skills):

* agent a (S + 2): one-hot skill; (delta_i(a) - tref) / scale; bound to a task (lambda_a. = 1);
* task u (S + 6): delta_u / scale; lambda_su; earliest start and completion with the
  earliest-starting allowed agents (shifted, scaled; the paper's features only give these
  implicitly); valid now (the env's task mask); waits for a predecessor; has a successor;
* agent-task (a, u) (4): delta_au / scale (transfer from where a is now); (avail_au - tref) /
  scale (when a could start u); lambda_au (a bound to u); a allowed on u now;
* task-task (u, v) (3 S, static per instance): delta_suv / scale; v is u's successor on s; v is
  u's predecessor on s.

Layout version 2 (``ModelConfig.features = 2``) appends static per-instance features that the
dispatching rules rank by and that version 1 only gives through several attention hops:

* task u (+4): its ticket's aggregated processing time / scale (the SPT/LPT key,
  :mod:`matap.heuristics._tickets`); u's position in the FCFS, SPT and LPT priority lists
  (:func:`matap.heuristics.rules.priority_order`) divided by the number of tasks;
* agent a (+1): its index among the agents of its skill / the number of them (the ``join``
  choice takes the lowest index);
* agent-task (a, u) (+2): (avail_au - the earliest start of u) / scale, and whether a can be at
  u by that start (the agents the ``join`` choice picks from).

Measured on 6 instances of 40 tickets (``bench/studies/policy_diagnostics.py``): on the
38-42 % of the steps where the non-delay set holds more than one task, the task's own
duration explains 14-18 % of the choices of ``lpt-nd`` / ``spt-nd``, the priority position
100 %.

Layout version 3 appends dynamic features that a makespan-minded rule ranks by
(:meth:`BatchedEnv.load_features`):

* task u (+2): the remaining work of its ticket (durations of its tasks not yet placed) / scale;
  log(1 + the largest remaining load over its required skills), the load of skill s being the
  summed duration of the unplaced tasks needing s / (number of agents of s) / scale;
* agent a (+1): log(1 + the remaining load of its skill).

Layout version 4 appends, per task u (+2), where the makespan is heading: with LB_u = the
earliest start of u + the remaining work of u's ticket (a bound on when the ticket can end if
u starts it now) and M the makespan of the partial plan (the latest completion so far, the
agents' ready times included): (LB_u - M) / scale, clipped to [-CLIP, CLIP] (> 0: the ticket
would extend the makespan), and (LB_u - max_v LB_v) / scale over the remaining tasks v, clipped
to [-CLIP, 0] (0: u's ticket is the critical one); 0 on padding and placed tasks.

Layout version 5 appends how big the instance and its fleet are, which every earlier feature
hides (times are scaled by the mean duration, loads divided by the agent counts, positions by
the task count, and softmax attention averages over the agents and tasks, so a 2/2/1/1 fleet
with 4 tickets and an 8/8/3/2 fleet with 40 tickets can give the same inputs):

* task u (+2): log(1 + the number of tasks not yet placed in the row); log of the smallest
  number of agents over u's required skills (its bottleneck skill's fleet); 0 on padding;
* agent a (+1): log of the number of agents of its skill; 0 on padding.

Masks (``task_mask``: remaining real tasks, ``agent_mask``: real agents) come from the env and
are never computed by the network.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .env import BatchedEnv

CLIP = 50.0


FEATURE_VERSION = 1  # the default layout; bump when the meaning or order of a feature changes
FEATURE_VERSIONS = (1, 2, 3, 4, 5)  # the layouts this module builds (module docstring)
#: the extra widths of layout 2 (appended after the version-1 features)
EXTRA_V2 = {"task": 4, "agent": 1, "at": 2}
#: the extra widths of layout 3 (appended after the version-2 features)
EXTRA_V3 = {"task": 2, "agent": 1, "at": 0}
#: the extra widths of layout 4 (appended after the version-3 features)
EXTRA_V4 = {"task": 2, "agent": 0, "at": 0}
#: the extra widths of layout 5 (appended after the version-4 features)
EXTRA_V5 = {"task": 2, "agent": 1, "at": 0}


def n_features(S: int, version: int = FEATURE_VERSION) -> dict[str, int]:
    """Feature widths for S skills in layout ``version``."""
    w = {"agent": S + 2, "task": S + 6, "at": 4, "tt": 3 * S}
    for ver, extra in ((2, EXTRA_V2), (3, EXTRA_V3), (4, EXTRA_V4), (5, EXTRA_V5)):
        if version >= ver:
            for k, v in extra.items():
                w[k] += v
    return w


def feature_layout(S: int, version: int = FEATURE_VERSION) -> str:
    """The signature of layout ``version`` for S skills, stored in checkpoints (e.g.
    ``matap-features/1 agent=6 task=10 at=4 tt=12``): a network only makes sense on the
    features it was trained on."""
    if version not in FEATURE_VERSIONS:
        raise ValueError(f"feature layout version must be one of {FEATURE_VERSIONS}, "
                         f"got {version!r}")
    w = n_features(S, version)
    return f"matap-features/{version} " + " ".join(f"{k}={v}" for k, v in w.items())


@dataclass
class Obs:
    """One batched observation (float32 features, bool masks)."""

    task_x: torch.Tensor  # (B, T, Ft)
    agent_x: torch.Tensor  # (B, A, Fa)
    at_x: torch.Tensor | None  # (B, A, T, Fat); None: not built (``observe(at=False)``)
    task_mask: torch.Tensor  # (B, T) remaining real tasks
    agent_mask: torch.Tensor  # (B, A)
    valid: torch.Tensor  # (B, T) the env's task mask
    env: BatchedEnv | None = None  # the env observed (for :meth:`at_column`)
    est: torch.Tensor | None = None  # (B, T) float64 earliest starts (layout 2's at_column)
    version: int = FEATURE_VERSION  # the feature layout

    def at_column(self, t: torch.Tensor) -> torch.Tensor:
        """(B, A, Fat): the agent-task features of task ``t[b]`` on each row (the same values
        as ``at_x[rows, :, t]``; computed for that column only when ``at_x`` was not built)."""
        if self.at_x is not None:
            return self.at_x[torch.arange(t.shape[0], device=t.device), :, t]
        return at_column(self.env, t, self.version, self.est)


def _tref(env: BatchedEnv) -> torch.Tensor:
    """(B,) the reference time of each row: its earliest agent ready time (0 without agents)."""
    real_a = env.agent_real
    big = torch.finfo(env.ready.dtype).max
    tref = torch.where(real_a, env.ready, big).min(dim=1).values
    return torch.where(real_a.any(1), tref, 0.0)


def _slack(av: torch.Tensor, est: torch.Tensor, allowed: torch.Tensor,
           sc: torch.Tensor) -> list[torch.Tensor]:
    """Layout 2's agent-task extras from avail ``av``, the tasks' earliest starts ``est``
    (broadcast to ``av``) and ``allowed``: the slack to the start and "there by the start"."""
    d = torch.nan_to_num(av - est, nan=0.0, posinf=CLIP, neginf=-CLIP)
    return [(d / sc).clamp(-CLIP, CLIP), (allowed & (d <= 1e-9)).double()]


def at_column(env: BatchedEnv, t: torch.Tensor, version: int = FEATURE_VERSION,
              est: torch.Tensor | None = None) -> torch.Tensor:
    """(B, A, Fat) float32: the agent-task features of :func:`observe` for the one task ``t[b]``
    of each row, computed for that column only (element by element the same operations, so the
    same values). ``est``: the rows' earliest starts (B, T) (layout 2; computed when None)."""
    rows = env.rows
    tref = _tref(env)
    sc3 = env.scale[:, None]
    av = env.avail[rows, :, t]  # (B, A)
    sk = env.skill.clamp(min=0)
    req_a = env.req[rows, t].gather(1, sk) & env.agent_real & env.remaining[rows, t][:, None]
    bat = env.bound_at[rows, :, t].gather(1, sk)  # (B, A)
    mine = env.bound == t[:, None]
    allowed = req_a & (((env.bound < 0) & (bat < 0)) | mine)
    cols = [
        ((av - env.ready) / sc3).clamp(-CLIP, CLIP),
        ((av - tref[:, None]) / sc3).clamp(-CLIP, CLIP),
        mine.double(),
        allowed.double(),
    ]
    if version >= 2:
        if est is None:
            est = env.earliest_start()
        cols += _slack(av, est[rows, t][:, None], allowed, sc3)
    at = torch.stack(cols, dim=2).float()
    return at * env.agent_real[:, :, None]


def tt_features(env: BatchedEnv) -> torch.Tensor:
    """(n_instances, T, T, 3 S) float32: the static task-task edge features."""
    S, T = env.S, env.T
    tr = env.transfer_i[:, :S] / env.scale_i[:, None, None, None]  # (n, S, T, T)
    ar = torch.arange(T, device=env.device)
    succ = env.succ_i[:, :, :, None] == ar[None, None, None, :]  # (n, S, u, v): v = succ_s(u)
    pred = env.pred_i[:, :, :, None] == ar[None, None, None, :]
    x = torch.cat([tr, succ.to(tr.dtype), pred.to(tr.dtype)], dim=1)  # (n, 3S, T, T)
    return x.permute(0, 2, 3, 1).float().contiguous()


def critical_features(env: BatchedEnv, est: torch.Tensor) -> torch.Tensor:
    """(B, T, 2) float32: layout 4's task extras (module docstring) from the earliest starts
    ``est`` as layout 1 reads them (a task no agent can start now at the reference time + CLIP
    scales)."""
    sc = env.scale[:, None]
    lb = est + env.ticket_left()
    live = env.remaining & env.task_real
    top = lb.masked_fill(~live, -torch.inf).max(dim=1, keepdim=True).values
    top = torch.where(torch.isfinite(top), top, 0.0)
    over = ((lb - env.max_ready[:, None]) / sc).clamp(-CLIP, CLIP)
    crit = ((lb - top) / sc).clamp(-CLIP, 0.0)
    return torch.stack([torch.where(live, over, 0.0), torch.where(live, crit, 0.0)],
                       dim=2).float()


def count_features(env: BatchedEnv) -> tuple[torch.Tensor, torch.Tensor]:
    """Layout 5's extras (module docstring): (B, T, 2) float32 task features [log(1 + the
    tasks not yet placed in the row), log(the fewest agents over the task's required skills)]
    and (B, A, 1) float32 agent features [log(the agents of its skill)]; 0 on padding."""
    n_ag = env.skill_onehot.sum(dim=1).to(env.dur.dtype)  # (B, S)
    left = (env.remaining & env.task_real).sum(dim=1).to(env.dur.dtype)  # (B,)
    fewest = torch.where(env.req, n_ag[:, None, :], torch.inf).min(dim=2).values
    fewest = torch.where(torch.isfinite(fewest), fewest, 1.0).clamp(min=1.0)
    real_t = env.task_real
    tf = torch.stack([torch.where(real_t, torch.log1p(left)[:, None], 0.0),
                      torch.where(real_t, torch.log(fewest), 0.0)], dim=2)
    mine = n_ag.gather(1, env.skill.clamp(min=0)).clamp(min=1.0)
    af = torch.where(env.agent_real, torch.log(mine), 0.0)[..., None]
    return tf.float(), af.float()


def observe(env: BatchedEnv, valid: torch.Tensor | None = None, *, at: bool = True,
            version: int = FEATURE_VERSION) -> Obs:
    """The dynamic features of the current states (``valid``: the env's task mask, computed
    when not given). ``at`` False: the agent-task features are not built (``at_x`` None; the
    decoder takes the chosen task's column from :meth:`Obs.at_column`). ``version``: the
    feature layout (module docstring)."""
    if valid is None:
        valid = env.valid_tasks()
    real_a = env.agent_real
    tref = _tref(env)
    sc = env.scale[:, None]

    def shift(x: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
        return ((x - tref.view(-1, *([1] * (x.dim() - 1)))) / scale).clamp(-CLIP, CLIP)

    allowed = env.allowed()
    est = env.earliest_start(allowed)
    est_f = torch.where(torch.isfinite(est), est, tref[:, None] + CLIP * sc)
    est_x = shift(est_f, sc)
    ect_x = (est_x + env.dur / sc).clamp(max=CLIP)
    has_succ = (env.succ >= 0).any(dim=1)
    task_x = torch.cat([
        (env.dur / sc)[..., None],
        env.req.double(),
        est_x[..., None],
        ect_x[..., None],
        valid.double()[..., None],
        (env.npred > 0).double()[..., None],
        has_succ.double()[..., None],
    ], dim=2).float()
    agent_x = torch.cat([
        env.skill_onehot.double(),
        shift(env.ready, sc)[..., None],
        (env.bound >= 0).double()[..., None],
    ], dim=2).float()
    if version >= 2:
        ts, ags = env.rank_features()
        task_x = torch.cat([task_x, ts], dim=2)
        agent_x = torch.cat([agent_x, ags], dim=2)
    if version >= 3:
        tl, al = env.load_features()
        task_x = torch.cat([task_x, tl], dim=2)
        agent_x = torch.cat([agent_x, al], dim=2)
    if version >= 4:
        task_x = torch.cat([task_x, critical_features(env, est_f)], dim=2)
    if version >= 5:
        tc, ac = count_features(env)
        task_x = torch.cat([task_x, tc], dim=2)
        agent_x = torch.cat([agent_x, ac], dim=2)
    if not at:
        return Obs(task_x, agent_x, None, env.remaining.clone(), real_a, valid, env, est,
                   version)
    sc3 = env.scale[:, None, None]
    ar = torch.arange(env.T, device=env.device)
    cols = [
        ((env.avail - env.ready[:, :, None]) / sc3).clamp(-CLIP, CLIP),
        shift(env.avail, sc3),
        (env.bound[:, :, None] == ar[None, None, :]).double(),
        allowed.double(),
    ]
    if version >= 2:
        cols += _slack(env.avail, est[:, None, :], allowed, sc3)
    at_x = torch.stack(cols, dim=3).float()
    at_x = at_x * real_a[:, :, None, None]
    return Obs(task_x, agent_x, at_x, env.remaining.clone(), real_a, valid, env, est, version)
