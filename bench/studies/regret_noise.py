"""How much of a candidate's regret belongs to the completion list (a study, session 27).

Usage::

    python -m matap.bench.studies.regret_noise [--checkpoint CKPT] [--n 24] [--lists 5]
        [--temperature 0.3] [--seed0 4500000] [--tickets 40] [--agents DR=8,HW=8,WR=3,WS=2]
        [--out FILE.json]

The ``regret-nd`` teacher (``matap train --teacher regret-nd``) values each candidate c of
each branching step i of the policy's greedy non-delay plan by one completion: "the plan's
first i tasks, then c, then the tasks in the greedy order's priority" (:mod:`matap.learned.keep`).
This study values every such candidate again along ``--lists`` - 1 other policy-like lists,
the orders of the policy's own non-delay samples at ``--temperature`` (keys 1, 2, ...: the
lists ``--regret-lists`` of ``matap train`` uses), on ``--n`` instances of the data-center
generator with seeds ``--seed0 + i`` (the default 4,500,000 is used by no training or
evaluation set). A candidate's regret under a list is its completion value minus the step's
best under that list (time units). Printed per range of steps (and overall):

* ``cands``: candidates per branching step;
* ``agree`` / ``chance``: how often a best candidate of the greedy list is also a best one of
  a sampled list, and the rate a uniformly random candidate would have;
* ``r(s,s')``: the mean correlation of two sampled lists' regret vectors at a step (1: the
  regret is the candidate's, whatever the list; 0: the list's alone);
* ``r(g,mean)``: the greedy list's regrets against the mean of the sampled lists';
* ``own``: the regret (greedy list) of the task the policy took, ``random``: of a uniformly
  random candidate, ``by others``: of the best candidate by the sampled lists' mean regret;
  ``own best``: how often the policy's task is a best candidate of the greedy list.

Deterministic: the figures are a function of the arguments alone.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

RANGES = ((0, 10), (10, 30), (30, 60), (60, 10**9))


def step_matrices(checkpoint: str | None, n: int, lists: int, temperature: float, seed0: int,
                  tickets: int, agents: dict) -> list[tuple[int, int, np.ndarray, int]]:
    """(seed, step, (lists, candidates) completion values, index of the policy's task) for
    every branching step of the policy's greedy plan on each instance; row 0 of a matrix is the
    greedy order's completions."""
    import torch

    from matap.datacenter import generate
    from matap.learned.inference import default_checkpoint
    from matap.learned.keep import one_task_deviations
    from matap.learned.rollout import construct
    from matap.learned.train import completion_lists, load_model

    model = load_model(checkpoint or default_checkpoint("cmax", nondelay=True))[0]
    out = []
    with torch.no_grad():
        for s in range(seed0, seed0 + n):
            inst = generate(tickets, agents=dict(agents), seed=s)
            env = construct(model, [inst], nondelay=True)
            order = [t for t, _ in env.actions(0)]
            orders = completion_lists(model, inst, order, lists, temperature)
            vals = []
            for q in orders:  # by=q: the own task of every branching step is valued too
                _, pairs, v, _ = one_task_deviations(inst, order, "cmax", by=q)
                vals.append(dict(zip(map(tuple, pairs), v.tolist(), strict=True)))
            for i in sorted({i for i, _ in vals[0]}):
                cands = sorted(c for j, c in vals[0] if j == i)
                M = np.array([[d[(i, c)] for c in cands] for d in vals])
                out.append((s, i, M, cands.index(order[i])))
    return out


def summarise(rows: list[tuple[int, int, np.ndarray, int]]) -> list[dict]:
    """The figures of the module docstring per range of steps, then overall."""
    res = []
    for lo, hi in (*RANGES, (0, 10**9)):
        acc: dict[str, list] = {k: [] for k in ("cands", "agree", "chance", "r_ss", "r_gm",
                                                 "own", "random", "others", "own_best")}
        for _, i, M, own in rows:
            if not lo <= i < hi:
                continue
            R = M - M.min(axis=1, keepdims=True)
            best0 = R[0] < 1e-6
            acc["cands"].append(M.shape[1])
            for k in range(1, len(R)):
                bk = R[k] < 1e-6
                acc["agree"].append(bool((best0 & bk).any()))
                acc["chance"].append(bk.mean())
            if len(R) > 2 and R[1].std() > 0 and R[2].std() > 0:
                acc["r_ss"].append(np.corrcoef(R[1], R[2])[0, 1])
            if len(R) > 1:
                m = R[1:].mean(axis=0)
                if R[0].std() > 0 and m.std() > 0:
                    acc["r_gm"].append(np.corrcoef(R[0], m)[0, 1])
                acc["others"].append(R[0, int(np.argmin(m))])
            acc["own"].append(R[0, own])
            acc["random"].append(R[0].mean())
            acc["own_best"].append(bool(best0[own]))
        res.append({"steps": f"{lo}-" + ("" if hi >= 10**9 else str(hi - 1)),
                    "n": len(acc["cands"]),
                    **{k: float(np.mean(v)) if v else float("nan") for k, v in acc.items()}})
    return res


def main(argv: list[str] | None = None) -> int:
    from matap.commands._dcflags import parse_agents
    from matap.errors import MatapInputError

    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.regret_noise",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", default=None, help="cmax policy (default: the shipped one)")
    ap.add_argument("--n", type=int, default=24, help="instances")
    ap.add_argument("--lists", type=int, default=5, help="the greedy order and lists-1 samples")
    ap.add_argument("--temperature", type=float, default=0.3)
    ap.add_argument("--seed0", type=int, default=4_500_000)
    ap.add_argument("--tickets", type=int, default=40)
    ap.add_argument("--agents", default="DR=8,HW=8,WR=3,WS=2")
    ap.add_argument("--out", default=None, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    if args.n < 1:
        raise MatapInputError(f"--n: must be >= 1, got {args.n}")
    if args.lists < 3:
        raise MatapInputError(f"--lists: must be >= 3 (two sampled lists), got {args.lists}")
    if not args.temperature > 0:
        raise MatapInputError(f"--temperature: must be > 0, got {args.temperature}")
    rows = step_matrices(args.checkpoint, args.n, args.lists, args.temperature, args.seed0,
                         args.tickets, parse_agents(args.agents))
    res = summarise(rows)
    cols = ("steps", "n", "cands", "agree", "chance", "r_ss", "r_gm", "own", "random",
            "others", "own_best")
    head = ("steps", "branching steps", "cands", "agree", "chance", "r(s,s')", "r(g,mean)",
            "own", "random", "by others", "own best")
    print("| " + " | ".join(head) + " |")
    print("|" + " --- |" * len(head))
    for r in res:
        print("| " + " | ".join(str(r[c]) if c in ("steps", "n") else f"{r[c]:.2f}"
                                for c in cols) + " |")
    if args.out:
        from pathlib import Path

        from matap.jsonio import atomic_write

        atomic_write(Path(args.out), json.dumps({"args": vars(args), "ranges": res},
                                                indent=1).encode())
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    raise SystemExit(run_study(main, "regret_noise"))
