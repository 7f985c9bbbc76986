"""``--timetable`` on solve and simulate: one row per agent and task whose times are the
evaluator's schedule (solve) or the executed times recorded in the plan (simulate)."""

from __future__ import annotations

import csv
from collections import Counter

import pytest

from matap import datacenter as dc
from matap.cli import main
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.plan import Plan, evaluate
from matap.timetable import COLUMNS, clock, parse_clock


@pytest.fixture
def inst_path(tmp_path):
    p = tmp_path / "dc.json"
    Instance.from_dict(dc.generate_dict(5, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=3,
                                        stagger=4.0)).save(p)
    return p


def _read(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        assert tuple(next(r)) == COLUMNS
        return [dict(zip(COLUMNS, row, strict=True)) for row in r]


def _check_rows(rows, inst, plan, start, end, day_start=None):
    # exactly the plan's (agent, task) pairs, each agent's tasks in its order
    got = [(r["agent"], r["task"]) for r in rows]
    want = [(inst.agent_ids[a], inst.task_ids[t]) for a, seq in enumerate(plan.sequences)
            for t in seq.tolist()]
    assert got == want and len(got) == inst.n_assignments
    for r in rows:
        t = inst.task_index[r["task"]]
        assert r["ticket"] == inst.tickets[t] and r["kind"] == inst.kinds[t]
        if day_start is None:
            assert float(r["start"]) == pytest.approx(start[t], abs=0.005)
            assert float(r["end"]) == pytest.approx(end[t], abs=0.005)
        else:
            assert (r["start"], r["end"]) == (clock(day_start + start[t]),
                                              clock(day_start + end[t]))
        if r["kind"] == "process":
            tk = next(x for x in inst.meta["tickets"] if x["id"] == r["ticket"])
            assert r["location"].startswith(f"{tk['room']} floor {tk['floor']}")
        else:
            assert r["location"] == "workstations"


@pytest.mark.parametrize("method", ["fcfs", "greedy"])
@pytest.mark.parametrize("start", [None, "07:45"])
def test_solve_timetable_is_the_evaluators_schedule(tmp_path, capsys, inst_path, method, start):
    tt, plan_path = tmp_path / "tt.csv", tmp_path / "plan.json"
    argv = ["solve", str(inst_path), "--method", method, "--objective", "csum",
            "--out", str(plan_path), "--timetable", str(tt)]
    if start:
        argv += ["--start", start]
    assert main(argv) == 0
    inst = Instance.load(inst_path)
    plan = Plan.load(plan_path, inst)
    sch = evaluate(inst, plan)
    _check_rows(_read(tt), inst, plan, sch.start, sch.end,
                None if start is None else parse_clock(start))


def test_simulate_timetable_is_the_executed_schedule(tmp_path, capsys, inst_path):
    tt, plan_path = tmp_path / "tt.csv", tmp_path / "exec.json"
    assert main(["simulate", str(inst_path), "--method", "greedy", "--objective", "cmax",
                 "--seed", "2", "--out", str(plan_path), "--timetable", str(tt)]) == 0
    inst = Instance.load(inst_path)
    plan = Plan.load(plan_path, inst)
    done = plan.meta["schedule"]
    start = [done[t][0] for t in inst.task_ids]
    end = [done[t][1] for t in inst.task_ids]
    rows = _read(tt)
    _check_rows(rows, inst, plan, start, end)
    # the true times differ from the estimates: the executed table is not the planned one
    sch = evaluate(inst, plan)
    assert any(abs(float(r["end"]) - sch.end[inst.task_index[r["task"]]]) > 0.01 for r in rows)
    assert Counter(r["agent"] for r in rows) == Counter(
        {inst.agent_ids[a]: len(s) for a, s in enumerate(plan.sequences) if len(s)})


def test_clock():
    assert parse_clock("08:05") == 485 and parse_clock("0:00") == 0
    assert clock(485) == "08:05" and clock(485.6) == "08:06"
    assert clock(23 * 60 + 59.4) == "23:59" and clock(24 * 60 + 61) == "+1d 01:01"
    for bad in ("24:00", "8", "08:60", "x"):
        with pytest.raises(MatapInputError, match="--start"):
            parse_clock(bad)


@pytest.mark.parametrize("extra, msg", [
    (["--start", "08:00"], "--start: needs --timetable"),
    (["--timetable", "-", "--json"], "--timetable"),
    (["--timetable", "nowhere/tt.csv"], "--timetable: folder"),
    (["--timetable", "tt.csv", "--start", "8h"], "--start"),
])
def test_bad_flags(tmp_path, capsys, inst_path, extra, msg, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for cmd in ("solve", "simulate"):
        rc = main([cmd, str(inst_path), "--method", "fcfs", "--objective", "cmax", *extra])
        err = capsys.readouterr().err
        assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "tt.csv").exists()
