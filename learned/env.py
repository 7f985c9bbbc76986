"""A batched torch re-implementation of the construction MDP of :mod:`matap.mdp`.

:class:`BatchedEnv` advances B rows at once; a row is one instance (``repeat`` rows per
instance for sampling). Instance data (durations, transfer matrices, chains, ...) are stored
once per instance, padded to the largest instance of the batch, and indexed through
``inst_of`` (row -> instance); the dynamic state is stored per row:

* ``remaining`` (B, T) bool, ``npred`` (B, T) int: remaining tasks, predecessors not yet done;
* ``ready`` (B, A), ``pos`` (B, A), ``bound`` (B, A): each agent's initial task (when it is
  free, where it is, which task it is bound to next, -1 none);
* ``bound_at`` (B, S, T): the agent bound to t on skill s (-1 none), ``free`` (B, S): free
  agents per skill;
* ``avail`` (B, A, T): the earliest start of t by a from where a is now.

Everything follows :class:`matap.mdp.State` exactly (float64 times): the same valid-action
conditions 1-4 (:meth:`BatchedEnv.plain_valid_tasks`), the same transition eq. (3)-(5) and the
same rewards, so a trajectory of actions gives the same plan and objective (tested in
``tests/test_learned_env.py``).

Dead-end-safe mode. Where an instance has links on at most one skill
(:attr:`matap.feasibility.ChainStructure.trivially_safe`, which is the case of every
data-center instance: chains are on DR only) the plain mask never dead-ends and is the safe
mask; the batched mask is then used as it is. For any other instance with ``safe=True`` the
env keeps, per row, a mirror :class:`matap.mdp.State` on CPU, steps it along, and takes the task
mask from its ``valid_tasks()`` (the exact look-ahead of :mod:`matap.feasibility`); this costs
CPU time per step on those rows only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from matap.instance import Instance
from matap.mdp import State, _chains
from matap.plan import Plan

#: the cap of layout 3's ticket-work feature (in units of the scale)
CLIP_LOAD = 50.0


class BatchedEnv:
    """B construction states over ``instances`` (each repeated ``repeat`` times, row-major:
    rows ``i*repeat ... i*repeat+repeat-1`` are instance i).

    Parameters
    ----------
    instances
        Instances with the same number of skills.
    repeat
        Rows per instance (samples).
    safe
        Dead-end-safe mode (module docstring).
    device
        Torch device of every tensor.
    """

    def __init__(self, instances: Sequence[Instance], *, repeat: int = 1, safe: bool = True,
                 device: str | torch.device = "cpu"):
        if not instances:
            raise ValueError("BatchedEnv needs at least one instance")
        S = instances[0].n_skills
        if any(i.n_skills != S for i in instances):
            raise ValueError("all instances of a batch must have the same number of skills")
        self.instances = list(instances)
        self.repeat = int(repeat)
        self.device = torch.device(device)
        dev = self.device
        n = len(instances)
        T = max(i.n_tasks for i in instances)
        A = max(i.n_agents for i in instances)
        K = max(i.transfer.shape[0] for i in instances)
        self.S, self.T, self.A = S, T, A
        f64 = torch.float64

        n_tasks = np.zeros(n, np.int64)
        n_agents = np.zeros(n, np.int64)
        dur = np.zeros((n, T))
        req = np.zeros((n, T, S), bool)
        skill = np.full((n, A), -1, np.int64)
        ready = np.zeros((n, A))
        nxt = np.full((n, A), -1, np.int64)
        tr = np.zeros((n, K, T, T))
        tidx = np.zeros((n, A), np.int64)
        init = np.zeros((n, A, T))
        succ = np.full((n, S, T), -1, np.int64)
        pred = np.full((n, S, T), -1, np.int64)
        scale = np.ones(n)
        for k, inst in enumerate(instances):
            t_, a_ = inst.n_tasks, inst.n_agents
            n_tasks[k], n_agents[k] = t_, a_
            dur[k, :t_] = inst.duration
            req[k, :t_] = inst.required
            skill[k, :a_] = inst.agent_skill
            ready[k, :a_] = inst.ready
            nxt[k, :a_] = inst.next_task
            tr[k, : inst.transfer.shape[0], :t_, :t_] = inst.transfer
            tidx[k, :a_] = inst.transfer_index
            init[k, :a_, :t_] = inst.initial_transfer
            succ[k, :, :t_] = inst.succ
            pred[k, :, :t_] = inst.pred
            m = float(inst.duration.mean()) if t_ else 0.0
            scale[k] = m if m > 0 else 1.0

        def tt(x, dtype=None):
            return torch.as_tensor(x, dtype=dtype, device=dev)

        # ---- per instance (static)
        self.n_tasks_i = tt(n_tasks)
        self.task_real_i = torch.arange(T, device=dev)[None, :] < self.n_tasks_i[:, None]
        self.agent_real_i = torch.arange(A, device=dev)[None, :] < tt(n_agents)[:, None]
        self.dur_i = tt(dur, f64)
        self.req_i = tt(req)
        self.skill_i = tt(skill)
        self.transfer_i = tt(tr, f64)
        self.tindex_i = tt(tidx)
        self.succ_i = tt(succ)
        self.pred_i = tt(pred)
        self.scale_i = tt(scale, f64)
        self.trivially_safe = [_chains(i).trivially_safe for i in instances]

        # ---- per row
        r = self.repeat
        B = n * r
        self.B = B
        self.inst_of = torch.arange(n, device=dev).repeat_interleave(r)
        io = self.inst_of
        self.rows = torch.arange(B, device=dev)
        self.task_real = self.task_real_i[io]
        self.agent_real = self.agent_real_i[io]
        self.dur = self.dur_i[io]
        self.req = self.req_i[io]
        self.skill = self.skill_i[io]
        self.succ = self.succ_i[io]
        self.scale = self.scale_i[io]
        self.remaining = self.task_real.clone()
        self.n_remaining = self.n_tasks_i[io].clone()
        self.pos = torch.full((B, A), -1, dtype=torch.long, device=dev)
        self.ready = tt(ready, f64)[io].clone()
        self.bound = tt(nxt)[io].clone()
        self.bound_at = torch.full((B, S, T), -1, dtype=torch.long, device=dev)
        ba, aa = torch.nonzero(self.bound >= 0, as_tuple=True)
        if len(ba):
            self.bound_at[ba, self.skill[ba, aa], self.bound[ba, aa]] = aa
        self.npred = (self.pred_i[io] >= 0).sum(dim=1)
        self.skill_onehot = torch.zeros(B, A, S, dtype=torch.bool, device=dev)
        real = self.skill >= 0
        self.skill_onehot[real] = torch.nn.functional.one_hot(self.skill[real], S).bool()
        self.free = (self.skill_onehot & (self.bound < 0)[:, :, None]).sum(dim=1)
        self.avail = self.ready[:, :, None] + tt(init, f64)[io]
        self.max_ready = torch.where(self.agent_real, self.ready, -torch.inf).max(dim=1).values
        self.max_ready = torch.where(self.agent_real.any(1), self.max_ready, 0.0)
        self.zsum = torch.zeros(B, dtype=f64, device=dev)  # minus the summed csum rewards
        self.cmax_pen = torch.zeros(B, dtype=f64, device=dev)  # minus the summed cmax rewards
        self.steps = 0
        self.act_task: list[torch.Tensor] = []
        self.act_agents: list[torch.Tensor] = []
        self.act_live: list[torch.Tensor] = []
        self.mirrors: list[State | None] = [None] * B
        if safe:
            for b in range(B):
                k = b // r
                if not self.trivially_safe[k] and instances[k].n_tasks:
                    self.mirrors[b] = State(instances[k], safe=True)  # may raise Infeasible
        self.safe = safe
        self._rank_cache: tuple[torch.Tensor, torch.Tensor] | None = None  # rank_features
        self._ticket_cache: tuple[torch.Tensor, int] | None = None  # load_features
        self._mirrored = any(m is not None for m in self.mirrors)

    # ------------------------------------------------------------------ static ranks
    def rank_features(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The static extras of feature layout 2 per row (computed once, then cached):
        (B, T, 4) float32 task features [its ticket's aggregated processing time / scale,
        position in the FCFS, SPT and LPT priority lists / n_tasks] and (B, A, 1) float32
        agent features [index among the agents of its skill / their number]; 0 on padding.
        The priority lists are the rules' own (:func:`matap.heuristics.rules.priority_order`),
        so a network can rank a non-delay set exactly as ``fcfs-nd`` / ``spt-nd`` /
        ``lpt-nd`` do."""
        if self._rank_cache is None:
            from matap.heuristics._tickets import tickets

            n = len(self.instances)
            tf = np.zeros((n, self.T, 4), np.float32)
            af = np.zeros((n, self.A, 1), np.float32)
            scale = self.scale_i.cpu().numpy()
            for k, inst in enumerate(self.instances):
                T = inst.n_tasks
                if T:
                    tk = tickets(inst)
                    tf[k, :T, 0] = tk.processing[tk.ticket_of] / scale[k]
                    for j, rule in enumerate(("fcfs", "spt", "lpt")):
                        order = tk.task_order(tk.order(rule))
                        tf[k, order, 1 + j] = np.arange(T, dtype=np.float32) / T
                for s in range(inst.n_skills):
                    ag = inst.agents_of_skill[s]
                    af[k, ag, 0] = np.arange(len(ag), dtype=np.float32) / max(len(ag), 1)
            io = self.inst_of
            self._rank_cache = (torch.as_tensor(tf, device=self.device)[io],
                                torch.as_tensor(af, device=self.device)[io])
        return self._rank_cache

    def load_features(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The dynamic extras of feature layout 3 in the current state: (B, T, 2) float32 task
        features [the remaining work of its ticket (summed durations of its ticket's tasks not
        yet placed) / scale, log(1 + the largest remaining load over its required skills)] and
        (B, A, 1) float32 agent features [log(1 + the remaining load of its skill)], where the
        remaining load of skill s is the summed duration of the tasks not yet placed that need
        s, divided by the number of agents of s and by the scale; 0 on padding. These are the
        quantities a makespan-minded rule ranks by (most work remaining, bottleneck skill),
        which layouts 1 and 2 do not show."""
        tick = (self.ticket_left() / self.scale[:, None]).clamp(max=CLIP_LOAD)
        sc = self.scale[:, None]
        left = torch.where(self.remaining, self.dur, 0.0)  # (B, T)
        n_ag = self.skill_onehot.sum(dim=1).clamp(min=1).to(left.dtype)  # (B, S)
        load = (left[:, :, None] * self.req).sum(dim=1) / n_ag / sc  # (B, S)
        load = torch.log1p(load)
        req_load = torch.where(self.req, load[:, None, :], 0.0).max(dim=2).values
        real_t = self.task_real
        tf = torch.stack([torch.where(real_t, tick, 0.0), torch.where(real_t, req_load, 0.0)],
                         dim=2)
        ag_load = load.gather(1, self.skill.clamp(min=0))
        af = torch.where(self.agent_real, ag_load, 0.0)[..., None]
        return tf.float(), af.float()

    def ticket_left(self) -> torch.Tensor:
        """(B, T) float64: the remaining work of each task's ticket (the summed durations of
        the ticket's tasks not yet placed), unscaled; 0 on padding."""
        if self._ticket_cache is None:
            from matap.heuristics._tickets import tickets

            n = len(self.instances)
            tof = np.zeros((n, self.T), np.int64)
            nk = 1
            for k, inst in enumerate(self.instances):
                if inst.n_tasks:
                    t_of = tickets(inst).ticket_of
                    tof[k, : inst.n_tasks] = t_of
                    nk = max(nk, int(t_of.max()) + 1)
            self._ticket_cache = (torch.as_tensor(tof, device=self.device)[self.inst_of], nk)
        tof, nk = self._ticket_cache
        left = torch.where(self.remaining, self.dur, 0.0)  # (B, T)
        per_ticket = torch.zeros(self.B, nk, dtype=left.dtype, device=self.device)
        per_ticket.scatter_add_(1, tof, left)
        return torch.where(self.task_real, per_ticket.gather(1, tof), 0.0)

    # ------------------------------------------------------------------ queries
    @property
    def done(self) -> torch.Tensor:
        """(B,) bool: rows with no task left."""
        return self.n_remaining == 0

    @property
    def all_done(self) -> bool:
        return bool(self.done.all())

    def plain_valid_tasks(self) -> torch.Tensor:
        """(B, T) bool: conditions 1-4 (as :meth:`matap.mdp.State.plain_valid_tasks`)."""
        need_free = self.req & (self.bound_at < 0).transpose(1, 2)  # (B, T, S)
        starved = (need_free & (self.free[:, None, :] <= 0)).any(dim=2)
        return self.remaining & (self.npred == 0) & ~starved

    def valid_tasks(self) -> torch.Tensor:
        """(B, T) bool: the task mask of the current mode (module docstring)."""
        v = self.plain_valid_tasks()
        if self.safe:
            for b, m in enumerate(self.mirrors):
                if m is not None and not m.done:
                    v[b, : m.inst.n_tasks] = torch.as_tensor(m.valid_tasks(), device=self.device)
        return v

    def allowed(self) -> torch.Tensor:
        """(B, A, T) bool: agent a may serve t now (t requires a's skill; a is bound to t, or a
        is free and no agent is bound to t on that skill)."""
        sk = self.skill.clamp(min=0)
        req_a = torch.gather(self.req.transpose(1, 2), 1, sk[:, :, None].expand(-1, -1, self.T))
        req_a &= self.agent_real[:, :, None] & self.remaining[:, None, :]
        bat = torch.gather(self.bound_at, 1, sk[:, :, None].expand(-1, -1, self.T))  # (B,A,T)
        free_a = (self.bound < 0)[:, :, None] & (bat < 0)
        mine = self.bound[:, :, None] == torch.arange(self.T, device=self.device)[None, None, :]
        return req_a & (free_a | mine)

    def agent_choice_mask(self, t: torch.Tensor) -> torch.Tensor:
        """(B, S, A) bool: per skill, the agents allowed for task ``t`` (B,) (all False for
        skills t does not require), as :meth:`matap.mdp.State.skill_candidates`."""
        rows = self.rows
        bat = self.bound_at[rows, :, t]  # (B, S)
        cand = self.skill_onehot.transpose(1, 2) & (self.bound < 0)[:, None, :]  # (B, S, A)
        forced = torch.zeros_like(cand)
        fb, fs = torch.nonzero(bat >= 0, as_tuple=True)
        forced[fb, fs, bat[fb, fs]] = True
        has = (bat >= 0)[:, :, None]
        m = torch.where(has, forced, cand)
        return m & self.req[rows, t][:, :, None]

    def earliest_start(self, allowed: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T) float64: the earliest start of every task with, per required skill, the
        allowed agent that can start it earliest (inf where a required skill has none)."""
        if allowed is None:
            allowed = self.allowed()
        av = torch.where(allowed, self.avail, torch.inf)  # (B, A, T)
        out = torch.full((self.B, self.T), -torch.inf, dtype=self.avail.dtype,
                         device=self.device)
        for s in range(self.S):
            ms = self.skill_onehot[:, :, s][:, :, None]
            best = torch.where(ms, av, torch.inf).min(dim=1).values
            out = torch.where(self.req[:, :, s], torch.maximum(out, best), out)
        return out

    def earliest_agents(self, t: torch.Tensor) -> torch.Tensor:
        """(B, S) long: per required skill of t the allowed agent that starts t earliest (lowest
        index on ties; -1 for skills t does not require), as
        :meth:`matap.mdp.State.earliest_agents`."""
        m = self.agent_choice_mask(t)
        av = self.avail[self.rows, :, t]  # (B, A)
        sc = torch.where(m, av[:, None, :], torch.inf)
        a = sc.argmin(dim=2)
        return torch.where(m.any(dim=2), a, -1)

    def join_agents(self, t: torch.Tensor, tol: float = 1e-9) -> torch.Tensor:
        """(B, S) long: per required skill of t the lowest-index allowed agent that can be at t
        by its common start (the latest over the skills of the earliest allowed agent's
        ``avail``; -1 for skills t does not require), as
        :func:`matap.heuristics.rules.join_agents`: the agents of the ``-nd`` rules."""
        m = self.agent_choice_mask(t)
        av = self.avail[self.rows, :, t]  # (B, A)
        sc = torch.where(m, av[:, None, :], torch.inf)  # (B, S, A)
        first = sc.min(dim=2).values  # (B, S)
        y = torch.where(m.any(dim=2), first, -torch.inf).max(dim=1).values  # (B,)
        ok = m & (sc <= y[:, None, None] + tol)
        a = ok.to(torch.int8).argmax(dim=2)
        return torch.where(m.any(dim=2), a, -1)

    # ------------------------------------------------------------------ transition
    def step(self, t: torch.Tensor, agents: torch.Tensor,
             active: torch.Tensor | None = None) -> torch.Tensor:
        """Take, on every row not done (and ``active``, (B,) bool, when given), task ``t`` (B,)
        with ``agents`` (B, S) (one agent per required skill, -1 elsewhere); other rows are left
        unchanged. Actions are not checked (use masks from :meth:`valid_tasks` and
        :meth:`agent_choice_mask`).

        Returns
        -------
        (B,) float64: z_t (0 on rows already done).
        """
        live = ~self.done
        if active is not None:
            live &= active
        rows = self.rows[live]
        t = t[live]
        ag = agents[live]
        req_t = self.req[rows, t]  # (L, S)
        use = req_t & (ag >= 0)
        agc = ag.clamp(min=0)
        av = self.avail[rows[:, None], agc, t[:, None]]  # (L, S)
        start = torch.where(use, av, -torch.inf).max(dim=1).values
        z = start + self.dur[rows, t]
        zfull = torch.zeros(self.B, dtype=self.avail.dtype, device=self.device)
        zfull[live] = z
        self.zsum[rows] += z
        self.cmax_pen[rows] += (z - self.max_ready[rows]).clamp(min=0.0)
        self.max_ready[rows] = torch.maximum(self.max_ready[rows], z)
        self.remaining[rows, t] = False
        self.n_remaining[rows] -= 1
        # every (row, skill) pair that takes an agent, in one go: within a step the pairs
        # touch distinct agents and distinct (row, skill) entries, so the writes do not overlap
        # (successors on two skills may be the same task: its npred is decremented per skill)
        pj, ps = torch.nonzero(use, as_tuple=True)
        if len(pj):
            r, tt_, a, zz = rows[pj], t[pj], agc[pj, ps], z[pj]
            self.bound_at[r, ps, tt_] = -1
            was_bound = self.bound[r, a] >= 0
            nx = self.succ[r, ps, tt_]
            self.bound[r, a] = nx
            hn = nx >= 0
            self.bound_at[r[hn], ps[hn], nx[hn]] = a[hn]
            self.free[r, ps] += (~hn).long() - (~was_bound).long()
            self.ready[r, a] = zz
            self.pos[r, a] = tt_
            ii = self.inst_of[r]
            self.avail[r, a] = zz[:, None] + self.transfer_i[ii, self.tindex_i[ii, a], tt_]
            self.npred.index_put_((r[hn], nx[hn]), torch.full_like(nx[hn], -1), accumulate=True)
        tfull = torch.full((self.B,), -1, dtype=torch.long, device=self.device)
        tfull[live] = t
        afull = torch.full((self.B, self.S), -1, dtype=torch.long, device=self.device)
        afull[live] = torch.where(use, ag, -1)
        self.act_task.append(tfull)
        self.act_agents.append(afull)
        self.act_live.append(live)
        self.steps += 1
        if self.safe and self._mirrored:
            tl, al = t.tolist(), torch.where(use, ag, -1).tolist()
            for j, b in enumerate(rows.tolist()):
                m = self.mirrors[b]
                if m is not None:
                    m.step(tl[j], [x for x in al[j] if x >= 0], check=False)
        return zfull

    # ------------------------------------------------------------------ results
    def objective(self, objective: str) -> torch.Tensor:
        """(B,) float64: the objective of each row's construction so far (as
        :meth:`matap.mdp.State.objective_value`)."""
        io = self.inst_of
        if objective == "csum":
            r0 = torch.as_tensor([float(i.ready.sum()) for i in self.instances],
                                 dtype=torch.float64, device=self.device)
            return r0[io] + self.zsum
        r0 = torch.as_tensor([float(i.ready.max()) if i.n_agents else 0.0 for i in self.instances],
                             dtype=torch.float64, device=self.device)
        return r0[io] + self.cmax_pen

    def actions(self, b: int) -> list[tuple[int, tuple[int, ...]]]:
        """Row b's actions in order, as ``(task, agents)`` like ``State.actions``."""
        out = []
        for t, a, live in zip(self.act_task, self.act_agents, self.act_live, strict=True):
            if bool(live[b]):
                out.append((int(t[b]), tuple(int(x) for x in a[b].tolist() if x >= 0)))
        return out

    def plans(self) -> list[Plan]:
        """One plan per row (each agent's tasks in the order they were assigned)."""
        if self.act_task:
            tasks = torch.stack(self.act_task, 1).cpu().numpy()  # (B, steps)
            agents = torch.stack(self.act_agents, 1).cpu().numpy()  # (B, steps, S)
        else:
            tasks = np.zeros((self.B, 0), np.int64)
            agents = np.zeros((self.B, 0, self.S), np.int64)
        out = []
        for b in range(self.B):
            inst = self.instances[b // self.repeat]
            seqs: list[list[int]] = [[] for _ in range(inst.n_agents)]
            for j in range(self.steps):
                if tasks[b, j] >= 0:
                    for a in agents[b, j]:
                        if a >= 0:
                            seqs[a].append(int(tasks[b, j]))
            out.append(Plan.from_lists(seqs))
        return out


class EnvRow:
    """One instance as a one-row :class:`BatchedEnv`, behind the single-state contract
    :class:`matap.mdp.ConstructionMDP` (numpy in, numpy out; for the conformance test and for
    callers that drive one construction)."""

    def __init__(self, inst: Instance, *, safe: bool = True, device: str | torch.device = "cpu"):
        self.inst = inst
        self.env = BatchedEnv([inst], safe=safe, device=device)

    @property
    def done(self) -> bool:
        return bool(self.env.done[0])

    def _t(self, t: int) -> torch.Tensor:
        return torch.tensor([int(t)], dtype=torch.long, device=self.env.device)

    def valid_tasks(self) -> np.ndarray:
        return self.env.valid_tasks()[0, : self.inst.n_tasks].cpu().numpy()

    def skill_candidates(self, t: int) -> list[np.ndarray]:
        m = self.env.agent_choice_mask(self._t(t))[0].cpu().numpy()  # (S, A)
        return [np.flatnonzero(m[s]) for s in self.inst.task_skills[t].tolist()]

    def earliest_agents(self, t: int) -> tuple[int, ...]:
        ea = self.env.earliest_agents(self._t(t))[0].tolist()
        return tuple(int(ea[s]) for s in self.inst.task_skills[t].tolist())

    def step(self, t: int, agents: Sequence[int]) -> float:
        ag = torch.full((1, self.env.S), -1, dtype=torch.long, device=self.env.device)
        for a in agents:
            ag[0, int(self.inst.agent_skill[a])] = int(a)
        return float(self.env.step(self._t(t), ag)[0])

    def objective_value(self, objective: str) -> float:
        return float(self.env.objective(objective)[0])

    def plan(self) -> Plan:
        return self.env.plans()[0]
