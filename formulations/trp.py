"""``seq-exact``: an exact method for single-agent sequencing instances (traveling repairman /
minimum latency for ``csum``, shortest Hamiltonian path for ``cmax``), by bounded dynamic
programming over the position-indexed formulation.

Applies where :func:`matap.heuristics.sequence.sequencing_problems` does (every task needs one
skill, every skill with tasks has one agent; e.g. the TSPLIB imports); elsewhere one line
(MatapInputError) says why. Each agent's problem is solved on its own (C_sum adds up, C_max is
the largest agent end, so per-agent optima are optimal for both).

The model (one agent, tasks 1..n, its start 0): a plan is a path 0 -> v_1 -> ... -> v_n; the arc
into position k costs c_uv = delta_uv + delta_v (c_0v = the initial transfer + delta_v) and, for
csum, delays the n - k + 1 tasks from position k on, so

    C_sum = (n + 1) ready + sum_k (n - k + 1) c_{v_(k-1) v_k},   C_max = ready + sum_k c_{v_(k-1) v_k}

(the position-indexed, "time-dependent TSP" formulation of Picard and Queyranne 1978: binary
x_uvk = u at position k-1 and v at k, every task at exactly one position, flow conservation
between consecutive positions). Precedence links fix a task's successor (the other arcs out of
u and into v are removed), an agent's ``next`` its first task.

Lower bound (Lagrangian relaxation of "every task exactly once"): with multipliers lambda_v,
the cheapest *walk* of n positions from 0 that never goes u -> v -> u (2-cycle elimination),
arc costs w_k c_uv - lambda_v, plus sum lambda_v, is a lower bound; it is computed backwards
in O(n^3) (best and second-best successor per position and task) and the multipliers are
improved by subgradient steps (Polyak's step towards the incumbent). The Lagrangian dual is
the linear relaxation of the position-indexed formulation over walks without 2-cycles (the
relaxation of Abeledo et al. 2013 before cuts); subgradient steps approach it from below, and
every step's value is a valid bound (burma14 with RET: 20,126, optimum 20,315).

Exact search (Held and Karp's dynamic programme with position weights): states (set S of
tasks done, last task j) layer by layer; since the weights depend on |S| only, a state's cost
is one number and only the cheapest path to each state is kept. A state is dropped when its
cost plus the walk bound from (|S|, j) plus the multipliers of the tasks not in S reaches the
incumbent (from ``seq-ls``). If no state survives to the last layer the incumbent is optimal;
otherwise the best full path is. The search gives up (status ``feasible``, the walk bound as
``bound``) when the time limit is spent or a layer exceeds ``max_states``; more than 62 tasks on
one agent are beyond its 64-bit sets (then only the bound is computed).
"""

from __future__ import annotations

import time

import numpy as np

from matap.enums import Objective
from matap.errors import MatapInputError
from matap.heuristics.sequence import AgentProblem, plan_of, search, sequencing_problems
from matap.instance import Instance
from matap.mdp import check_objective
from matap.plan import evaluate
from matap.result import Result

MAX_TASKS = 62
#: candidate entries (states x tasks) expanded at once
_CHUNK = 4_000_000


def arc_costs(p: AgentProblem) -> np.ndarray:
    """(n+1, n+1) c_uv over the nodes 0 (start) and 1..n (tasks); inf where no plan uses the
    arc (u = v, into the start, against a precedence link or the agent's ``next``)."""
    n = p.size
    c = np.full((n + 1, n + 1), np.inf)
    c[0, 1:] = p.initial + p.duration
    c[1:, 1:] = p.transfer + p.duration[None, :]
    np.fill_diagonal(c, np.inf)
    c[:, 0] = np.inf
    for u, v in enumerate(p.succ.tolist()):
        if v >= 0:
            keep = c[u + 1, v + 1]
            c[u + 1, :] = np.inf
            c[:, v + 1] = np.inf
            c[u + 1, v + 1] = keep
    if p.first >= 0:
        keep = c[0, p.first + 1]
        c[0, :] = np.inf
        c[:, p.first + 1] = np.inf
        c[0, p.first + 1] = keep
    return c


def weights(n: int, objective: str) -> np.ndarray:
    """w[k] for the arc into position k = 1..n (w[0] unused)."""
    if objective == Objective.CSUM:
        return np.r_[0.0, np.arange(n, 0, -1, dtype=float)]
    return np.r_[0.0, np.ones(n)]


def constant(p: AgentProblem, objective: str) -> float:
    """The part of the agent's objective that no order changes (its ready time)."""
    return p.ready * (p.size + 1 if objective == Objective.CSUM else 1)


