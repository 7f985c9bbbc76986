"""The anytime trace (``trace=True`` of cpsat, lns, ls; :mod:`matap.anytime`): it changes no plan
and no value, and it is monotone with its last point the result's own.

The runs compared are deterministic: cpsat with 1 worker and no time limit (it proves the
optimum), lns from a deterministic start with a fixed number of repairs that each prove their
window, ls in iteration mode. Each pair of runs (with and without the trace) must return the
same plan, value and bound; the oracle for the trace's last point is the result itself.
"""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from matap import methods
from matap.anytime import Trace
from matap.datacenter import generate
from matap.errors import OptionError
from matap.randgen import random_instance

SMALL = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}

RUNS = {  # deterministic settings per method
    "cpsat": {"workers": 1},
    "lns": {"hint": "greedy", "iterations": 4, "window": 3, "time_limit": 60},
    "ls": {"iterations": 1500},
}


def _instances():
    return [("dc4s1", generate(4, agents=SMALL, seed=1)), ("dc5s2", generate(5, agents=SMALL, seed=2)),
            ("rand3", random_instance(3, n_tasks=6))]


def _seqs(plan):
    return [s.tolist() for s in plan.sequences]


def check_trace(res) -> None:
    """The trace's promises (matap.anytime) against the result it came with."""
    pts = res.meta["trace"]
    assert pts, "a traced run with a plan has at least its final point"
    times = [p[0] for p in pts]
    values = [p[1] for p in pts]
    bnds = [p[2] for p in pts]
    assert all(t >= 0 for t in times)
    assert times == sorted(times)
    assert all(b <= a + 1e-12 for a, b in zip(values, values[1:], strict=False))
    known = [b for b in bnds if b is not None]
    assert all(b >= a - 1e-12 for a, b in zip(known, known[1:], strict=False))
    assert all(b is None or b <= v + 1e-9 for v, b in zip(values, bnds, strict=True))
    assert values[-1] == pytest.approx(res.value, rel=1e-12)
    if res.bound is None:
        assert bnds[-1] is None
    else:
        assert bnds[-1] == pytest.approx(res.bound, rel=1e-12)
    assert times[-1] <= res.time_s + 1e-9  # the registry's clock starts just before the method's


@pytest.mark.parametrize("name", list(RUNS))
@pytest.mark.parametrize("objective", ["cmax", "csum"])
def test_trace_changes_no_plan_and_is_monotone(name: str, objective: str) -> None:
    for label, inst in _instances():
        opts = dict(RUNS[name])
        limit = opts.pop("time_limit", None)
        plain = methods.solve(name, inst, objective, time_limit=limit, seed=3, **opts)
        traced = methods.solve(name, inst, objective, time_limit=limit, seed=3, trace=True, **opts)
        assert "trace" not in plain.meta, label
        assert _seqs(traced.plan) == _seqs(plain.plan), label
        assert traced.value == plain.value, label
        assert traced.bound == plain.bound, label
        assert traced.status == plain.status, label
        check_trace(traced)


def test_cpsat_trace_starts_at_the_hint_and_ends_proven() -> None:
    inst = generate(5, agents=SMALL, seed=2)
    res = methods.solve("cpsat", inst, "cmax", seed=0, workers=1, trace=True)
    pts = res.meta["trace"]
    hint = methods.solve(res.meta["hint"], inst, "cmax")
    assert pts[0][1] == pytest.approx(hint.value)  # the start plan is the first incumbent
    assert res.status == "optimal" and pts[-1][1] == pytest.approx(pts[-1][2])


def test_time_limited_traces_keep_their_promises() -> None:
    """Under a time limit the runs are not reproducible, but each trace keeps its promises."""
    inst = generate(6, agents=SMALL, seed=0)
    for name, opts in (("cpsat", {"workers": 1}), ("lns", {}), ("ls", {})):
        res = methods.solve(name, inst, "csum", time_limit=0.6, seed=0, trace=True, **opts)
        check_trace(res)


def test_trace_is_an_option_only_of_the_traced_methods() -> None:
    for name in RUNS:
        assert methods.check_options(name, {"trace": True}).options["trace"] is False
    with pytest.raises(OptionError, match="trace"):
        methods.check_options("greedy", {"trace": True})


@given(st.floats(0, 100), st.lists(st.tuples(st.one_of(st.none(), st.floats(0, 50)),
                                               st.one_of(st.none(), st.floats(0, 1))), max_size=30))
def test_trace_points_are_monotone_whatever_is_added(opt, adds) -> None:
    """Any order of incumbents (>= the optimum) and valid bounds (<= it) gives a monotone trace
    whose value is the best incumbent added and whose bound is the best bound added."""
    tr = Trace(0.0)
    for dv, fb in adds:
        tr.add(None if dv is None else opt + dv, None if fb is None else opt * fb)
    pts = tr.points
    values = [p[1] for p in pts]
    assert values == sorted(values, reverse=True)
    known = [p[2] for p in pts if p[2] is not None]
    assert known == sorted(known)
    assert all(p[2] is None or p[2] <= p[1] for p in pts)
    seen_v = [opt + dv for dv, _ in adds if dv is not None]
    if seen_v:
        assert values[-1] == min(seen_v)
        seen_b = [opt * fb for dv, fb in adds if fb is not None]
        if known:
            assert known[-1] == max(seen_b)


