"""Gantt charts in the style of the paper's Figure 3: one row per agent, grouped by skill; a
second plan is drawn below the first on a shared time axis.

What a row shows, left to right: the agent's initial task (dark, hatched, until its ready
time), then for each task it does the travel or set-up to it (the transfer time: a thin grey
hatched bar), the wait until the task's other agents have arrived (white: idle), and the task
(a bar in its ticket's colour, labelled with the task id where the id fits, else with the ticket
where that fits). A key below the chart gives the ticket colours; the dashed line marks Cmax.

:func:`gantt_figure` returns the matplotlib Figure (for notebooks and other tools);
:func:`draw` writes it as a PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.plan import Plan, Schedule, evaluate

TRAVEL_COLOUR = "0.62"
INITIAL_COLOUR = "0.30"
LABEL_PT = 7.5
WIDTH_IN = 13.0
_AXES_IN = WIDTH_IN - 1.5  # the axes' width: the figure less the agent labels and margins


def _ticket_of(inst: Instance, t: int) -> str:
    if inst.tickets and inst.tickets[t] is not None:
        return inst.tickets[t]
    return inst.task_ids[t]


def _natural(s: str) -> tuple:
    import re

    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", s))


def segments(inst: Instance, plan: Plan, sch: Schedule) -> list[dict[str, Any]]:
    """What each agent does when: dicts with ``agent``, ``kind`` (``initial``, ``travel``,
    ``task``; the gaps between them are idle time), ``start``, ``end`` and, for a task,
    ``task``. Travel runs from the agent's previous completion (its ready time for the first
    task) for the transfer time; the rest until the task starts is waiting."""
    out: list[dict[str, Any]] = []
    for a, seq in enumerate(plan.sequences):
        free = float(inst.ready[a])
        if free > 0:
            out.append({"agent": a, "kind": "initial", "start": 0.0, "end": free})
        prev = -1
        for v in seq.tolist():
            d = float(inst.initial_transfer[a, v] if prev < 0 else inst.agent_transfer(a)[prev, v])
            if d > 0:
                out.append({"agent": a, "kind": "travel", "start": free, "end": free + d})
            out.append({"agent": a, "kind": "task", "task": v, "start": float(sch.start[v]),
                        "end": float(sch.end[v])})
            free, prev = float(sch.end[v]), v
    return out


def gantt_figure(inst: Instance, plans: list[Plan], *, titles: list[str] | None = None,
                 ticket_key: bool = True):
    """The Gantt chart of one or more plans as a :class:`matplotlib.figure.Figure` (one panel per
    plan, shared time axis). Every plan must be feasible.

    Raises
    ------
    MatapInputError
        A plan is infeasible (its reason is named).
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    schedules = []
    for k, p in enumerate(plans):
        sch = evaluate(inst, p)
        if not sch.feasible:
            raise MatapInputError(f"plan {k + 1}: infeasible ({sch.reason})")
        schedules.append(sch)
    from .style import FONT, ticket_colours

    tickets = sorted({_ticket_of(inst, t) for t in range(inst.n_tasks)}, key=_natural)
    colour = ticket_colours(tickets)
    order = sorted(range(inst.n_agents), key=lambda a: (inst.agent_skill[a], a))
    n_rows = inst.n_agents
    horizon = max([s.cmax for s in schedules] + [1e-9]) or 1.0
    x_max = horizon * 1.06
    per_pt = x_max / (_AXES_IN * 72.0)  # time units per typographic point
    key_rows = -(-len(tickets) // 14) if ticket_key else 0
    panel_h = max(2.2, 0.3 * n_rows + 0.9)
    fig_h = panel_h * len(plans) + 0.9 + 0.25 * key_rows
    import matplotlib

    with matplotlib.rc_context(FONT):
        fig = Figure(figsize=(WIDTH_IN, fig_h), layout="constrained")
        axes = fig.subplots(len(plans), 1, sharex=True, squeeze=False)
        for k, (p, sch) in enumerate(zip(plans, schedules, strict=True)):
            ax = axes[k][0]
            row_of = {a: n_rows - 1 - r for r, a in enumerate(order)}
            for seg in segments(inst, p, sch):
                y = row_of[seg["agent"]]
                x0, x1 = seg["start"], seg["end"]
                if seg["kind"] == "initial":
                    ax.barh(y, x1 - x0, left=x0, height=0.7, color=INITIAL_COLOUR, hatch="xx",
                            edgecolor="white", linewidth=0)
                elif seg["kind"] == "travel":
                    ax.barh(y, x1 - x0, left=x0, height=0.28, color=TRAVEL_COLOUR, hatch="////",
                            edgecolor="white", linewidth=0)
                else:
                    t = seg["task"]
                    tk = _ticket_of(inst, t)
                    ax.barh(y, max(x1 - x0, horizon * 0.002), left=x0, height=0.8,
                            color=colour[tk], edgecolor="0.2", linewidth=0.5)
                    room = (x1 - x0) / per_pt - 3.0  # points available inside the bar
                    for lab in (inst.task_ids[t], tk):
                        if len(lab) * 0.6 * LABEL_PT <= room:
                            ax.text((x0 + x1) / 2, y, lab, ha="center", va="center",
                                    fontsize=LABEL_PT, clip_on=True)
                            break
            ax.set_yticks(range(n_rows))
            ax.set_yticklabels([inst.agent_ids[a] for a in order][::-1])
            prev = None
            for row, a in enumerate(order):  # skill group separators
                s = inst.agent_skill[a]
                if prev is not None and s != prev:
                    ax.axhline(n_rows - row - 0.5, color="0.4", linewidth=0.8)
                prev = s
            ax.axvline(sch.cmax, color="crimson", linestyle="--", linewidth=1.2)
            right = sch.cmax > 0.8 * x_max
            ax.text(sch.cmax, n_rows - 0.4, f" Cmax {sch.cmax:.1f} ", color="crimson",
                    va="bottom", ha="right" if right else "left", fontsize=8.5)
            title = (titles[k] if titles and k < len(titles)
                     else str(p.meta.get("method", f"plan {k + 1}")))
            ax.set_title(f"{title}: Cmax {sch.cmax:.1f}, Csum {sch.csum:.1f} {inst.time_unit}",
                         loc="left")
            ax.set_xlim(0, x_max)
            ax.set_ylim(-0.7, n_rows + 0.35)
            ax.grid(axis="x", alpha=0.25)
        axes[-1][0].set_xlabel(f"time ({inst.time_unit})")
        what = [Patch(facecolor=INITIAL_COLOUR, hatch="xx", edgecolor="white",
                      label="initial task (until ready)"),
                Patch(facecolor=TRAVEL_COLOUR, hatch="////", edgecolor="white",
                      label="travel / set-up (transfer time)"),
                Patch(facecolor="white", edgecolor="0.5", label="idle: waiting for the other agents"),
                Patch(facecolor="0.85", edgecolor="0.2", label="task (colour: its ticket)")]
        fig.legend(handles=what, loc="outside upper center", ncol=4, frameon=False, fontsize=8)
        if ticket_key:
            fig.legend(handles=[Patch(facecolor=colour[t], edgecolor="0.2", label=t)
                                for t in tickets],
                       loc="outside lower center", ncol=min(14, len(tickets)), frameon=False,
                       fontsize=8, handlelength=1.4, columnspacing=1.0,
                       title="ticket colours", title_fontsize=8.5)
    return fig


def draw(inst: Instance, plans: list[Plan], out: str | Path, *, titles: list[str] | None = None,
         dpi: int = 110) -> Path:
    """Draw one panel per plan into ``out`` (PNG); every plan must be feasible.

    Raises
    ------
    MatapInputError
        A plan is infeasible (its reason is named).
    """
    fig = gantt_figure(inst, plans, titles=titles)
    out = Path(out)
    from matap.jsonio import save_figure

    save_figure(fig, out, dpi=dpi)  # atomic: whole or nothing
    return out
