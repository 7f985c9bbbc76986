"""``report.md`` from ``results.csv``: Table-1-style summaries, charts, a Gantt chart.

Definitions (per instance and objective, then averaged over the instances where the method
returned a plan):
- change against FCFS: 100 (v - v_fcfs) / v_fcfs;
- gap: 100 (v - b) / b with b the best proven lower bound over all methods (exact methods report
  one; where some method proved optimality, b is the optimum);
- total time: the sum of the methods' own solve times.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RULE_NAMES = ("fcfs", "spt", "lpt")


@dataclass
class Block:
    """Rows of one preset part (or of a custom run)."""

    label: str
    instances: list[str]
    rows: list[dict[str, str]]
    paper: tuple | None = None  # (LPT cmax, policy cmax, SPT csum, policy csum)


def _f(x: str | float | None) -> float | None:
    if x is None or x == "":
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def summarize(rows: Sequence[dict[str, str]], objective: str) -> dict[str, dict]:
    """Per method: n, mean value, mean change vs fcfs, mean/worst gap, #optimal, total time."""
    rows = [r for r in rows if r["objective"] == objective]
    by_inst: dict[str, dict[str, dict]] = defaultdict(dict)
    for r in rows:
        by_inst[r["instance"]][r["method"]] = r
    best_bound = {}
    for inst, ms in by_inst.items():
        bounds = [_f(r["bound"]) for r in ms.values() if _f(r["bound"]) is not None]
        best_bound[inst] = max(bounds) if bounds else None
    methods = sorted({r["method"] for r in rows}, key=_method_order)
    out = {}
    for m in methods:
        vals, changes, gaps, times, opt = [], [], [], [], 0
        n_all = 0
        for inst, ms in by_inst.items():
            if m not in ms:
                continue
            n_all += 1
            r = ms[m]
            times.append(_f(r["time_s"]) or 0.0)
            v = _f(r["value"])
            if r["status"] == "optimal":
                opt += 1
            if v is None:
                continue
            vals.append(v)
            f = _f(ms["fcfs"]["value"]) if "fcfs" in ms else None
            if f:
                changes.append(100.0 * (v - f) / f)
            b = best_bound[inst]
            if b:
                gaps.append(100.0 * (v - b) / b)
        out[m] = {
            "n": n_all, "solved": len(vals),
            "mean": float(np.mean(vals)) if vals else None,
            "change": float(np.mean(changes)) if changes else None,
            "gap": float(np.mean(gaps)) if gaps else None,
            "worst_gap": float(np.max(gaps)) if gaps else None,
            "optimal": opt, "time": float(np.sum(times)),
        }
    return out


def _method_order(m: str) -> tuple[int, str]:
    order = ["fcfs", "spt", "lpt", "greedy", "pilot", "ls", "policy", "policy-sample",
             "policy-pilot", "policy-nd",
             "policy-nd-sample", "policy-paper", "policy-paper-sample", "cpsat", "mip",
             "mip-highs", "enum"]
    return (order.index(m) if m in order else len(order), m)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.2f}%"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _secs(x: float) -> str:
    return f"{x:.1f} s" if x < 600 else f"{x / 60:.1f} min"


