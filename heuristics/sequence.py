"""Single-agent sequencing: the instances where MATAP is one traveling-repairman / TSP-path
problem per agent, and ``seq-ls``, a local search for them.

**When it applies** (:func:`sequencing_problems`): every task needs exactly one skill and every
skill that some task needs has exactly one agent. Then no task waits for a second agent, each
agent's tasks are its skill's tasks, and a plan is one independent sequence per agent: task v
after u ends at z_v = z_u + delta_auv + delta_v (the first at ready_a + delta_av + delta_v).
C_sum is the sum of the ready times plus, per agent, the latency sum of z over its sequence;
C_max the largest agent end (or ready time). Precedence links on the skill make blocks (a chain
is done without a break), an agent's ``next`` fixes the block it starts with. The TSPLIB imports
(one agent ``V0``, the closing task ``RET``) and the Vallada-Ruiz imports with one machine are
of this form; the data-center instances are not (collaborative tasks).

**``seq-ls``** (:func:`solve`) follows the GILS-RVND scheme of Silva, Subramanian, Vidal and
Ochi (2012) for the minimum latency problem, on blocks instead of nodes:

* every subsequence is summarised by its duration D (from the start of its first task to the
  end of its last), its latency C (the sum of its tasks' completions counted from that start)
  and its task count W; concatenation is O(1): D = D1 + d + D2, C = C1 + W2 (D1 + d) + C2,
  W = W1 + W2, with d the transfer from the last task of the first part to the first task of
  the second. The data of any segment of the current sequence (forward and reversed) come from
  prefix sums in O(1), so a whole neighbourhood is evaluated at once with numpy;
* neighbourhoods (best improvement each): swap of two blocks, 2-opt (reverse a segment),
  or-opt of 1, 2 and 3 consecutive blocks (reinsertion); RVND: a random neighbourhood of the
  list, which is refilled after each improvement and loses the neighbourhood otherwise;
* perturbation: double bridge (two non-overlapping segments of 1 to max(1, m/10) blocks
  exchange places) of the best sequence of the current start; a start ends after ``ils``
  perturbations without improvement (default min(100, blocks));
* starts: a randomised nearest-neighbour construction (candidate list of the alpha fraction of
  the nearest blocks, alpha drawn from {0, 0.01, ..., 0.25}).

Without ``time_limit`` the search does ``starts`` starts (default 10) and ends: the plan depends
on the seed only. With one it stops when the limit is spent (then also after more starts).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cache

import numpy as np

from matap.enums import Objective
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.mdp import check_objective
from matap.plan import Plan, evaluate
from matap.result import Result

_EPS = 1e-9


# ------------------------------------------------------------------ the problem form


@dataclass(frozen=True)
class AgentProblem:
    """One agent's sequencing problem (local task numbers 0..m-1).

    ``tasks`` are the instance's task indices of the agent's skill, ``transfer`` (m, m) and
    ``initial`` (m,) the agent's transfer times, ``duration`` (m,), ``succ`` the local chain
    successor (-1: none, a precedence link of the skill) and ``first`` the local task the agent
    must start with (its ``next``; -1: none).
    """

    agent: int
    tasks: np.ndarray
    ready: float
    duration: np.ndarray
    transfer: np.ndarray
    initial: np.ndarray
    succ: np.ndarray
    first: int

    @property
    def size(self) -> int:
        return len(self.tasks)

    def blocks(self) -> list[list[int]]:
        """The chains of the skill (each a list of local tasks, done without a break), in
        order of their heads."""
        pred = np.full(self.size, -1)
        for u, v in enumerate(self.succ.tolist()):
            if v >= 0:
                pred[v] = u
        out = []
        for h in range(self.size):
            if pred[h] < 0:
                chain = [h]
                while self.succ[chain[-1]] >= 0:
                    chain.append(int(self.succ[chain[-1]]))
                out.append(chain)
        return out

    def value(self, order: list[int], objective: str) -> float:
        """The agent's part of ``objective`` for the local task order ``order``: for csum its
        ready time plus the sum of its tasks' completions, for cmax its end."""
        t, total = self.ready, self.ready
        prev = -1
        for v in order:
            t += (self.initial[v] if prev < 0 else self.transfer[prev, v]) + self.duration[v]
            total += t
            prev = v
        return float(total if objective == Objective.CSUM else t)