# ---------------------------------------------------------------------- the study
def test_step_at_reads_the_last_point_at_or_before_each_time() -> None:
    from matap.bench.studies.anytime import step_at

    pts = [[0.5, 10.0, None], [1.0, 8.0, 2.0], [3.0, 7.0, 4.0]]
    times = [0.1, 0.5, 0.9, 1.0, 2.9, 3.0, 99.0]
    assert step_at(pts, times, 1) == [None, 10.0, 10.0, 8.0, 8.0, 7.0, 7.0]
    assert step_at(pts, times, 2) == [None, None, None, 2.0, 2.0, 4.0, 4.0]


def _tiny_set(tmp_path):
    """A matap-lib-like set of one 4-ticket instance whose bks.csv holds the enum optimum."""
    import gzip
    import json

    from matap.datacenter import generate_dict
    from matap.formulations import enum
    from matap.instance import Instance

    d = tmp_path / "set"
    (d / "instances").mkdir(parents=True)
    doc = generate_dict(4, agents=SMALL, seed=1)
    path = d / "instances" / "tiny.json.gz"
    path.write_bytes(gzip.compress(json.dumps(doc).encode()))
    opt = enum.solve(Instance.load(path), "cmax")
    assert opt.status == "optimal"
    (d / "bks.csv").write_text("instance,objective,value,bound,status,method,time_s,date\n"
                               f"tiny,cmax,{opt.value!r},{opt.value!r},proven,enum,0,2026-12-16\n")
    return d, opt.value


def test_study_writes_rows_resumes_without_recomputing_and_reports(tmp_path, monkeypatch,
                                                                   capsys) -> None:
    import csv
    import json

    from matap.bench.studies import anytime, run

    d, opt = _tiny_set(tmp_path)
    out = tmp_path / "out"
    argv = ["--instances", str(d), "--time-limit", "0.5", "--objectives", "cmax", "--out", str(out)]
    assert anytime.main(argv) == 0
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["method"] for r in rows) == ["cpsat", "lns", "ls"]
    for r in rows:
        assert r["end"] == "ok" and r["traced"] == "1"
        pts = json.loads(r["trace"])
        assert pts[-1][1] == pytest.approx(float(r["value"]))
        assert float(r["value"]) >= opt - 1e-9  # no method beats the enumerated optimum
        assert float(r["bks"]) == pytest.approx(opt)
        assert float(r["comb_bound"]) <= opt + 1e-9
    cp = next(r for r in rows if r["method"] == "cpsat")
    assert cp["status"] == "optimal" and float(cp["value"]) == pytest.approx(opt)
    report = (out / "report.md").read_text()
    assert "--time-limit 0.5" in report and "Machine:" in report
    assert "| cpsat | 1 |" in report and "1.0000" in report  # cpsat value / best known at the end
    png = out / "anytime-cmax.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = (out / "results.csv").read_text()

    def boom(*a, **k):
        raise AssertionError("a stored run was computed again")

    real_run = anytime.run_one
    monkeypatch.setattr(anytime, "run_one", boom)
    png.unlink()
    assert anytime.main(argv) == 0  # every row stored: nothing runs, the report is rewritten
    assert (out / "results.csv").read_text() == before
    assert png.exists()
    # the report divides by the library's best known value as it is now, not as it was when
    # the rows ran (here a best known value twice the optimum: cpsat's value is 0.5 of it)
    (d / "bks.csv").write_text("instance,objective,value,bound,status,method,time_s,date\n"
                               f"tiny,cmax,{2 * opt!r},,open,ls,0,2026-12-17\n")
    assert anytime.main(argv) == 0
    assert "| cpsat | 1 |" in (out / "report.md").read_text()
    assert "0.5000" in (out / "report.md").read_text()
    assert (out / "results.csv").read_text() == before
    # --redo METHOD:OBJECTIVE runs those rows again, and only those
    ran = []
    monkeypatch.setattr(anytime, "run_one", lambda *a, **k: ran.append(a) or real_run(*a, **k))
    assert anytime.main([*argv, "--redo", "cpsat:cmax"]) == 0
    assert [(a[2], a[3]) for a in ran] == [("cmax", "cpsat")]
    assert anytime.main([*argv, "--redo", "lns:csum"]) == 0  # no such stored row: nothing runs
    assert len(ran) == 1
    # other settings than the stored rows', or a bad flag: one line, exit 2
    assert run(lambda: anytime.main([*argv[:2], "--time-limit", "0.4", *argv[4:]]), "anytime") == 2
    capsys.readouterr()
    assert run(lambda: anytime.main([*argv, "--methods", "nosuch"]), "anytime") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("anytime: --methods") and "nosuch" in err[0]
    assert run(lambda: anytime.main(["--instances", str(tmp_path / "none"), "--out",
                                     str(tmp_path / "o2")]), "anytime") == 2
    assert not (tmp_path / "o2").exists()
