"""The public Python API (matap.solve/load/evaluate, InstanceBuilder, Schedule.to_frame) and the
method contract of matap.methods (types, options, time limits)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import matap
from matap import methods
from matap.errors import MatapInputError, OptionError

ROOT = Path(__file__).resolve().parents[1]


def readme_snippet() -> str:
    text = (ROOT / "README.md").read_text()
    sec = text.split("## From Python", 1)[1]
    m = re.search(r"```python\n(.*?)```", sec, re.S)
    assert m, "README: no python block under 'From Python'"
    return m.group(1)


def test_readme_snippet_runs(tmp_path, monkeypatch, capsys):
    """The README's Python block runs as written, and prints what its comments say."""
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_snippet(), "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "optimal 24.0 24.0"


def tiny() -> matap.InstanceBuilder:
    return (matap.InstanceBuilder(name="tiny")
            .agent("R0", "DR", at=(0, 0), speed=2.0).agent("W0", "HW", at=(10, 0))
            .task("L0", 5, ["DR"], at=(0, 4)).task("P0", 10, ["DR", "HW"], at=(8, 4))
            .task("U0", 3, ["DR"], at=(0, 4)).link("DR", "L0", "P0"))


def test_builder_times_are_distances_over_speeds():
    inst = tiny().build()
    dr = inst.skills.index("DR")
    L, P = inst.task_index["L0"], inst.task_index["P0"]
    assert inst.transfer[dr, L, P] == pytest.approx(8.0 / 2.0)
    r0 = inst.agent_index["R0"]
    assert inst.initial_transfer[r0, L] == pytest.approx(4.0 / 2.0)
    w0 = inst.agent_index["W0"]
    assert inst.initial_transfer[w0, P] == pytest.approx(math.hypot(2.0, 4.0))


def test_builder_mixed_speeds_give_agent_matrices():
    inst = (matap.InstanceBuilder().agent("a", "S", at=(0, 0), speed=1.0)
            .agent("b", "S", at=(0, 0), speed=1.0).agent("c", "S", at=(0, 0), speed=4.0)
            .task("u", 1, "S", at=(0, 0)).task("v", 1, "S", at=(3, 4)).build())
    u, v = inst.task_index["u"], inst.task_index["v"]
    for aid, speed in (("a", 1.0), ("b", 1.0), ("c", 4.0)):
        assert inst.agent_transfer(inst.agent_index[aid])[u, v] == pytest.approx(5.0 / speed)


@given(st.lists(st.tuples(st.integers(0, 20), st.integers(0, 20)), min_size=2, max_size=5),
       st.sampled_from([1.0, 2.0, 0.5]))
def test_builder_coordinates_equal_explicit_matrices(points, speed):
    """An instance from coordinates is the instance from the matrices they stand for."""
    n = len(points)
    geo, mat = matap.InstanceBuilder(metric="manhattan"), matap.InstanceBuilder()
    geo.agent("a0", "S", at=(0, 0), speed=speed)
    mat.agent("a0", "S")
    for k, p in enumerate(points):
        geo.task(f"t{k}", 1.0 + k, ["S"], at=p)
        mat.task(f"t{k}", 1.0 + k, ["S"])
    d = [[(abs(p[0] - q[0]) + abs(p[1] - q[1])) / speed for q in points] for p in points]
    mat.transfer("S", d).initial_transfer("a0", [(p[0] + p[1]) / speed for p in points])
    a, b = geo.build(), mat.build()
    assert np.allclose(a.transfer, b.transfer) and np.allclose(a.initial_transfer, b.initial_transfer)
    plan = {"a0": [f"t{k}" for k in range(n)]}
    assert matap.evaluate(a, plan).csum == pytest.approx(matap.evaluate(b, plan).csum)


def test_builder_errors_name_the_key():
    with pytest.raises(MatapInputError, match=r"tasks\[u\]\.at"):
        matap.InstanceBuilder().agent("a", "S", at=(0, 0)).task("u", 1, "S").build()
    with pytest.raises(MatapInputError, match=r"speed"):
        matap.InstanceBuilder().agent("a", "S", speed=0)
    with pytest.raises(MatapInputError, match="precedence"):
        (matap.InstanceBuilder().agent("a", "S", at=(0, 0)).task("u", 1, "S", at=(0, 0))
         .link("S", "u", "u").build())


def test_solve_accepts_paths_and_dicts(tmp_path):
    inst = tiny().build()
    path = inst.save(tmp_path / "tiny.json")
    by_obj = matap.solve(inst, "enum", "csum")
    assert matap.load(path).to_dict() == inst.to_dict()
    for given_ in (path, str(path), json.loads(Path(path).read_text())):
        r = matap.solve(given_, "enum", "csum")
        assert r.value == pytest.approx(by_obj.value) and r.status == matap.Status.OPTIMAL


def test_to_frame_matches_the_schedule():
    inst = tiny().build()
    sch = matap.evaluate(inst, matap.solve(inst, "greedy", "csum").plan)
    df = sch.to_frame()
    assert list(df.columns) == ["agent", "task", "ticket", "kind", "location", "start", "end"]
    assert len(df) == inst.n_assignments
    for row in df.itertuples():
        v = inst.task_index[row.task]
        assert (row.start, row.end) == (sch.start[v], sch.end[v])
        assert inst.agent_index[row.agent] in sch.agents[v]
    with pytest.raises(ValueError):
        matap.evaluate(inst, {"R0": ["L0"]}).to_frame()