def sequencing_problems(inst: Instance, method: str = "seq-exact") -> list[AgentProblem]:
    """The instance as independent single-agent sequencing problems, one per agent that has
    tasks (module docstring: every task needs one skill, every needed skill has one agent).

    Raises
    ------
    MatapInputError
        One line naming the first task or skill that breaks the form, and ``method``.
    """
    why = (f"{method} applies only to single-agent sequencing (every task needs one skill and "
           f"every skill with tasks has one agent)")
    nsk = inst.required.sum(axis=1)
    for t in range(inst.n_tasks):
        if nsk[t] != 1:
            names = ", ".join(inst.skills[s] for s in inst.task_skills[t])
            raise MatapInputError(f'instance: task "{inst.task_ids[t]}" needs {int(nsk[t])} '
                                  f"skills ({names}): {why}")
    out = []
    for s in range(inst.n_skills):
        tasks = np.flatnonzero(inst.required[:, s])
        if len(tasks) == 0:
            continue
        agents = inst.agents_of_skill[s]
        if len(agents) != 1:
            raise MatapInputError(f"instance: skill {inst.skills[s]} has {len(agents)} agents "
                                  f"for its {len(tasks)} tasks: {why}")
        a = int(agents[0])
        loc = {int(t): i for i, t in enumerate(tasks)}
        succ = np.array([loc[int(inst.succ[s, t])] if inst.succ[s, t] >= 0 else -1 for t in tasks])
        nt = int(inst.next_task[a])
        m = inst.agent_transfer(a)[np.ix_(tasks, tasks)].astype(float)
        out.append(AgentProblem(a, tasks, float(inst.ready[a]), inst.duration[tasks].astype(float),
                                m, inst.initial_transfer[a, tasks].astype(float), succ,
                                loc[nt] if nt >= 0 else -1))
    return out


def is_sequencing(inst: Instance) -> bool:
    """Whether :func:`sequencing_problems` accepts ``inst``."""
    try:
        sequencing_problems(inst)
    except MatapInputError:
        return False
    return True


def must_be_last(inst: Instance, objective: str) -> np.ndarray:
    """(T,) bool: the tasks of blocks that no plan can do before another task of their agent
    without being worse than a plan doing them last (empty unless :func:`is_sequencing`).

    A block B (a chain; not the agent's forced first one) qualifies when every transfer out of
    its last task t to another task of the agent exceeds V, the agent's part of ``objective``
    for its blocks in file order with B moved to the end: in a plan where B is not last, the
    task after t ends no earlier than that transfer, so the agent's part exceeds V. This is how
    a closing task is modelled (the TSPLIB imports' ``RET``: the transfers out of it are a
    constant above the file order's objective). Dispatching rules use it to keep such a block
    for the end (``greedy``).
    """
    objective = check_objective(objective)
    out = np.zeros(inst.n_tasks, dtype=bool)
    try:
        probs = sequencing_problems(inst)
    except MatapInputError:
        return out
    for p in probs:
        blocks = p.blocks()
        if len(blocks) < 2:
            continue
        blocks.sort(key=lambda c: c[0] != p.first)  # the forced first block stays first
        for b in blocks:
            if b[0] == p.first:
                continue
            others = [v for c in blocks if c is not b for v in c]
            ref = [v for c in blocks if c is not b for v in c] + b
            if p.transfer[b[-1], others].min() > p.value(ref, objective):
                out[p.tasks[b]] = True
    return out


