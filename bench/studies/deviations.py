"""What one different choice does to a plan: every one-task deviation from a non-delay order
and the value of its completion (a study; prints a table, or ``--json``).

For each instance (40 tickets on 8/8/3/2, fresh seeds 5,000,000 + ``--offset`` + i:
``eval_policy``'s sets) and each base order, the shipped policy's greedy order (``policy``) and
the non-delay order of the paper's rule (``rule``: ``lpt-nd`` for C_max, ``spt-nd`` for
C_sum), every step's other non-delay candidates are taken in turn and the plan is completed with
the base order as its priority list (:func:`matap.learned.keep.one_task_deviations`, what the
keeping sets, ``improve_order`` and the ``regret-nd`` teacher read). The change of each
completion against the base plan, in percent, is summarised over all deviations of all
instances: the share that improve / tie / worsen, quantiles, the mean, and per instance the
best one.

Why (model card, "Session 20"): rollouts (``pilot``, ``policy-pilot``, the lookahead teacher)
gain 2-4 points on C_max by choosing among such deviations, and a greedy policy trained on the
very same completion values (``matap train --teacher regret-nd``) gains nothing. If a
deviation's effect on the makespan is about as likely to be good as bad, with a median of 0,
then what the rollouts collect is the best of many draws of that spread, which no rule read
off the step can predict; where the deviations mostly lose (a structured objective), a greedy
choice can be learned.

Usage: ``python -m matap.bench.studies.deviations [--n 32] [--offset 2600000]
[--objectives cmax,csum] [--bases policy,rule] [--threads 1] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

AGENTS = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
EVAL0 = 5_000_000  # eval_policy's sets
BASES = ("policy", "rule")
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def rule_order(inst, objective: str) -> list[int]:
    """The non-delay order of the paper's rule for ``objective`` (``lpt-nd`` / ``spt-nd``)."""
    from matap.heuristics.rules import decode_nondelay, priority_order
    from matap.mdp import State

    st = State(inst, safe=True)
    decode_nondelay(st, priority_order(inst, "lpt" if objective == "cmax" else "spt")[0])
    return [t for t, _ in st.actions]


def summarise(changes: list[np.ndarray], tol: float = 1e-7) -> dict:
    """The statistics of the module docstring over per-instance arrays of changes (%)."""
    allc = np.concatenate(changes)
    return {"instances": len(changes), "deviations": int(allc.size),
            "improve": float((allc < -tol).mean()), "tie": float((np.abs(allc) <= tol).mean()),
            "worsen": float((allc > tol).mean()), "mean": float(allc.mean()),
            "quantiles": {str(q): float(x) for q, x in zip(QUANTILES, np.quantile(allc, QUANTILES),
                                                          strict=True)},
            "best_mean": float(np.mean([c.min() for c in changes if c.size]))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=32, help="instances (default 32)")
    ap.add_argument("--offset", type=int, default=2_600_000,
                    help="seeds 5,000,000 + OFFSET + i (default 2,600,000)")
    ap.add_argument("--objectives", default="cmax,csum", help="default cmax,csum")
    ap.add_argument("--bases", default="policy,rule", help="default policy,rule")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    objectives = [o for o in a.objectives.split(",") if o]
    bases = [b for b in a.bases.split(",") if b]
    if a.n < 1 or a.offset < 0 or not objectives or not bases \
            or any(o not in ("cmax", "csum") for o in objectives) \
            or any(b not in BASES for b in bases):
        ap.error("--n >= 1, --offset >= 0, --objectives from cmax,csum, --bases from "
                 "policy,rule")
    import torch

    from matap.datacenter import generate
    from matap.learned.inference import solve_many
    from matap.learned.keep import one_task_deviations

    torch.set_num_threads(a.threads)
    insts = [generate(40, agents=dict(AGENTS), seed=EVAL0 + a.offset + i) for i in range(a.n)]
    res: dict = {"n": a.n, "offset": a.offset, "tickets": 40, "agents": AGENTS}
    t0 = time.perf_counter()
    for obj in objectives:
        orders: dict[int, list[int]] = {}
        solve_many(insts, obj, nondelay=True, orders=orders)
        for base in bases:
            changes = []
            for i, inst in enumerate(insts):
                order = orders[i] if base == "policy" else rule_order(inst, obj)
                value, _, vals, _ = one_task_deviations(inst, order, obj)
                changes.append(100 * (vals.numpy() / value - 1))
            res[f"{obj}/{base}"] = summarise(changes)
    res["time_s"] = time.perf_counter() - t0
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{a.n} instances of 40 tickets on 8/8/3/2 (seeds {EVAL0 + a.offset}+), "
          f"{res['time_s']:.0f} s; change of each completion against its base plan, %")
    print("| objective / base | deviations | improve | tie | worsen | mean | 5% | 25% | 50% "
          "| 75% | 95% | best per instance |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for obj in objectives:
        for base in bases:
            s = res[f"{obj}/{base}"]
            qs = " | ".join(f"{x:+.2f}" for x in s["quantiles"].values())
            print(f"| {obj} / {base} | {s['deviations']} | {s['improve']:.1%} | {s['tie']:.1%} "
                  f"| {s['worsen']:.1%} | {s['mean']:+.2f} | {qs} | {s['best_mean']:+.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
