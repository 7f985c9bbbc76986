"""Value-keeping target sets (``matap train --keep-sets``): at each step of a teacher's
non-delay construction, every task after which the teacher's own order still reaches the
teacher's value.

A teacher plan replayed in its construction order ``order`` (the non-delay reading, agents by
the ``join`` rule) passes through states s_0, s_1, ...; at s_i the non-delay set N_i holds the
tasks a non-delay construction may take. For a task c of N_i, the *completion* of "``order``'s
first i tasks, then c" takes at every later step the task of the non-delay set that comes
first in ``order`` (``order`` as a priority list; c's own place is skipped). The keeping set
K_i is {c in N_i : completion value <= the teacher's value + ``tol``}. ``order[i]`` is always in
it (its completion is the teacher's plan), so K_i is never empty. On C_max the sets are small
(a list schedule's makespan moves with almost any change of order: mean size 1.8 against 7-9
tasks in N_i on the lookahead teacher's entries, model card "Session 16"). The imitation loss
then asks for the probability of K_i instead of the single task the teacher happened to take
(``imitation_loss`` ``keep``).

The completions are rule-like constructions (no network): one
batched env per chunk of (step, task) pairs, every row the same instance, so the sets of an
instance cost about n * (mean |N_i|) rows of n steps.

A completion can also beat the teacher:
:func:`improve_order` takes the best one as the new order and repeats (a steepest-descent over
one-task deviations with the order as its own completion rule), a cheap improvement of a
teacher plan that stays a non-delay order.
"""

from __future__ import annotations

import torch

from matap.instance import Instance
from matap.plan import Plan

from .env import BatchedEnv
from .rollout import nondelay_set


def replay_order(inst: Instance, order: list[int], objective: str
                 ) -> tuple[list[list[int]], float]:
    """Replay ``order`` (non-delay, ``join`` agents): the non-delay set of each step and the
    ``objective`` of the plan it builds. Raises ValueError where a task of ``order`` is not in
    its step's non-delay set."""
    env, sets = _replay(inst, order)
    return sets, float(env.objective(objective)[0])


def order_plan(inst: Instance, order: list[int]) -> Plan:
    """The plan ``order`` builds (non-delay, ``join`` agents; ValueError as
    :func:`replay_order`)."""
    return _replay(inst, order)[0].plans()[0]


def _replay(inst: Instance, order: list[int]) -> tuple[BatchedEnv, list[list[int]]]:
    env = BatchedEnv([inst], safe=True)
    sets = []
    for i, t in enumerate(order):
        nd = nondelay_set(env, env.valid_tasks())[0]
        if not bool(nd[t]):
            raise ValueError(f"order: task {t} at step {i} is not in the non-delay set")
        sets.append(nd.nonzero().flatten().tolist())
        tt = torch.tensor([t])
        env.step(tt, env.join_agents(tt))
    if not bool(env.done.all()):
        raise ValueError(f"order: {len(order)} tasks, the instance has {inst.n_tasks}")
    return env, sets


def completions(inst: Instance, order: list[int], pairs: list[tuple[int, int]],
                objective: str, *, orders: bool = False, by: list[int] | None = None):
    """(len(pairs),) float64: the value of the completion (module docstring) of each
    (step i, task c) of ``pairs``; c must be in step i's non-delay set along ``order``.
    ``orders``: also return each completion's construction order (a list per pair). ``by``:
    the priority list that completes (every task, best first; default ``order`` itself), the
    prefix before step i being ``order``'s either way."""
    n = len(order)
    lst = order if by is None else by
    pos = torch.full((inst.n_tasks,), float(n), dtype=torch.float64)
    pos[torch.as_tensor(lst)] = torch.arange(len(lst), dtype=torch.float64)
    R = len(pairs)
    env = BatchedEnv([inst], repeat=R, safe=True)
    at = torch.as_tensor([i for i, _ in pairs])
    dev_task = torch.as_tensor([c for _, c in pairs])
    ordt = torch.as_tensor(order)
    for k in range(n):
        nd = nondelay_set(env, env.valid_tasks())
        first = pos[None, :].expand(R, -1).masked_fill(~nd, torch.inf).argmin(dim=1)
        t = torch.where(at > k, ordt[k], torch.where(at == k, dev_task, first))
        if not bool(nd[env.rows, t].all()):
            raise ValueError(f"pairs: a task that is not in the non-delay set at step {k}")
        env.step(t, env.join_agents(t))
    if orders:
        return env.objective(objective), [[t for t, _ in env.actions(b)] for b in range(R)]
    return env.objective(objective)


def one_task_deviations(inst: Instance, order: list[int], objective: str, *,
                        max_rows: int = 512, with_orders: bool = False,
                        by: list[int] | None = None
                        ) -> tuple[float, list[tuple[int, int]], torch.Tensor, list[list[int]]]:
    """Every one-task deviation from ``order`` and its completion: ``order``'s value, the
    (step, task) pairs (every other task of each step's non-delay set), their completion
    values and (``with_orders``, else []) completion orders; ``max_rows`` completions run at
    a time. ``by``: complete by this priority list instead of ``order`` (:func:`completions`);
    then the pairs also hold ``order``'s own task at every step with two or more candidates,
    whose completion by ``by`` is not ``order``'s value."""
    sets, value = replay_order(inst, order, objective)
    pairs = [(i, c) for i, nd in enumerate(sets) for c in nd
             if c != order[i] or (by is not None and len(nd) > 1)]
    vals, orders = [torch.zeros(0, dtype=torch.float64)], []
    for j in range(0, len(pairs), max_rows):
        chunk = pairs[j : j + max_rows]
        if with_orders:
            v, o = completions(inst, order, chunk, objective, orders=True, by=by)
            orders += o
        else:
            v = completions(inst, order, chunk, objective, by=by)
        vals.append(v)
    return value, pairs, torch.cat(vals), orders


def keep_sets(inst: Instance, order: list[int], objective: str, *, tol: float = 1e-6,
              max_rows: int = 512) -> tuple[list[list[int]], float]:
    """The keeping set of every step of ``order`` (module docstring) and the teacher's value
    (of ``order`` replayed). Deterministic."""
    value, pairs, v, _ = one_task_deviations(inst, order, objective, max_rows=max_rows)
    keep = [[t] for t in order]
    for (i, c), x in zip(pairs, v.tolist(), strict=True):
        if x <= value + tol:
            keep[i].append(c)
    return [sorted(k) for k in keep], value


def improve_order(inst: Instance, order: list[int], objective: str, *, passes: int = 4,
                  max_rows: int = 512) -> tuple[list[int], float, int]:
    """Steepest descent over one-task deviations (module docstring): at most ``passes``
    times, the best completion of every (step, task) of the current order replaces it where
    it is strictly better. Returns (order, its value, the passes that improved); the order
    is a non-delay order never worse than the given one. Deterministic."""
    value, improved = replay_order(inst, order, objective)[1], 0
    while improved < passes:
        _, pairs, v, orders = one_task_deviations(inst, order, objective, max_rows=max_rows,
                                                  with_orders=True)
        if not pairs or float(v.min()) >= value - 1e-9:
            break
        r = int(v.argmin())
        value, order = float(v[r]), orders[r]
        improved += 1
    return order, value, improved
