"""``matap bench table2``: rows per (instance, method, objective, variance, threshold), resume,
--limit-instances, --methods, the report beside the paper's figures."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from matap import datacenter as dc
from matap import methods as registry
from matap.bench import table2
from matap.cli import main
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.simulate import simulate
from matap.uncertainty import realize

SMALL = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}
N_THRESHOLDS = len(table2.THRESHOLDS)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("t2inst")
    for seed in (1, 2):
        name = f"dc-4t-s{seed}"
        dc.generate(4, agents=SMALL, seed=seed, name=name).save(d / f"{name}.json")
    return d


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _bench(*args: str) -> int:
    """``matap bench table2 ...``; with ``--instances``, table2.run directly (suite.run treats
    ``--instances`` as a custom run before it looks at the preset name)."""
    argv = ["bench", "table2", "--no-progress", "--workers", "1", *args]
    if "--instances" not in args:
        return main(argv)
    from matap.cli import build_parser

    ns = build_parser().parse_args(argv)
    ns.command_line = "matap " + " ".join(argv)  # as matap.cli.main records it
    return table2.run(ns)


def test_folder_run_rows_report_and_resume(folder, tmp_path, monkeypatch):
    monkeypatch.setattr(table2, "_policy_available", lambda: False)  # the rules only here
    out = tmp_path / "t2"
    assert _bench("--instances", str(folder), "--out", str(out)) == 0
    rows = _rows(out / "results.csv")
    assert len(rows) == 2 * 2 * 2 * N_THRESHOLDS
    keys = {table2._key(r) for r in rows}
    assert len(keys) == len(rows)
    assert {(r["method"], r["objective"]) for r in rows} == {("lpt", "cmax"), ("spt", "csum")}
    assert {r["threshold"] for r in rows} == {"once", "20", "15", "10", "7.5"}
    assert not any(r["error"] for r in rows)
    groups: dict[tuple, set] = {}
    for r in rows:
        reg = 100 * (float(r["realized"]) - float(r["hindsight"])) / float(r["hindsight"])
        assert float(r["regret"]) == pytest.approx(reg, abs=1e-4)
        groups.setdefault((r["instance"], r["objective"], r["variance"]), set()).add(r["hindsight"])
        if r["threshold"] == "once":
            assert r["replans"] == "0"
    assert all(len(h) == 1 for h in groups.values())  # one hindsight per group
    # one row recomputed through the public API with the documented seed
    r = next(x for x in rows if x["threshold"] == "10" and x["variance"] == "high"
             and x["objective"] == "cmax")
    est = Instance.load(folder / f"{r['instance']}.json")
    true = realize(est, "high", table2.truth_seed(r["instance"], 0))
    solver, future = registry.replanning_solvers("lpt", est)
    sim = simulate(est, true, solver, "cmax", threshold=10.0, hindsight=future)
    assert float(r["realized"]) == pytest.approx(sim.realized, abs=1e-5)
    assert int(r["replans"]) == sim.n_replans
    text = (out / "report.md").read_text().splitlines()
    assert text[0] == "# matap bench: table2" and text[2] == "Produced by:"
    assert text[5].startswith("matap bench table2") and text[8].startswith("Machine: ")
    assert any("Which rule is best" in x for x in text)
    assert (out / "regret.png").stat().st_size > 0 and (out / "rules.csv").exists()

    # rerun: nothing recomputed
    real_run_group = table2.run_group

    def boom(g):
        raise AssertionError("recomputed a finished row")

    monkeypatch.setattr(table2, "run_group", boom)
    assert _bench("--instances", str(folder), "--out", str(out)) == 0
    assert len(_rows(out / "results.csv")) == len(rows)
    monkeypatch.setattr(table2, "run_group", real_run_group)

    # a run stopped part-way: exactly the missing rows are computed, hindsight reused
    lines = (out / "results.csv").read_text().splitlines()
    (out / "results.csv").write_text("\n".join(lines[:-3]) + "\n" + lines[-3][:20])  # torn
    calls = []
    real = table2.run_group

    def counting(g):
        calls.append(g)
        return real(g)

    monkeypatch.setattr(table2, "run_group", counting)
    assert _bench("--instances", str(folder), "--out", str(out)) == 0
    assert sum(len(g.thresholds) for g in calls) == 3
    assert all(g.hindsight is not None for g in calls)
    again = _rows(out / "results.csv")
    assert sorted(table2._key(x) for x in again) == sorted(keys)
    by = {table2._key(x): x for x in again}
    for x in rows:
        assert by[table2._key(x)]["realized"] == x["realized"]


def test_limit_instances_and_objective_with_the_preset(tmp_path, monkeypatch):
    monkeypatch.setattr(table2, "_policy_available", lambda: False)  # the rules only here
    monkeypatch.setattr(table2, "TICKETS", (3,))
    out = tmp_path / "t2"
    assert _bench("--limit-instances", "2", "--objective", "cmax", "--out", str(out),
                  "--instance-cache", str(tmp_path / "cache")) == 0
    rows = _rows(out / "results.csv")
    assert len({r["instance"] for r in rows}) == 2
    assert len(rows) == 2 * 2 * N_THRESHOLDS and {r["objective"] for r in rows} == {"cmax"}
    assert len(list((tmp_path / "cache").glob("t2-3t*/*.json"))) == 2  # folder: set + profile
    assert "capped at 2" in (out / "report.md").read_text()


def test_methods_flag_adds_rows_for_every_objective(folder, tmp_path, monkeypatch):
    monkeypatch.setitem(registry.METHODS, "fake-rule", "matap.heuristics.rules:solve_fcfs")
    out = tmp_path / "t2"
    assert _bench("--instances", str(folder), "--limit-instances", "1", "--out", str(out),
                  "--methods", "fake-rule,lpt", "--objective", "csum") == 0
    rows = _rows(out / "results.csv")
    assert {(r["method"], r["objective"]) for r in rows} == {("fake-rule", "csum"),
                                                             ("lpt", "csum")}
    assert len(rows) == 2 * 2 * N_THRESHOLDS
    assert "method `fake-rule`" in (out / "report.md").read_text()


def test_bad_input_is_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(table2, "TICKETS", (3,))
    base = ["--out", str(tmp_path / "x"), "--instance-cache", str(tmp_path / "c")]
    for extra in (["--scheduler", "tcp://x:1"], ["--limit-instances", "0"],
                  ["--objective", "both"], ["--methods", "nope"], ["--redo", " , "]):
        assert _bench(*base, *extra) == 2
        err = capsys.readouterr().err.strip()
        assert err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "x" / "results.csv").exists()


def test_policy_flag(tmp_path, capsys, monkeypatch):
    """``--methods policy`` adds the policy's rows where the learned model is installed (the
    case where it is not: test_policy_flag_without_the_learned_model)."""
    pytest.importorskip("torch")
    monkeypatch.setattr(table2, "TICKETS", (3,))
    args = ["--out", str(tmp_path / "x"), "--instance-cache", str(tmp_path / "c"),
            "--limit-instances", "1", "--objective", "cmax", "--methods", "policy"]
    assert _bench(*args) == 0
    rows = _rows(tmp_path / "x" / "results.csv")
    assert {r["method"] for r in rows} == {"policy"} and not any(r["error"] for r in rows)


def test_policy_flag_without_the_learned_model(tmp_path, capsys, monkeypatch):
    """Where the learned model's module cannot be imported, ``--methods policy`` is a one-line
    error naming it, before anything is written."""
    monkeypatch.setitem(registry.METHODS, "policy", "matap.learned.no_such_module:solve_greedy")
    monkeypatch.setattr(table2, "TICKETS", (3,))
    args = ["--out", str(tmp_path / "x"), "--instance-cache", str(tmp_path / "c"),
            "--limit-instances", "1", "--objective", "cmax", "--methods", "policy"]
    with pytest.raises(MatapInputError):
        registry.get("policy")
    assert _bench(*args) == 2
    err = capsys.readouterr().err.strip()
    assert "not available" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x" / "results.csv").exists()


def test_report_means_and_paper_figures(tmp_path):
    rng = np.random.default_rng(0)
    rows = []
    for k in range(3):
        for var in table2.VARIANCES:
            for t in table2.THRESHOLDS:
                rows.append({"instance": f"i{k}", "tickets": "40", "method": "spt",
                             "objective": "csum", "variance": var,
                             "threshold": table2.threshold_label(t),
                             "regret": float(rng.uniform(0, 20)),
                             "replans": int(rng.integers(0, 30)), "time_s": 0.1, "error": ""})
    rows[0] = {**rows[0], "error": "boom", "regret": ""}
    summ = table2.summarize(rows)
    ok = [r for r in rows if r["variance"] == "low" and r["threshold"] == "20" and not r["error"]]
    s = summ[("spt", "csum", 40, "low", "20")]
    assert s["n"] == len(ok) and math.isclose(s["regret"], np.mean([r["regret"] for r in ok]))
    assert summ[("spt", "csum", 40, "low", "once")]["failed"] == 1
    path = table2.write_report(tmp_path, {"40 tickets": {}}, rows, [], command="matap bench x")
    text = path.read_text()
    paper = table2.PAPER_TABLE2[("csum", 40, "high")]
    assert f"{paper[-1][0]:.2f}% ({paper[-1][1]})" in text
    assert f"{s['regret']:.2f}% ({s['replans']:.0f})" in text


def test_replan_trend_script_runs(capsys):
    from matap.bench.studies import replan_trend

    assert replan_trend.main(["--instances", "1", "--tickets", "4", "--thresholds",
                              "once,20,7.5", "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    assert set(d["thresholds"]) == {"once", "20", "7.5"} and "trend" in d
    assert d["thresholds"]["once"]["replans"] == 0


@pytest.mark.slow
def test_replan_trend_holds_for_lpt_on_12_instances():
    """Issue 8: 12 instances of 40 tickets, high variance, LPT: regret falls from planning once
    to 20 min to 7.5 min while the re-plans rise."""
    from matap.bench.studies.replan_trend import measure

    res = measure(12, 40, "high", "lpt", "cmax", (None, 20.0, 7.5))
    assert res["trend"]["regret_falls"] and res["trend"]["replans_rise"]


def test_policy_beside_the_rules_batched_hindsight_and_best_known(folder, tmp_path):
    """By default the policies run beside the rules; their hindsight (batched over the instances)
    is the value the one-by-one path computes; ``best_known`` is ls on the true times
    (recomputed here independently) and the ``vs best known`` regret uses the smaller of it and
    every method's hindsight, so it is never below what a plan on the true times allows."""
    pytest.importorskip("torch")
    out = tmp_path / "t2p"
    assert _bench("--instances", str(folder), "--out", str(out), "--objective", "cmax") == 0
    rows = _rows(out / "results.csv")
    from matap.bench.presets import POLICIES

    assert POLICIES == ["policy"]
    assert {r["method"] for r in rows} == {"lpt", *POLICIES}
    assert not any(r["error"] for r in rows)
    best = {(r["instance"], r["objective"], r["variance"]): float(r["best_known"])
            for r in _rows(out / "best.csv")}
    for r in rows:
        if r["method"] not in POLICIES or r["threshold"] != "once":
            continue
        est = Instance.load(folder / f"{r['instance']}.json")
        true = realize(est, r["variance"], table2.truth_seed(r["instance"], 0))
        _, future = registry.replanning_solvers(r["method"], est)
        from matap.plan import evaluate
        from matap.simulate import objective_of

        h = objective_of(true, evaluate(true, future(true, "cmax")).end, "cmax")
        assert float(r["hindsight"]) == pytest.approx(h, abs=1e-6)
        ls = registry.solve("ls", true, "cmax", iterations=table2.BEST_ITERATIONS).value
        assert best[(r["instance"], "cmax", r["variance"])] == pytest.approx(ls)
    summ = table2.summarize([{**r, "best_known": best[(r["instance"], r["objective"],
                                                        r["variance"])]} for r in rows])
    for k, s in summ.items():
        ref = [min([best[(r["instance"], "cmax", r["variance"])]]
                   + [float(x["hindsight"]) for x in rows if x["instance"] == r["instance"]
                      and x["variance"] == r["variance"]])
               for r in rows if (r["method"], r["variance"], r["threshold"]) == (k[0], k[3], k[4])]
        real = [float(r["realized"]) for r in rows
                if (r["method"], r["variance"], r["threshold"]) == (k[0], k[3], k[4])]
        want = np.mean([100 * (a - b) / b for a, b in zip(real, ref, strict=True)])
        assert s["regret_best"] == pytest.approx(want) and s["regret_best"] >= -1e-9
    text = (out / "report.md").read_text()
    assert "method `policy`" in text and "method `policy-nd`" not in text
    assert "ours vs best known" in text


