"""The three readings of the paper's rules and the two agent choices, on data-center instances
(a study).

Usage::

    python -m matap.bench.studies.rule_readings [--count 128] [--tickets 40] [--seed 0]
        [--profile paper] [--out reports/rule-readings]

For every rule (fcfs, spt, lpt), reading (insert, append, nd) and agent choice (join, arrival)
it runs :func:`matap.heuristics.rules.solve_rule` once per instance (the plan does not depend on
the objective), has the evaluator score both objectives, and reports the mean objective, the
mean change against the paper's reading of FCFS (``fcfs``: insertion, join) and against FCFS as
first shipped (``fcfs-append``, arrival), and the total time over the instances. Greedy runs as
a reference. Writes ``OUT/report.md`` and ``OUT/results.csv``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from matap import datacenter as dc
from matap.bench.store import write_table
from matap.heuristics.rules import READINGS, RULES, solve_rule
from matap.plan import evaluate


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    from matap.bench.header import report_header, study_command
    from matap.heuristics.greedy import solve as greedy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=128)
    ap.add_argument("--tickets", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--out", default="reports/rule-readings")
    args = ap.parse_args(argv)
    params = dc.profile(args.profile)
    insts = [dc.generate(args.tickets, seed=args.seed + i, params=params)
             for i in range(args.count)]
    variants = [(r, rd, ch) for rd in READINGS for ch in ("join", "arrival") for r in RULES]
    vals: dict[tuple[str, str, str], np.ndarray] = {}
    times: dict[tuple[str, str, str], float] = {}
    for key in tqdm(variants, desc="readings"):
        r, rd, ch = key
        out, tot = [], 0.0
        for inst in insts:
            t0 = time.perf_counter()
            res = solve_rule(inst, "cmax", r, rd, ch)
            tot += time.perf_counter() - t0
            sch = evaluate(inst, res.plan)
            assert sch.feasible, sch.reason
            out.append((sch.cmax, sch.csum))
        vals[key], times[key] = np.asarray(out), tot
    g = []
    tg = 0.0
    for inst in insts:
        row = []
        for obj in ("cmax", "csum"):
            t0 = time.perf_counter()
            row.append(greedy(inst, obj).value)
            tg += time.perf_counter() - t0
        g.append(row)
    vals[("greedy", "-", "-")], times[("greedy", "-", "-")] = np.asarray(g), tg / 2
    ref = vals[("fcfs", "insert", "join")]
    old = vals[("fcfs", "append", "arrival")]
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    lines = report_header("The readings of the paper's rules",
                          study_command("matap.bench.studies.rule_readings", argv))
    lines += [f"{args.count} data-center instances, {args.tickets} tickets, 8/8/3/2 agents, "
              f"seeds {args.seed}..{args.seed + args.count - 1}, profile `{args.profile}`. "
              "Change: per instance, then averaged. Registry names: `fcfs`/`spt`/`lpt` = insert + "
              "join, `*-append` = append + arrival, `*-nd` = nd + join; the other agent choice "
              "through the option `agent_choice`. Time: total over the instances for one "
              "objective (the plan serves both), the machine shared (pessimistic).", "",
              "| rule | reading | agents | mean C_max | vs fcfs, C_max | vs fcfs-append, C_max "
              "| mean C_sum | vs fcfs, C_sum | vs fcfs-append, C_sum | time |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    rows = []
    for key, v in vals.items():
        r, rd, ch = key
        c1 = 100 * np.mean(v / ref - 1, axis=0)
        c2 = 100 * np.mean(v / old - 1, axis=0)
        rows.append({"rule": r, "reading": rd, "agents": ch, "cmax": v[:, 0].mean(),
                     "csum": v[:, 1].mean(), "vs_fcfs_cmax": c1[0], "vs_fcfs_csum": c1[1],
                     "vs_append_cmax": c2[0], "vs_append_csum": c2[1], "time_s": times[key]})
        lines.append(f"| {r} | {rd} | {ch} | {v[:, 0].mean():.1f} | {c1[0]:+.2f}% | {c2[0]:+.2f}% "
                     f"| {v[:, 1].mean():.0f} | {c1[1]:+.2f}% | {c2[1]:+.2f}% | {times[key]:.2f} s |")
    write_table(outdir / "results.csv", rows)
    (outdir / "report.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {outdir / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
