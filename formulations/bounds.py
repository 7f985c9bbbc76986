"""Combinatorial lower bounds on C_max and C_sum, valid for every feasible plan.

Each bound is a relaxation computed in milliseconds to seconds (no solver); the exact models
state the same quantities as constraints, and ``lns`` and the benchmark library report their
maximum. ``docs/formulation.md`` (section "Lower bounds") says where each comes from.

C_max (:func:`cmax_bounds`):

* ``ready``: the largest ready time (the initial tasks end then);
* ``chain``: a precedence chain (critical path): earliest start e_v (ready times, cheapest
  transfers, chain predecessors) plus delta_v plus the tail q_v of the chain after v;
* ``skill``: per skill s with m agents: every agent works its tasks one after another from its
  ready time, each task costing its duration plus the cheapest transfer into it, so the busiest
  agent ends no earlier than (sum of ready times + sum of those costs) / m; the schedule then
  lasts at least the shortest tail of a task of s;
* ``skill_assignment``: the same with the transfers into the block heads given by an exact
  assignment (each head entered from a distinct block tail or initial task).

C_sum (:func:`csum_bounds`):

* ``earliest``: the sum of the earliest completions e_v + delta_v, plus the ready times;
* ``skill``: per skill s, the sum of z_v over its tasks is at least a machine-scheduling optimum
  of its work (:meth:`SkillLoad.csum_bound`: SRPT with releases on one
  agent, shortest-first on m agents, a block (chain) version with Smith's rule), the other tasks
  counted at their earliest completions;
* ``skill_weighted``: the tasks following a task of s along the links anchored to it (weights),
  Smith's rule on the m agents;
* ``skill_stair``: the block bound on machines available from the queue of the first blocks
  on a skill with fewer agents (:func:`fluid_weighted_bound`);
* ``skill_pair``: for a skill with two agents, the block relaxation solved exactly
  (:func:`two_agent_block_bound`, machines available as in ``skill_stair``);
* ``skill_entry``: ``skill_stair`` / ``skill_pair`` plus the least weighted excess of the
  agents' entries into the block heads over the cheapest ones (:func:`entry_excess`, an
  assignment of heads to block tails and initial tasks);
* ``skill_route``: a skill with one or two agents alone, its blocks routed exactly
  (:func:`route_bound`: transfers between blocks as the agents would take them).

C_max also has ``skill_route`` (the same routing, least makespan).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from matap.instance import Instance
from matap.mdp import check_objective

from ._arcs import ArcStructure, TimeData, arc_structure, blocks
from ._windows import earliest_starts, tails


def _data(inst: Instance):
    arcs = arc_structure(inst)
    td = TimeData.of(inst)
    es = earliest_starts(inst, arcs, td)
    q = tails(inst, td, arcs)
    loads = skill_loads(inst, arcs, td, es)
    return td, es, q, loads


def _head_entry_costs(inst: Instance, s: int, td: TimeData) -> tuple[list, np.ndarray]:
    """(the blocks of skill s, the (blocks + agents)^2 matrix of entry transfers): row i is
    block i's head, entered from block j's tail (column j, cheapest over the skill's agents) or
    from agent k's initial task (column blocks + k); inf where not allowed (``next``). The
    agents' rows are 0: unused tails and initial tasks (an agent's last block, idle agents)."""
    blks = blocks(inst, s)
    ags = inst.agents_of_skill[s].tolist()
    nb, m = len(blks), len(ags)
    tails_ = [b[-1] for b in blks]
    cost = np.full((nb + m, nb + m), np.inf)
    for i, blk in enumerate(blks):
        h = blk[0]
        bound_to = [a for a in ags if inst.next_task[a] == h]
        for k, a in enumerate(ags):
            if bound_to and a not in bound_to:
                continue
            if inst.next_task[a] >= 0 and inst.next_task[a] != h:
                continue
            cost[i, nb + k] = td.init[a, h]
        if not bound_to:
            for j, t in enumerate(tails_):
                if j != i:
                    cost[i, j] = min(td.trans[a][t, h] for a in ags)
    cost[nb:, :] = 0.0
    return blks, cost


def _assignment_min(cost: np.ndarray) -> float | None:
    """The least total of an assignment over the finite entries of ``cost`` (None: none)."""
    from ortools.graph.python import linear_sum_assignment

    scale = 1000.0
    ap = linear_sum_assignment.SimpleLinearSumAssignment()
    rows, cols = np.nonzero(np.isfinite(cost))
    ap.add_arcs_with_cost(rows.tolist(), cols.tolist(),
                          np.floor(cost[rows, cols] * scale).astype(np.int64).tolist())
    if len(cost) == 0 or ap.solve() != ap.OPTIMAL:
        return None
    return max(float(ap.optimal_cost()) / scale, 0.0)


def head_transfer_assignment(inst: Instance, s: int, td: TimeData) -> tuple[float, float]:
    """(cheapest total transfer into the block heads of skill s, the same by cheapest arcs).

    Every block (a chain on s, done by one agent without a break) is entered once, either
    from an agent's initial task or from the tail of another block, and every tail and every
    initial task is left at most once: the cheapest such entry costs form an assignment
    problem (heads to tails and agents), solved exactly; the second number is the sum of each
    head's cheapest entry alone (what :class:`SkillLoad` counts). Both are lower bounds on the
    agents' total transfer time into the heads.
    """
    if not len(blocks(inst, s)) or not len(inst.agents_of_skill[s]):
        return 0.0, 0.0
    blks, cost = _head_entry_costs(inst, s, td)
    nb = len(blks)
    greedy = float(np.where(np.isfinite(cost[:nb]), cost[:nb], np.inf).min(axis=1).sum())
    if not np.isfinite(greedy):
        return 0.0, 0.0
    best = _assignment_min(cost)
    return (greedy, greedy) if best is None else (best, greedy)


def cmax_bounds(inst: Instance) -> dict[str, float]:
    """The C_max lower bounds by name (module docstring); each is valid on its own."""
    td, es, q, loads = _data(inst)
    out = {"ready": td.const("cmax")}
    if inst.n_tasks:
        out["chain"] = float((es + td.duration + q).max())
    best = 0.0
    best_ap = 0.0
    aps: dict[int, tuple[float, float]] = {}
    for ld in loads:
        if len(ld.tasks):
            tail = float(q[ld.tasks].min())
            best = max(best, ld.cmax_bound() + tail)
            ap, cheapest = aps[ld.skill] = head_transfer_assignment(inst, ld.skill, td)
            if ap > cheapest:
                best_ap = max(best_ap, (ld.ready_sum + float(ld.busy.sum()) - cheapest + ap)
                              / ld.n_agents + tail)
    out["skill"] = best
    out["skill_assignment"] = max(best, best_ap)
    stair = 0.0
    for ld in loads:
        if len(ld.tasks):
            ap, cheapest = aps[ld.skill]
            work = float(ld.busy.sum()) + max(0.0, ap - cheapest)
            ready = np.sort(td.ready[inst.agents_of_skill[ld.skill]])
            for q_s in _first_queues(inst, ld.skill, td, es):
                # r routes used: r C >= the r smallest ready times + work + queue idle
                c_r = min((float(ready[:r].sum()) + work + q_s.idle_sum(r)) / r
                          for r in range(1, ld.n_agents + 1))
                stair = max(stair, c_r + float(q[ld.tasks].min()))
    out["skill_stair"] = max(out["skill_assignment"], stair)
    route = 0.0
    for ld in loads:
        r = route_bound(inst, ld.skill, td, "cmax")
        if r is not None:
            route = max(route, r + float(q[ld.tasks].min()))
    out["skill_route"] = max(out["skill_stair"], route)
    return out


@dataclass(frozen=True)
class _Queue:
    """The first blocks of skill s's agents queueing on the agents of another skill s'.

    At most ``n_free`` blocks of s have a head that does not need s'; with r agents of s
    at work, at least k = r - n_free of them start with a head that needs s', and those k heads
    share the c = |A_s'| agents of s' (each busy for the head's duration), from ``e0`` (their
    earliest start) on. An agent of s waits before such a first head from its ready time plus
    the initial transfer (at most ``reach``) until the head starts.
    """

    n_free: int
    c: int
    d: np.ndarray  # durations of the heads that need s', ascending
    e0: float
    reach: float

    def starts(self, k: int) -> np.ndarray:
        """Lower bounds on the k earliest starts among any k of the heads, in order: the i-th
        (1-based) follows at least i - c completed heads on c agents."""
        k = min(k, len(self.d))
        out = np.full(max(k, 0), self.e0)
        if k <= self.c:
            return out
        pre = np.concatenate([[0.0], np.cumsum(self.d)])
        for i in range(self.c, k):
            n = i - self.c + 1  # heads done before the (i+1)-th starts
            out[i] += max(pre[n] / self.c, -(-n // self.c) * float(self.d[0]))
        return out

    def availability(self, ready: np.ndarray) -> np.ndarray:
        """Lower bounds on the sorted times from which the m agents of s (ready times
        ``ready``, ascending) can be busy on blocks: n_free of them from the earliest ready
        time, the others from the queue's starts less ``reach``; the i-th smallest of each
        list paired (the agents' count by any time is at most that of either list)."""
        m = len(ready)
        k = max(0, m - self.n_free)
        st = np.maximum(self.starts(k) - self.reach, float(ready[0]))
        sig = np.sort(np.concatenate([np.full(m - len(st), float(ready[0])), st]))
        return np.maximum(ready, sig)

    def idle_sum(self, r: int) -> float:
        """A lower bound on the agents of s's total wait before their first blocks when r of
        them work: the k heads' starts, at least k e0 plus the shortest-first start offsets on
        c agents (the optimum of P_c || sum S_j over the k shortest heads), less k reach."""
        k = min(r - self.n_free, len(self.d))
        if k <= 0:
            return 0.0
        st = np.zeros(k)
        for i in range(self.c, k):
            st[i] = st[i - self.c] + float(self.d[i - self.c])
        return max(0.0, k * self.e0 + float(st.sum()) - k * self.reach)


def _first_queues(inst: Instance, s: int, td: TimeData, es: np.ndarray) -> list[_Queue]:
    """One :class:`_Queue` per other skill s' whose agents are fewer than skill s's."""
    heads = [b[0] for b in blocks(inst, s)]
    ags = inst.agents_of_skill[s]
    out = []
    for s2 in range(inst.n_skills):
        c = len(inst.agents_of_skill[s2])
        if s2 == s or c == 0 or c >= len(ags):
            continue
        need = [h for h in heads if inst.required[h, s2]]
        if len(need) <= c:
            continue
        reach = float(max(td.ready[a] + td.init[a, h] for a in ags for h in need))
        out.append(_Queue(len(heads) - len(need), c, np.sort(td.duration[need]),
                          float(es[need].min()), reach))
    return out


def _anchors(inst: Instance, td: TimeData, in_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every task u outside skill s's tasks: the nearest task v of s before it along the
    precedence links (any skill), and the lag L with z_u >= z_v + L (each link p -> q adds the
    cheapest transfer of its skill plus delta_q); anchor -1 where none."""
    T, S = inst.n_tasks, inst.n_skills
    anchor = np.full(T, -1, dtype=np.int64)
    lag = np.zeros(T)
    link = np.full((S, T), np.inf)  # cheapest transfer on the s-link into q
    for s in range(S):
        ags = inst.agents_of_skill[s].tolist()
        for q in np.flatnonzero(inst.pred[s] >= 0).tolist():
            p = int(inst.pred[s, q])
            link[s, q] = min(td.trans[a][p, q] for a in ags) if ags else 0.0
    for u in arc_order(inst):
        if in_s[u]:
            continue
        best = None
        for s in range(S):
            p = int(inst.pred[s, u])
            if p < 0:
                continue
            d = link[s, u] + td.duration[u]
            if in_s[p]:
                cand = (p, d)
            elif anchor[p] >= 0:
                cand = (int(anchor[p]), lag[p] + d)
            else:
                continue
            if best is None or cand[1] > best[1]:
                best = cand
        if best is not None:
            anchor[u], lag[u] = best
    return anchor, lag


def arc_order(inst: Instance) -> list[int]:
    """Tasks in an order compatible with every precedence chain."""
    from matap.graph import topological_order

    return list(topological_order(inst.succ, inst.pred, depth_first=True))


def weighted_parallel_bound(w: np.ndarray, p: np.ndarray, m: int) -> float:
    """A lower bound on min sum w_j C_j on m identical machines from time 0: Smith's rule on
    one machine m times faster plus (m-1)/(2m) sum w_j p_j (Eastman, Even and Isaacs 1964;
    exact for m = 1)."""
    if not len(w):
        return 0.0
    order = np.argsort(-(w / np.maximum(p, 1e-12)), kind="stable")
    wspt = float((w[order] * np.cumsum(p[order])).sum())
    return wspt / m + (m - 1) / (2 * m) * float((w * p).sum())


def csum_bounds(inst: Instance) -> dict[str, float]:
    """The C_sum lower bounds by name (module docstring); each is valid on its own."""
    td, es, _q, loads = _data(inst)
    const = td.const("csum")
    low = es + td.duration
    out = {"earliest": float(low.sum()) + const}
    best = 0.0
    best_w = 0.0
    for ld in loads:
        rest = np.ones(inst.n_tasks, dtype=bool)
        rest[ld.tasks] = False
        best = max(best, ld.csum_bound() + float(low[rest].sum()) + const)
        # tasks after a task v of s along the links end no earlier than z_v plus the lag:
        # sum z >= sum over s's tasks of w_v z_v + lags + the other tasks' earliest ends
        anchor, lag = _anchors(inst, td, ~rest)
        pos = {int(t): k for k, t in enumerate(ld.tasks.tolist())}
        w = np.ones(len(ld.tasks))
        extra = 0.0
        for u in np.flatnonzero(rest).tolist():
            if anchor[u] >= 0:
                w[pos[int(anchor[u])]] += 1
                extra += float(lag[u])
            else:
                extra += float(low[u])
        wb = weighted_parallel_bound(w, ld.busy, ld.n_agents) + float(w.sum()) * ld.ready_min
        best_w = max(best_w, wb + extra + const)
    out["skill"] = best
    out["skill_weighted"] = best_w
    # per skill, its blocks on machines available from the queue of the first heads (stair),
    # exactly on two machines (pair), and either plus the agents' excess entries into the heads
    # (entry: a head entered at more than its cheapest transfer delays its block's tasks)
    stair = pair = entry = 0.0
    for ld in loads:
        if not len(ld.block_w):
            continue
        rest = np.ones(inst.n_tasks, dtype=bool)
        rest[ld.tasks] = False
        base = float(low[rest].sum()) + const + ld.block_const
        ready = np.sort(td.ready[inst.agents_of_skill[ld.skill]])
        queues = [q_s.availability(ready) for q_s in _first_queues(inst, ld.skill, td, es)]
        best_ld = fluid_weighted_bound(ld.block_w, ld.block_p, ready)
        for alpha in queues:
            st_ld = fluid_weighted_bound(ld.block_w, ld.block_p, alpha)
            stair = max(stair, st_ld + base)
            best_ld = max(best_ld, st_ld)
        if ld.n_agents == 2:
            pr_ld = two_agent_block_bound(ld.block_w, ld.block_p,
                                          np.max(np.vstack([ready, *queues]), axis=0))
            pair = max(pair, pr_ld + base)
            best_ld = max(best_ld, pr_ld)
        excess = entry_excess(inst, ld, td)
        if excess > 0:
            entry = max(entry, best_ld + base + excess)
    out["skill_stair"] = stair
    out["skill_pair"] = max(stair, pair)
    out["skill_entry"] = max(out["skill_pair"], entry)
    route = 0.0
    for ld in loads:
        r = route_bound(inst, ld.skill, td, "csum")
        if r is not None:
            rest = np.ones(inst.n_tasks, dtype=bool)
            rest[ld.tasks] = False
            route = max(route, r + float(low[rest].sum()) + const)
    out["skill_route"] = max(out["skill_pair"], route)
    return out


def entry_excess(inst: Instance, ld: SkillLoad, td: TimeData) -> float:
    """A lower bound on sum_J k_J d_J over the blocks J of skill ``ld.skill`` (k_J tasks), where
    d_J >= 0 is how much longer the agent's transfer into J's head is than the cheapest one
    that :class:`SkillLoad` counts in J's busy time.

    Every block is entered once, from an agent's initial task or from the tail of another
    block, and every tail and initial task is left at most once: the least weighted excess is
    an assignment problem (heads to tails and agents), solved exactly. In a plan, block J's
    agent is busy from its departure for the head to the tail's end, at least p_J + d_J, and
    its tasks end at least d_J later than with p_J from the same departure; so a block bound
    on sum k_J C_J with lengths p_J, plus this excess, is a lower bound too.
    """
    s = ld.skill
    if not len(blocks(inst, s)) or not len(inst.agents_of_skill[s]):
        return 0.0
    blks, cost = _head_entry_costs(inst, s, td)
    pos = {int(t): k for k, t in enumerate(ld.tasks.tolist())}
    for i, blk in enumerate(blks):
        cheapest = float(ld.busy[pos[blk[0]]] - td.duration[blk[0]])
        cost[i] = len(blk) * np.maximum(cost[i] - cheapest, 0.0)
    if not np.isfinite(cost[:len(blks)]).any(axis=1).all():
        return 0.0
    best = _assignment_min(cost)
    return 0.0 if best is None else best


ROUTE_MAX_BLOCKS = 13  # the exact block-routing bound runs up to this many blocks (2^n n^2)


def route_bound(inst: Instance, s: int, td: TimeData, objective: str,
                max_blocks: int = ROUTE_MAX_BLOCKS) -> float | None:
    """The agents of skill s alone, done exactly: a lower bound on C_max, or on the sum of
    z_v over the tasks of s, for skills with one or two agents and at most ``max_blocks``
    blocks (else None).

    Each agent does whole blocks (a chain on s, one agent without a break) one after another;
    block J takes at least len_J (its durations and the transfers inside it) from its head's
    start y_J, its task t ends no earlier than y_J + prefix_t, and the next block K starts no
    earlier than the end of J plus the cheapest transfer of an agent of s from J's tail to K's
    head; the first block no earlier than the least ready time plus initial transfer. Every
    other constraint (the other skills, ``next``, the arc structure) is dropped, so the
    optimum of what is left is a lower bound. It is found by dynamic programming over the sets
    of blocks: for each set, the best path (C_max: least end; C_sum: least sum of w_J y_J,
    with w_J the number of tasks of J, as in the traveling repairman recursion), then the best
    split of the blocks between the (at most two) agents.
    """
    ags = inst.agents_of_skill[s].tolist()
    blks = blocks(inst, s)
    n, m = len(blks), len(ags)
    if not n or m == 0 or m > 2 or n > max_blocks:
        return None
    heads = [b[0] for b in blks]
    tails_ = [b[-1] for b in blks]
    length = np.zeros(n)
    extra = 0.0  # sum over tasks of prefix_t (C_sum)
    for i, b in enumerate(blks):
        pre = 0.0
        for k, t in enumerate(b):
            if k:
                pre += min(td.trans[a][b[k - 1], t] for a in ags)
            pre += float(td.duration[t])
            extra += pre
        length[i] = pre
    setup = np.array([[min(td.trans[a][tails_[i], heads[j]] for a in ags) if i != j else 0.0
                       for j in range(n)] for i in range(n)])
    first = np.array([min(td.ready[a] + td.init[a, heads[j]] for a in ags) for j in range(n)])
    w = np.array([float(len(b)) for b in blks])
    full = (1 << n) - 1
    best = np.full(full + 1, np.inf)  # per set: C_max or sum of w_J y_J of its best path
    best[0] = 0.0
    # f[S, j]: C_max: least end of a path over S ending at j; C_sum: least sum over S of
    # w_K (y_K - y_j) of a path over S starting at j (built backwards)
    f = np.full((full + 1, n), np.inf)
    wsum = np.zeros(full + 1)
    for S in range(1, full + 1):
        members = [j for j in range(n) if S >> j & 1]
        if len(members) == 1:
            j = members[0]
            wsum[S] = w[j]
            f[S, j] = first[j] + length[j] if objective == "cmax" else 0.0
        else:
            j0 = members[0]
            wsum[S] = wsum[S ^ (1 << j0)] + w[j0]
            mem = np.array(members)
            for j in members:
                R = S ^ (1 << j)
                if objective == "cmax":
                    f[S, j] = float(np.min(f[R, mem] + setup[mem, j])) + length[j]
                else:
                    f[S, j] = float(np.min((length[j] + setup[j, mem]) * wsum[R] + f[R, mem]))
        mem = np.array(members)
        if objective == "cmax":
            best[S] = float(f[S, mem].min())
        else:
            best[S] = float(np.min(wsum[S] * first[mem] + f[S, mem]))
    if m == 1:
        res = float(best[full])
    else:
        sets = np.arange(full + 1)
        other = best[full ^ sets]
        res = float((np.maximum(best, other) if objective == "cmax" else best + other).min())
    return res if objective == "cmax" else res + extra


PAIR_MAX_STEPS = 20_000  # grid points of the two-agent block bound's load axis


def two_agent_block_bound(w: np.ndarray, p: np.ndarray, alpha: np.ndarray,
                          max_steps: int = PAIR_MAX_STEPS) -> float:
    """A lower bound on min sum w_j C_j over jobs (weights ``w``, lengths ``p``) on two
    machines available from the times ``alpha``: the optimum of P2 || sum w_j C_j with those
    availabilities, solved exactly on lengths rounded down to a grid.

    For a fixed split of the jobs, Smith's order (largest w/p first) is optimal on each
    machine, so a dynamic programme over the jobs in Smith's order with the load of the first
    machine as its state is exact (Rothkopf 1966). The lengths are rounded down to a grid of
    at most ``max_steps`` steps over the total (exact when every length is on the grid):
    shorter jobs never cost more, so the result stays a lower bound. Never below the
    contra-polymatroid bound :func:`fluid_weighted_bound` computed on the same rounded data.
    """
    w = np.asarray(w, dtype=float)
    p = np.asarray(p, dtype=float)
    alpha = np.sort(np.asarray(alpha, dtype=float))
    if not len(w):
        return 0.0
    total = float(p.sum())
    grid = max(total / max_steps, 1e-3) if total > 0 else 1.0
    k = np.floor(p / grid + 1e-9).astype(np.int64)
    # exact grid for data with at most 2 decimals and small totals
    if total <= max_steps * 0.01 and np.all(np.abs(p * 100 - np.round(p * 100)) <= 1e-6):
        grid = 0.01
        k = np.round(p * 100).astype(np.int64)
    pg = k * grid
    order = np.argsort(-(w / np.maximum(p, 1e-12)), kind="stable")
    n_steps = int(k.sum())
    t = np.arange(n_steps + 1) * grid
    f = np.full(n_steps + 1, np.inf)
    f[0] = 0.0
    done = 0.0
    for j in order.tolist():
        kj, wj, pj = int(k[j]), float(w[j]), float(pg[j])
        on2 = f + wj * (alpha[1] + (done - t) + pj)  # first machine's load stays t
        on1 = f + wj * (alpha[0] + t + pj)  # first machine's load becomes t + p_j
        if kj:
            on2[kj:] = np.minimum(on2[kj:], on1[:-kj])
        else:
            on2 = np.minimum(on2, on1)
        f = on2
        done += pj
    return float(f.min())


def fluid_weighted_bound(w: np.ndarray, p: np.ndarray, alpha: np.ndarray) -> float:
    """A lower bound on min sum w_j C_j on machines available from the times ``alpha``.

    The mean busy time M_j = S_j + p_j / 2 of a job done without a break satisfies, for every
    set S of jobs, sum_{j in S} p_j M_j >= G(p(S)), where G(x) is the least integral of t over
    x units of work done at the machines' available capacity (machine i from alpha_i on); G
    is convex, so the constraints form a contra-polymatroid and Smith's order (largest w/p
    first) gives the least sum of w_j M_j (Queyranne 1993; with all alpha = 0 this is the
    Eastman-Even-Isaacs bound). C_j = M_j + p_j / 2.
    """
    alpha = np.sort(np.asarray(alpha, dtype=float))
    if not len(w) or not len(alpha):
        return 0.0
    order = np.argsort(-(w / np.maximum(p, 1e-12)), kind="stable")
    done, g_prev, total = 0.0, 0.0, 0.0
    for j in order.tolist():
        done += float(p[j])
        tau, g = _fill(done, alpha)
        if p[j] <= 1e-12:
            total += float(w[j]) * tau
        else:
            total += float(w[j]) * ((g - g_prev) / float(p[j]) + float(p[j]) / 2)
        g_prev = g
    return total


def _fill(x: float, alpha: np.ndarray) -> tuple[float, float]:
    """(tau, G): the time by which machines available from the sorted ``alpha`` can have done
    x units of work, and the integral of t over that work done as early as possible."""
    k = 1
    while True:
        tau = (x + float(alpha[:k].sum())) / k
        if k == len(alpha) or tau <= alpha[k]:
            break
        k += 1
    return tau, float(((tau * tau - alpha[:k] ** 2) / 2).sum())


def lower_bound(inst: Instance, objective: str) -> float:
    """The best of the combinatorial bounds of ``objective`` (a valid lower bound)."""
    check_objective(objective)
    parts = cmax_bounds(inst) if objective == "cmax" else csum_bounds(inst)
    return max(parts.values())


# ---------------------------------------------------------------------- skill loads
@dataclass(frozen=True)
class SkillLoad:
    """The work of one skill: its tasks and the agents' busy time on each.

    Each agent of skill s is busy on v from y_v - m_v to z_v, where m_v is the cheapest
    transfer into v (from i(a) or any allowed task); these intervals never overlap within one
    agent's sequence, and none starts before the agent's ready time.
    """

    skill: int
    tasks: np.ndarray
    busy: np.ndarray  # duration_v + m_v
    release: np.ndarray  # max(earliest start - m_v, smallest ready time)
    n_agents: int
    ready_sum: float
    ready_min: float
    block_w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    block_p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    block_const: float = 0.0

    def csum_bound(self) -> float:
        """A lower bound on the sum of z_v over the skill's tasks: the best of two.

        Tasks: with one agent, preemptive shortest-remaining-time on the busy intervals with
        releases (the optimum of 1|r_j,pmtn|sum C_j); with m agents, shortest-busy-first from the
        smallest ready time (the optimum of P||sum C_j).

        Blocks (a chain on the skill is done by one agent without a break): block J with k_J
        tasks and busy time p_J starts at S_J and its tasks end no earlier than S_J plus their
        prefix of p_J, so the sum is at least sum_J k_J S_J + const; sum_J k_J (S_J + p_J) is a
        weighted completion time on m agents, bounded by Smith's rule on one agent m times faster
        plus (m-1)/(2m) sum k_J p_J (Eastman, Even and Isaacs, 1964).
        """
        n = len(self.tasks)
        if n == 0:
            return 0.0
        if self.n_agents == 1:
            lb_tasks = _srpt(self.busy, self.release)
        else:
            p = np.sort(self.busy)[::-1]  # longest first: multiplier 1, 1, ..., 2, 2, ...
            mult = np.arange(n) // self.n_agents + 1
            lb_tasks = float(n * self.ready_min + (p * mult).sum())
        lb_blocks = 0.0
        if len(self.block_w):
            w, p, m = self.block_w, self.block_p, self.n_agents
            order = np.argsort(-(w / np.maximum(p, 1e-12)), kind="stable")
            wspt = float((w[order] * np.cumsum(p[order])).sum())
            lb_blocks = (wspt / m + (m - 1) / (2 * m) * float((w * p).sum())
                         + float(w.sum()) * self.ready_min + self.block_const)
        return max(lb_tasks, lb_blocks)

    def cmax_bound(self) -> float:
        """A lower bound on the makespan: the agents' ready times plus the total busy time,
        shared as evenly as possible."""
        if len(self.tasks) == 0:
            return 0.0
        return float((self.ready_sum + self.busy.sum()) / self.n_agents)


def _srpt(p: np.ndarray, r: np.ndarray) -> float:
    """Sum of completion times of preemptive SRPT on one machine (optimal for 1|r,pmtn|sum C)."""
    import heapq

    order = np.argsort(r, kind="stable")
    rem: list[tuple[float, int]] = []
    t = 0.0
    total = 0.0
    k = 0
    n = len(p)
    while k < n or rem:
        if not rem:
            t = max(t, float(r[order[k]]))
        while k < n and r[order[k]] <= t + 1e-12:
            heapq.heappush(rem, (float(p[order[k]]), int(order[k])))
            k += 1
        left, j = heapq.heappop(rem)
        nxt = float(r[order[k]]) if k < n else np.inf
        if t + left <= nxt + 1e-12:
            t += left
            total += t
        else:
            heapq.heappush(rem, (left - (nxt - t), j))
            t = nxt
    return total


def skill_loads(inst: Instance, arcs: ArcStructure, td: TimeData,
                es: np.ndarray) -> list[SkillLoad]:
    """One :class:`SkillLoad` per skill with tasks."""
    T = inst.n_tasks
    m_in = np.full((inst.n_skills, T), np.inf)
    for a in range(inst.n_agents):
        s = int(inst.agent_skill[a])
        for u, v in arcs.arcs[a]:
            m_in[s, v] = min(m_in[s, v], td.trans[a][u, v])
        for v in arcs.first[a]:
            if v >= 0:
                m_in[s, v] = min(m_in[s, v], td.init[a, v])
    out = []
    for s in range(inst.n_skills):
        tasks = np.flatnonzero(inst.required[:, s])
        ags = inst.agents_of_skill[s]
        if not len(tasks) or not len(ags):
            continue
        mv = np.where(np.isfinite(m_in[s, tasks]), m_in[s, tasks], 0.0)
        busy = td.duration[tasks] + mv
        rmin = float(td.ready[ags].min())
        rel = np.maximum(es[tasks] - mv, rmin)
        pos = {int(t): k for k, t in enumerate(tasks.tolist())}
        bw, bp, bconst = [], [], 0.0
        for blk in blocks(inst, s):
            pre = 0.0
            prefixes = []
            for t in blk:
                pre += float(busy[pos[t]])
                prefixes.append(pre)
            bw.append(len(blk))
            bp.append(pre)
            bconst += sum(prefixes) - len(blk) * pre
        out.append(SkillLoad(s, tasks, busy, rel, len(ags), float(td.ready[ags].sum()), rmin,
                             np.asarray(bw, float), np.asarray(bp, float), bconst))
    return out
