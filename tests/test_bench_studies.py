"""The studies resume through the one result writer (matap.bench.store.ResultStore): a killed
run's torn last row is dropped and computed again, complete rows are kept as they are, and a
second run into the same result file is refused with one line naming the pid that holds it."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from matap.bench.studies import exact_scaling, external

TIMEOUT = 120  # bounds a test's running time, never its verdict

EXT = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "external"
if not EXT.exists():  # CI lays shared/ beside the checkout
    EXT = Path("/work/shared/benchmarks/external")

# Each study on a tiny piece of work (two rows), with the result file and report in the test's
# folder: (module, arguments, the study's key columns).
STUDIES = {
    "external": (external, ["--only", "I_6_2_S_1-9_1", "--heuristics", "greedy",
                            "--mip-max-tasks", "0", "--small-limit", "5"],
                 ("instance", "objective", "method")),
    "exact_scaling": (exact_scaling, ["--sizes", "1", "--seeds", "2", "--methods", "cpsat",
                                      "--objectives", "cmax", "--time-limit", "5",
                                      "--workers", "1"],
                      ("tickets", "seed", "method", "objective")),
}


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _args(name: str, tmp_path: Path) -> list[str]:
    return [*STUDIES[name][1], "--csv", str(tmp_path / "r.csv"), "--out", str(tmp_path / "r.md")]


def _needs(name: str) -> None:
    if name == "external" and not EXT.exists():
        pytest.skip("external benchmark files not present")


@contextlib.contextmanager
def _held(folder: Path, table: str = "results.csv") -> Iterator[int]:
    """Another process holds ``folder/table`` through a ResultStore while the block runs;
    yields its pid."""
    code = ("import sys, time; from pathlib import Path; from matap.bench.store import ResultStore;"
            "st = ResultStore(Path(sys.argv[1]), ['k'], ['k'], name=sys.argv[2]);"
            "print('locked', flush=True); time.sleep(600)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(folder), table],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        yield holder.pid
    finally:
        holder.kill()
        holder.wait()


def _one_line_error(*argv: str) -> str:
    """``python ARGV`` exits 2 with exactly one line on stderr and no traceback; the line."""
    r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=TIMEOUT,
                       env=dict(os.environ, PYTHONUNBUFFERED="1"))
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_a_torn_last_row_is_computed_again_and_complete_rows_are_kept(name: str, tmp_path: Path):
    _needs(name)
    module, _, key = STUDIES[name]
    csv_path = tmp_path / "r.csv"
    assert module.main(_args(name, tmp_path)) == 0
    first = _rows(csv_path)
    assert len(first) == 2 and {r["end"] for r in first} == {"ok"}
    # a kill in the middle of the last write: the line lacks its commit marker; and a mark on
    # the first row, kept only if that row is not computed again
    lines = csv_path.read_text().splitlines(keepends=True)
    lines[1] = lines[1].replace(f",{first[0]['status']},", ",kept-as-stored,", 1)
    lines[-1] = lines[-1][: len(lines[-1]) // 2]
    csv_path.write_text("".join(lines))
    assert module.main(_args(name, tmp_path)) == 0
    again = {tuple(r[c] for c in key): r for r in _rows(csv_path)}
    assert len(again) == 2 and {r["end"] for r in again.values()} == {"ok"}
    assert again[tuple(first[0][c] for c in key)]["status"] == "kept-as-stored"
    last = again[tuple(first[1][c] for c in key)]
    assert last["status"] == first[1]["status"] and last["tasks" if name == "external"
                                                        else "n_tasks"] != ""
    report = (tmp_path / "r.md").read_text()
    assert report.splitlines()[2] == "Produced by:" and "Machine:" in report


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_a_second_run_on_the_same_result_file_is_refused_with_the_holder_pid(name: str,
                                                                             tmp_path: Path):
    module = STUDIES[name][0].__name__
    with _held(tmp_path, "r.csv") as pid:
        line = _one_line_error("-m", module, *_args(name, tmp_path))
        assert str(pid) in line and "r.csv" in line
        assert not (tmp_path / "r.md").exists()  # nothing ran
        # another table in the same folder is not held
        from matap.bench.store import ResultStore

        with ResultStore(tmp_path, ["k"], ["k"], name="other.csv") as st:
            st.add({"k": "a"})


def test_external_refuses_rows_stored_with_another_time_limit(tmp_path: Path):
    _needs("external")
    assert external.main(_args("external", tmp_path)) == 0
    from matap.errors import MatapInputError

    with pytest.raises(MatapInputError, match="time_limit=5.0 \\(now 7"):
        external.main([*_args("external", tmp_path), "--small-limit", "7"])


def test_external_redo_by_method_and_objective(tmp_path: Path, monkeypatch):
    """``--redo cpsat:cmax`` recomputes only those rows; ``--redo cpsat`` both objectives."""
    _needs("external")
    args = [*_args("external", tmp_path), "--heuristics", ""]
    assert external.main(args) == 0
    first = {(r["objective"], r["method"]) for r in _rows(tmp_path / "r.csv")}
    assert ("cmax", "cpsat") in first
    ran: list[tuple[str, str]] = []
    real = external.run_one

    def counted(r):
        ran.append((r["objective"], r["method"]))
        return real(r)

    monkeypatch.setattr(external, "run_one", counted)
    assert external.main(args) == 0
    assert ran == []  # everything stored: nothing runs
    assert external.main([*args, "--redo", "cpsat:cmax"]) == 0
    assert ran == [("cmax", "cpsat")]
    assert {(r["objective"], r["method"]) for r in _rows(tmp_path / "r.csv")} == first
    from matap.errors import MatapInputError

    with pytest.raises(MatapInputError, match="--redo: unknown objective 'x'"):
        external.main([*args, "--redo", "cpsat:x"])
    from matap.bench.store import parse_redo, redo_matches

    csum_row = {"method": "cpsat", "objective": "csum"}
    assert redo_matches(parse_redo("cpsat"), csum_row)
    assert not redo_matches(parse_redo("cpsat:cmax"), csum_row)
    assert not redo_matches(parse_redo("mip:csum"), csum_row)


def test_exact_scaling_refuses_rows_stored_with_another_time_limit(tmp_path: Path):
    assert exact_scaling.main(_args("exact_scaling", tmp_path)) == 0
    from matap.errors import MatapInputError

    with pytest.raises(MatapInputError, match="time_limit=5.0 \\(now 7"):
        exact_scaling.main([*_args("exact_scaling", tmp_path), "--time-limit", "7"])


# ---------------------------------------------------------------------------- table2
@pytest.fixture(scope="module")
def t2_instances(tmp_path_factory) -> Path:
    from matap import datacenter as dc

    d = tmp_path_factory.mktemp("t2inst")
    dc.generate(2, agents={"DR": 1, "HW": 1, "WR": 1, "WS": 1}, seed=1, name="dc-2t").save(
        d / "dc-2t.json")
    return d


def _table2(instances: Path, out: Path, *extra: str) -> int:
    from matap.cli import main

    return main(["bench", "table2", "--instances", str(instances), "--methods", "fcfs",
                 "--objective", "cmax", "--workers", "1", "--no-progress", "--out", str(out),
                 *extra])


def test_table2_a_torn_last_row_is_computed_again_in_each_of_its_tables(t2_instances: Path,
                                                                        tmp_path: Path):
    out = tmp_path / "t2"
    assert _table2(t2_instances, out) == 0
    keys = {"results.csv": ("instance", "method", "objective", "variance", "threshold"),
            "best.csv": ("instance", "objective", "variance", "seed"),
            "rules.csv": ("instance", "method", "objective")}
    first = {name: _rows(out / name) for name in keys}
    assert [len(first[n]) for n in keys] == [10, 2, 6]
    for name, rows in first.items():
        assert {r["end"] for r in rows} == {"ok"}
        lines = (out / name).read_text().splitlines(keepends=True)
        col = "realized" if name == "results.csv" else ("best_known" if name == "best.csv"
                                                        else "value")
        cells = lines[1].rstrip("\n").split(",")
        cells[list(rows[0]).index(col)] = "123456.5"  # kept only if this row is not recomputed
        lines[1] = ",".join(cells) + "\n"
        lines[-1] = lines[-1][: len(lines[-1]) // 2]
        (out / name).write_text("".join(lines))
    assert _table2(t2_instances, out) == 0
    for name, key in keys.items():
        again = {tuple(r[c] for c in key): r for r in _rows(out / name)}
        assert len(again) == len(first[name]) and {r["end"] for r in again.values()} == {"ok"}
        col = "realized" if name == "results.csv" else ("best_known" if name == "best.csv"
                                                        else "value")
        assert again[tuple(first[name][0][c] for c in key)][col] == "123456.5"
        torn = first[name][-1]
        assert again[tuple(torn[c] for c in key)][col] == torn[col]  # recomputed, same value
    assert (out / "report.md").read_text().splitlines()[2] == "Produced by:"


def test_table2_refuses_rows_of_another_seed(t2_instances: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture):
    out = tmp_path / "t2"
    assert _table2(t2_instances, out) == 0
    capsys.readouterr()
    assert _table2(t2_instances, out, "--seed", "1") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "truth_seed=" in err[0] and "--seed" in err[0], err


def test_table2_refuses_a_results_file_held_by_another_run(t2_instances: Path, tmp_path: Path):
    out = tmp_path / "t2"
    with _held(out) as pid:
        line = _one_line_error("-m", "matap", "bench", "table2", "--instances", str(t2_instances),
                               "--methods", "fcfs", "--objective", "cmax", "--no-progress",
                               "--out", str(out))
        assert str(pid) in line
        assert not (out / "report.md").exists()


# ---------------------------------------------------------------------------- bks
def test_bks_runs_are_committed_rows_and_a_torn_one_is_dropped(
        tmp_path: Path, capsys: pytest.CaptureFixture):
    from matap.bench import bks
    from matap.cli import main

    bks.build(tmp_path / "lib", [bks.SetSpec("tiny", bks._ag(2, 2, 1, 1), ((2, 0), (3, 1)))])
    lib, out = tmp_path / "lib" / "tiny", tmp_path / "rep"

    def bench(methods: str) -> int:
        return main(["bench", "bks", "--instances", str(lib), "--methods", methods,
                     "--objective", "cmax", "--no-progress", "--out", str(out)])

    assert bench("fcfs") == 0
    first = _rows(out / "results.csv")
    assert len(first) == 2 and {r["end"] for r in first} == {"ok"}
    assert {r["method"] for r in first} == {"fcfs"}
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    lines.append(f"tiny,{first[0]['instance']},spt,cmax,1")  # torn: a killed run's last write
    (out / "results.csv").write_text("".join(lines))
    assert bench("fcfs") == 0
    rows = _rows(out / "results.csv")
    assert [(r["instance"], r["method"]) for r in rows] == \
        [(r["instance"], r["method"]) for r in first]  # the torn spt row is gone
    assert {r["end"] for r in rows} == {"ok"} and all(r["value"] != "1" for r in rows)
    # a second command into the same report folder is refused, naming the holder
    with _held(out) as pid:
        capsys.readouterr()
        assert bench("fcfs") == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(pid) in err[0], err
    assert bench("fcfs") == 0  # free again once the holder is gone


# ---------------------------------------------------------------------------- eval_policy
def test_eval_policy_report_is_rewritten_from_its_stored_results(tmp_path: Path):
    """``--report-from``: the shipped report's tables come back from its JSON, under the one
    report header (title, Produced by, the run's note, the machine)."""
    from matap.bench.studies import eval_policy

    root = Path(eval_policy.__file__).resolve().parents[2] / "reports"
    if not (root / "policy.json").exists():
        pytest.skip("reports/policy.json not present")
    out = tmp_path / "policy.md"
    assert eval_policy.main(["--report-from", str(root / "policy.json"), "--out", str(out)]) == 0
    new, old = out.read_text().splitlines(), (root / "policy.md").read_text().splitlines()
    assert new[2] == "Produced by:" and new[10].startswith("Machine:")
    body = new.index("## Training distribution: 40 tickets, 8/8/3/2 agents, "
                     f"{json.loads((root / 'policy.json').read_text())['n']} instances")
    assert new[body:] == old[old.index(new[body]):]


def test_eval_policy_compare_is_paired_and_moves_with_the_offset(tmp_path: Path):
    """``--compare`` of a copy of the shipped checkpoint: no difference, the same margin over
    the ``-nd`` rule for both; ``--offset`` gives other instances; ``--offset`` alone is one
    line, exit 2."""
    pytest.importorskip("torch")
    import shutil

    from matap.bench.studies import eval_policy
    from matap.learned.inference import default_checkpoint

    shutil.copy(default_checkpoint("cmax", nondelay=True), tmp_path / "cmax-nd.pt")
    eval_policy.DECODING["nondelay"] = True
    try:
        a = eval_policy.compare(str(tmp_path), 2, ["cmax"])["cmax"]
        b = eval_policy.compare(str(tmp_path), 2, ["cmax"], offset=700_000)["cmax"]
    finally:
        eval_policy.DECODING["nondelay"] = False
    for r in (a, b):
        assert r["diff"] == 0.0 and r["candidate"] == r["shipped"] and r["rule"] == "lpt-nd"
        assert r["margin_shipped"] == r["margin_candidate"]
        assert r["margin_shipped"] == pytest.approx(r["rule_change"] - r["shipped"])
    assert b["offset"] == 700_000 and b["rule_change"] != a["rule_change"]
    assert eval_policy.main(["--offset", "5"]) == 2


def test_eval_policy_compare_on_another_row(tmp_path: Path, capsys):
    """``--compare --tickets / --agents``: the set is of that shape (the instances' agent and
    ticket counts), still paired; bad values and either flag without ``--compare`` are one
    line, exit 2."""
    pytest.importorskip("torch")
    import shutil

    from matap.bench.studies import eval_policy
    from matap.learned.inference import default_checkpoint

    shutil.copy(default_checkpoint("cmax", nondelay=True), tmp_path / "cmax-nd.pt")
    eval_policy.DECODING["nondelay"] = True
    try:
        r = eval_policy.compare(str(tmp_path), 2, ["cmax"], tickets=6,
                                agents={"DR": 2, "HW": 3, "WR": 1, "WS": 1})["cmax"]
    finally:
        eval_policy.DECODING["nondelay"] = False
    assert r["diff"] == 0.0 and r["tickets"] == 6 and r["agents"]["HW"] == 3
    insts = eval_policy._instances(2, 6, {"DR": 2, "HW": 3, "WR": 1, "WS": 1})
    hw = insts[0].skills.index("HW")
    assert int((insts[0].agent_skill == hw).sum()) == 3
    for argv in (["--tickets", "20"], ["--agents", "DR=4"],
                 ["--compare", str(tmp_path), "--agents", "XX=4"],
                 ["--compare", str(tmp_path), "--agents", "DR=0"],
                 ["--compare", str(tmp_path), "--tickets", "0"]):
        capsys.readouterr()
        assert eval_policy.main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and ("--tickets" in err or "--agents" in err), err


def test_eval_policy_small_gaps_are_against_cpsat_on_fresh_small_instances(tmp_path: Path,
                                                                          capsys):
    """``--compare --small-gaps N``: N fresh instances of each of 2-6 tickets on 2/2/1/1 (none
    of them the ``gaps`` preset's), each proven gap of the policy its value over the CP-SAT
    optimum (here: the same file on both sides, so equal gaps, each >= 0)."""
    pytest.importorskip("torch")
    import shutil

    from matap import methods as registry
    from matap.bench.studies import eval_policy
    from matap.learned.inference import default_checkpoint

    small = eval_policy.small_instances(1)
    assert [len(set(i.tickets)) for i in small] == [2, 3, 4, 5, 6]
    preset = {json.dumps(i.to_dict(), sort_keys=True) for i in eval_policy._gaps_instances()}
    assert not preset & {json.dumps(i.to_dict(), sort_keys=True) for i in small}
    shutil.copy(default_checkpoint("cmax", nondelay=True), tmp_path / "cmax-nd.pt")
    eval_policy.DECODING["nondelay"] = True
    try:
        r = eval_policy.compare(str(tmp_path), 1, ["cmax"], small=1)["cmax"]["small_gaps"]
        v, _ = eval_policy._policy(small, "cmax", None, None)
    finally:
        eval_policy.DECODING["nondelay"] = False
    opt = [registry.solve("cpsat", i, "cmax", time_limit=20.0) for i in small]
    proven = [(k, o.value) for k, o in enumerate(opt) if str(o.status) == "optimal"]
    assert r["proven"] == len(proven) and r["n"] == 5
    want = [100 * (v[k] - o) / o for k, o in proven]
    assert r["shipped"] == r["candidate"] == pytest.approx(sum(want) / len(want))
    assert min(want) >= -1e-9 and r["shipped_worst"] == pytest.approx(max(want))
    assert eval_policy.main(["--small-gaps", "2"]) == 2
    assert eval_policy.main(["--compare", str(tmp_path), "--small-gaps", "-1"]) == 2
    assert "--small-gaps" in capsys.readouterr().err


def test_rescore_plans_agrees_with_the_committed_reports_and_catches_a_changed_value(
        tmp_path: Path) -> None:
    """Every stored plan of reports/default re-scores to its row; a copy with one value moved
    by 0.05, and one with a plan turned infeasible, are caught by name."""
    import shutil

    from matap.bench.studies import rescore_plans

    src = Path(__file__).resolve().parents[1] / "reports" / "default"
    n, bad = rescore_plans.rescore("default", src)
    assert n == len(list((src / "plans").glob("*.json"))) > 0
    assert bad == []
    dst = tmp_path / "default"
    shutil.copytree(src, dst)
    lines = (dst / "results.csv").read_text().splitlines()
    head = lines[0].split(",")
    i = next(i for i, line in enumerate(lines[1:], 1)
             if (dst / "plans" / "{}.{}.{}.json".format(*line.split(",")[:3])).exists())
    row = lines[i].split(",")
    row[head.index("value")] = f"{float(row[head.index('value')]) + 0.05:.2f}"
    lines[i] = ",".join(row)
    (dst / "results.csv").write_text("\n".join(lines) + "\n")
    plan = dst / "plans" / f"{row[0]}.{row[1]}.{row[2]}.json"
    other = sorted(p for p in (dst / "plans").glob("*.json") if p != plan)[0]
    doc = json.loads(other.read_text())
    doc["sequences"] = {k: [] for k in doc["sequences"]}  # no task assigned: infeasible
    other.write_text(json.dumps(doc))
    n2, bad2 = rescore_plans.rescore("default", dst)
    assert n2 == n and len(bad2) == 2
    assert any(plan.name in b and "results.csv says" in b for b in bad2)
    assert any(other.name in b and "infeasible" in b for b in bad2)
    assert rescore_plans.main(["--folder", str(dst)]) == 1
    assert rescore_plans.main(["--folder", str(tmp_path / "none")]) == 2
