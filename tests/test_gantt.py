"""Figures: matap gantt (a PNG with one panel per plan; infeasible plans refused), what a Gantt
row shows (travel, waiting and tasks against the evaluator's schedule), labels that fit their
bars, the fixed method colours, the report charts and the report header."""

from __future__ import annotations

import json
import subprocess
import sys

import matplotlib.image as mpimg
import pytest

from matap import datacenter as dc
from matap import methods as registry
from matap.cli import main
from matap.plan import evaluate


def test_gantt_one_and_two_plans(tmp_path):
    inst = dc.generate(4, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=2)
    inst.save(tmp_path / "i.json")
    for m in ("fcfs", "spt"):
        registry.solve(m, inst, "cmax").plan.save(tmp_path / f"{m}.json", inst)
    assert main(["gantt", str(tmp_path / "i.json"), str(tmp_path / "fcfs.json"),
                 "--out", str(tmp_path / "one.png")]) == 0
    assert main(["gantt", str(tmp_path / "i.json"), str(tmp_path / "fcfs.json"),
                 str(tmp_path / "spt.json"), "--out", str(tmp_path / "two.png")]) == 0
    one, two = mpimg.imread(tmp_path / "one.png"), mpimg.imread(tmp_path / "two.png")
    assert one.shape[1] == two.shape[1] and two.shape[0] > 1.5 * one.shape[0]
    assert one.std() > 0.05  # not a blank canvas