def table(summary: dict[str, dict]) -> list[str]:
    lines = ["| method | instances | solved | mean objective | change vs FCFS | mean gap to best "
             "bound | worst gap | proven optimal | total time |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m, s in summary.items():
        lines.append(f"| {m} | {s['n']} | {s['solved']} | {_num(s['mean'])} | {_pct(s['change'])} "
                     f"| {_pct(s['gap'])} | {_pct(s['worst_gap'])} | {s['optimal']} "
                     f"| {_secs(s['time'])} |")
    return lines


def gap_summary(blocks: list[Block], objectives: Sequence[str]) -> list[str]:
    """One table per objective: method x block, cells 'mean / worst' gap to the best bound."""
    lines = ["## Gap to the optimum by size (mean / worst)", ""]
    for obj in objectives:
        summs = [(b.label, summarize(b.rows, obj)) for b in blocks]
        methods = sorted({m for _, s in summs for m in s}, key=_method_order)
        lines += [f"### {obj}", "", "| method | " + " | ".join(lab.split(",")[0] for lab, _ in summs)
                  + " |", "| --- |" + " --- |" * len(summs)]
        for m in methods:
            cells = []
            for _, s in summs:
                x = s.get(m)
                cells.append("-" if not x or x["gap"] is None else
                             f"{x['gap']:.1f}% / {x['worst_gap']:.1f}%")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def write_report(out: Path, blocks: list[Block], *, title: str, command: str,
                 notes: Sequence[str] = (), instances_dir: Path | None = None,
                 gantt: bool = True, gap_table: bool = False) -> Path:
    """Write ``out/report.md`` (and its PNG charts beside it); returns the report's path.

    ``command`` is the exact command line (:func:`matap.bench.header.command_line`); the header
    adds the measured machine line.
    """
    from .header import command_log, report_header

    out = Path(out)
    lines = report_header(title, command, commands=command_log(out, command))
    lines += list(notes)
    if notes:
        lines.append("")
    all_rows = [r for b in blocks for r in b.rows]
    objectives = [o for o in ("cmax", "csum") if any(r["objective"] == o for r in all_rows)]
    if gap_table:
        lines += gap_summary(blocks, objectives)
    paper_rows = []
    for b in blocks:
        lines += [f"## {b.label}", ""]
        for obj in objectives:
            summ = summarize(b.rows, obj)
            if not summ:
                continue
            lines += [f"### {obj}", ""] + table(summ) + [""]
            if b.paper is not None:
                paper_rows.append((b.label, obj, summ, b.paper))
    if paper_rows:
        lines += ["## Beside the paper (Table 1: mean change against FCFS)", "",
                  "| set | objective | paper: rule | ours: rule | paper: policy (best) | ours: policy "
                  "| ours: best method |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for label, obj, summ, pap in paper_rows:
            rule = "lpt" if obj == "cmax" else "spt"
            p_rule, p_pol = (pap[0], pap[1]) if obj == "cmax" else (pap[2], pap[3])
            ours_rule = summ.get(rule, {}).get("change")
            ours_pol = summ.get("policy", {}).get("change")
            best = min(((s["change"], m) for m, s in summ.items() if s["change"] is not None),
                       default=(None, "-"))
            lines.append(f"| {label} | {obj} | {rule.upper()} {p_rule:+.2f}% | {_pct(ours_rule)} "
                         f"| {p_pol:+.2f}% | {_pct(ours_pol)} | {best[1]} {_pct(best[0])} |")
        lines.append("")
    charts = _charts(out, all_rows)
    for name, caption in charts:
        lines += [f"![{caption}]({name})", ""]
    if gantt and instances_dir is not None:
        g = _gantt(out, all_rows, instances_dir)
        if g:
            lines += ["## Gantt chart", "", g[1], "", f"![Gantt chart]({g[0]})", ""]
    path = out / "report.md"
    from matap.jsonio import atomic_write

    atomic_write(path, "\n".join(lines).encode("utf-8"))  # whole or nothing, even if killed
    return path


def size_groups(sizes: Sequence[int], spread: float = 0.15) -> dict[int, int]:
    """Group nearby instance sizes (the task count of one ticket count varies a little): sorted,
    a new group starts where a size exceeds the group's first by more than ``spread``. Returns
    size -> group index."""
    out: dict[int, int] = {}
    first, g = None, -1
    for n in sorted(set(sizes)):
        if first is None or n > first * (1 + spread):
            first, g = n, g + 1
        out[n] = g
    return out


def _charts(out: Path, rows: list[dict[str, str]]) -> list[tuple[str, str]]:
    """Per objective, against size (one line per method, in its fixed colour): the gap to the
    best bound where some method proved a bound, else the change against FCFS; and the time.
    Nearby sizes are pooled (:func:`size_groups`), x at the group's mean task count."""
    sizes = sorted({int(r["n_tasks"]) for r in rows if r.get("n_tasks")})
    group = size_groups(sizes)
    if len(set(group.values())) < 2:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matap.style import FONT, integer_axis, method_style

    made = []
    for obj in ("cmax", "csum"):
        rs = [r for r in rows if r["objective"] == obj and r.get("n_tasks")]
        if not rs:
            continue
        by_inst: dict[str, list] = defaultdict(list)
        for r in rs:
            by_inst[r["instance"]].append(r)
        bb, fcfs = {}, {}
        for inst, lst in by_inst.items():
            b = [_f(r["bound"]) for r in lst if _f(r["bound"]) is not None]
            bb[inst] = max(b) if b else None
            fcfs[inst] = next((_f(r["value"]) for r in lst if r["method"] == "fcfs"), None)
        use_gap = any(v for v in bb.values())
        methods = sorted({r["method"] for r in rs}, key=_method_order)
        series: dict[str, tuple[dict, dict]] = {}
        for m in methods:
            left: dict[int, list] = defaultdict(list)
            times: dict[int, list] = defaultdict(list)
            xs: dict[int, list] = defaultdict(list)
            for r in rs:
                if r["method"] != m:
                    continue
                n = int(r["n_tasks"])
                g = group[n]
                xs[g].append(n)
                times[g].append(_f(r["time_s"]) or 0.0)
                v = _f(r["value"])
                ref = bb[r["instance"]] if use_gap else fcfs[r["instance"]]
                if v is not None and ref:
                    left[g].append(100 * (v - ref) / ref)
            series[m] = ({g: (float(np.mean(xs[g])), float(np.mean(ys))) for g, ys in left.items()},
                         {g: (float(np.mean(xs[g])), max(float(np.mean(ys)), 1e-4))
                          for g, ys in times.items()})
        left_methods = {m for m, (sl, _) in series.items() if sl and (use_gap or m != "fcfs")}
        has_left = bool(left_methods)
        with plt.rc_context(FONT):
            n_panels = 2 if has_left else 1
            fig, axes = plt.subplots(1, n_panels, figsize=(5.2 * n_panels + 1.6, 3.9),
                                     squeeze=False)
            axes = list(axes[0])
            ax_t = axes[-1]
            for m in methods:
                sl, st = series[m]
                style = method_style(m)
                if m in left_methods:
                    pts = sorted(sl.values())
                    axes[0].plot([x for x, _ in pts], [y for _, y in pts], **style)
                pts = sorted(st.values())
                ax_t.plot([x for x, _ in pts], [y for _, y in pts], **style)
            if has_left:
                ax = axes[0]
                if use_gap:
                    ax.set_ylabel("mean gap to best bound (%)")
                    ax.set_title(f"{obj}: gap to the best bound against size")
                else:
                    ax.axhline(0.0, color=method_style("fcfs")["color"], linewidth=1.0,
                               linestyle="--")
                    ax.set_ylabel("mean change against FCFS (%)")
                    ax.set_title(f"{obj}: change against FCFS (dashed: FCFS) against size")
            ax_t.set_ylabel("mean time per instance (s)")
            ax_t.set_yscale("log")
            ax_t.set_title(f"{obj}: solve time against size")
            for ax in axes:
                ax.set_xlabel("tasks per instance (mean of the size group)")
                integer_axis(ax.xaxis)
                ax.grid(alpha=0.3)
            handles, labels = ax_t.get_legend_handles_labels()
            fig.legend(handles, labels, loc="center right", title="method", frameon=False)
            fig.tight_layout(rect=(0, 0, 1 - 1.4 / (5.2 * n_panels + 1.6), 1))
            name = f"chart-{obj}.png"
            from matap.jsonio import save_figure

            save_figure(fig, out / name, dpi=110)
            plt.close(fig)
        what = "gap to the best bound" if use_gap else "change against FCFS" if has_left else ""
        made.append((name, f"{obj}: {what + ' and ' if what else ''}time against size"))
    return made


def _gantt(out: Path, rows: list[dict[str, str]], instances_dir: Path):
    """Figure-3 style: one paper-sized instance, the best method against the best rule."""
    from matap.errors import MatapInputError
    from matap.instance import Instance
    from matap.plan import Plan
    from matap.plotting import draw

    cands = [r for r in rows if r["objective"] == "cmax" and _f(r["value"]) is not None]
    if not cands:
        cands = [r for r in rows if _f(r["value"]) is not None]
    if not cands:
        return None
    biggest = max(int(r["n_tasks"] or 0) for r in cands)
    inst_name = sorted({r["instance"] for r in cands if int(r["n_tasks"] or 0) == biggest})[0]
    obj = cands[0]["objective"]
    mine = [r for r in cands if r["instance"] == inst_name and r["objective"] == obj]
    rules = [r for r in mine if r["method"] in RULE_NAMES]
    if not rules:
        return None
    best = min(mine, key=lambda r: (_f(r["value"]), _method_order(r["method"])))
    others = [r for r in rules if r["method"] != best["method"]]
    if not others:
        return None
    best_rule = min(others, key=lambda r: (_f(r["value"]), _method_order(r["method"])))
    files = list(Path(instances_dir).rglob(f"{inst_name}.json"))
    if not files:
        return None
    inst = Instance.load(files[0])
    plans = []
    for r in (best, best_rule):
        p = out / "plans" / f"{inst_name}.{r['method']}.{obj}.json"
        try:
            plans.append(Plan.load(p, inst))
        except MatapInputError:  # a plan left out (not in git) or damaged: no chart, no crash
            return None
    name = "gantt.png"
    draw(inst, plans, out / name, titles=[f"{best['method']} ({obj})",
                                          f"{best_rule['method']} (rule, {obj})"])
    v1, v2 = _f(best["value"]), _f(best_rule["value"])
    caption = (f"Instance `{inst_name}`, {obj}: {best['method']} {v1:.1f} (top) against "
               f"{best_rule['method']} {v2:.1f} (bottom), {100 * (v1 - v2) / v2:+.1f}%.")
    return name, caption
