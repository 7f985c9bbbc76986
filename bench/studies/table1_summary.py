"""Table 1 beside the paper, cell by cell, with a reading of which claims hold (a study).

Usage::

    python -m matap.bench.studies.table1_summary [--results reports/table1/results.csv]
        [--out reports/table1/summary.md]

Reads the rows ``matap bench table1`` wrote (any subset: the counts say how many instances each
cell has) and writes one table per objective: for every set of the paper's grid, the paper's
rule (LPT for C_max, SPT for C_sum) and policy beside ours: the rule in its three readings,
greedy, ls and the policy, as the mean change against ``fcfs`` (insertion reading) over the
instances where both ran. Then a reading computed from those numbers: which of the paper's
claims hold on this generator. Last, target 1 of issue 12 per set: each learned policy
(:data:`POLICIES`, greedy decoding) against the best non-learned constructive method of the
row (every reading of FCFS, SPT and LPT, and greedy), as the margin in points of the mean
change (positive: the policy is better).
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from matap.bench.presets import PAPER_TABLE1

RULE = {"cmax": "lpt", "csum": "spt"}
NEAR = 1.5  # points: "lands on the paper's figure"
#: the learned methods compared, greedy decoding: the shipped policy (non-delay, the ``-nd``
#: checkpoints; named ``policy-nd`` before session 9) and the paper's action space
#: (``policy-paper``, named ``policy`` before)
POLICIES = ("policy", "policy-paper")
#: the non-learned constructive methods of target 1 (issue 12): every reading and greedy
CONSTRUCTIVE = tuple(f"{r}{x}" for r in ("fcfs", "spt", "lpt") for x in ("", "-append", "-nd")) \
    + ("greedy",)
TARGET_MARGIN = 2.0  # points, target 1 at 40 tickets (8/8/3/2)


def _set_of(instance: str) -> tuple[int, tuple[int, ...]] | None:
    """(tickets, agents) of a table1 instance name ``dc-40t[-a4x4x2x1]-s60021``."""
    parts = instance.split("-")
    try:
        tickets = int(parts[1].rstrip("t"))
    except (IndexError, ValueError):
        return None
    agents = (8, 8, 3, 2)
    for p in parts[2:]:
        if p.startswith("a") and "x" in p:
            agents = tuple(int(x) for x in p[1:].split("x"))
    return tickets, agents


def changes(rows: list[dict[str, str]]) -> dict[tuple, dict[str, dict[str, list[float]]]]:
    """set -> objective -> method -> per-instance change (%) against fcfs."""
    return _lists(changes_by_instance(rows))


def _lists(by: dict) -> dict[tuple, dict[str, dict[str, list[float]]]]:
    """:func:`changes_by_instance` without the instance names."""
    return {k: {o: {m: list(d.values()) for m, d in om.items()} for o, om in ko.items()}
            for k, ko in by.items()}


def changes_by_instance(rows: list[dict[str, str]]) -> dict[tuple, dict[str, dict[str, dict]]]:
    """set -> objective -> method -> {instance: change (%) against fcfs}."""
    val: dict[tuple, float] = {}
    for r in rows:
        if r.get("status") in ("feasible", "optimal") and r.get("value"):
            val[(r["instance"], r["method"], r["objective"])] = float(r["value"])
    out: dict[tuple, dict[str, dict[str, dict]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(dict)))
    for (inst, m, obj), v in val.items():
        f = val.get((inst, "fcfs", obj))
        key = _set_of(inst)
        if f is None or key is None:
            continue
        out[key][obj][m][inst] = 100.0 * (v - f) / f
    return out


def _cell(xs: list[float] | None, n_full: int) -> str:
    if not xs:
        return "-"
    s = f"{np.mean(xs):+.2f}%"
    return s if len(xs) == n_full else f"{s} (n={len(xs)})"


def best_constructive(c: dict[str, list[float]]) -> tuple[str, float] | None:
    """The non-learned constructive method (:data:`CONSTRUCTIVE`) with the lowest mean change
    in one cell's per-method changes, and that mean; None when none ran."""
    means = {m: float(np.mean(c[m])) for m in CONSTRUCTIVE if c.get(m)}
    if not means:
        return None
    m = min(means, key=means.get)
    return m, means[m]