def walk_tables(c: np.ndarray, w: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, ...]:
    """Backward tables of the 2-cycle-free walks: ``h1[k, j]`` the cheapest completion from j
    at position k (positions k+1..n, arc into position q costing w[q] c - lambda), ``s1`` its
    successor, ``h2``/``s2`` the cheapest with another successor."""
    n = c.shape[0] - 1
    ar = np.arange(n + 1)
    h1 = np.zeros((n + 1, n + 1))
    h2 = np.zeros((n + 1, n + 1))
    s1 = np.full((n + 1, n + 1), -1)
    s2 = np.full((n + 1, n + 1), -1)
    for k in range(n - 1, -1, -1):
        # value of j -> l with l continuing at position k+1 without going back to j
        cont = np.where(s1[k + 1][None, :] == ar[:, None], h2[k + 1][None, :], h1[k + 1][None, :])
        M = w[k + 1] * c + cont - lam[None, :]  # +inf where the arc or the rest is impossible
        o = np.argpartition(M, 1, axis=1)[:, :2]
        v = M[ar[:, None], o]
        sw = v[:, 1] < v[:, 0]
        o[sw] = o[sw][:, ::-1]
        v[sw] = v[sw][:, ::-1]
        h1[k], s1[k], h2[k], s2[k] = v[:, 0], o[:, 0], v[:, 1], o[:, 1]
    return h1, s1, h2, s2


def _visits(tables: tuple[np.ndarray, ...], n: int) -> np.ndarray:
    h1, s1, h2, s2 = tables
    j, prev, cnt = 0, -1, np.zeros(n + 1)
    for k in range(n):
        nxt = int(s1[k, j]) if s1[k, j] != prev else int(s2[k, j])
        cnt[nxt] += 1
        prev, j = j, nxt
    return cnt


def walk_bound(c: np.ndarray, w: np.ndarray, ub: float, *, deadline: float = float("inf"),
               iterations: int = 1500) -> tuple[float, np.ndarray]:
    """The best Lagrangian walk bound found (without the constant) and its multipliers
    (lambda[0] = 0): subgradient steps (UB - value) / |g|^2 g, the step factor halved after 20
    steps without a better bound."""
    n = c.shape[0] - 1
    lam = np.zeros(n + 1)
    best, best_lam = -np.inf, lam.copy()
    step, since = 1.0, 0
    for _ in range(iterations):
        tab = walk_tables(c, w, lam)
        val = float(tab[0][0, 0] + lam[1:].sum())
        if not np.isfinite(val):
            break
        if val > best + 1e-12 * max(1.0, abs(val)):
            best, best_lam, since = val, lam.copy(), 0
        else:
            since += 1
            if since >= 20:
                step, since = step / 2, 0
        g = 1.0 - _visits(tab, n)[1:]
        if not g.any() or step < 1e-4 or time.perf_counter() > deadline:
            break
        gap = ub - val if np.isfinite(ub) else abs(val) * 0.1 + 1.0
        lam[1:] += step * max(gap, 1e-9) / float(g @ g) * g
    return best, best_lam


