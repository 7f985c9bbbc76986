"""Calibration of the data-center generator against the paper's Table 1 (a study).

Usage::

    python -m matap.bench.studies.calibrate_generator [--count 128] [--sensitivity-count 32]
        [--out reports/calibration]

Writes ``OUT/report.md`` and ``OUT/sensitivity.csv`` (nothing in the source tree):

1. **Sensitivity.** From the ``paper`` profile, one knob at a time (share of tickets with an
   unload, spread of the tickets' processing times, WS and WR counts, travel scale), the mean
   change against FCFS of LPT on C_max and of SPT on C_sum, all three rules in the insertion
   reading (the registry's ``fcfs``/``spt``/``lpt``), over ``--sensitivity-count`` instances of
   40 tickets (seeds 0..), with the tickets' processing-time coefficient of variation and the
   mean task count.
2. **Calibration check.** Both profiles on ``--count`` instances of 40 tickets, 8/8/3/2 agents,
   for two seed ranges (0.. and the table1 preset's 40-ticket seeds), against the paper's
   -4.98% (LPT, C_max) and -7.87% (SPT, C_sum): within 1.5 points or not.

The rules' plans do not depend on the objective, so each rule runs once per instance and the
evaluator scores both objectives of its plan.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from matap import datacenter as dc
from matap.bench.store import write_table
from matap.heuristics._tickets import tickets
from matap.heuristics.rules import solve_rule
from matap.plan import evaluate

PAPER = {"lpt_cmax": -4.98, "spt_csum": -7.87}
TOLERANCE = 1.5
TABLE1_SEED0 = 20_000 + 1000 * 40 + 21  # bench/presets.py table1, 40 tickets, 8/8/3/2


def rule_ratios(params: dc.DatacenterParams, count: int, seed0: int = 0,
                agents: dict[str, int] | None = None, n_tickets: int = 40) -> dict[str, float]:
    """Mean change (%) against FCFS of LPT (C_max) and SPT (C_sum), insertion reading, plus the
    tickets' processing-time CV and the mean number of tasks, over ``count`` instances."""
    vals: dict[str, list[tuple[float, float]]] = {r: [] for r in ("fcfs", "spt", "lpt")}
    cv, tasks = [], []
    for s in range(seed0, seed0 + count):
        inst = dc.generate(n_tickets, seed=s, params=params, agents=agents)
        tasks.append(inst.n_tasks)
        p = tickets(inst).processing
        cv.append(float(p.std() / p.mean()))
        for r in vals:
            sch = evaluate(inst, solve_rule(inst, "cmax", r).plan)
            assert sch.feasible, sch.reason
            vals[r].append((sch.cmax, sch.csum))
    f, sp, lp = (np.asarray(vals[r]) for r in ("fcfs", "spt", "lpt"))
    return {
        "lpt_cmax": float(100 * np.mean(lp[:, 0] / f[:, 0] - 1)),
        "spt_csum": float(100 * np.mean(sp[:, 1] / f[:, 1] - 1)),
        "spt_cmax": float(100 * np.mean(sp[:, 0] / f[:, 0] - 1)),
        "lpt_csum": float(100 * np.mean(lp[:, 1] / f[:, 1] - 1)),
        "cv": float(np.mean(cv)),
        "tasks": float(np.mean(tasks)),
    }