def target1_lines(ch: dict, by_inst: dict, n_inst: dict, keys: list) -> list[str]:
    """Target 1 of issue 12, per objective and set: the margin of each policy over the best
    non-learned constructive method (module docstring) with its paired standard error over the
    instances both ran on, and which sets it wins. ``ch``: :func:`changes`, ``by_inst``:
    :func:`changes_by_instance` of the same rows."""
    L = ["## Target 1 (issue 12): each policy against the best non-learned constructive method",
         "", "Margin = the best constructive method's mean change minus the policy's, in points "
         "(positive: the policy is better); SE: its standard error over the instances "
         f"(paired). Target: at least {TARGET_MARGIN:g} points at 40 tickets, 8/8/3/2, and "
         "better than the best method in every other set.", ""]
    for obj in ("cmax", "csum"):
        L += [f"### {obj}", "",
              "| tickets | agents | instances | best constructive | its change | "
              + " | ".join(f"{p} | margin (SE)" for p in POLICIES) + " |",
              "| --- | --- | --- | --- | --- | " + " | ".join("--- | ---" for _ in POLICIES)
              + " |"]
        wins: dict[str, list[bool]] = defaultdict(list)
        for k in keys:
            c = by_inst[k][obj]
            best = best_constructive(ch[k][obj])
            if best is None:
                continue
            cells = []
            for p in POLICIES:
                both = sorted(set(c.get(p, {})) & set(c[best[0]]))
                if both:
                    d = np.array([c[best[0]][i] - c[p][i] for i in both])
                    se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0
                    mp = float(np.mean(list(c[p].values())))
                    cells.append(f"{mp:+.2f}% | {float(d.mean()):+.2f} ({se:.2f})")
                    if k != (40, (8, 8, 3, 2)):
                        wins[p].append(float(d.mean()) > 0)
                else:
                    cells.append("- | -")
            L.append(f"| {k[0]} | {'/'.join(map(str, k[1]))} | {n_inst[k]} | `{best[0]}` | "
                     f"{best[1]:+.2f}% | " + " | ".join(cells) + " |")
        L.append("")
        for p in POLICIES:
            if wins.get(p):
                L.append(f"- `{p}` beats the best constructive method in {sum(wins[p])} of "
                         f"{len(wins[p])} other sets.")
        L.append("")
    return L


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import report_header, study_command

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="reports/table1/results.csv")
    ap.add_argument("--out", default="reports/table1/summary.md")
    args = ap.parse_args(argv)
    with open(args.results, newline="") as f:
        rows = list(csv.DictReader(f))
    by_inst = changes_by_instance(rows)
    ch = _lists(by_inst)
    n_inst = {k: len({r["instance"] for r in rows if _set_of(r["instance"]) == k}) for k in ch}
    lines = report_header("Table 1 beside the paper",
                          study_command("matap.bench.studies.table1_summary", argv))
    lines += [f"From `{args.results}`. Mean change against `fcfs` (the paper's reading: idle-gap "
              "insertion) per instance, then averaged; (n=K) where a cell has fewer instances "
              "than its set. Paper: Table 1 (its policy column is the best of its sampled "
              "solutions; ours are greedy: `policy`, the shipped policy, non-delay decoding, "
              "and `policy-paper`, the paper's action space).", ""]
    keys = [k for k in PAPER_TABLE1 if k in ch]
    verdict: dict[str, list] = defaultdict(list)
    for obj in ("cmax", "csum"):
        rule = RULE[obj]
        pi = (0, 1) if obj == "cmax" else (2, 3)
        lines += [f"## {obj}", "",
                  f"| tickets | agents | instances | paper {rule.upper()} | ours {rule} (insert) "
                  f"| {rule}-append | {rule}-nd | greedy | ls | paper policy | "
                  + " | ".join(f"ours {p}" for p in POLICIES) + " |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | "
                  + " | ".join("---" for _ in POLICIES) + " |"]
        for k in keys:
            c = ch[k][obj]
            pap = PAPER_TABLE1[k]
            n = n_inst[k]
            lines.append(
                f"| {k[0]} | {'/'.join(map(str, k[1]))} | {n} | {pap[pi[0]]:+.2f}% "
                f"| {_cell(c.get(rule), n)} | {_cell(c.get(rule + '-append'), n)} "
                f"| {_cell(c.get(rule + '-nd'), n)} | {_cell(c.get('greedy'), n)} "
                f"| {_cell(c.get('ls'), n)} | {pap[pi[1]]:+.2f}% | "
                + " | ".join(_cell(c.get(p), n) for p in POLICIES) + " |")
            mean = {m: float(np.mean(v)) for m, v in c.items() if v}
            if rule in mean:
                verdict[f"rule_near_{obj}"].append(abs(mean[rule] - pap[pi[0]]) <= NEAR)
                verdict[f"rule_gains_{obj}"].append(mean[rule] < 0)
            for pol in POLICIES:
                if pol not in mean or rule not in mean:
                    continue
                verdict[f"{pol}_beats_rule_{obj}"].append(mean[pol] < mean[rule])
                verdict[f"{pol}_near_{obj}"].append(abs(mean[pol] - pap[pi[1]]) <= NEAR)
                verdict[f"{pol}_beats_greedy_{obj}"].append(
                    "greedy" in mean and mean[pol] < mean["greedy"])
                best_rule = min(mean.get(r, np.inf) for r in (rule, rule + "-nd"))
                verdict[f"{pol}_beats_best_reading_{obj}"].append(mean[pol] < best_rule)
            if "ls" in mean:
                verdict[f"ls_best_{obj}"].append(mean["ls"] <= min(mean.values()) + 1e-9)
        lines.append("")

    def frac(key: str) -> str:
        v = verdict.get(key, [])
        return f"{sum(v)} of {len(v)} sets" if v else "no set yet"

    lines += ["## Reading (computed from the tables above)", ""]
    for obj in ("cmax", "csum"):
        rule = RULE[obj].upper()
        lines += [
            f"- **{obj}, the rule.** {rule} (insertion) improves on FCFS in "
            f"{frac('rule_gains_' + obj)} and lands within {NEAR} points of the paper's figure in "
            f"{frac('rule_near_' + obj)}. The generator was calibrated on the 40-ticket, 8/8/3/2 "
            "set only (docs/datacenter.md); the other sets test how far that calibration carries.",
            *(f"- **{obj}, `{pol}`.** It beats {rule} (insertion) in "
              f"{frac(pol + '_beats_rule_' + obj)}, the best of {rule}'s insertion and non-delay "
              f"readings in {frac(pol + '_beats_best_reading_' + obj)}, and greedy in "
              f"{frac(pol + '_beats_greedy_' + obj)}; its change against FCFS is within {NEAR} "
              f"points of the paper's in {frac(pol + '_near_' + obj)}." for pol in POLICIES),
            f"- **{obj}, ls** (100 iterations from the best of the rules and greedy) is the best "
            f"method of its row in {frac('ls_best_' + obj)}.",
        ]
    lines += ["", *target1_lines(ch, by_inst, n_inst, keys), ""]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