def bounded_dp(c: np.ndarray, w: np.ndarray, ub: float, lam: np.ndarray, *,
               deadline: float = float("inf"), max_states: int = 3_000_000
               ) -> tuple[str, list[int] | None, int]:
    """Held-Karp over (set, last) with the walk bound as completion bound, looking for a path
    cheaper than ``ub``. Returns (``"done"``, the best path (nodes 1..n) or None when none is
    cheaper than ``ub``, states kept) or (``"stopped"``, None, states) at the deadline or when
    a layer holds more than ``max_states`` states (or its expansion 4 ``max_states``)."""
    n = c.shape[0] - 1
    h1 = walk_tables(c, w, lam)[0]
    lamc = lam.copy()
    lamc[0] = 0.0
    ltot = float(lamc.sum())
    tol = 1e-9 * max(1.0, abs(ub))
    bits = np.left_shift(np.int64(1), np.arange(n + 1, dtype=np.int64))
    bits[0] = 0
    masks = np.zeros(1, np.int64)
    last = np.zeros(1, np.int64)
    cost = np.zeros(1)
    lsum = np.zeros(1)
    parents: list[tuple[np.ndarray, np.ndarray]] = []
    kept = 0
    for k in range(1, n + 1):
        if time.perf_counter() > deadline:
            return "stopped", None, kept
        step = max(1, _CHUNK // (n + 1))
        parts, found = [], 0
        for a in range(0, len(masks), step):
            sl = slice(a, a + step)
            cc = cost[sl, None] + w[k] * c[last[sl]]
            free = (masks[sl, None] & bits[None, :]) == 0
            free[:, 0] = False
            nl = lsum[sl, None] + lamc[None, :]
            lb = cc + h1[k][None, :] + (ltot - nl)
            si, lj = np.nonzero(free & (lb < ub - tol))
            parts.append((si + a, lj, cc[si, lj], nl[si, lj]))
            found += len(si)
            if found > 4 * max_states or time.perf_counter() > deadline:
                return "stopped", None, kept
        si = np.concatenate([q[0] for q in parts])
        lj = np.concatenate([q[1] for q in parts])
        if len(si) == 0:
            return "done", None, kept
        ncost = np.concatenate([q[2] for q in parts])
        nls = np.concatenate([q[3] for q in parts])
        nm = masks[si] | bits[lj]
        key = nm * (n + 1) + lj
        order = np.lexsort((ncost, key))
        key, si, lj, ncost, nls, nm = (x[order] for x in (key, si, lj, ncost, nls, nm))
        first = np.r_[True, key[1:] != key[:-1]]
        masks, last, cost, lsum = nm[first], lj[first], ncost[first], nls[first]
        parents.append((si[first], last))
        kept += len(masks)
        if len(masks) > max_states:
            return "stopped", None, kept
    b = int(np.argmin(cost))
    path = []
    for k in range(n - 1, -1, -1):
        par, node = parents[k]
        path.append(int(node[b]))
        b = int(par[b])
    return "done", path[::-1], kept


def _path_cost(c: np.ndarray, w: np.ndarray, path: list[int]) -> float:
    prev, tot = 0, 0.0
    for k, v in enumerate(path, start=1):
        tot += w[k] * c[prev, v]
        prev = v
    return tot


def solve_agent(p: AgentProblem, objective: str, *, deadline: float, seed: int = 0,
                ls_deadline: float | None = None, max_states: int = 3_000_000
                ) -> tuple[list[int], float, bool, dict]:
    """One agent: (local task order, proven lower bound of the agent's objective, proven
    optimal, counters). The incumbent comes from ``seq-ls`` (until ``ls_deadline``, or 2
    starts without one)."""
    n = p.size
    if n == 0:
        v = constant(p, objective)
        return [], v, True, {}
    order, _ = search(p, objective, seed=seed, starts=3,
                      deadline=deadline if ls_deadline is None else ls_deadline)
    c = arc_costs(p)
    w = weights(n, objective)
    k0 = constant(p, objective)
    path = [v + 1 for v in order]
    ub = _path_cost(c, w, path)
    meta: dict = {"ls": float(ub + k0)}
    lb, lam = walk_bound(c, w, ub, deadline=deadline)
    meta["walk_bound"] = float(lb + k0)
    if lb >= ub - 1e-9 * max(1.0, abs(ub)):
        return order, ub + k0, True, meta
    if n > MAX_TASKS:
        meta["dp"] = f"not run: {n} tasks > {MAX_TASKS}"
        return order, lb + k0, False, meta
    status, best, kept = bounded_dp(c, w, ub, lam, deadline=deadline, max_states=max_states)
    meta["dp_states"] = kept
    meta["dp"] = status
    if status != "done":
        return order, lb + k0, False, meta
    if best is not None and _path_cost(c, w, best) < ub:
        order = [v - 1 for v in best]
        ub = _path_cost(c, w, best)
    return order, ub + k0, True, meta


def solve(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
          max_states: int = 3_000_000) -> Result:
    """``seq-exact`` (module docstring): proven optimal plans of single-agent sequencing
    instances.

    ``time_limit`` covers the whole call (the ``seq-ls`` incumbent: 3 starts, at most a fifth
    of it; the agents share it in proportion to their task counts); without it the search runs to its end
    (or to ``max_states``). Status ``optimal`` when every agent is proven, else ``feasible``
    with the sum (csum) or maximum (cmax) of the agents' bounds. Raises MatapInputError (one
    line naming why) when the instance is not of the form.
    """
    objective = check_objective(objective)
    t0 = time.perf_counter()
    probs = sequencing_problems(inst, "seq-exact")
    if max_states < 1:
        raise MatapInputError(f"max_states: must be at least 1, got {max_states}")
    orders, lbs, proven, metas = [], [], True, []
    for k, p in enumerate(probs):
        if time_limit is None:
            deadline, ls_deadline = float("inf"), None
        else:
            now = time.perf_counter()
            share = sum(q.size for q in probs[k:]) or 1
            left = max(0.0, t0 + time_limit - now) * p.size / share
            deadline, ls_deadline = now + left, now + left / 5
        order, lb, ok, meta = solve_agent(p, objective, deadline=deadline, seed=seed + k,
                                          ls_deadline=ls_deadline, max_states=max_states)
        orders.append(order)
        lbs.append(lb)
        metas.append(meta)
        proven = proven and ok
    plan = plan_of(inst, probs, orders)
    value = evaluate(inst, plan).objective(objective)
    idle = [float(inst.ready[a]) for a in range(inst.n_agents) if a not in {p.agent for p in probs}]
    if objective == Objective.CSUM:
        bound = sum(lbs) + sum(idle)
    else:
        bound = max(lbs + idle) if (lbs or idle) else 0.0
    if proven:
        bound = value
    status = "optimal" if proven else "feasible"
    meta = metas[0] if len(metas) == 1 else {"agents": metas}
    return Result("seq-exact", objective, plan, value, bound, status, time.perf_counter() - t0, meta)
