"""Improved teacher entries (``matap train --improve-passes``, ``train.improve_entry``) and
parallel teacher data (``--teacher-workers``): an improved entry's plan, order and value agree
with each other by the numpy MDP and the evaluator, it is never worse than the teacher's and
unchanged where there is nothing to improve; a run with two workers writes the same entries
as one; the JSON-lines caches survive a torn last line."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from matap.datacenter import generate  # noqa: E402
from matap.errors import MatapInputError  # noqa: E402
from matap.heuristics.rules import decode_nondelay, join_agents  # noqa: E402
from matap.learned.keep import improve_order  # noqa: E402
from matap.learned.train import (  # noqa: E402
    TrainConfig,
    _by_seed,
    improve_entry,
    teacher_order,
    teacher_plan_nd,
    train,
)
from matap.mdp import State  # noqa: E402
from matap.plan import Plan, evaluate  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _replay(inst, order: list[int]) -> Plan:
    """The plan of a non-delay order by the numpy MDP (join agents)."""
    state = State(inst, safe=True)
    for t in order:
        state.step(t, join_agents(state, t))
    return state.plan()


def _order_entry(inst, seed: int, objective: str) -> dict:
    """A teacher entry holding a random non-delay order (often improvable)."""
    rng = np.random.default_rng(seed)
    st_ = State(inst, safe=True)
    decode_nondelay(st_, rng.permutation(inst.n_tasks))
    order = [t for t, _ in st_.actions]
    plan = _replay(inst, order)
    return {"seed": seed, "value": evaluate(inst, plan).objective(objective), "fcfs": 1.0,
            "sequences": [list(map(int, q)) for q in plan.sequences], "order": order,
            "focus": [0]}


def _rule_entry(inst, seed: int, objective: str) -> dict:
    plan, val, follow = teacher_plan_nd(inst, objective)
    return {"seed": seed, "value": val, "fcfs": 1.0, "follow": follow,
            "sequences": [list(map(int, q)) for q in plan.sequences]}


def _check(inst, d: dict, e: dict, objective: str, passes: int) -> None:
    assert e["value"] <= d["value"] + 1e-9
    assert e["improve_passes"] == passes
    if e["improved"] == 0:
        assert {k: v for k, v in e.items() if k not in ("improved", "improve_passes")} == d
        return
    assert 1 <= e["improved"] <= passes and e["value"] < d["value"] - 1e-9
    assert e["teacher_value"] == d["value"] and "follow" not in e and "focus" not in e
    plan = Plan.from_lists(e["sequences"])
    assert evaluate(inst, plan).objective(objective) == pytest.approx(e["value"])
    numpy_plan = _replay(inst, e["order"])  # the order rebuilds the plan, by the numpy MDP
    assert [list(s) for s in numpy_plan.sequences] == e["sequences"]
    best = improve_order(inst, teacher_order(inst, d), objective, passes=passes)[1]
    assert e["value"] == pytest.approx(best)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), tickets=st.integers(2, 6),
       objective=st.sampled_from(["cmax", "csum"]), rule=st.booleans())
def test_an_improved_entry_agrees_with_itself_and_is_never_worse(seed: int, tickets: int,
                                                                 objective: str,
                                                                 rule: bool) -> None:
    inst = generate(tickets, agents=AG, seed=seed)
    d = (_rule_entry if rule else _order_entry)(inst, seed, objective)
    _check(inst, d, improve_entry(inst, d, objective, 3), objective, 3)


def test_random_orders_are_improved_and_entries_without_an_order_are_not() -> None:
    improved = 0
    for seed in range(6):
        inst = generate(6, agents=AG, seed=seed)
        d = _order_entry(inst, seed, "cmax")
        e = improve_entry(inst, d, "cmax", 2)
        _check(inst, d, e, "cmax", 2)
        improved += e["improved"] > 0
        assert improve_entry(inst, d, "cmax", 0) == {**d, "improved": 0, "improve_passes": 0}
        no_order = {k: v for k, v in d.items() if k != "order"}  # e.g. an ls plan
        assert improve_entry(inst, no_order, "cmax", 2) == {**no_order, "improved": 0,
                                                            "improve_passes": 2}
    assert improved >= 3  # the improving branch is what the checks above exercise


def _run(path, workers: int, **kw) -> None:
    kw = {"improve_passes": 2, **kw}
    cfg = TrainConfig(objective="cmax", model="tiny", tickets=[5, 3], agents=AG,
                      teacher="best-nd", instances=6, epochs=1, batch=3, val=2, val_every=2,
                      threads=1, nondelay=True, follow=True,
                      teacher_workers=workers, model_overrides={"features": 3, "agents": "join"},
                      **kw)
    train(cfg, path, progress=False, log=lambda *_: None)


def test_two_teacher_workers_write_the_entries_of_one_and_a_rerun_reuses_them(tmp_path
                                                                           ) -> None:
    _run(tmp_path / "one", 1)
    _run(tmp_path / "two", 2, keep_sets=True)
    for name in ("teacher.jsonl", "improved.jsonl"):
        one, two = _by_seed(tmp_path / "one" / name), _by_seed(tmp_path / "two" / name)
        assert sorted(one) == list(range(1_000_000, 1_000_006)) and one == two
    teacher = _by_seed(tmp_path / "one" / "teacher.jsonl")
    improved = _by_seed(tmp_path / "one" / "improved.jsonl")
    assert all(improved[s]["value"] <= teacher[s]["value"] + 1e-9 for s in teacher)
    keep = _by_seed(tmp_path / "two" / "keep.jsonl")  # the sets are those of the improved orders
    assert all(keep[s]["keep"] is not None for s in keep)
    before = {n: (tmp_path / "two" / n).read_text() for n in ("teacher.jsonl", "improved.jsonl")}
    _run(tmp_path / "two", 2, keep_sets=True)  # a rerun computes nothing again
    assert all((tmp_path / "two" / n).read_text() == t for n, t in before.items())
    _run(tmp_path / "one", 1, improve_passes=1)  # another number of passes: improved again
    again = _by_seed(tmp_path / "one" / "improved.jsonl")
    assert sorted(again) == sorted(teacher) and all(e["improve_passes"] == 1
                                                    for e in again.values())


def test_a_torn_last_cache_line_is_dropped_and_a_bad_one_before_it_is_an_error(tmp_path
                                                                             ) -> None:
    p = tmp_path / "teacher.jsonl"
    good = "".join(json.dumps({"seed": s, "value": 1.0}) + "\n" for s in (1, 2))
    p.write_text(good + '{"seed": 3, "val')
    assert sorted(_by_seed(p)) == [1, 2]
    assert p.read_text() == good  # cut off, so the next entry starts on its own line
    p.write_text('{"seed": 1\n' + good)
    with pytest.raises(MatapInputError, match="line 1 is not JSON"):
        _by_seed(p)


@pytest.mark.parametrize("extra, flag", [
    (["--improve-passes", "2"], "--improve-passes"),
    (["--improve-passes", "-1", "--nondelay", "--follow"], "--improve-passes"),
    (["--teacher-workers", "0"], "--teacher-workers"),
])
def test_bad_improve_and_worker_flags_are_one_line_and_exit_2(tmp_path, capsys, extra,
                                                              flag) -> None:
    from matap.cli import main

    argv = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--teacher", "best-nd", *extra,
            "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_a_damaged_teacher_cache_is_one_line_and_exit_2_and_kept(tmp_path, capsys) -> None:
    from matap.cli import main

    run = tmp_path / "r"
    run.mkdir()
    bad = '{"seed": 1\n{"seed": 2}\n'
    (run / "teacher.jsonl").write_text(bad)
    argv = ["train", "--objective", "cmax", "--model", "tiny", "--tickets", "4", "--agents",
            "DR=2,HW=2,WR=1,WS=1", "--instances", "2", "--epochs", "1", "--val", "1",
            "--threads", "1", "--no-progress", "--teacher", "best-nd", "--out", str(run)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "teacher.jsonl: line 1" in err and "Traceback" not in err and err.count("\n") == 1
    assert (run / "teacher.jsonl").read_text() == bad  # nothing lost


def test_fit_check_scores_a_runs_checkpoint_on_its_own_plans(tmp_path, capsys) -> None:
    from matap.bench.studies import fit_check
    from matap.learned.train import load_model

    _run(tmp_path / "r", 1)
    cfg, insts, ents = fit_check.entries(tmp_path / "r")
    assert ents and all(e["order"] for e in ents)  # the first shape, 5 tickets, with orders
    assert all(i.n_tasks == len(e["order"]) for i, e in zip(insts, ents, strict=True))
    r = fit_check.fit(load_model(tmp_path / "r" / "last.pt")[0], insts, ents, "cmax", True)
    assert 0.0 <= r["teacher_forced"] <= 1.0 and 0.0 <= r["deviations"] <= len(ents[0]["order"])
    assert fit_check.main([str(tmp_path / "r"), str(tmp_path / "r" / "last.pt")]) == 0
    assert "greedy" in capsys.readouterr().out
    assert fit_check.main([str(tmp_path / "none"), "x.pt"]) == 2


def test_a_rerun_without_resume_keeps_the_previous_runs_checkpoints(tmp_path) -> None:
    """Running a finished run's command again starts over (reusing the teacher caches) and
    keeps the earlier checkpoints and log in replaced/1, replaced/2, ...: nothing is lost."""
    _run(tmp_path / "r", 1)
    first = {f: (tmp_path / "r" / f).read_bytes() for f in ("last.pt", "log.csv")}
    _run(tmp_path / "r", 1)
    _run(tmp_path / "r", 1)
    for k in (1, 2):
        assert (tmp_path / "r" / "replaced" / str(k) / "last.pt").exists()
    assert {f: (tmp_path / "r" / "replaced" / "1" / f).read_bytes() for f in first} == first
    assert (tmp_path / "r" / "last.pt").exists() and not (tmp_path / "r" / "replaced" / "3").exists()
