"""The benchmark runner: contract files, resume after a kill, Dask gives the same results."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from matap import datacenter as dc
from matap.bench.runner import COLUMNS, Job, Runner
from matap.cli import main

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def instances(tmp_path_factory):
    d = tmp_path_factory.mktemp("inst")
    out = {}
    for seed in range(3):
        name = f"dc-3t-s{seed}"
        inst = dc.generate(3, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed, name=name)
        inst.save(d / f"{name}.json")
        out[name] = inst
    return d, out


def _rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _strip(rows):
    return sorted((r["instance"], r["method"], r["objective"], r["value"], r["status"])
                  for r in rows)


def test_bench_writes_the_contract_files(instances, tmp_path):
    d, _ = instances
    out = tmp_path / "b"
    assert main(["bench", "--instances", str(d), "--methods", "fcfs,spt", "--objective", "csum",
                 "--out", str(out), "--no-progress"]) == 0
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == COLUMNS[:7] == ["instance", "method", "objective", "value", "bound",
                                          "status", "time_s"]
    rows = _rows(out / "results.csv")
    assert len(rows) == 6 and {r["status"] for r in rows} == {"feasible"}
    assert len(list((out / "plans").glob("*.json"))) == 6
    assert (out / "plans" / "dc-3t-s0.spt.csum.json").exists()
    assert "change vs FCFS" in (out / "report.md").read_text()


def test_rerun_recomputes_nothing(instances, tmp_path, monkeypatch):
    d, insts = instances
    jobs = [Job(k, m, "cmax") for k in insts for m in ("fcfs", "lpt")]
    Runner(tmp_path, progress=False).run(jobs[:3], insts)
    calls = []
    import matap.bench.runner as rmod

    real = rmod.run_job
    monkeypatch.setattr(rmod, "run_job", lambda job, inst: calls.append(job.key) or real(job, inst))
    rows = Runner(tmp_path, progress=False).run(jobs, insts)
    assert calls == [j.key for j in jobs[3:]]
    assert len(rows) == len(jobs) == len(_rows(tmp_path / "results.csv"))


def test_torn_last_line_is_dropped(instances, tmp_path):
    _, insts = instances
    jobs = [Job(k, "fcfs", "csum") for k in insts]
    Runner(tmp_path, progress=False).run(jobs, insts)
    p = tmp_path / "results.csv"
    text = p.read_text().splitlines()
    p.write_text("\n".join(text[:-1]) + "\n" + text[-1][:12])  # a row cut mid-write
    rows = Runner(tmp_path, progress=False).run(jobs, insts)
    assert len(rows) == 3 and len(_rows(p)) == 3


def test_killed_run_resumes(instances, tmp_path):
    d, insts = instances
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        from matap import methods as registry
        registry.METHODS["slow"] = "fake_methods:slow_fcfs"
        from matap.bench.runner import Job, Runner
        from matap.instance import Instance
        from pathlib import Path
        insts = {{p.stem: Instance.load(p) for p in sorted(Path({str(d)!r}).glob("*.json"))}}
        jobs = [Job(k, "slow", o) for k in insts for o in ("cmax", "csum")]
        Runner(Path({str(tmp_path)!r}), progress=False).run(jobs, insts)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    csv_path = tmp_path / "results.csv"
    deadline = time.time() + 60
    while time.time() < deadline:
        if csv_path.exists() and len(_rows(csv_path)) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = _rows(csv_path)
    assert 2 <= len(before) < 6
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    after = _rows(csv_path)
    assert len(after) == 6 and len({(r["instance"], r["objective"]) for r in after}) == 6
    assert after[: len(before)] == before  # rows done before the kill were kept, not recomputed


def test_local_pool_and_dask_agree(instances, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, insts = instances
    jobs = [Job(k, m, o) for k in insts for m in ("fcfs", "spt", "greedy") for o in ("cmax", "csum")]
    Runner(tmp_path / "pool", workers=2, progress=False).run(jobs, insts)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        Runner(tmp_path / "dask", scheduler=client, progress=False).run(jobs, insts)
    a = _strip(_rows(tmp_path / "pool" / "results.csv"))
    b = _strip(_rows(tmp_path / "dask" / "results.csv"))
    assert a == b and len(a) == len(jobs)
    for name in (tmp_path / "pool" / "plans").iterdir():
        pa = json.loads(name.read_text())
        pb = json.loads((tmp_path / "dask" / "plans" / name.name).read_text())
        assert pa["sequences"] == pb["sequences"]


def test_bench_bad_input(instances, tmp_path):
    d, _ = instances
    r = subprocess.run([sys.executable, "-m", "matap", "bench", "--instances", str(d), "--methods",
                        "fcfs,nope", "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([sys.executable, "-m", "matap", "bench", "no-such-preset"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "preset" in r.stderr


def test_json_config_generates_and_resumes(tmp_path, capsys):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"name": "mine", "parts": [
        {"label": "tiny", "generate": {"tickets": 2, "agents": "DR=1,HW=1,WR=1,WS=1", "count": 2,
                                       "seed": 5},
         "methods": ["fcfs", "enum"], "objectives": ["cmax"], "time_limit": 20}]}))
    args = ["bench", str(cfg), "--out", str(tmp_path / "o"), "--instance-cache",
            str(tmp_path / "cache"), "--no-progress", "--workers", "1"]
    assert main(args) == 0
    rows = _rows(tmp_path / "o" / "results.csv")
    assert len(rows) == 4 and {r["status"] for r in rows if r["method"] == "enum"} == {"optimal"}
    report = (tmp_path / "o" / "report.md").read_text()
    assert "| enum |" in report and "+0.00%" in report  # gap of enum to the best bound is 0
    assert main(args) == 0
    assert _rows(tmp_path / "o" / "results.csv") == rows


def test_redo_recomputes_only_the_named_methods(instances, tmp_path, monkeypatch):
    _, insts = instances
    jobs = [Job(k, m, "csum") for k in insts for m in ("fcfs", "lpt")]
    Runner(tmp_path, progress=False).run(jobs, insts)
    calls = []
    import matap.bench.runner as rmod

    real = rmod.run_job
    monkeypatch.setattr(rmod, "run_job", lambda job, inst: calls.append(job.key) or real(job, inst))
    rows = Runner(tmp_path, progress=False, redo=frozenset({"lpt"})).run(jobs, insts)
    assert sorted(calls) == sorted(j.key for j in jobs if j.method == "lpt")
    assert len(rows) == len(_rows(tmp_path / "results.csv")) == len(jobs)
    # a method named in redo but not run again leaves neither rows nor plans behind
    plans = lambda m: sorted((tmp_path / "plans").glob(f"*.{m}.csum.json"))  # noqa: E731
    assert len(plans("fcfs")) == len(insts) and len(plans("lpt")) == len(insts)
    with Runner(tmp_path, progress=False, redo=frozenset({"fcfs"})) as r:
        left = r.run([j for j in jobs if j.method == "lpt"], insts)
    assert {row["method"] for row in _rows(tmp_path / "results.csv")} == {"lpt"}
    assert plans("fcfs") == [] and len(plans("lpt")) == len(insts) == len(left)


def test_redo_with_an_objective_keeps_the_other_objectives_rows_and_logs_both_runs(tmp_path):
    """``matap bench --objective cmax --redo M`` drops and re-solves M's cmax rows only (M's
    csum rows and plans stay: that run does not solve them again), the report still shows the
    stored csum rows, and it names both commands, in order (``commands.txt``)."""
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"name": "mine", "parts": [
        {"label": "tiny", "generate": {"tickets": 2, "agents": "DR=1,HW=1,WR=1,WS=1", "count": 2,
                                       "seed": 5},
         "methods": ["fcfs", "lpt"], "objectives": ["cmax", "csum"]}]}))
    out = tmp_path / "o"
    args = ["bench", str(cfg), "--out", str(out), "--instance-cache", str(tmp_path / "cache"),
            "--no-progress", "--workers", "1"]
    assert main(args) == 0
    before = {(r["instance"], r["method"], r["objective"]): r for r in _rows(out / "results.csv")}
    assert main([*args, "--objective", "cmax", "--redo", "lpt"]) == 0
    after = {(r["instance"], r["method"], r["objective"]): r for r in _rows(out / "results.csv")}
    assert after.keys() == before.keys()
    for k, r in after.items():  # every row but lpt's cmax ones: the very same stored row
        if k[1:] != ("lpt", "cmax"):
            assert r == before[k], k
    assert len(list((out / "plans").glob("*.lpt.csum.json"))) == 2
    report = (out / "report.md").read_text()
    assert "### csum" in report and "### cmax" in report  # stored csum rows still shown
    assert "Produced by (in this order" in report
    lines = [ln for ln in report.splitlines() if ln.startswith("- `matap bench")]
    assert len(lines) == 2 and "--redo lpt" in lines[1] and "--redo" not in lines[0]