def plan_of(inst: Instance, probs: list[AgentProblem], orders: list[list[int]]) -> Plan:
    """The plan doing ``orders[i]`` (local task numbers of ``probs[i]``) on each agent."""
    seqs: list[list[int]] = [[] for _ in range(inst.n_agents)]
    for p, order in zip(probs, orders, strict=True):
        seqs[p.agent] = [int(p.tasks[v]) for v in order]
    return Plan.from_lists(seqs)


# ------------------------------------------------------------------ blocks and segment data


class _Blocks:
    """The blocks of one agent problem with their internal data, and the extended transfer
    matrix over the nodes 0 (the agent's start), 1..m (tasks), m+1 (a sink reached at no
    cost). Element 0 is the fixed prefix (the start, plus the forced first block), element
    ``nb + 1`` the sink; elements 1..nb are the movable blocks."""

    def __init__(self, p: AgentProblem):
        m = p.size
        ext = np.zeros((m + 2, m + 2))
        ext[0, 1:m + 1] = p.initial
        ext[1:m + 1, 1:m + 1] = p.transfer
        self.ext = ext
        chains = p.blocks()
        fixed = [c for c in chains if c[0] == p.first]
        movable = [c for c in chains if c[0] != p.first]
        self.chains = movable
        nb = len(movable)
        self.nb = nb
        first = np.zeros(nb + 2, dtype=np.int64)
        last = np.zeros(nb + 2, dtype=np.int64)
        dur = np.zeros(nb + 2)
        lat = np.zeros(nb + 2)
        w = np.zeros(nb + 2)
        for e, c in enumerate(movable, start=1):
            first[e], last[e] = c[0] + 1, c[-1] + 1
            t, tot = 0.0, 0.0
            for k, v in enumerate(c):
                t += (0.0 if k == 0 else p.transfer[c[k - 1], v]) + p.duration[v]
                tot += t
            dur[e], lat[e], w[e] = t, tot, len(c)
        # element 0: the agent's start (ready), then the forced first block if any
        t, tot, prev, cnt = p.ready, 0.0, 0, 0
        self.prefix = fixed[0] if fixed else []
        for v in self.prefix:
            t += ext[prev, v + 1] + p.duration[v]
            tot += t
            prev, cnt = v + 1, cnt + 1
        first[0], last[0], dur[0], lat[0], w[0] = 0, prev, t, tot, cnt
        first[nb + 1] = last[nb + 1] = m + 1
        self.first, self.last, self.dur, self.lat, self.w = first, last, dur, lat, w

    def tasks(self, order: list[int]) -> list[int]:
        """Local task order of a block order (elements 1..nb)."""
        out = list(self.prefix)
        for e in order:
            out.extend(self.chains[e - 1])
        return out


class _Seq:
    """Segment data of a full element sequence (0, blocks..., sink) in O(1) per segment."""

    def __init__(self, bl: _Blocks, seq: np.ndarray):
        self.bl = bl
        self.seq = seq
        f, la = bl.first[seq], bl.last[seq]
        self.f, self.l = f, la
        du, w, lat = bl.dur[seq], bl.w[seq], bl.lat[seq]
        self.w = w
        link = bl.ext[la[:-1], f[1:]]
        start = np.zeros(len(seq))
        start[1:] = np.cumsum(du[:-1] + link)
        end = start + du
        self.start, self.end = start, end
        self.pw = np.r_[0.0, np.cumsum(w)]
        self.pws = np.r_[0.0, np.cumsum(w * start)]
        self.pl = np.r_[0.0, np.cumsum(lat)]
        # reversed order over the blocks 1..L-2: rstart[k] for the chain L-2, L-3, ..., 1
        L = len(seq)
        rstart = np.zeros(L)
        if L > 2:
            inner = np.arange(L - 2, 0, -1)  # L-2 .. 1
            rlink = bl.ext[la[inner[:-1]], f[inner[1:]]]
            rs = np.zeros(len(inner))
            rs[1:] = np.cumsum(du[inner[:-1]] + rlink)
            rstart[inner] = rs
        self.rstart = rstart
        self.rend = rstart + du
        self.prws = np.r_[0.0, np.cumsum(w * rstart)]

    def seg(self, a: np.ndarray, b: np.ndarray) -> tuple:
        """(D, C, W, first node, last node) of the segments [a..b] (arrays, a <= b)."""
        W = self.pw[b + 1] - self.pw[a]
        st = self.start[a]
        C = self.pws[b + 1] - self.pws[a] - st * W + self.pl[b + 1] - self.pl[a]
        return self.end[b] - st, C, W, self.f[a], self.l[b]

    def rev(self, a: np.ndarray, b: np.ndarray) -> tuple:
        """The same for the segments [a..b] reversed (blocks b, b-1, ..., a; 1 <= a <= b)."""
        W = self.pw[b + 1] - self.pw[a]
        st = self.rstart[b]
        C = self.prws[b + 1] - self.prws[a] - st * W + self.pl[b + 1] - self.pl[a]
        return self.rend[a] - st, C, W, self.f[b], self.l[a]


