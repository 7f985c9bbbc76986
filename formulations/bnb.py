"""``bnb``: depth-first branch and bound over MDP constructions, with state dominance.

An exact method for small instances (it proves C_sum at 8-11 tickets of the data center, 2/2/1/1
agents, where CP-SAT's search stalls: ``reports/exact-scaling.md``). Written from the MDP, not
from a model: a node is a partial construction (the plain valid actions of
:class:`matap.mdp.State`: a task whose predecessors are placed, one agent per required skill, an
agent bound to a chain task takes nothing else), its children every action, cheapest
completion first. Every feasible plan has a topological order of its tasks and taking the tasks in
that order is valid, so the leaves hold every feasible plan.

What keeps it small:

* **dominance** (the reason it works): a construction's future depends only on the set of
  placed tasks, each agent's position, its chain binding and the time it becomes free. Two
  nodes with the same placed set, positions and bindings, where one is no later for every agent
  and no worse on the objective so far, share every completion, the first one's never worse
  (the schedule is monotone in the agents' free times). A node dominated by one already
  searched is cut. The same plan reached through another order of independent actions is the
  commonest case. Positions are compared by *location*: two tasks from which an agent's
  transfers to every task are the same (a delivery robot at the workstation after any load or
  unload) are one place. Interchangeable agents (:func:`matap.graph.twin_classes`) are sorted,
  so a node and its agent-swapped copy are one state.
* **bounds**: a node is cut when a lower bound on its best completion reaches the incumbent
  (:meth:`_Search.lower_bound`):
  - each remaining task completes no earlier than every required skill's best agent can reach
    it (from where it is, or after its bound chain task, by the cheapest transfer into the task)
    and its chain predecessor allows;
  - a skill with one agent does its remaining tasks one after another: for C_sum the
    preemptive SRPT schedule of them, released at the per-task earliest starts, with lengths
    including the cheapest transfer in; for C_max the agent's free time plus their lengths;
  - a skill with several agents and precedence chains (the delivery robots: a ticket is one
    block) schedules the unstarted blocks as jobs on its agents from when they become free
    (after the block they are bound to); the weighted sum of block starts is bounded level by
    level by SPT list schedules (optimal for identical machines with availability times), by
    Eastman, Even and Isaacs' bound, and, when those do not cut and the skill has two agents,
    exactly by a dynamic programme in Smith's order (:func:`_two_agent_dp`); a skill with
    several agents and no chains by SPT list schedules, task by task;
  - the tasks of a one-agent skill by its bound plus the others by a several-agent skill's bound
    (the sets are disjoint, so the sums add).
* **incumbent**: the best fast method's plan (:func:`._start.upper_bound_plan`) before the
  search.

The result is ``optimal`` when the search ends (the bound is the value), else the best plan
found with the root bound. ``memo_limit`` caps the stored states (past it no new state is
stored: the search stays exact, only with less pruning). Cost: Python, 0.3-0.4 ms a node on
this project's 2-core machine; the dominance store holds one entry per state kept.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from typing import Any

import numpy as np

from matap.graph import topological_order, twin_representative
from matap.instance import Instance
from matap.mdp import InfeasibleInstance, check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

from . import _common as C

INF = math.inf
EPS = 1e-9  # relative tolerance of the comparisons (times are sums of data values)


class _Search:
    """The search tree of one instance; see the module docstring."""

    def __init__(self, inst: Instance, objective: str, *, ub: float = INF,
                 deadline: float = INF, memo_limit: int = 2_000_000, dominance: bool = True):
        self.inst = inst
        self.obj = objective
        T, A, S = inst.n_tasks, inst.n_agents, inst.n_skills
        self.T, self.A = T, A
        self.dur = [float(x) for x in inst.duration]
        self.req = [[int(s) for s in np.flatnonzero(inst.required[v])] for v in range(T)]
        self.reqset = [[bool(inst.required[v, s]) for s in range(S)] for v in range(T)]
        self.ags = [[int(a) for a in x] for x in inst.agents_of_skill]
        self.req_agents = [[(s, self.ags[s]) for s in self.req[v]] for v in range(T)]
        self.skill = [int(s) for s in inst.agent_skill]
        self.tr = [inst.agent_transfer(a).astype(float).tolist() for a in range(A)]
        self.init = inst.initial_transfer.astype(float).tolist()
        self.ready = [float(x) for x in inst.ready]
        self.next0 = [int(x) for x in inst.next_task]
        self.succ = [[int(inst.succ[s, u]) for s in range(S)] for u in range(T)]
        self.preds = [[(int(inst.pred[s, v]), s) for s in range(S) if inst.pred[s, v] >= 0]
                      for v in range(T)]
        self.topo = topological_order(inst.succ, inst.pred)
        self.twin = [int(x) for x in twin_representative(inst)]
        # am[a][p + 1][v]: the least transfer a needs into v, from position p (-1: its initial
        # task) or from any task it may do first
        min_in = C.min_transfer_in(inst)
        self.am = [np.minimum(np.vstack([inst.initial_transfer[a][None, :],
                                         inst.agent_transfer(a)]), min_in[a]).tolist()
                   for a in range(A)]
        # the least transfer along a link p -> v (whichever agent of its skill)
        self.link = {}
        for v in range(T):
            for p, s in self.preds[v]:
                d = min((self.tr[a][p][v] for a in self.ags[s]), default=0.0)
                self.link[(p, v)] = max(self.link.get((p, v), 0.0), d)
        # blocks (maximal chains) of the skills with several agents and links
        self.blk: dict[int, list[tuple[list[int], float, list[float]]]] = {}
        self.blk_tail: dict[int, list[int]] = {}
        for s in range(S):
            if len(self.ags[s]) < 2 or not (inst.succ[s] >= 0).any():
                continue
            lst = []
            tail = self.blk_tail[s] = [-1] * T
            for b in C.blocks(inst, s):
                offs, t = [], 0.0
                for i, u in enumerate(b):
                    if i:
                        t += min(self.tr[a][b[i - 1]][u] for a in self.ags[s])
                    t += self.dur[u]
                    offs.append(t)
                lst.append((b, t, offs))
                for u in b:
                    tail[u] = b[-1]
            self.blk[s] = lst
        # location classes: positions with the same transfers to every task, per agent (the
        # first such position names the class)
        self.loc = []
        for a in range(A):
            _u, first, inv = np.unique(inst.agent_transfer(a), axis=0, return_index=True,
                                       return_inverse=True)
            self.loc.append(first[inv.ravel()].tolist())
        # agents in twin classes (one list per class, singletons included), for the state key
        grp: dict[int, list[int]] = {}
        for a in range(A):
            grp.setdefault(self.twin[a], []).append(a)
        self.groups = [grp[r] for r in sorted(grp)]
        # the comparison tolerance: EPS times a bound on every time of the schedule
        span = (sum(self.dur) + max(self.ready, default=0.0)
                + sum(max(max(r) for r in self.tr[a]) if T else 0.0 for a in range(A))
                + max((max(r) for r in self.init), default=0.0))
        self.tol = EPS * max(1.0, span)
        self.single = [s for s in range(S) if len(self.ags[s]) == 1]
        self.multi = [s for s in range(S) if len(self.ags[s]) >= 2]
        self.best = ub
        self.best_actions: list[tuple[int, tuple[int, ...]]] | None = None
        self.deadline = deadline
        self.memo_limit = memo_limit
        self.dominance = dominance
        self.memo: dict[Any, list] = {}
        self.n_memo = 0
        self.nodes = 0
        self.cut_dominated = 0
        self.cut_bound = 0
        self.complete = True
        self.root_bound = None

    # ------------------------------------------------------------------ helpers
    def _arrive(self, a: int, pos: int, v: int) -> float:
        return self.init[a][v] if pos < 0 else self.tr[a][pos][v]

    def _leq(self, x: float, y: float) -> bool:
        return x <= y + self.tol

    # ------------------------------------------------------------------ bounds
    def lower_bound(self, placed: int, free: list, pos: list, bound: list, cost: float,
                    stop: float = INF) -> float:
        """A lower bound on the objective of every completion of the node, the cheap bounds
        first, the exact two-agent block programme last; it returns as soon as the bound
        reaches ``stop`` (the incumbent: the node is cut either way)."""
        R = [v for v in self.topo if not (placed >> v) & 1]
        if not R:
            return cost
        A, am, dur, ags, reqset = self.A, self.am, self.dur, self.ags, self.reqset
        F = [0.0] * A
        rows: list = [None] * A
        forced = {}
        for a in range(A):
            b = bound[a]
            if b < 0:
                F[a] = free[a]
                rows[a] = am[a][pos[a] + 1]
            else:  # a does b next: other tasks come after it
                arrive = free[a] + self._arrive(a, pos[a], b)
                F[a] = arrive + dur[b]
                rows[a] = am[a][b + 1]
                forced[(b, self.skill[a])] = arrive
        zlb: dict[int, float] = {}
        forced_tasks = {b for b, _s in forced}
        link, preds = self.link, self.preds
        for v in R:
            e = 0.0
            for s, ag in self.req_agents[v]:
                m = forced.get((v, s)) if v in forced_tasks else None
                if m is None:
                    if not ag:  # no agent has the skill: nothing completes
                        return INF
                    a = ag[0]
                    m = F[a] + rows[a][v]
                    for a in ag[1:]:
                        x = F[a] + rows[a][v]
                        if x < m:
                            m = x
                if m > e:
                    e = m
            for p, _s in preds[v]:
                if not (placed >> p) & 1:
                    x = zlb[p] + link[(p, v)]
                    if x > e:
                        e = x
            zlb[v] = e + dur[v]
        if self.obj == "cmax":
            lb = max(cost, max(zlb.values()))
            for s in self.single:
                a = ags[s][0]
                row = am[a][pos[a] + 1]
                work = sum([dur[v] + row[v] for v in R if reqset[v][s]])
                if work:
                    lb = max(lb, free[a] + work)
            for s in self.multi:  # the agents of s share its remaining work
                ag = ags[s]
                rw = [am[a][pos[a] + 1] for a in ag]
                work = sum([dur[v] + min([r[v] for r in rw]) for v in R if reqset[v][s]])
                if work:
                    lb = max(lb, (sum([free[a] for a in ag]) + work) / len(ag))
            return lb
        tot = sum(zlb.values())
        best = tot
        stop = stop - cost
        if self._leq(stop, best):
            return cost + best
        block_jobs = {}  # skill -> its block relaxation over all its remaining tasks
        for s in self.multi:
            Rs = [v for v in R if reqset[v][s]]
            if not Rs:
                continue
            z = sum([zlb[v] for v in Rs])
            if s in self.blk:
                g, mach, jobs = self._block_jobs(s, set(Rs), placed, free, pos, bound, zlb)
                block_jobs[s] = (z, g, mach, jobs)
                x = g + _weighted_starts(mach, jobs)
            else:
                x = self._multi_bound(s, Rs, placed, free, pos, bound, zlb)
            best = max(best, tot - z + max(x, z))
            if self._leq(stop, best):
                return cost + best
        singles = []
        for s in self.single:
            a = ags[s][0]
            row = am[a][pos[a] + 1]
            Rs = [v for v in R if reqset[v][s]]
            if not Rs:
                continue
            z1 = sum([zlb[v] for v in Rs])
            g = _srpt_sum(free[a], sorted([(zlb[v] - dur[v] - row[v], dur[v] + row[v])
                                           for v in Rs]))
            if g < z1:
                g = z1
            for i, (_s0, g0, _z0, rs0) in enumerate(singles):
                if rs0 == Rs:  # the same tasks (a lockstep pair): keep the stronger bound
                    if g > g0:
                        singles[i] = (s, g, z1, Rs)
                    break
            else:
                singles.append((s, g, z1, Rs))
            best = max(best, tot - z1 + g)
            if self._leq(stop, best):
                return cost + best
        # the cheap bounds did not cut: the two-agent block relaxations, solved exactly
        for z, g, mach, jobs in block_jobs.values():
            if len(mach) == 2 and jobs and len(jobs) <= DP_MAX_JOBS:
                best = max(best, tot - z + max(g + _two_agent_dp(mach, jobs), z))
                if self._leq(stop, best):
                    return cost + best
        for s1, g1, z1, _rs in singles:
            Q = [v for v in R if not reqset[v][s1]]
            if not Q:
                continue
            zq = tot - z1
            bq = zq
            for s in self.multi:
                Qs = [v for v in Q if reqset[v][s]]
                if Qs:
                    bq = max(bq, zq - sum([zlb[v] for v in Qs])
                             + self._multi_bound(s, Qs, placed, free, pos, bound, zlb))
            best = max(best, g1 + bq)
            if self._leq(stop, best):
                return cost + best
        return cost + best

    def _multi_bound(self, s: int, Rs: list, placed: int, free: list, pos: list, bound: list,
                     zlb: dict) -> float:
        """A lower bound on the sum of z over Rs (tasks that all require s, several agents)."""
        zsum = sum([zlb[v] for v in Rs])
        if s in self.blk:
            g = self._block_bound(s, set(Rs), placed, free, pos, bound, zlb)
            return g if g > zsum else zsum
        am, dur = self.am, self.dur
        rw = [am[a][pos[a] + 1] for a in self.ags[s]]
        p = sorted([dur[v] + min([r[v] for r in rw]) for v in Rs])
        g = _spt_sum(sorted([free[a] for a in self.ags[s]]), [(x, 0.0) for x in p])
        return g if g > zsum else zsum

    def _block_bound(self, s: int, Q: set, placed: int, free: list, pos: list, bound: list,
                     zlb: dict) -> float:
        """A lower bound on the sum of z over Q: :meth:`_block_jobs`, the weighted starts by
        :func:`_weighted_starts`."""
        g, mach, jobs = self._block_jobs(s, Q, placed, free, pos, bound, zlb)
        return g + _weighted_starts(mach, jobs)

    def _block_jobs(self, s: int, Q: set, placed: int, free: list, pos: list, bound: list,
                    zlb: dict) -> tuple[float, list, list]:
        """The block relaxation of the sum of z over Q: (g, agents' free times sorted, jobs
        (length, entry, weight) sorted). Tasks of started blocks count by their own bounds;
        each unstarted block is one job (its least entry transfer plus its length) on the
        agents of s, and its Q tasks end at the block's start plus their offsets in it, so the
        sum is g (those bounds and offsets) plus sum_j w_j S_j, w_j its number of Q tasks."""
        am = self.am
        tail = self.blk_tail[s]
        mach, rws = [], []
        busy = set()  # the blocks (by tail) an agent is bound to: started, whoever placed them
        for a in self.ags[s]:
            b = bound[a]
            t = tail[b] if b >= 0 else -1
            if t < 0:
                mach.append(free[a] if b < 0 else zlb[b])
                rws.append(am[a][(pos[a] if b < 0 else b) + 1])
            else:  # busy until its current block ends
                busy.add(t)
                mach.append(zlb[t])
                rws.append(am[a][t + 1])
        g = 0.0
        jobs = []
        for b, length, offs in self.blk[s]:
            h = b[0]
            if (placed >> h) & 1 or b[-1] in busy:
                g += sum([zlb[u] for u in b if u in Q])
                continue
            w = 0
            for u, o in zip(b, offs, strict=True):
                if u in Q:
                    w += 1
                    g += o
            if w:
                sig = min([r[h] for r in rws])
                jobs.append((sig + length, sig, w))
        jobs.sort()
        mach.sort()
        return g, mach, jobs

    # ------------------------------------------------------------------ dominance
    def _dominated(self, placed: int, free: list, pos: list, bound: list, cost: float) -> bool:
        """True when a stored state dominates this one; else store it (dropping the stored
        states it dominates)."""
        loc = self.loc
        disc, times = [], []
        for grp in self.groups:
            if len(grp) == 1:
                a = grp[0]
                p = pos[a]
                disc.append((loc[a][p] if p >= 0 else -1, bound[a]))
                times.append(free[a])
                continue
            for p, b, f in sorted([(loc[a][pos[a]] if pos[a] >= 0 else -1, bound[a], free[a])
                                   for a in grp]):
                disc.append((p, b))
                times.append(f)
        key = (placed, tuple(disc))
        lst = self.memo.get(key)
        tol = self.tol
        n = len(times)
        if lst is not None:
            keep = []
            for ft, c in lst:
                if c <= cost + tol:
                    for i in range(n):
                        if ft[i] > times[i] + tol:
                            break
                    else:
                        return True
                if cost <= c + tol:
                    for i in range(n):
                        if times[i] > ft[i] + tol:
                            break
                    else:  # the new state dominates this stored one
                        continue
                keep.append((ft, c))
            self.n_memo -= len(lst) - len(keep)
        else:
            keep = []
        if self.n_memo < self.memo_limit:
            keep.append((times, cost))
            self.n_memo += 1
        if keep:
            self.memo[key] = keep
        elif lst is not None:
            del self.memo[key]
        return False

    # ------------------------------------------------------------------ search
    def _children(self, placed: int, free: list, pos: list, bound: list) -> list:
        out = []
        for v in range(self.T):
            if (placed >> v) & 1 or any(not (placed >> p) & 1 for p, _ in self.preds[v]):
                continue
            cands = []
            for s in self.req[v]:
                forced = [a for a in self.ags[s] if bound[a] == v]
                if forced:
                    cands.append(forced)
                    continue
                seen, c = set(), []
                for a in self.ags[s]:
                    if bound[a] >= 0:
                        continue
                    if pos[a] < 0:  # unused twins are interchangeable: the first one only
                        if self.twin[a] in seen:
                            continue
                        seen.add(self.twin[a])
                    c.append(a)
                if not c:
                    break
                cands.append(c)
            else:
                for agents in itertools.product(*cands):
                    st = max(free[a] + self._arrive(a, pos[a], v) for a in agents)
                    out.append((st + self.dur[v], v, agents))
        out.sort()
        return out

    def _run(self, placed: int, free: list, pos: list, bound: list, cost: float,
             actions: list) -> None:
        self.nodes += 1
        if not self.complete:
            return
        if placed == (1 << self.T) - 1:
            if cost < self.best and not self._leq(self.best, cost):
                self.best = cost
                self.best_actions = list(actions)
            return
        for z, v, agents in self._children(placed, free, pos, bound):
            # before every child (one costs ms on large instances); freeing the store after
            # the search takes about a microsecond per entry, inside the caller's limit too
            if time.perf_counter() > self.deadline - 1e-6 * self.n_memo:
                self.complete = False
                return
            nc = cost + z if self.obj == "csum" else max(cost, z)
            if self._leq(self.best, nc):
                self.cut_bound += 1
                continue
            f2, p2, b2 = list(free), list(pos), list(bound)
            for a in agents:
                f2[a] = z
                p2[a] = v
                b2[a] = self.succ[v][self.skill[a]]
            pl2 = placed | (1 << v)
            if self.dominance and self._dominated(pl2, f2, p2, b2, nc):
                self.cut_dominated += 1
                continue
            if self._leq(self.best, self.lower_bound(pl2, f2, p2, b2, nc, self.best)):
                self.cut_bound += 1
                continue
            actions.append((v, agents))
            self._run(pl2, f2, p2, b2, nc, actions)
            actions.pop()
            if not self.complete:
                return

    def root(self) -> tuple[int, list, list, list, float]:
        const = sum(self.ready) if self.obj == "csum" else max(self.ready, default=0.0)
        return 0, list(self.ready), [-1] * self.A, list(self.next0), const

    def search(self) -> _Search:
        node = self.root()
        self.root_bound = self.lower_bound(*node)
        old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(old, 4 * self.T + 200))
        try:
            self._run(*node, [])
        finally:
            sys.setrecursionlimit(old)
        return self

    def plan(self) -> Plan | None:
        if self.best_actions is None:
            return None
        seqs: list[list[int]] = [[] for _ in range(self.A)]
        for v, agents in self.best_actions:
            for a in agents:
                seqs[a].append(v)
        return Plan.from_lists(seqs)


DP_MAX_JOBS = 14  # the exact two-agent block bound runs on at most this many unstarted blocks


def _two_agent_dp(mach: list, jobs: list) -> float:
    """The least sum_j w_j S_j of jobs (length p, entry sig, weight w) on two identical agents
    free at ``mach`` (sorted; S_j = the agent's time plus sig): each agent takes its jobs in
    Smith's order (p / w; an exchange argument), so a dynamic programme over the jobs in that
    order, state = when the first agent is free, is exact (Rothkopf 1966)."""
    f1, f2 = mach
    states = {f1: 0.0}  # the earlier agent's free time (the agents are alike) -> least cost
    tot = f1 + f2
    for p, sig, w in sorted(jobs, key=lambda j: (j[0] / j[2], j)):
        new: dict[float, float] = {}
        for t1, c in states.items():
            t2 = tot - t1
            for a, b, v in ((t1 + p, t2, c + w * (t1 + sig)), (t1, t2 + p, c + w * (t2 + sig))):
                k = a if a <= b else b
                if v < new.get(k, INF):
                    new[k] = v
        tot += p
        states = new
    return min(states.values())


def _weighted_starts(mach: list, jobs: list) -> float:
    """A lower bound on sum_j w_j S_j for jobs (length, entry, weight; sorted) on identical
    agents free at ``mach`` (sorted): level by level (sum_j w_j S_j = sum_k sum_{w_j >= k}
    S_j, each level by the SPT list schedule of its jobs alone) and Eastman, Even and Isaacs'
    bound, the larger. 0 without jobs."""
    if not jobs:
        return 0.0
    lev = 0.0
    for k in range(1, max(j[2] for j in jobs) + 1):
        lev += _spt_sum(list(mach), [(p, sig) for p, sig, w in jobs if w >= k], starts=True)
    return max(lev, _eei(mach, jobs))


def _eei(mach: list, jobs: list) -> float:
    """Eastman, Even and Isaacs' bound on sum_j w_j S_j for jobs (length p, entry sig, weight
    w) on m identical agents free at ``mach`` (sorted): with the agents' differences as
    zero-weight jobs (a relaxation: they need not come first), sum w C >= w(J) f_1 + Z_1 / m +
    (m - 1) / (2 m) sum w p, Z_1 the WSPT single-agent value; S_j = C_j - p_j + sig_j."""
    m = len(mach)
    f1 = mach[0]
    items = [(p / w, p, w) for p, _sig, w in jobs]
    items += [(INF, f - f1, 0) for f in mach[1:] if f > f1]
    items.sort()
    t = z1 = wp = 0.0
    for _r, p, w in items:
        t += p
        z1 += w * t
        wp += w * p
    wt = sum(w for _p, _s, w in jobs)
    wc = wt * f1 + z1 / m + (m - 1) / (2 * m) * wp
    return wc - sum(w * (p - sig) for p, sig, w in jobs)


def _srpt_sum(t0: float, jobs: list) -> float:
    """Sum of completions of the preemptive SRPT schedule (optimal for 1|r_j, pmtn|sum C_j,
    so a lower bound on every one-agent sequence): ``jobs`` = (release, length) sorted by
    release, the agent free from ``t0``."""
    import heapq

    heap: list = []
    t, i, n, g = t0, 0, len(jobs), 0.0
    while i < n or heap:
        if not heap and jobs[i][0] > t:
            t = jobs[i][0]
        while i < n and jobs[i][0] <= t:
            heapq.heappush(heap, jobs[i][1])
            i += 1
        rem = heapq.heappop(heap)
        nxt = jobs[i][0] if i < n else INF
        if t + rem <= nxt:
            t += rem
            g += t
        else:
            heapq.heappush(heap, rem - (nxt - t))
            t = nxt
    return g


def _spt_sum(mach: list, jobs: list, *, starts: bool = False) -> float:
    """Jobs (length, entry) in the given (SPT) order, each on the agent free first; the sum of
    completions, or with ``starts`` of start times (free time plus entry). ``mach``: the agents'
    free times, sorted (changed in place)."""
    g = 0.0
    two = len(mach) == 2
    for p, sig in jobs:
        t = mach[0]
        g += t + sig if starts else t + p
        mach[0] = t + p
        if two:
            if mach[0] > mach[1]:
                mach[0], mach[1] = mach[1], mach[0]
        else:
            mach.sort()
    return g


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          memo_limit: int = 2_000_000, dominance: bool = True, start: bool = True) -> Result:
    """Exact optimum by branch and bound with state dominance (module docstring).

    ``time_limit`` (s, default: until proven) covers the start plan and the search; when it
    ends the search first, the result is the best plan found (``feasible``) with the root
    bound. ``memo_limit``: the most states the dominance store keeps. ``dominance``: cut
    dominated nodes (off: plain branch and bound, for checks). ``start``: begin from the best
    fast method's plan (off: from no incumbent). ``seed`` is unused (the search is
    deterministic). ``meta``: nodes, cuts, stored states, root bound, complete.
    """
    check_objective(objective)
    t0 = time.perf_counter()
    triv = C.trivial_result("bnb", inst, objective, t0)
    if triv is not None:
        return triv
    ub_plan, ub = None, INF
    if start:
        try:
            ub_plan, ub, _src = C.start_plan(inst, objective, None)
        except InfeasibleInstance:
            return C.infeasible_result("bnb", objective, t0, source="completability search")
    deadline = INF if time_limit is None else t0 + float(time_limit)
    srch = _Search(inst, objective, ub=ub, deadline=deadline, memo_limit=memo_limit,
                   dominance=dominance).search()
    plan = srch.plan()
    value = None
    if plan is not None:
        sch = evaluate(inst, plan)
        if not sch.feasible:  # the search's own arithmetic disagrees with the evaluator
            raise RuntimeError(f"bnb built an infeasible plan: {sch.reason}")
        value = float(sch.objective(objective))
    if ub_plan is not None and (value is None or ub < value):
        plan, value = ub_plan, float(ub)
    meta = {"nodes": srch.nodes, "cut_dominated": srch.cut_dominated,
            "cut_bound": srch.cut_bound, "states": srch.n_memo,
            "root_bound": srch.root_bound, "complete": srch.complete}
    elapsed = time.perf_counter() - t0
    if plan is None:
        status = "infeasible" if srch.complete else "unknown"
        return Result("bnb", objective, None, None, None, status, elapsed, meta)
    if srch.complete:
        return Result("bnb", objective, plan, value, value, "optimal", elapsed, meta)
    bound = min(float(srch.root_bound), value)
    return Result("bnb", objective, plan, value, bound, "feasible", elapsed, meta)
