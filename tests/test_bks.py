"""matap-lib: the bks file is only ever changed by confirmed plans and proven bounds; a row no
plan supports is named and refused; the shipped library's stored plans score their rows."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from matap.bench import bks
from matap.cli import main
from matap.errors import MatapInputError
from matap.formulations import enum
from matap.instance import Instance
from matap.plan import Plan, evaluate


@pytest.fixture
def libset(tmp_path: Path) -> Path:
    spec = bks.SetSpec("tiny", bks._ag(2, 2, 1, 1), ((2, 0), (3, 1)))
    bks.build(tmp_path, [spec])
    return tmp_path / "tiny"


def _rows(d: Path) -> dict:
    return {(r.instance, r.objective): r for r in bks.read_bks(d / "bks.csv")}


def test_improve_keeps_only_confirmed_values_and_proven_bounds(libset: Path) -> None:
    runs = bks.improve_set(libset, ["fcfs"], ["cmax", "csum"], None, progress=False)
    first = _rows(libset)
    assert len(first) == 4 and len(runs) == 4
    bks.improve_set(libset, ["cpsat"], ["cmax", "csum"], 30, progress=False)
    rows = _rows(libset)
    for (name, obj), r in rows.items():
        inst = Instance.load(bks.instance_path(libset, name))
        opt = enum.solve(inst, obj)
        assert r.value == pytest.approx(opt.value)  # cpsat proves these tiny ones
        assert r.value <= first[(name, obj)].value + 1e-9
        assert r.bound <= opt.value + 1e-9
        assert r.status == "proven"
        plan = Plan.load(bks.plan_path(libset, name, obj), inst)
        assert evaluate(inst, plan).objective(obj) == pytest.approx(r.value)
    bks.verify_set(libset)


def test_from_best_starts_hinted_methods_from_the_stored_plan(libset: Path, monkeypatch) -> None:
    """``from_best``: a method declaring ``hint`` gets the stored best plan (a Plan of this
    instance); the pooled relaxation's proven bound is accepted, never above the optimum."""
    from matap import methods as registry

    bks.build(libset.parent, [bks.SetSpec("four", bks._ag(2, 2, 1, 1), ((4, 0), (4, 1)))])
    libset = libset.parent / "four"  # four tickets: fcfs is not proven by the bounds
    bks.improve_set(libset, ["fcfs"], ["cmax"], None, progress=False)
    assert any(r.status == "open" for r in _rows(libset).values())
    seen = []
    real = registry.solve

    def spy(name, inst, objective, **kw):
        seen.append(kw.get("hint"))
        return real(name, inst, objective, **kw)

    monkeypatch.setattr(registry, "solve", spy)
    bks.improve_set(libset, ["pooled"], ["cmax"], 10, progress=False, from_best=True)
    assert seen and all(isinstance(h, Plan) for h in seen)
    for (name, obj), r in _rows(libset).items():
        inst = Instance.load(bks.instance_path(libset, name))
        opt = enum.solve(inst, obj)
        assert r.value >= opt.value - 1e-9 and r.bound <= opt.value + 1e-9
    bks.verify_set(libset)


def test_a_worse_method_changes_nothing(libset: Path) -> None:
    bks.improve_set(libset, ["cpsat"], ["csum"], 30, progress=False)
    before = (libset / "bks.csv").read_text()
    bks.improve_set(libset, ["fcfs"], ["csum"], None, progress=False)
    assert (libset / "bks.csv").read_text() == before


def _tamper(d: Path, column: str, f) -> int:
    path = d / "bks.csv"
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    rows[1][column] = f(rows[1])
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=bks.COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return 3  # line of rows[1]


@pytest.mark.parametrize("column,edit,word", [
    ("value", lambda r: str(float(r["value"]) * 0.9), "claimed"),
    ("bound", lambda r: str(float(r["value"]) * 1.5), "bound"),
    ("status", lambda r: "proven" if r["status"] == "open" else "open", "status"),
])
def test_a_hand_edited_row_is_named_and_refused(libset: Path, capsys, column, edit, word) -> None:
    bks.improve_set(libset, ["spt"], ["cmax", "csum"], None, progress=False)
    line = _tamper(libset, column, edit)
    tampered = (libset / "bks.csv").read_text()
    with pytest.raises(MatapInputError, match=f"bks.csv:{line} .*{word}"):
        bks.verify_set(libset)
    rc = main(["bench", "bks", "--instances", str(libset), "--methods", "spt", "--no-progress",
               "--out", str(libset.parent / "rep")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and f"bks.csv:{line}" in err and "\n" not in err
    assert (libset / "bks.csv").read_text() == tampered  # nothing changed


def test_a_missing_plan_is_refused(libset: Path) -> None:
    bks.improve_set(libset, ["spt"], ["cmax"], None, progress=False)
    r = bks.read_bks(libset / "bks.csv")[0]
    bks.plan_path(libset, r.instance, "cmax").unlink()
    with pytest.raises(MatapInputError, match="no plan"):
        bks.verify_set(libset)


def test_cli_writes_report(libset: Path, tmp_path: Path) -> None:
    out = tmp_path / "rep"
    rc = main(["bench", "bks", "--instances", str(libset), "--methods", "spt,lpt", "--objective",
               "cmax", "--no-progress", "--out", str(out)])
    assert rc == 0
    text = (out / "report.md").read_text()
    assert "spt gap %" in text and "best known vs bound" in text and "Produced by" in text
    assert main(["bench", "bks", "--instances", str(libset), "--methods", "nope"]) == 2


def _shipped_sets(big: bool):
    root = bks.LIB / bks.VERSION
    if not root.is_dir():
        return []
    return [d for d in bks.set_dirs(root) if big == ("200t" in d.name or "100t" in d.name
                                                      or "80t" in d.name)]


@pytest.mark.parametrize("d", _shipped_sets(False), ids=lambda d: d.name)
def test_shipped_library_plans_score_their_rows(d: Path) -> None:
    rows = bks.verify_set(d)  # every stored plan re-scored by the evaluator
    names = bks.instance_names(d)
    assert len(names) >= 8
    assert {(r.instance, r.objective) for r in rows} == {(n, o) for n in names for o in bks.OBJECTIVES}


@pytest.mark.slow
@pytest.mark.parametrize("d", _shipped_sets(True), ids=lambda d: d.name)
def test_shipped_library_plans_score_their_rows_large(d: Path) -> None:
    bks.verify_set(d)


def test_copy_of_shipped_small_set_resists_tampering(tmp_path: Path) -> None:
    src = bks.LIB / bks.VERSION / "small"
    if not (src / "bks.csv").exists():
        pytest.skip("library not built")
    d = tmp_path / "small"
    shutil.copytree(src, d)
    _tamper(d, "value", lambda r: str(float(r["value"]) - 1.0))
    with pytest.raises(MatapInputError, match="bks.csv:3"):
        bks.verify_set(d)


def test_a_run_on_one_set_reports_every_set_of_its_version(tmp_path: Path) -> None:
    specs = [bks.SetSpec(n, bks._ag(2, 2, 1, 1), ((2, k),)) for k, n in enumerate(("one", "two"))]
    bks.build(tmp_path / "v9", specs)
    out = tmp_path / "rep"
    for name in ("one", "two"):
        assert main(["bench", "bks", "--instances", str(tmp_path / "v9" / name), "--methods", "spt",
                     "--no-progress", "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "| one |" in text and "| two |" in text
