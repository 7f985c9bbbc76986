"""Resuming ``matap bench``: stored rows are re-scored against their plans; rows that are damaged,
inconsistent or not backed by their plan are recomputed, and only those (docs/reliability.md)."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
from helpers import tiny_instances

import matap.bench.runner as rmod
from matap.cli import main

METHODS = "fcfs,spt,enum"


@pytest.fixture(scope="module")
def insts(tmp_path_factory) -> Path:
    return tiny_instances(tmp_path_factory.mktemp("inst"))


@pytest.fixture(scope="module")
def clean(insts: Path, tmp_path_factory) -> Path:
    """A finished run (the reference every resumed run must end equal to)."""
    out = tmp_path_factory.mktemp("clean") / "b"
    assert _bench(insts, out) == 0
    return out


def _bench(insts: Path, out: Path) -> int:
    return main(["bench", "--instances", str(insts), "--methods", METHODS, "--objective", "cmax",
                 "--workers", "1", "--time-limit", "30", "--out", str(out), "--no-progress",
                 "--no-gantt"])


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _values(out: Path) -> list[tuple]:
    return sorted((r["instance"], r["method"], r["objective"], r["value"], r["bound"],
                   r["status"]) for r in _rows(out / "results.csv"))


def _edit(out: Path, key: tuple[str, str], **cells: str) -> None:
    """Set ``cells`` of the row of (instance, method) in ``out/results.csv``."""
    p = out / "results.csv"
    rows = _rows(p)
    for r in rows:
        if (r["instance"], r["method"]) == key:
            r.update(cells)
    with p.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def _plan(out: Path, inst: str, method: str) -> Path:
    return out / "plans" / f"{inst}.{method}.cmax.json"


@pytest.fixture
def calls(monkeypatch) -> list[tuple]:
    """The (instance, method, objective) of every job the bench runs."""
    seen: list[tuple] = []
    real = rmod.run_job
    monkeypatch.setattr(rmod, "run_job", lambda job, inst: seen.append(job.key) or real(job, inst))
    return seen


def test_a_rerun_of_an_untouched_folder_recomputes_nothing(clean: Path, tmp_path: Path,
                                                           calls: list, capsys, insts: Path):
    out = tmp_path / "b"
    shutil.copytree(clean, out)
    assert _bench(insts, out) == 0
    assert calls == [] and "warning" not in capsys.readouterr().err
    assert _values(out) == _values(clean)


def test_tampered_rows_and_swapped_plans_are_recomputed_and_only_they(
        clean: Path, tmp_path: Path, calls: list, capsys, insts: Path):
    out = tmp_path / "b"
    shutil.copytree(clean, out)
    _edit(out, ("s0", "fcfs"), value="-5")  # a value no plan can have
    _edit(out, ("s1", "spt"), value="abc")  # unparsable: once a crash
    _edit(out, ("s2", "spt"), value="1")  # a plausible value its plan does not score
    _edit(out, ("s0", "enum"), bound="1e9")  # a bound above the value
    shutil.copy(_plan(out, "s1", "fcfs"), _plan(out, "s2", "enum"))  # another instance's plan
    shutil.copy(_plan(out, "s1", "fcfs"), _plan(out, "s1", "enum"))  # fcfs's plan in enum's slot
    assert _bench(insts, out) == 0
    assert sorted(calls) == sorted([("s0", "fcfs", "cmax"), ("s1", "spt", "cmax"),
                                    ("s2", "spt", "cmax"), ("s0", "enum", "cmax"),
                                    ("s2", "enum", "cmax"), ("s1", "enum", "cmax")])
    assert "warning" in capsys.readouterr().err
    assert _values(out) == _values(clean)
    rows = _rows(out / "results.csv")
    assert len(rows) == 9 and all(r["end"] == "ok" for r in rows)


def test_an_optimal_row_whose_bound_differs_from_its_value_is_recomputed(
        clean: Path, tmp_path: Path, calls: list, insts: Path):
    out = tmp_path / "b"
    shutil.copytree(clean, out)
    row = next(r for r in _rows(out / "results.csv") if r["method"] == "enum")
    assert row["status"] == "optimal"
    _edit(out, (row["instance"], "enum"), bound=str(float(row["value"]) / 2))
    assert _bench(insts, out) == 0
    assert calls == [(row["instance"], "enum", "cmax")]
    assert _values(out) == _values(clean)


def test_a_plan_swapped_for_an_equal_valued_one_of_another_method_is_recomputed(
        clean: Path, tmp_path: Path, calls: list, insts: Path):
    """The plan's own metadata names its method: another method's plan never backs a row, even
    when its value happens to be the same."""
    out = tmp_path / "b"
    shutil.copytree(clean, out)
    shutil.copy(_plan(out, "s0", "fcfs"), _plan(out, "s0", "spt"))
    fcfs = next(r["value"] for r in _rows(out / "results.csv")
                if (r["instance"], r["method"]) == ("s0", "fcfs"))
    _edit(out, ("s0", "spt"), value=fcfs)
    assert _bench(insts, out) == 0
    assert calls == [("s0", "spt", "cmax")]
    assert _values(out) == _values(clean)


def test_a_row_without_its_plan_file_is_kept(clean: Path, tmp_path: Path, calls: list,
                                             insts: Path):
    """Plans may be left out (of git, say): such a row is kept as it is, unless the row itself
    is inconsistent."""
    out = tmp_path / "b"
    shutil.copytree(clean, out)
    _plan(out, "s0", "fcfs").unlink()
    _plan(out, "s1", "fcfs").unlink()
    _edit(out, ("s1", "fcfs"), value="-5")
    assert _bench(insts, out) == 0
    assert calls == [("s1", "fcfs", "cmax")]
    assert _values(out) == _values(clean)


def test_rows_without_a_value_are_kept_as_they_are(insts: Path, tmp_path: Path, monkeypatch,
                                                   capsys):
    """A failed method's row (status unknown, no plan) is not recomputed by a rerun."""
    from matap import methods as registry

    monkeypatch.setitem(registry.METHODS, "boom", f"{__name__}:boom")
    args = ["bench", "--instances", str(insts), "--methods", "fcfs,boom", "--objective", "cmax",
            "--workers", "1", "--out", str(tmp_path / "b"), "--no-progress", "--no-gantt"]
    assert main(args) == 1
    before = _rows(tmp_path / "b" / "results.csv")
    seen: list = []
    real = rmod.run_job
    monkeypatch.setattr(rmod, "run_job", lambda job, inst: seen.append(job.key) or real(job, inst))
    assert main(args) == 1
    assert seen == [] and _rows(tmp_path / "b" / "results.csv") == before