def test_gantt_refuses_infeasible_plan(tmp_path):
    inst = dc.generate(2, agents={"DR": 1, "HW": 1, "WR": 1, "WS": 1}, seed=0)
    inst.save(tmp_path / "i.json")
    (tmp_path / "p.json").write_text(json.dumps({"format": "matap-plan/1", "sequences": {}}))
    r = subprocess.run([sys.executable, "-m", "matap", "gantt", str(tmp_path / "i.json"),
                        str(tmp_path / "p.json"), "--out", str(tmp_path / "g.png")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "infeasible" in r.stderr and "Traceback" not in r.stderr


def _solved(seed=2, n=4, stagger=15.0):
    inst = dc.generate(n, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed, stagger=stagger)
    return inst, [registry.solve(m, inst, "cmax").plan for m in ("greedy", "fcfs")]


@pytest.mark.parametrize("seed", range(4))
def test_segments_follow_the_evaluator(seed):
    """Per agent: initial task until ready, then per task the transfer time as travel, a
    non-negative wait, and the task at the evaluator's times; nothing overlaps."""
    from matap.plotting import segments

    inst, plans = _solved(seed)
    for plan in plans:
        sch = evaluate(inst, plan)
        segs = segments(inst, plan, sch)
        for a, seq in enumerate(plan.sequences):
            mine = [g for g in segs if g["agent"] == a]
            assert [g["task"] for g in mine if g["kind"] == "task"] == seq.tolist()
            assert all(x["end"] <= y["start"] + 1e-9 for x, y in zip(mine, mine[1:], strict=False))
            free, prev = float(inst.ready[a]), -1
            assert any(g["kind"] == "initial" for g in mine) == (free > 0)
            for v in seq.tolist():
                d = inst.initial_transfer[a, v] if prev < 0 else inst.agent_transfer(a)[prev, v]
                tr = [g for g in mine if g["kind"] == "travel" and g["start"] == free]
                assert (len(tr) == 1 and tr[0]["end"] - free == pytest.approx(d)) or d == 0
                assert free + d <= sch.start[v] + 1e-9  # arrives, then waits (idle)
                free, prev = float(sch.end[v]), v


def test_figure_labels_fit_their_bars_and_name_tasks():
    from matplotlib.figure import Figure

    from matap.plotting import gantt_figure

    inst, plans = _solved(3, n=6)
    fig = gantt_figure(inst, plans, titles=["greedy", "fcfs"])
    assert isinstance(fig, Figure) and len(fig.axes) == 2 and len(fig.legends) == 2
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    labels = 0
    for ax in fig.axes:
        bars = {(round(b.get_y() + b.get_height() / 2, 6), round(b.get_x() + b.get_width() / 2, 6)): b
                for b in ax.patches}
        for t in ax.texts:
            if t.get_text().strip().startswith("Cmax"):
                continue
            x, y = t.get_position()
            bar = bars[(round(y, 6), round(x, 6))]
            assert t.get_text() in inst.task_ids or t.get_text() in inst.tickets
            assert t.get_window_extent(r).width <= bar.get_window_extent(r).width
            assert t.get_fontsize() >= 7
            labels += 1
    assert labels >= inst.n_tasks  # most bars are wide enough for a label
    ticket_key = fig.legends[1]
    assert sorted(x.get_text() for x in ticket_key.get_texts()) == sorted(set(inst.tickets))


def test_method_colours_fixed_and_distinct():
    from matap.style import METHOD_COLOURS, method_colour

    cs = [method_colour(m) for m in {*registry.METHODS, *METHOD_COLOURS}]
    assert len(set(cs)) == len(cs)  # a new method: give it a colour in matap/style.py
    assert method_colour("made-up") == method_colour("made-up")


def _rows(with_bounds: bool):
    rows = []
    for n_tasks, inst in ((9, "a"), (10, "b"), (20, "c"), (22, "d")):
        for m, v in (("fcfs", 100.0), ("spt", 90.0), ("greedy", 80.0)):
            rows.append({"instance": inst, "method": m, "objective": "cmax", "value": str(v),
                         "bound": "70" if with_bounds and m == "greedy" else "",
                         "status": "feasible", "time_s": "0.01", "n_tasks": str(n_tasks)})
    return rows


@pytest.mark.parametrize("with_bounds", [False, True])
def test_report_charts_have_no_empty_panel(tmp_path, with_bounds):
    import matplotlib.pyplot as plt

    from matap.bench import report

    seen = {}
    orig = plt.Figure.savefig

    def spy(fig, *a, **k):
        seen["axes"] = [(ax.get_ylabel(), len(ax.get_lines())) for ax in fig.axes]
        seen["xticks"] = [t for ax in fig.axes for t in ax.get_xticks()]
        return orig(fig, *a, **k)

    plt.Figure.savefig = spy
    try:
        made = report._charts(tmp_path, _rows(with_bounds))
    finally:
        plt.Figure.savefig = orig
    assert [m[0] for m in made] == ["chart-cmax.png"]
    assert len(seen["axes"]) == 2 and all(n >= 1 for _, n in seen["axes"])
    assert ("gap" in seen["axes"][0][0]) == with_bounds
    assert all(float(t).is_integer() for t in seen["xticks"])
    assert report.size_groups([9, 10, 20, 22]) == {9: 0, 10: 0, 20: 1, 22: 1}


def test_report_header_command_and_machine():
    from matap.bench.header import command_line, machine_line, report_header

    assert command_line(["matap", "bench", "table1", "--note", "a b"]) == \
        "matap bench table1 --note 'a b'"
    line = machine_line()
    assert line.startswith("Machine: ") and " cores (of " in line and "load average" in line
    h = report_header("T", "matap bench x")
    assert h[:7] == ["# T", "", "Produced by:", "", "```", "matap bench x", "```"]
    assert h[8].startswith("Machine: ")
    # one logged command: the code block; several (a --redo run): each, in order
    assert report_header("T", "matap bench x", commands=["matap bench x"])[:7] == h[:7]
    h2 = report_header("T", "b", commands=["a", "b"], note="N")
    assert h2[2] == ("Produced by (in this order; `results.csv` keeps the latest run of each "
                     "row):")
    assert h2[4:8] == ["- `a`", "- `b`", "", "N"] and h2[9].startswith("Machine: ")