def _cat(ext: np.ndarray, x: tuple, y: tuple) -> tuple:
    d = ext[x[4], y[3]]
    return x[0] + d + y[0], x[1] + y[2] * (x[0] + d) + y[1], x[2] + y[2], x[3], y[4]


@cache
def _moves(nb: int) -> dict[str, tuple[np.ndarray, ...]]:
    """Index arrays of every move on nb blocks (positions 1..nb; the sink is nb + 1)."""
    P = np.arange(1, nb + 1)
    i, j = np.triu_indices(nb, 1)
    i, j = P[i], P[j]
    out = {"swap": (i, j), "2opt": (i, j)}
    for k in (1, 2, 3):
        fi, fj, bi, bj = [], [], [], []
        for s in range(1, nb - k + 2):
            for t in range(s + k, nb + 1):  # segment s..s+k-1 moved after t
                fi.append(s)
                fj.append(t)
            for t in range(1, s):  # moved before t
                bi.append(s)
                bj.append(t)
        out[f"or{k}f"] = (np.array(fi, dtype=np.int64), np.array(fj, dtype=np.int64))
        out[f"or{k}b"] = (np.array(bi, dtype=np.int64), np.array(bj, dtype=np.int64))
    return out


class _Search:
    """GILS-RVND over the blocks of one agent problem (module docstring)."""

    NEIGHBOURHOODS = ("swap", "2opt", "or1", "or2", "or3")

    def __init__(self, p: AgentProblem, objective: str, rng: np.random.Generator,
                 deadline: float):
        self.bl = _Blocks(p)
        self.csum = objective == Objective.CSUM
        self.rng = rng
        self.deadline = deadline
        self.moves = _moves(self.bl.nb)

    def cost(self, seq: np.ndarray) -> float:
        s = _Seq(self.bl, seq)
        L = len(seq)
        D, C, *_ = s.seg(np.array([0]), np.array([L - 1]))
        return float(C[0] if self.csum else D[0])

    def _best(self, s: _Seq, name: str) -> tuple[float, np.ndarray | None]:
        """Best move of neighbourhood ``name``: (its cost, the new sequence) or (inf, None)."""
        ext, L, seq = self.bl.ext, len(s.seq), s.seq
        end = L - 1
        cands = []
        if name == "swap":
            i, j = self.moves["swap"]
            if len(i) == 0:
                return np.inf, None
            adj = j == i + 1
            ia, ja = i[adj], j[adj]
            x = _cat(ext, _cat(ext, _cat(ext, s.seg(ia * 0, ia - 1), s.seg(ja, ja)), s.seg(ia, ia)),
                     s.seg(ja + 1, ja * 0 + end))
            cands.append((x, ia, ja))
            ib, jb = i[~adj], j[~adj]
            if len(ib):
                y = _cat(ext, s.seg(ib * 0, ib - 1), s.seg(jb, jb))
                y = _cat(ext, _cat(ext, y, s.seg(ib + 1, jb - 1)), s.seg(ib, ib))
                y = _cat(ext, y, s.seg(jb + 1, jb * 0 + end))
                cands.append((y, ib, jb))
        elif name == "2opt":
            i, j = self.moves["2opt"]
            if len(i) == 0:
                return np.inf, None
            x = _cat(ext, _cat(ext, s.seg(i * 0, i - 1), s.rev(i, j)), s.seg(j + 1, j * 0 + end))
            cands.append((x, i, j))
        else:
            k = int(name[2])
            i, j = self.moves[f"or{k}f"]
            if len(i):
                x = _cat(ext, _cat(ext, s.seg(i * 0, i - 1), s.seg(i + k, j)), s.seg(i, i + k - 1))
                x = _cat(ext, x, s.seg(j + 1, j * 0 + end))
                cands.append((x, i, j))
            i, j = self.moves[f"or{k}b"]
            if len(i):
                x = _cat(ext, _cat(ext, s.seg(j * 0, j - 1), s.seg(i, i + k - 1)), s.seg(j, i - 1))
                x = _cat(ext, x, s.seg(i + k, i * 0 + end))
                cands.append((x, -i, j))  # negative i: backward move
        best, arg = np.inf, None
        for x, i, j in cands:
            val = x[1] if self.csum else x[0]
            q = int(np.argmin(val))
            if val[q] < best:
                best, arg = float(val[q]), (int(i[q]), int(j[q]))
        if arg is None:
            return np.inf, None
        a, b = arg
        lst = seq.tolist()
        if name == "swap":
            lst[a], lst[b] = lst[b], lst[a]
        elif name == "2opt":
            lst[a:b + 1] = lst[a:b + 1][::-1]
        else:
            k = int(name[2])
            if a > 0:  # segment a..a+k-1 after b
                lst = lst[:a] + lst[a + k:b + 1] + lst[a:a + k] + lst[b + 1:]
            else:
                a = -a  # segment a..a+k-1 before b
                lst = lst[:b] + lst[a:a + k] + lst[b:a] + lst[a + k:]
        return best, np.asarray(lst, dtype=np.int64)

    def rvnd(self, seq: np.ndarray, val: float) -> tuple[np.ndarray, float]:
        todo = list(self.NEIGHBOURHOODS)
        s = _Seq(self.bl, seq)
        while todo and time.perf_counter() < self.deadline:
            name = todo[int(self.rng.integers(len(todo)))]
            new_val, new = self._best(s, name)
            if new is not None and new_val < val - _EPS * max(1.0, abs(val)):
                seq, val = new, new_val
                s = _Seq(self.bl, seq)
                todo = list(self.NEIGHBOURHOODS)
            else:
                todo.remove(name)
        return seq, val

    def construct(self) -> np.ndarray:
        """Randomised nearest neighbour from the prefix (candidate list of an alpha fraction)."""
        bl = self.bl
        alpha = float(self.rng.choice(np.arange(26) / 100.0))
        left = list(range(1, bl.nb + 1))
        seq = [0]
        while left:
            d = bl.ext[bl.last[seq[-1]], bl.first[left]]
            order = np.argsort(d, kind="stable")
            r = max(1, int(alpha * len(left)))
            pick = int(order[int(self.rng.integers(r))])
            seq.append(left.pop(pick))
        seq.append(bl.nb + 1)
        return np.asarray(seq, dtype=np.int64)

    def perturb(self, seq: np.ndarray) -> np.ndarray:
        """Double bridge: two non-overlapping segments of the blocks exchange places."""
        nb = self.bl.nb
        if nb < 2:
            return seq.copy()
        mx = max(1, nb // 10)
        l1 = int(self.rng.integers(1, mx + 1))
        l2 = int(self.rng.integers(1, mx + 1))
        l1, l2 = min(l1, nb - 1), min(l2, nb - min(l1, nb - 1))
        a = int(self.rng.integers(1, nb - l1 - l2 + 2))  # first segment a..a+l1-1
        b = int(self.rng.integers(a + l1, nb - l2 + 2))  # second b..b+l2-1
        lst = seq.tolist()
        new = lst[:a] + lst[b:b + l2] + lst[a + l1:b] + lst[a:a + l1] + lst[b + l2:]
        return np.asarray(new, dtype=np.int64)


def search(p: AgentProblem, objective: str, *, seed: int = 0, deadline: float = float("inf"),
           starts: int | None = 10, ils: int | None = None,
           initial: list[int] | None = None) -> tuple[list[int], dict]:
    """GILS-RVND on one agent problem: the best local task order found and counters.

    Stops after ``starts`` starts (None: only at ``deadline``) or at ``deadline``; ``initial``
    (a local task order respecting the blocks) is used as the first start instead of a
    construction.
    """
    check_objective(objective)
    rng = np.random.default_rng(seed)
    srch = _Search(p, objective, rng, deadline)
    bl = srch.bl
    if bl.nb == 0:
        return bl.tasks([]), {"starts": 0, "perturbations": 0}
    ils = min(100, bl.nb) if ils is None else ils
    best_seq, best = None, np.inf
    done_starts = perturbations = 0
    first_seq = None
    if initial is not None:
        head = {c[0]: e for e, c in enumerate(bl.chains, start=1)}
        first_seq = np.asarray([0] + [head[v] for v in initial if v in head] + [bl.nb + 1])
    while (starts is None or done_starts < starts) and time.perf_counter() < deadline:
        seq = first_seq if (done_starts == 0 and first_seq is not None) else srch.construct()
        seq, val = srch.rvnd(seq, srch.cost(seq))
        loc_seq, loc = seq, val
        fails = 0
        while fails < ils and time.perf_counter() < deadline:
            cand = srch.perturb(loc_seq)
            cand, cval = srch.rvnd(cand, srch.cost(cand))
            perturbations += 1
            if cval < loc - _EPS * max(1.0, abs(loc)):
                loc_seq, loc, fails = cand, cval, 0
            else:
                fails += 1
        done_starts += 1
        if loc < best:
            best_seq, best = loc_seq, loc
    if best_seq is None:  # the deadline came before the first start ended
        best_seq = first_seq if first_seq is not None else np.arange(bl.nb + 2)
    return bl.tasks(best_seq[1:-1].tolist()), {"starts": done_starts, "perturbations": perturbations}


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          starts: int = 10, ils: int | None = None) -> Result:
    """``seq-ls``: GILS-RVND (module docstring) on each agent of a single-agent sequencing
    instance.

    ``time_limit`` bounds the whole call (the agents share it in proportion to their task
    counts); without it each agent's search ends after ``starts`` starts (``ils`` perturbations
    without improvement each, default min(100, blocks)), so the plan depends on ``seed`` only.
    Status ``feasible``. Raises MatapInputError (one line) when the instance is not of the form.
    """
    objective = check_objective(objective)
    t0 = time.perf_counter()
    probs = sequencing_problems(inst, "seq-ls")
    if starts < 1:
        raise MatapInputError(f"starts: must be at least 1, got {starts}")
    if ils is not None and ils < 0:
        raise MatapInputError(f"ils: must be >= 0, got {ils}")
    orders, meta = [], {"starts": 0, "perturbations": 0}
    for k, p in enumerate(probs):
        if time_limit is None:
            deadline, n_starts = float("inf"), starts
        else:
            left = t0 + time_limit - time.perf_counter()
            share = sum(q.size for q in probs[k:]) or 1
            deadline, n_starts = time.perf_counter() + max(0.0, left) * p.size / share, None
        order, m = search(p, objective, seed=seed + k, deadline=deadline, starts=n_starts, ils=ils)
        orders.append(order)
        meta["starts"] += m["starts"]
        meta["perturbations"] += m["perturbations"]
    plan = plan_of(inst, probs, orders)
    value = evaluate(inst, plan).objective(objective)
    return Result("seq-ls", objective, plan, value, None, "feasible", time.perf_counter() - t0, meta)