def test_objective_and_status_are_strings():
    inst = tiny().build()
    r = matap.solve(inst, "fcfs", "cmax")
    assert r.objective is matap.Objective.CMAX and r.objective == "cmax"
    assert r.status == "feasible" and isinstance(r.status, matap.Status)
    assert json.loads(json.dumps(r.to_json()))["status"] == "feasible"
    assert f"{r.objective}/{r.status}" == "cmax/feasible"
    with pytest.raises(MatapInputError, match="objective"):
        matap.solve(inst, "fcfs", "makespan")


def test_options_are_what_the_method_declares():
    inst = tiny().build()
    assert "iterations" in methods.method("ls").options
    assert "workers" in methods.method("cpsat").options
    with pytest.raises(OptionError, match="'workers'") as e:
        matap.solve(inst, "greedy", "cmax", workers=2)
    assert e.value.option == "workers" and "\n" not in str(e.value)
    r = matap.solve(inst, "ls", "cmax", iterations=50, seed=3)
    assert r.plan is not None


def test_every_method_declares_time_limit_and_seed():
    for name in methods.METHODS:
        try:
            fn = methods.get(name)
        except MatapInputError:
            continue  # not installed here
        import inspect

        params = inspect.signature(fn).parameters
        assert params["time_limit"].kind is inspect.Parameter.KEYWORD_ONLY, name
        assert params["seed"].kind is inspect.Parameter.KEYWORD_ONLY, name
        assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()), name


@pytest.mark.parametrize("bad", [-1.0, float("nan"), "soon"])
def test_time_limit_checked(bad):
    with pytest.raises(MatapInputError, match="time_limit"):
        matap.solve(tiny().build(), "fcfs", "cmax", time_limit=bad)


def test_time_s_covers_the_whole_call(monkeypatch):
    """time_s is the registry's wall clock around the call, whatever the method reports."""
    import time

    from matap.heuristics import greedy

    real = greedy.solve

    def slow(inst, objective, *, time_limit=None, seed=0):
        time.sleep(0.05)
        res = real(inst, objective)
        res.time_s = 0.0
        return res

    monkeypatch.setitem(methods.METHODS, "slow-greedy", "test_api:slow_target")
    monkeypatch.setattr(methods, "_resolve", lambda target: (slow, {}))
    r = matap.solve(tiny().build(), "slow-greedy", "cmax")
    assert r.time_s >= 0.05


@pytest.mark.parametrize("method", ["cpsat", "mip", "enum", "ls"])
def test_spent_time_limit_still_answers(method):
    """A zero budget: the call returns (a plan found by the start heuristics, or none) rather than
    searching; the verdict never depends on machine speed."""
    try:
        methods.get(method)
    except MatapInputError:
        pytest.skip(f"{method} not installed")
    inst = tiny().build()
    r = matap.solve(inst, method, "cmax", time_limit=0.0)
    assert r.status in (matap.Status.FEASIBLE, matap.Status.OPTIMAL, matap.Status.UNKNOWN)
    if r.plan is not None:
        assert matap.evaluate(inst, r.plan).cmax == pytest.approx(r.value)


def test_cli_unknown_option_names_the_flag(tmp_path, capsys):
    from matap.cli import main

    path = tiny().build().save(tmp_path / "tiny.json")
    assert main(["solve", str(path), "--method", "fcfs", "--objective", "cmax", "--workers", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0] and "fcfs" in err[0]


def test_library_keys_become_flags_only_on_the_command_line(tmp_path, capsys):
    """The library names the key (``variance: ...``); ``matap`` shows the flag; a file's own
    key (a FormatError) is never renamed."""
    from matap.cli import main
    from matap.commands._flags import name_flag
    from matap.errors import FormatError
    from matap.uncertainty import spread

    with pytest.raises(MatapInputError, match=r"^variance: "):
        spread("mid")
    path = tiny().build().save(tmp_path / "tiny.json")
    assert main(["simulate", str(path), "--method", "fcfs", "--objective", "cmax",
                 "--variance", "mid"]) == 2
    assert capsys.readouterr().err.strip().endswith('--variance: must be "low" or "high", got "mid"')
    assert name_flag(FormatError("instance", "bad"), {"--instance"}) == "instance: bad"
    assert name_flag(MatapInputError("time_limit: bad"), {"--time-limit"}) == "--time-limit: bad"
    assert name_flag(MatapInputError("seedling: x"), {"--seed"}) == "seedling: x"


def test_simulate_takes_solvers_and_the_registry_builds_them():
    from matap.datacenter import generate
    from matap.simulate import simulate
    from matap.uncertainty import realize

    est = generate(4, seed=3)
    true = realize(est, "high", 3)
    with pytest.raises(TypeError, match="solver"):
        simulate(est, true, "lpt", "cmax")
    plan, future = methods.replanning_solvers("lpt", est)
    assert plan is not future  # the rule re-plans with whole-ticket priorities
    assert future(est, "cmax").meta.get("method") == "lpt"
    g_plan, g_future = methods.replanning_solvers("greedy", est)
    assert g_plan is g_future
    r = simulate(est, true, plan, "cmax", threshold=5.0, hindsight=future)
    h = matap.evaluate(true, future(true, "cmax")).cmax
    assert r.hindsight == pytest.approx(h) and r.method == "lpt"
    with pytest.raises(OptionError):
        methods.solver("greedy", workers=3)
