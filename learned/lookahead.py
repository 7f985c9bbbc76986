"""One-step lookahead on the policy's own construction (a rollout improvement, Bertsekas'
"rollout algorithm"): the teacher ``rollout-nd`` of ``matap train``.

Start from the greedy non-delay plan of a network. For every step i of the current plan and
every other task c of that step's non-delay set, the network completes the prefix "the plan's
first i tasks, then c" greedily (:func:`matap.learned.rollout.construct` ``forced``). The best
completion that beats the current plan becomes the current plan, and the search goes again
from it, up to ``passes`` times or until no deviation improves. So the result is never worse
than the greedy plan, it is a plan the non-delay construction can replay in its own order, and
it differs from the greedy plan at a few steps only: targets close to what the network does,
with the decisions that matter changed.

Each row of a pass keeps the random ids of the unforced construction (every row is the same
instance with sample index 0), so forcing a row along the current plan rebuilds the current
plan exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from matap.instance import Instance

from .env import BatchedEnv
from .model import MASKED, PolicyNet
from .rollout import construct


@dataclass
class Improved:
    """The result of :func:`improve`: the best plan's task order (its construction order),
    its value, the greedy plan's value, the passes that improved, the completions run and the
    steps of the order where the network's greedy choice is another task (:func:`deviations`)."""

    order: list[int]
    value: float
    greedy_value: float
    improved: int
    rollouts: int
    env: BatchedEnv  # a finished env of one row holding the best plan (``env.plans()[0]``)
    focus: list[int]


def _traced(model: PolicyNet, inst: Instance, seed: int,
            order: list[int] | None = None) -> tuple[BatchedEnv, list]:
    """The greedy construction (forced along ``order`` when given) and its task logits, step by
    step (``construct``'s ``trace``)."""
    trace: list = []
    forced = None if order is None else torch.tensor([order], dtype=torch.long)
    env = construct(model, [inst], nondelay=True, seed=seed, forced=forced, trace=trace)
    return env, trace


def _alternatives(order: list[int], trace: list, width: int) -> list[tuple[int, int]]:
    """At each step of ``order`` (traced: :func:`_traced`), the ``width`` tasks of the
    non-delay set that the network ranks highest after the one ``order`` takes (``width`` 0:
    all of them), as (step, task)."""
    cand = []
    for i, tl in enumerate(trace):
        row = tl[0].clone()
        row[order[i]] = -torch.inf
        idx = (torch.isfinite(row) & (row > MASKED / 2)).nonzero().flatten()
        idx = idx[row[idx].argsort(descending=True)]
        if width:
            idx = idx[:width]
        cand += [(i, int(c)) for c in idx.tolist()]
    return cand


def _focus(order: list[int], trace: list) -> list[int]:
    return [i for i, tl in enumerate(trace) if int(tl[0].argmax()) != order[i]]


def improve(model: PolicyNet, inst: Instance, objective: str, *, passes: int = 3,
            width: int = 2, max_rows: int = 256, seed: int = 0) -> Improved:
    """The lookahead improvement of ``model``'s greedy non-delay plan on ``inst`` (module
    docstring): at most ``passes`` passes, each one batch of completions (``max_rows`` rows
    at a time), trying at each step the ``width`` tasks the network ranks next (0: every task
    of the non-delay set). Deterministic for a given (model, instance, seed)."""
    model.eval()
    env, trace = _traced(model, inst, seed)
    order = [int(t) for t, _ in env.actions(0)]
    value = float(env.objective(objective)[0])
    greedy_value, improved, rollouts = value, 0, 0
    for _ in range(passes):
        cand = _alternatives(order, trace, width)
        best = None
        for j in range(0, len(cand), max_rows):
            chunk = cand[j : j + max_rows]
            L = max(i for i, _ in chunk) + 1
            forced = torch.full((len(chunk), L), -1, dtype=torch.long)
            for r, (i, c) in enumerate(chunk):
                forced[r, :i] = torch.tensor(order[:i], dtype=torch.long)
                forced[r, i] = c
            e = construct(model, [inst] * len(chunk), nondelay=True, seed=seed, forced=forced)
            rollouts += len(chunk)
            v = e.objective(objective)
            r = int(v.argmin())
            if best is None or float(v[r]) < best[0]:
                best = (float(v[r]), e, r)
        if best is None or best[0] >= value - 1e-9:
            break
        value, e, r = best
        order = [int(t) for t, _ in e.actions(r)]
        improved += 1
        env, trace = _traced(model, inst, seed, order)
    return Improved(order, value, greedy_value, improved, rollouts, env, _focus(order, trace))


def deviations(model: PolicyNet, inst: Instance, order: list[int], seed: int = 0) -> list[int]:
    """The steps of the construction forced along ``order`` at which ``model``'s greedy
    non-delay choice is not ``order``'s task."""
    return _focus(order, _traced(model, inst, seed, order)[1])