def knobs() -> list[tuple[str, str, dict, dict | None]]:
    """(group, label, parameter changes from ``paper``, agent counts) of the sensitivity table."""
    out: list[tuple[str, str, dict, dict | None]] = [("profile", "paper (calibrated)", {}, None)]
    for label, mix in (("no unloads (install only)", (100, 0, 0, 0)),
                       ("25% (install 75, repair 20, decomm. 5)", (75, 0, 20, 5)),
                       ("55% (default mix 45/30/20/5)", (45, 30, 20, 5)),
                       ("75% (mature site 25/45/25/5)", (25, 45, 25, 5)),
                       ("100% (replace 50, repair 50)", (0, 50, 50, 0))):
        out.append(("tickets with an unload", label, {"mix": mix}, None))
    for label, sp in (("1 server always", (1.0,)), ("0.9/0.1 (paper)", (0.9, 0.1)),
                      ("0.75/0.25", (0.75, 0.25)), ("0.5/0.25/0.15/0.1 (spec)", (0.5, 0.25, 0.15, 0.10))):
        out.append(("servers per ticket", label, {"servers_p": sp}, None))
    for sig in (0.2, 0.35, 0.5, 0.7):
        out.append(("process sigma", f"{sig:g}" + (" (paper)" if sig == 0.35 else ""),
                    {"process_sigma": sig}, None))
    for ws in (1, 2, 3):
        out.append(("WS count", f"{ws}" + (" (paper)" if ws == 2 else ""), {},
                    {**dc.DEFAULT_AGENTS, "WS": ws}))
    for wr in (2, 3, 4):
        out.append(("WR count", f"{wr}" + (" (paper)" if wr == 3 else ""), {},
                    {**dc.DEFAULT_AGENTS, "WR": wr}))
    for ts in (1.0, 1.5, 2.0, 3.0):
        out.append(("travel scale", f"{ts:g}" + (" (paper)" if ts == 2.0 else " (spec)" if ts == 1 else ""),
                    {"travel_scale": ts}, None))
    out.append(("profile", "spec (the specification's figures)",
                {"servers_p": (0.5, 0.25, 0.15, 0.10), "process_sigma": 0.3, "travel_scale": 1.0},
                None))
    return out


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import report_header, study_command

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=128)
    ap.add_argument("--sensitivity-count", type=int, default=32)
    ap.add_argument("--out", default="reports/calibration")
    args = ap.parse_args(argv)
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    base = dc.PROFILES["paper"]
    rows = []
    for group, label, change, agents in tqdm(knobs(), desc="sensitivity"):
        r = rule_ratios(base.replace(**change), args.sensitivity_count, agents=agents)
        rows.append({"group": group, "setting": label, **{k: round(v, 3) for k, v in r.items()}})
    write_table(out / "sensitivity.csv", rows)
    checks = []
    for name in ("paper", "spec"):
        for seed0 in (0, TABLE1_SEED0):
            r = rule_ratios(dc.PROFILES[name], args.count, seed0=seed0)
            ok = all(abs(r[k] - PAPER[k]) <= TOLERANCE for k in PAPER)
            checks.append((name, seed0, r, ok))
    lines = report_header("Generator calibration against the paper's Table 1",
                          study_command("matap.bench.studies.calibrate_generator", argv))
    lines += [
        "Rules in the insertion reading (the registry's `fcfs`, `spt`, `lpt`); mean change "
        "against FCFS per instance, then averaged; 40 tickets. The paper: LPT -4.98% (C_max), "
        "SPT -7.87% (C_sum).", "",
        f"## Calibration check ({args.count} instances, 8/8/3/2 agents)", "",
        "| profile | seeds | LPT, C_max | SPT, C_sum | within 1.5 points | SPT, C_max | LPT, C_sum "
        "| ticket CV | tasks |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, seed0, r, ok in checks:
        lines.append(f"| {name} | {seed0}..{seed0 + args.count - 1} | {r['lpt_cmax']:+.2f}% "
                     f"| {r['spt_csum']:+.2f}% | {'yes' if ok else 'no'} | {r['spt_cmax']:+.2f}% "
                     f"| {r['lpt_csum']:+.2f}% | {r['cv']:.2f} | {r['tasks']:.1f} |")
    lines += ["", f"## Sensitivity ({args.sensitivity_count} instances, seeds 0.., one knob at a "
              "time from the paper profile)", "",
              "| knob | setting | LPT, C_max | SPT, C_sum | SPT, C_max | LPT, C_sum | ticket CV "
              "| tasks |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['group']} | {r['setting']} | {r['lpt_cmax']:+.2f}% | {r['spt_csum']:+.2f}% "
                     f"| {r['spt_cmax']:+.2f}% | {r['lpt_csum']:+.2f}% | {r['cv']:.2f} "
                     f"| {r['tasks']:.1f} |")
    lines += ["", f"Run time: {time.perf_counter() - t0:.0f} s.", ""]
    (out / "report.md").write_text("\n".join(lines))
    print(f"wrote {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