def test_redo_drops_the_stored_rows_of_the_methods_named(folder, tmp_path):
    """``--redo M``: every stored row of M goes before the run; M runs again where it is
    asked for and vanishes from the table and the report where it is not (a renamed method),
    while the other methods' rows stay as they were (an empty list: test_bad_input_...)."""
    out = tmp_path / "t2r"
    common = ("--instances", str(folder), "--out", str(out), "--objective", "cmax")
    assert _bench(*common, "--methods", "lpt,spt") == 0
    before = _rows(out / "results.csv")
    assert {r["method"] for r in before} == {"lpt", "spt"}
    assert _bench(*common, "--methods", "lpt", "--redo", "spt") == 0
    after = _rows(out / "results.csv")
    assert {r["method"] for r in after} == {"lpt"}
    key = ("instance", "variance", "threshold", "realized")
    assert sorted(tuple(r[k] for k in key) for r in after) == sorted(
        tuple(r[k] for k in key) for r in before if r["method"] == "lpt")
    assert "method `spt`" not in (out / "report.md").read_text()
    assert _bench(*common, "--methods", "lpt,spt", "--redo", "spt") == 0
    again = _rows(out / "results.csv")
    assert sorted(tuple(r[k] for k in key) for r in again if r["method"] == "spt") == sorted(
        tuple(r[k] for k in key) for r in before if r["method"] == "spt")


