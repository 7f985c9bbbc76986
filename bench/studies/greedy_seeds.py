"""How much the greedy policy's plan depends on its seed, and what the best of K seeds gives
(a study; writes ``reports/greedy-seeds.md``).

The network reads random node ids (``learned/model.py``), drawn from the method's ``--seed``
(:mod:`matap.learned.rng`), so the ``policy`` method (greedy non-delay decoding) builds one
plan per (instance, seed, checkpoint), and another seed can give another plan. On fresh
instances of the default generator (40 tickets, 8/8/3/2, seeds ``EVAL_SEED0 + i`` of
:mod:`matap.bench.studies.eval_policy`, never used in training) this study runs ``policy``
with seeds 0..K-1 (batched, :func:`matap.learned.inference.solve_many`) and reports, as mean
change against FCFS (the gap-insertion reading): each seed's mean, the best of the first k
seeds per instance (multi-start greedy decoding), and the paired margin of each over the best
non-delay rule of the objective (``fcfs-nd`` / ``spt-nd`` / ``lpt-nd``, the best
non-learned constructive method at this size in ``reports/table1/summary.md``), with its
standard error.

Usage: ``python -m matap.bench.studies.greedy_seeds [--n 64] [--seeds 8] [--objectives
cmax,csum] [--tickets 40] [--out reports/greedy-seeds.md]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from matap.bench.header import report_header, study_command
from matap.bench.studies.table1_compare import _mean_se

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "greedy-seeds.md"
RULES = ("fcfs-nd", "spt-nd", "lpt-nd")


def run(n: int, seeds: int, objectives: list[str], tickets: int = 40,
        agents: dict | None = None) -> dict:
    """Per objective: the FCFS values, the best rule's name and values, the (seeds, n) values of
    ``policy`` with seeds 0..K-1, and the wall time of each seed's batch."""
    from matap import methods
    from matap.bench.studies.eval_policy import DEFAULT, _instances
    from matap.learned.inference import solve_many

    insts = _instances(n, tickets, agents or DEFAULT)
    out: dict = {"n": n, "tickets": tickets, "seeds": seeds, "objectives": {}}
    for obj in objectives:
        fcfs = np.array([methods.solve("fcfs", i, obj).value for i in insts])
        rules = {r: np.array([methods.solve(r, i, obj).value for i in insts]) for r in RULES}
        best = min(rules, key=lambda r: float(np.mean(rules[r] / fcfs)))
        vals, times = [], []
        for s in range(seeds):
            t0 = time.perf_counter()
            vals.append([r.value for r in solve_many(insts, obj, seed=s, nondelay=True)])
            times.append(time.perf_counter() - t0)
        out["objectives"][obj] = {"fcfs": fcfs.tolist(), "rule": best,
                                  "rule_values": rules[best].tolist(), "values": vals,
                                  "times": times}
    return out


def summary(res: dict) -> dict[str, list[dict]]:
    """Per objective, one row per k = 1, 2, 4, ... <= K: the best of the first k seeds' mean
    change against FCFS, its margin over the rule and the margin's standard error."""
    rows: dict[str, list[dict]] = {}
    for obj, r in res["objectives"].items():
        f = np.array(r["fcfs"])
        v = np.array(r["values"])

        def change(x, f=f):
            return 100.0 * (np.asarray(x, dtype=float) / f - 1)

        rule = change(r["rule_values"])
        ks = [k for k in (1, 2, 4, 8, 16, 32, 64) if k <= len(v)]
        if len(v) not in ks:
            ks.append(len(v))
        rows[obj] = []
        for k in ks:
            best = change(v[:k].min(0))
            margin, se = _mean_se(rule - best)
            rows[obj].append({"k": k, "change": float(best.mean()), "margin": margin,
                              "se": se, "time_s": float(sum(r["times"][:k]))})
    return rows


def write_report(res: dict, path: Path, argv: list[str] | None = None) -> None:
    rows = summary(res)
    lines = report_header("The greedy policy's seed: per-seed plans and the best of K seeds",
                          study_command("matap.bench.studies.greedy_seeds", argv))
    lines += [f"Protocol: the module's docstring (`matap.bench.studies.greedy_seeds`). "
              f"{res['n']} instances of {res['tickets']} tickets, 8/8/3/2 agents; the shipped "
              f"checkpoints; `policy` with seeds 0..{res['seeds'] - 1}. Times: wall time of "
              f"the batched runs on the machine above (1 torch thread).", ""]
    for obj, r in res["objectives"].items():
        f = np.array(r["fcfs"])
        per = [100.0 * float(np.mean(np.array(v) / f - 1)) for v in r["values"]]
        rule = 100.0 * float(np.mean(np.array(r["rule_values"]) / f - 1))
        lines += [f"## {obj}", "",
                  f"Best non-delay rule: `{r['rule']}`, {rule:+.2f} % against FCFS. Each "
                  f"seed's `policy` mean: " + ", ".join(f"{x:+.2f}" for x in per)
                  + f" % (spread {max(per) - min(per):.2f} points).", "",
                  "| best of k seeds | change vs FCFS | margin over the rule (SE) | time |",
                  "| ---: | ---: | ---: | ---: |"]
        lines += [f"| {x['k']} | {x['change']:+.2f} % | {x['margin']:+.2f} ({x['se']:.2f}) | "
                  f"{x['time_s']:.1f} s |" for x in rows[obj]]
        lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    import sys

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--tickets", type=int, default=40)
    ap.add_argument("--objectives", default="cmax,csum")
    ap.add_argument("--out", default=str(REPORT))
    args = ap.parse_args(argv)
    if args.n < 1 or args.seeds < 1 or args.tickets < 1:
        print("--n, --seeds and --tickets must be >= 1", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(1)
    objs = [o.strip() for o in args.objectives.split(",") if o.strip()]
    res = run(args.n, args.seeds, objs, args.tickets)
    write_report(res, Path(args.out), sys.argv[1:] if argv is None else argv)
    for obj, rows in summary(res).items():
        for x in rows:
            print(obj, x)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
