"""``matap bench`` planning: repeated methods and objectives run once, config values checked
before anything runs (one line naming the key or value, exit 2, nothing written)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from helpers import tiny_instances

from matap.cli import main


@pytest.fixture(scope="module")
def insts(tmp_path_factory) -> Path:
    return tiny_instances(tmp_path_factory.mktemp("inst"))


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _keys(path: Path) -> list[tuple[str, str, str]]:
    return sorted((r["instance"], r["method"], r["objective"]) for r in _rows(path))


def _config(tmp_path: Path, doc: dict) -> str:
    p = tmp_path / "cfg.json"
    p.write_text(json.dumps(doc))
    return str(p)


def _bench(*args: str, workers: str = "1") -> int:
    return main(["bench", *args, "--workers", workers, "--no-progress", "--no-gantt"])


def boom_with_option(inst, objective, *, time_limit=None, seed=0, level: int = 1):
    """A test method with an option that fails for a reason other than its option."""
    raise ValueError("the boom method always fails")


def test_a_method_repeated_in_the_flag_runs_once(insts: Path, tmp_path: Path, capsys):
    out = tmp_path / "b"
    assert _bench("--instances", str(insts), "--methods", "fcfs,spt,fcfs", "--objective", "cmax",
                  "--out", str(out)) == 0
    assert "(6 results)" in capsys.readouterr().out
    keys = _keys(out / "results.csv")
    assert len(keys) == len(set(keys)) == 6
    assert {k[1] for k in keys} == {"fcfs", "spt"}


def test_methods_and_objectives_repeated_in_a_config_run_once(insts: Path, tmp_path: Path,
                                                              capsys):
    cfg = _config(tmp_path, {"parts": [{"label": "p", "instances": str(insts),
                                        "methods": ["fcfs", "fcfs"],
                                        "objectives": ["cmax", "csum", "cmax"]}]})
    out = tmp_path / "b"
    assert _bench(cfg, "--out", str(out)) == 0
    assert "(6 results)" in capsys.readouterr().out
    keys = _keys(out / "results.csv")
    assert len(keys) == len(set(keys)) == 6
    assert _bench(cfg, "--out", str(out)) == 0  # a rerun: the same rows, nothing compacted
    assert _keys(out / "results.csv") == keys


def test_the_same_job_in_two_parts_is_one_row(insts: Path, tmp_path: Path, capsys):
    part = {"instances": str(insts), "methods": ["fcfs"], "objectives": ["cmax"]}
    cfg = _config(tmp_path, {"parts": [dict(part, label="a"), dict(part, label="b")]})
    assert _bench(cfg, "--out", str(tmp_path / "b")) == 0
    assert "(3 results)" in capsys.readouterr().out
    assert len(_rows(tmp_path / "b" / "results.csv")) == 3


BAD_CONFIGS = {
    "label-int": ({"label": 5}, "parts[0].label"),
    "label-empty": ({"label": " "}, "parts[0].label"),
    "option-type": ({"options": {"fcfs": {"agent_choice": 5}}}, "options.fcfs.agent_choice"),
    "option-value": ({"options": {"fcfs": {"agent_choice": "nonsense"}}},
                     "options.fcfs.agent_choice"),
    "option-bool-for-int": ({"methods": ["ls"], "options": {"ls": {"restart_after": True}}},
                            "options.ls.restart_after"),
    "option-infinite": ({"methods": ["ls"], "options": {"ls": {"temperature": 1e400}}},
                        "options.ls.temperature"),
    "option-value-beside-iterations": (
        {"methods": ["ls"], "options": {"ls": {"iterations": 10, "start": "nope"}}},
        "options.ls.start"),
}


@pytest.mark.parametrize("change,names", BAD_CONFIGS.values(), ids=BAD_CONFIGS)
def test_bad_config_values_are_one_line_and_write_nothing(insts: Path, tmp_path: Path, capsys,
                                                          change: dict, names: str):
    part = {"label": "p", "instances": str(insts), "methods": ["fcfs"], "objectives": ["cmax"]}
    cfg = _config(tmp_path, {"parts": [{**part, **change}]})
    out = tmp_path / "b"
    assert _bench(cfg, "--out", str(out)) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and names in err[0] and "internal error" not in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("doc,names", [
    ({"name": [1, 2]}, "name"),
    ({"description": 3}, "description"),
], ids=["name-list", "description-int"])
def test_bad_config_names_are_one_line(insts: Path, tmp_path: Path, capsys, doc: dict,
                                       names: str):
    part = {"label": "p", "instances": str(insts), "methods": ["fcfs"], "objectives": ["cmax"]}
    cfg = _config(tmp_path, {**doc, "parts": [part]})
    assert _bench(cfg, "--out", str(tmp_path / "b")) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and f"config: {names}" in err[0], err
    assert not (tmp_path / "b").exists()


def test_two_parts_with_one_label_are_refused(insts: Path, tmp_path: Path, capsys):
    part = {"label": "same", "instances": str(insts), "methods": ["fcfs"]}
    cfg = _config(tmp_path, {"parts": [part, dict(part, methods=["spt"])]})
    assert _bench(cfg, "--out", str(tmp_path / "b")) == 2
    err = capsys.readouterr().err.strip()
    assert "parts[1].label" in err and "parts[0]" in err and "\n" not in err
    assert not (tmp_path / "b").exists()


def test_one_job_with_two_settings_is_refused_before_anything_runs(insts: Path, tmp_path: Path,
                                                                   capsys):
    part = {"instances": str(insts), "methods": ["fcfs"], "objectives": ["cmax"]}
    cfg = _config(tmp_path, {"parts": [dict(part, label="a", time_limit=5),
                                       dict(part, label="b", time_limit=7)]})
    assert _bench(cfg, "--out", str(tmp_path / "b")) == 2
    err = capsys.readouterr().err.strip()
    assert "parts[1]" in err and "parts[0]" in err and "time_limit" in err and "\n" not in err
    assert not (tmp_path / "b").exists()


def test_good_option_values_pass_the_probe_and_are_stored(insts: Path, tmp_path: Path):
    cfg = _config(tmp_path, {"parts": [{"label": "p", "instances": str(insts),
                                        "methods": ["fcfs", "ls"], "objectives": ["cmax"],
                                        "options": {"fcfs": {"agent_choice": "arrival"},
                                                    "ls": {"iterations": 20, "start": "spt"}}}]})
    out = tmp_path / "b"
    assert _bench(cfg, "--out", str(out)) == 0
    rows = _rows(out / "results.csv")
    assert len(rows) == 6 and {r["status"] for r in rows} == {"feasible"}
    assert {json.loads(r["options"]).get("agent_choice") for r in rows
            if r["method"] == "fcfs"} == {"arrival"}


def test_a_failure_not_naming_an_option_is_left_to_the_run(insts: Path, tmp_path: Path,
                                                           monkeypatch, capsys):
    """The probe stops a run only for an error that names an option: a method that fails for
    another reason runs, and its failure is recorded as before (exit 1)."""
    from matap import methods as registry

    monkeypatch.setitem(registry.METHODS, "boomopt", f"{__name__}:boom_with_option")
    cfg = _config(tmp_path, {"parts": [{"label": "p", "instances": str(insts),
                                        "methods": ["boomopt"], "objectives": ["cmax"],
                                        "options": {"boomopt": {"level": 3}}}]})
    assert _bench(cfg, "--out", str(tmp_path / "b")) == 1
    rows = _rows(tmp_path / "b" / "results.csv")
    assert len(rows) == 3 and all("boom" in r["error"] for r in rows)


def test_the_probe_in_worker_processes_names_the_value(insts: Path, tmp_path: Path, capsys):
    """With several workers the probes run in a pool; the first bad value (config order) is
    named, whatever process finds it first."""
    cfg = _config(tmp_path, {"parts": [
        {"label": "a", "instances": str(insts), "methods": ["fcfs", "spt"],
         "objectives": ["cmax", "csum"],
         "options": {"fcfs": {"agent_choice": "bad1"}, "spt": {"agent_choice": "bad2"}}}]})
    assert _bench(cfg, "--out", str(tmp_path / "b"), workers="2") == 2
    err = capsys.readouterr().err.strip()
    assert "parts[0].options.fcfs.agent_choice" in err and "bad1" in err and "\n" not in err
    assert not (tmp_path / "b").exists()