def test_redo_with_an_objective_drops_only_that_objectives_rows(folder, tmp_path):
    """``--objective O --redo M`` recomputes M's rows of O only; M's rows of the other
    objective stay as they were, and the report, whose rows now come from two runs, lists both
    commands in order (``commands.txt``)."""
    out = tmp_path / "t2o"
    base = ("--instances", str(folder), "--out", str(out), "--methods", "lpt")
    assert _bench(*base) == 0
    before = _rows(out / "results.csv")
    assert {r["objective"] for r in before} == {"csum", "cmax"}
    (out / "commands.txt").unlink()  # a folder written before the log: seeded from report.md
    first = (out / "report.md").read_text().split("```")[1].strip()
    assert _bench(*base, "--objective", "csum", "--redo", "lpt") == 0
    after = _rows(out / "results.csv")
    key = ("instance", "objective", "variance", "threshold", "realized", "hindsight")
    assert sorted(tuple(r[k] for k in key) for r in after) == sorted(
        tuple(r[k] for k in key) for r in before)  # deterministic: the same values come back
    cmax_time = {(r["instance"], r["variance"], r["threshold"]): r["time_s"]
                 for r in before if r["objective"] == "cmax"}
    assert {(r["instance"], r["variance"], r["threshold"]): r["time_s"]
            for r in after if r["objective"] == "cmax"} == cmax_time  # not recomputed
    cmds = (out / "commands.txt").read_text().splitlines()
    assert len(cmds) == 2 and cmds[0] == first and "--redo lpt" in cmds[1]
    text = (out / "report.md").read_text()
    assert "Produced by (in this order" in text
    assert text.index(cmds[0]) < text.index(cmds[1])