def boom(inst, objective, *, time_limit=None, seed=0):
    """A test method that always fails."""
    raise RuntimeError("boom: this method always fails")


@pytest.mark.parametrize("row,ok", [
    ({"value": "12.5", "bound": "", "status": "feasible"}, True),
    ({"value": "12.5", "bound": "12.5", "status": "optimal"}, True),
    ({"value": "12.5", "bound": "10", "status": "feasible"}, True),
    ({"value": "", "bound": "10", "status": "unknown"}, True),
    ({"value": "", "bound": "", "status": "infeasible"}, True),
    ({"value": "abc", "bound": "", "status": "feasible"}, False),
    ({"value": "nan", "bound": "", "status": "feasible"}, False),
    ({"value": "inf", "bound": "", "status": "feasible"}, False),
    ({"value": "-5", "bound": "", "status": "feasible"}, False),
    ({"value": "12.5", "bound": "x", "status": "feasible"}, False),
    ({"value": "12.5", "bound": "13", "status": "feasible"}, False),
    ({"value": "12.5", "bound": "10", "status": "optimal"}, False),
])
def test_row_consistency(row: dict, ok: bool):
    full = {"instance": "s0", "method": "m", "objective": "cmax", "time_s": "0.1", "error": "",
            **row}
    assert (rmod.row_problem(full) is None) == ok
