"""Reliability promises (issue 14), tested on the real command line in subprocesses.

The error promise of shared/spec/cli.md: bad input of any kind gives exactly one line on stderr,
exit status 2, no traceback, and nothing partial left behind.
"""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import assert_one_line_error, base_doc
from helpers import matap as _matap

TIMEOUT = 120  # bounds a test's running time, never its verdict


def matap(*args: str, cwd: Path, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    """``python -m matap ARGS`` in a subprocess (:func:`helpers.matap`)."""
    return _matap(*args, cwd=cwd, timeout=timeout)


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """A folder with a valid instance ``i.json`` and a plan ``p.json`` for it."""
    _write(tmp_path / "i.json", base_doc())
    r = matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "p.json",
              cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return tmp_path


def _instance_text_with_duration(text: str) -> str:
    doc = json.dumps(base_doc())
    i = doc.index('"duration": ') + len('"duration": ')
    j = doc.index(",", i)
    return doc[:i] + text + doc[j:]


# ---------------------------------------------------------------- bad input files
@pytest.mark.parametrize("text, key", [
    ("1e300", "tasks[0].duration"),
    ("1.7e308", "tasks[0].duration"),
    ("1e400", "tasks[0].duration"),
    ("9" * 330, "tasks[0].duration"),
    ("9" * 5000, "tasks[0].duration"),
    ("NaN", "tasks[0].duration"),
    ("1000000001", "tasks[0].duration"),
])
def test_extreme_numbers_are_rejected_naming_the_key(work: Path, text: str, key: str):
    (work / "x.json").write_text(_instance_text_with_duration(text))
    for cmd in (["validate", "x.json"], ["solve", "x.json", "--method", "greedy", "--objective",
                                         "cmax", "--json"]):
        r = matap(*cmd, cwd=work)
        assert_one_line_error(r, key)
        assert "Infinity" not in r.stdout and "NaN" not in r.stdout


def test_the_largest_time_value_is_accepted_and_solved_exactly(work: Path):
    doc = base_doc()
    doc["tasks"][0]["duration"] = 1e9
    _write(work / "x.json", doc)
    r = matap("solve", "x.json", "--method", "greedy", "--objective", "cmax", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["value"] >= 1e9 and out["status"] == "feasible"


def test_gzip_with_corrupt_middle_bytes(work: Path):
    raw = bytearray(gzip.compress(json.dumps(base_doc()).encode()))
    for k in range(len(raw) // 2, len(raw) // 2 + 16):
        raw[k] ^= 0x5A
    (work / "c.json.gz").write_bytes(bytes(raw))
    assert_one_line_error(matap("validate", "c.json.gz", cwd=work), "c.json.gz")


@pytest.mark.parametrize("coord", ["nan", "inf", "1e308", "-1e308"])
def test_tsplib_bad_coordinates(work: Path, coord: str):
    (work / "t.tsp").write_text(
        "NAME: t\nTYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n"
        f"1 0 0\n2 {coord} 1\n3 2 2\nEOF\n")
    r = matap("import", "tsplib", "t.tsp", "--out", "o.json", cwd=work)
    assert_one_line_error(r, "t.tsp")
    assert not (work / "o.json").exists()


@pytest.mark.parametrize("num", ["9" * 330, "1000000001"])
def test_vallada_ruiz_huge_time(work: Path, num: str):
    (work / "v.txt").write_text(f"2 1 0\n1\n0 {num}\n0 3\nSSD\nM0\n0 1\n1 0\n")
    r = matap("import", "vallada-ruiz", "v.txt", "--out", "o.json", cwd=work)
    assert_one_line_error(r, "v.txt")
    assert not (work / "o.json").exists()


# ---------------------------------------------------------------- reproducible local search
def test_ls_iteration_mode_ignores_the_clock():
    """With ``iterations`` the time limit is ignored: a limit far too short for any machine still
    gives the full iteration count and the same plan bit for bit."""
    from matap.heuristics import local_search as ls
    from matap.randgen import random_instance

    inst = random_instance(11, n_tasks=10, chain_skills="one")
    a = ls.solve(inst, "cmax", iterations=150, seed=4, time_limit=1e-9)
    b = ls.solve(inst, "cmax", iterations=150, seed=4, time_limit=1e-9)
    assert a.meta["iterations"] == b.meta["iterations"] == 150
    assert a.plan.to_dict(inst) == b.plan.to_dict(inst) and a.value == b.value


# ---------------------------------------------------------------- results never wrong or lost
HERE = Path(__file__).resolve().parent

_DRIVER = """
import signal, sys
# Ctrl-C as from a terminal, even where the test run itself was started with SIGINT ignored
# (a background job of a shell without job control): the tests send it on purpose
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, {tests!r})
from matap import methods
methods.METHODS.update(wait="fake_methods:wait_fcfs", boom="fake_methods:boom")
if {cpsat_marker!r}:
    from pathlib import Path
    from ortools.sat.python import cp_model
    real = cp_model.CpSolver.Solve
    def marked(self, *a, **k):
        Path({cpsat_marker!r}).write_text("")
        return real(self, *a, **k)
    cp_model.CpSolver.Solve = marked
    import highspy
    real_run = highspy.Highs.run
    def marked_run(self, *a, **k):
        Path({cpsat_marker!r}).write_text("")
        return real_run(self, *a, **k)
    highspy.Highs.run = marked_run
from matap.cli import main
sys.argv = ["matap", *sys.argv[1:]]
sys.exit(main())  # as the console script: the process is matap's
"""


def driver(args: list[str], cwd: Path, *, cpsat_marker: str = "", markers: Path | None = None,
           **kw) -> subprocess.Popen:
    """The real ``matap`` CLI in a subprocess (own process group), with the test methods ``wait``
    (signals when in flight) and ``boom`` (always fails) registered."""
    code = _DRIVER.format(tests=str(HERE), cpsat_marker=cpsat_marker)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if markers is not None:
        env["MATAP_TEST_MARKERS"] = str(markers)
    return subprocess.Popen([sys.executable, "-c", code, *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


def wait_for(pred, what: str, timeout: float = TIMEOUT) -> None:
    import time

    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _csv_rows(path: Path) -> list[dict]:
    import csv

    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.fixture
def insts(tmp_path: Path) -> Path:
    from matap import datacenter as dc

    d = tmp_path / "inst"
    d.mkdir()
    for seed in range(2):
        dc.generate(3, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=seed,
                    name=f"s{seed}").save(d / f"s{seed}.json")
    return d


def _methods_stored(out: Path) -> list[str]:
    """The methods of the complete rows in ``out/results.csv`` so far (none while it is absent)."""
    try:
        return [r["method"] for r in _csv_rows(out / "results.csv") if r.get("end") == "ok"]
    except FileNotFoundError:
        return []


def _big_instance(path: Path) -> Path:
    from matap import datacenter as dc

    dc.generate(12, seed=3, name="big").save(path)
    return path


@pytest.mark.parametrize("method", ["cpsat", "pooled"])
def test_ctrl_c_during_cpsat_solve_exits_130_and_returns_no_result(tmp_path: Path, method: str):
    """Every CP-SAT call goes through the interrupt-safe one (``pooled`` runs CP-SAT itself, its
    pooled-agent relaxation and probes): Ctrl-C is an interrupt, not a cut-short result."""
    import signal

    _big_instance(tmp_path / "big.json")
    marker = tmp_path / "solving"
    p = driver(["solve", "big.json", "--method", method, "--objective", "csum", "--time-limit",
                "300", "--out", "plan.json", "--json"], tmp_path, cpsat_marker=str(marker))
    wait_for(marker.exists, "the CP-SAT solve to start")
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 130, (p.returncode, err)
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert out == "" and not (tmp_path / "plan.json").exists()


def test_ctrl_c_during_a_highs_solve_stops_it_at_once(tmp_path: Path):
    """HiGHS ran on to its time limit after Ctrl-C: now it is cancelled (the verdict is the exit
    status and the one line; the 300 s limit only bounds the test)."""
    import signal

    _big_instance(tmp_path / "big.json")
    marker = tmp_path / "solving"
    p = driver(["solve", "big.json", "--method", "mip-highs", "--objective", "csum",
                "--time-limit", "300", "--out", "plan.json"], tmp_path, cpsat_marker=str(marker))
    wait_for(marker.exists, "the HiGHS solve to start")
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 130, (p.returncode, err)
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert not (tmp_path / "plan.json").exists()


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_during_bench_stores_no_row_for_the_interrupted_job(tmp_path: Path, workers: str):
    import signal

    d = tmp_path / "inst"
    d.mkdir()
    _big_instance(d / "big.json")
    marker = tmp_path / "solving"
    p = driver(["bench", "--instances", "inst", "--methods", "fcfs,cpsat", "--objective", "csum",
                "--time-limit", "300", "--out", "b", "--no-progress", "--workers", workers],
               tmp_path, cpsat_marker=str(marker))
    wait_for(marker.exists, "the CP-SAT solve to start")
    # with 2 workers fcfs and cpsat run side by side: wait for fcfs's row too, however slow
    wait_for(lambda: "fcfs" in _methods_stored(tmp_path / "b"), "the fcfs row")
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 130, (p.returncode, err)
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    rows = _csv_rows(tmp_path / "b" / "results.csv")
    assert [r["method"] for r in rows] == ["fcfs"]
    assert not (tmp_path / "b" / "plans" / "big.cpsat.csum.json").exists()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_to_the_process_alone_stops_cbc_too(tmp_path: Path):
    """SIGINT to matap only (not its group) while CBC runs: exit 130, and CBC does not run on."""
    import signal

    from matap.interrupts import descendants

    _big_instance(tmp_path / "big.json")
    p = driver(["solve", "big.json", "--method", "mip", "--objective", "csum", "--time-limit",
                "300"], tmp_path)
    kids: list[int] = []

    def cbc_started() -> bool:
        kids[:] = descendants(p.pid)
        return bool(kids)

    wait_for(cbc_started, "CBC to start")
    os.kill(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 130, (p.returncode, err)
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    wait_for(lambda: not any(_alive(k) for k in kids), "CBC to end")


def test_sigterm_during_a_solve_exits_143_with_one_line(tmp_path: Path):
    import signal

    _big_instance(tmp_path / "big.json")
    marker = tmp_path / "solving"
    p = driver(["solve", "big.json", "--method", "cpsat", "--objective", "csum", "--time-limit",
                "300", "--out", "plan.json"], tmp_path, cpsat_marker=str(marker))
    wait_for(marker.exists, "the CP-SAT solve to start")
    os.kill(p.pid, signal.SIGTERM)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 143, (p.returncode, err)
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err
    assert not (tmp_path / "plan.json").exists()


def test_an_interrupt_before_the_solver_has_really_started_is_not_lost():
    """CP-SAT's ``StopSearch`` does nothing until ``Solve`` has built its internal wrapper (and
    HiGHS may reset a cancel when ``run`` begins), so a Ctrl-C in that window (wide on a loaded
    machine) used to be lost: the solve ran on to its time limit. The solver here behaves the same
    way, and it starts only after the first stop request was lost; the interrupt must still stop
    it (the verdict is how it ended, never how long it took)."""
    import _thread
    import threading

    from matap.interrupts import run_cancellable

    running, stopped, lost = threading.Event(), threading.Event(), threading.Event()
    ended: list[str] = []

    def run() -> str:
        _thread.interrupt_main()  # Ctrl-C: the main thread is waiting on this helper
        lost.wait(TIMEOUT)  # the solver starts only once a stop request has been lost
        running.set()
        ended.append("stopped" if stopped.wait(TIMEOUT) else "ran on to its time limit")
        return ended[-1]

    def cancel() -> None:  # a no-op until the solver runs, as CP-SAT's StopSearch
        if running.is_set():
            stopped.set()
        else:
            lost.set()

    import signal

    # the interrupt is simulated: it needs Python's SIGINT handler, which a run started with
    # SIGINT ignored (a background job of a shell without job control) does not have
    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_cancellable(run, cancel)
    finally:
        signal.signal(signal.SIGINT, prev)
    assert lost.is_set() and ended == ["stopped"]


def test_ctrl_c_while_the_command_is_still_importing(tmp_path: Path):
    """SIGINT while ``import matap`` runs (about 0.5 s, longer under load), before ``main`` can
    catch anything: one line and exit 130, no traceback. The interrupt is made to arrive there
    (the import of numpy), not timed."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import os, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal\n"
        "class Trip:\n"
        "    done = False\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'numpy' and not Trip.done:\n"
        "            Trip.done = True\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "        return None\n"
        "sys.meta_path.insert(0, Trip())\n")
    paths = [str(site), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
    r = subprocess.run([sys.executable, "-m", "matap", "solve", "nofile.json", "--method", "fcfs",
                        "--objective", "cmax"], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=TIMEOUT)
    assert r.returncode == 130, (r.returncode, r.stderr[-2000:])
    assert r.stderr.strip().splitlines() == ["matap: interrupted"] and r.stdout == ""
    # the library itself is left alone: there an interrupt is the caller's KeyboardInterrupt
    r = subprocess.run([sys.executable, "-c", "import matap"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert r.returncode != 0 and "KeyboardInterrupt" in r.stderr


def test_torn_row_is_dropped_and_recomputed(insts: Path, tmp_path: Path):
    from matap.cli import main

    args = ["bench", "--instances", str(insts), "--methods", "fcfs,spt", "--objective", "csum",
            "--out", str(tmp_path / "b"), "--no-progress", "--no-gantt"]
    assert main(args) == 0
    p = tmp_path / "b" / "results.csv"
    lines = p.read_text().splitlines()
    header = lines[0].split(",")
    cut = ",".join(lines[-1].split(",")[: header.index("time_s") + 1])  # torn after time_s
    p.write_text("\n".join(lines[:-1] + [cut]) + "\n")
    assert main(args) == 0  # the report step must not crash either
    rows = _csv_rows(p)
    assert len(rows) == 4 and all(r["end"] == "ok" and r["n_tasks"] for r in rows)
    assert sorted(rows, key=str) == sorted(_csv_rows(p), key=str)


def test_a_second_run_into_the_same_folder_names_the_holder(insts: Path, tmp_path: Path):
    import signal

    markers = tmp_path / "m"
    markers.mkdir()
    a = driver(["bench", "--instances", str(insts), "--methods", "wait", "--objective", "cmax",
                "--out", "b", "--no-progress"], tmp_path, markers=markers)
    try:
        wait_for(lambda: any(markers.iterdir()), "the first run's job to start")
        r = matap("bench", "--instances", str(insts), "--methods", "fcfs", "--out", "b",
                  "--no-progress", cwd=tmp_path)
        assert_one_line_error(r, str(a.pid))
        assert _csv_rows(tmp_path / "b" / "results.csv") == []
    finally:
        os.killpg(a.pid, signal.SIGINT)
        a.communicate(timeout=TIMEOUT)
    assert a.returncode == 130


def test_a_lock_left_by_a_dead_process_is_taken_over(insts: Path, tmp_path: Path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / ".lock").write_text(f"{dead} somehost\n")
    r = matap("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
              "--out", "b", "--no-progress", "--no-gantt", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert len(_csv_rows(tmp_path / "b" / "results.csv")) == 2


def test_rerun_with_other_settings_is_refused_naming_the_difference(insts: Path, tmp_path: Path):
    base = ["bench", "--instances", str(insts), "--methods", "fcfs,ls", "--objective", "cmax",
            "--out", "b", "--no-progress", "--no-gantt"]
    r = matap(*base, "--iterations", "30", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    before = (tmp_path / "b" / "results.csv").read_text()
    for extra, name in ((["--iterations", "40"], "options"), (["--iterations", "30", "--seed", "5"],
                                                              "seed"),
                        (["--iterations", "30", "--time-limit", "7"], "time_limit")):
        r = matap(*base, *extra, cwd=tmp_path)
        assert_one_line_error(r, name, "--redo")
        assert (tmp_path / "b" / "results.csv").read_text() == before
    r = matap(*base, "--iterations", "40", "--redo", "ls", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = _csv_rows(tmp_path / "b" / "results.csv")
    assert {r["mode"] for r in rows if r["method"] == "ls"} == {"iterations"}
    assert all(json.loads(r["options"]) == {"iterations": 40} for r in rows if r["method"] == "ls")


def test_ls_iterations_through_bench_is_reproducible(insts: Path, tmp_path: Path):
    for out in ("b1", "b2"):
        r = matap("bench", "--instances", str(insts), "--methods", "ls", "--iterations", "300",
                  "--out", out, "--no-progress", "--no-gantt", "--seed", "3", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    for plan in sorted((tmp_path / "b1" / "plans").glob("*.json")):
        a = json.loads(plan.read_text())
        b = json.loads((tmp_path / "b2" / "plans" / plan.name).read_text())
        assert a["sequences"] == b["sequences"] and a["meta"]["value"] == b["meta"]["value"]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "\nState:\tZ" not in f.read()
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_pool_workers_die_with_their_parent(insts: Path, tmp_path: Path):
    import signal

    markers = tmp_path / "m"
    markers.mkdir()
    p = driver(["bench", "--instances", str(insts), "--methods", "wait", "--objective", "cmax",
                "--out", "b", "--no-progress", "--workers", "2"], tmp_path, markers=markers)
    wait_for(lambda: len(list(markers.iterdir())) >= 2, "both workers to start a job")
    pids = [int(m.name.split("-")[1]) for m in markers.iterdir()]
    assert p.pid not in pids
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=TIMEOUT)
    wait_for(lambda: not any(_alive(w) for w in pids), "the workers to end")


def test_two_files_for_one_instance_name(insts: Path, tmp_path: Path):
    src = insts / "s0.json"
    (insts / "s0.json.gz").write_bytes(gzip.compress(src.read_bytes()))
    r = matap("bench", "--instances", str(insts), "--out", "b", "--no-progress", cwd=tmp_path)
    assert_one_line_error(r, "s0.json'", "s0.json.gz")


def test_no_command_prints_usage_on_stderr(tmp_path: Path):
    r = matap(cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == ""
    assert "usage:" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------- the error promise, every command
_BAD = [
    # output paths: a folder, under a file, an unsupported picture format
    ("solve i.json --method fcfs --objective cmax --out adir", "adir"),
    ("solve i.json --method fcfs --objective cmax --out afile/x.json", "afile"),
    ("simulate i.json --method fcfs --objective cmax --out adir", "adir"),
    ("simulate i.json --method fcfs --objective cmax --realized-out afile/x.json", "afile"),
    ("import tsplib t.tsp --out adir", "adir"),
    ("export i.json --objective cmax --out adir", "adir"),
    ("export i.json --objective cmax --out afile/x.lp", "afile"),
    ("gantt i.json p.json --out adir", "adir"),
    ("gantt i.json p.json --out x.txt", "x.txt"),
    ("gantt i.json p.json --out afile/x.png", "afile"),
    ("generate --tickets 2 --out adir", "adir"),
    ("generate --tickets 2 --out afile/x.json", "afile"),
    ("generate --tickets 2 --out g.json --draw adir", "--draw"),
    ("generate --tickets 2 --out g.json --draw afile/x.png", "afile"),
    ("bench --instances inst --out afile --no-progress", "afile"),
    ("train --objective cmax --out afile --instances 2", "afile"),
    ("train --objective cmax --out afile/run --instances 2", "afile"),
    ("draw i.json --out x.txt", "--out"),
    # flags: one seed range, counts, time limits, addresses
    ("solve i.json --method cpsat --objective cmax --seed 2147483648", "--seed"),
    ("solve i.json --method fcfs --objective cmax --seed -1", "--seed"),
    ("solve i.json --method policy-sample --objective cmax --seed 1180591620717411303424", "--seed"),
    ("simulate i.json --method fcfs --objective cmax --seed -1", "--seed"),
    ("generate --tickets 2 --seed 2147483648 --out s.json", "--seed"),
    ("bench --instances inst --seed -1 --out bb --no-progress", "--seed"),
    ("solve i.json --method cpsat --objective cmax --workers -3", "--workers"),
    ("solve i.json --method ls --objective cmax --time-limit inf", "--time-limit"),
    ("solve i.json --method ls --objective cmax --time-limit nan", "--time-limit"),
    ("solve i.json --method ls --objective cmax --time-limit 1e30", "--time-limit"),
    ("solve i.json --method ls --objective cmax --iterations 0", "--iterations"),
    ("solve i.json --method fcfs --objective cmax --iterations 5", "--iterations"),
    ("bench --instances inst --scheduler notaurl --out bb --no-progress", "--scheduler"),
    ("bench --instances inst --limit-instances 0 --out bb --no-progress", "--limit-instances"),
    ("bench --instances inst --methods fcfs --iterations 5 --out bb --no-progress", "--iterations"),
    ("generate --tickets 1000000000 --out big.json", "--tickets"),
    ("generate --tickets 0 --out z.json", "--tickets"),
    ("train --objective cmax --tickets 0 --out tr0 --instances 2", "--tickets"),
    ("train --objective cmax --resume --out trnone --instances 2", "--resume"),
    # input files and plans
    ("validate nofile.json", "nofile.json"),
    ("validate adir", "adir"),
    ("evaluate i.json adir", "adir"),
    ("evaluate i.json i.json", "i.json"),
    ("solve nofile.json --method fcfs --objective cmax", "nofile.json"),
    ("solve i.json --method gredy --objective cmax", "gredy"),
    ("gantt i.json i.json --out g.png", "i.json"),
    ("bench table2 --limit-instances 0 --out bb --no-progress", "--limit-instances"),
    ("bench --instances badinst --out bb --no-progress", "x.json"),
    ("bench cfg-empty.json --out bb --no-progress", "parts"),
    ("bench cfg-huge.json --out bb --no-progress", "tickets"),
    ("generate --tickets 3 --stagger 1e300 --out st.json", "--stagger"),
    ("bench cfg-key.json --out bb --no-progress", "objectivs"),
    ("bench cfg-method.json --out bb --no-progress", "gredy"),
]


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad")
    _write(d / "i.json", base_doc())
    assert matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "p.json",
                 cwd=d).returncode == 0
    (d / "adir").mkdir()
    (d / "afile").write_text("")
    (d / "inst").mkdir()
    _write(d / "inst" / "i.json", base_doc())
    (d / "t.tsp").write_text("NAME: t\nTYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EUC_2D\n"
                             "NODE_COORD_SECTION\n1 0 0\n2 1 1\n3 2 2\nEOF\n")
    part = {"label": "x", "instances": "inst", "methods": ["fcfs"]}
    _write(d / "cfg-key.json", {"parts": [{**part, "objectivs": ["cmax"]}]})
    _write(d / "cfg-empty.json", {"parts": []})
    _write(d / "cfg-huge.json", {"parts": [{"generate": {"tickets": 2000000}, "methods": ["fcfs"]}]})
    (d / "badinst").mkdir()
    _write(d / "badinst" / "a.json", base_doc())
    (d / "badinst" / "x.json").write_text(_instance_text_with_duration("1e300"))
    _write(d / "cfg-method.json", {"parts": [{**part, "methods": ["gredy"]}]})
    return d


def _listing(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


@pytest.mark.parametrize("cmd, name", _BAD, ids=[c for c, _ in _BAD])
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(bad_inputs: Path, cmd: str, name: str):
    import shlex

    before = _listing(bad_inputs)
    r = matap(*shlex.split(cmd), cwd=bad_inputs)
    assert_one_line_error(r, name)
    assert _listing(bad_inputs) == before  # nothing partial: no *.tmp, no instance, no folder


def test_failed_write_leaves_no_temporary_file(tmp_path: Path):
    from matap.errors import MatapInputError
    from matap.jsonio import atomic_write, write_json

    (tmp_path / "adir").mkdir()
    with pytest.raises(MatapInputError, match="adir"):
        write_json({"a": 1}, tmp_path / "adir")

    def half(tmp: Path) -> None:
        tmp.write_text("partial")
        raise OSError(28, "No space left on device")

    with pytest.raises(MatapInputError, match="No space"):
        atomic_write(tmp_path / "x.json", half)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir"]


def test_json_output_is_never_infinity():
    import io
    from contextlib import redirect_stdout

    from matap.commands._common import emit_json

    buf = io.StringIO()
    with redirect_stdout(buf):
        emit_json({"value": float("inf"), "bound": float("nan"), "ok": 1.5})
    assert json.loads(buf.getvalue()) == {"value": None, "bound": None, "ok": 1.5}


def test_evaluate_and_gantt_warn_on_a_plan_for_another_instance(work: Path):
    doc = json.loads((work / "p.json").read_text())
    doc["instance"] = "someone-else"
    _write(work / "q.json", doc)
    r = matap("evaluate", "i.json", "q.json", cwd=work)
    assert r.returncode == 0 and "warning" in r.stderr and "someone-else" in r.stderr
    r = matap("gantt", "i.json", "q.json", "--out", "g.png", cwd=work)
    assert r.returncode == 0 and "someone-else" in r.stderr


def test_a_method_failing_everywhere_is_reported_and_exits_1(insts: Path, tmp_path: Path):
    p = driver(["bench", "--instances", str(insts), "--methods", "fcfs,boom", "--objective", "cmax",
                "--out", "b", "--no-progress", "--no-gantt"], tmp_path)
    out, err = p.communicate(timeout=TIMEOUT)
    assert p.returncode == 1, err
    assert "boom" in err and "Traceback" not in err
    report = (tmp_path / "b" / "report.md").read_text()
    assert "Failures" in report and "boom" in report and "2 of 2" in report


def test_plan_files_among_the_instances_are_skipped_with_a_warning(insts: Path, tmp_path: Path):
    r = matap("solve", str(insts / "s0.json"), "--method", "fcfs", "--objective", "cmax",
              "--out", str(insts / "s0.plan.json"), cwd=tmp_path)
    assert r.returncode == 0
    r = matap("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
              "--out", "b", "--no-progress", "--no-gantt", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr and "s0.plan.json" in r.stderr
    assert sorted(row["instance"] for row in _csv_rows(tmp_path / "b" / "results.csv")) == \
        ["s0", "s1"]


def test_csv_floats_carry_no_binary_noise(tmp_path: Path):
    from matap.bench.store import ResultStore

    with ResultStore(tmp_path, ["k", "v"], ["k"]) as st:
        st.add({"k": "a", "v": 773.6300000000002})
    assert _csv_rows(tmp_path / "results.csv")[0]["v"] == "773.63"


def test_bench_config_options_give_iteration_mode_rows(insts: Path, tmp_path: Path):
    _write(tmp_path / "cfg.json", {"name": "it", "parts": [
        {"label": "p", "instances": str(insts), "methods": ["fcfs", "ls"], "objectives": ["cmax"],
         "time_limit": 1e-6, "options": {"ls": {"iterations": 100}}}]})
    r = matap("bench", "cfg.json", "--out", "b", "--no-progress", "--no-gantt", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {(x["instance"], x["method"]): x for x in _csv_rows(tmp_path / "b" / "results.csv")}
    assert {rows[k]["mode"] for k in rows if k[1] == "ls"} == {"iterations"}
    assert {json.loads(rows[k]["options"])["iterations"] for k in rows if k[1] == "ls"} == {100}
    _write(tmp_path / "bad.json", {"parts": [
        {"label": "p", "instances": str(insts), "methods": ["fcfs"],
         "options": {"fcfs": {"iterations": 5}}}]})
    assert_one_line_error(matap("bench", "bad.json", "--out", "c", "--no-progress", cwd=tmp_path),
                          "iterations")


@pytest.mark.parametrize("method", ["fcfs", "greedy", "ls", "cpsat", "mip", "mip-highs"])
def test_every_method_handles_the_largest_time_values(method: str):
    """Times up to the documented maximum (1e9): every method's plan is feasible, no better than
    the exhaustive optimum, and its bound no higher (the evaluator and enum are the oracles)."""
    from matap import methods
    from matap.formulations import enum
    from matap.instance import MAX_TIME, Instance
    from matap.plan import evaluate

    d = base_doc()
    for t in d["tasks"]:
        t["duration"] = MAX_TIME - 7.25
    d["agents"][1]["ready"] = MAX_TIME
    d["transfer"]["DR"][0][1] = MAX_TIME
    d["initial_transfer"]["HW0"][2] = MAX_TIME
    inst = Instance.from_dict(d)
    opts = {"iterations": 50} if method == "ls" else {}
    for obj in ("cmax", "csum"):
        opt = enum.solve(inst, obj)
        assert opt.status == "optimal"
        r = methods.solve(method, inst, obj, time_limit=60, **opts)
        assert r.plan is not None and evaluate(inst, r.plan).feasible
        assert r.value >= opt.value * (1 - 1e-12)
        if r.bound is not None:
            assert r.bound <= opt.value * (1 + 1e-12)
        if r.status == "optimal":
            assert r.value == pytest.approx(opt.value, rel=1e-12)


@pytest.mark.parametrize("damage", ["x\0y\n", "a," + "x" * 200_000 + "\n", "\xff\xfe,,,\n",
                                    "instance,method,objective\n"],
                         ids=["nul", "huge-field", "not-utf8", "short-row"])
def test_damaged_lines_in_results_csv_are_dropped(insts: Path, tmp_path: Path, damage: str):
    args = ("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
            "--out", "b", "--no-progress", "--no-gantt")
    assert matap(*args, cwd=tmp_path).returncode == 0
    p = tmp_path / "b" / "results.csv"
    good = _csv_rows(p)
    with p.open("a", encoding="utf-8", errors="surrogateescape") as f:
        f.write(damage)
    r = matap(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _csv_rows(p) == good


def test_results_written_before_the_commit_column_are_kept(insts: Path, tmp_path: Path):
    """A results.csv in the earlier layout (no options/mode/end): complete rows are kept (not
    recomputed), a torn one is recomputed."""
    old = ("instance,method,objective,value,bound,status,time_s,n_tasks,n_agents,time_limit,seed,"
           "error\n"
           "s0,fcfs,cmax,12345.5,,feasible,0.5,9,6,,0,\n"
           "s1,fcfs,cmax,99")
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "results.csv").write_text(old)
    r = matap("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
              "--out", "b", "--no-progress", "--no-gantt", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = {x["instance"]: x for x in _csv_rows(tmp_path / "b" / "results.csv")}
    assert rows["s0"]["value"] == "12345.5"  # kept as it was
    assert rows["s1"]["value"] != "99" and rows["s1"]["end"] == "ok"  # recomputed


@pytest.mark.parametrize("preset", ["table2", "default"])
def test_every_bench_preset_refuses_a_locked_folder(tmp_path: Path, preset: str):
    """Another process holds the folder (ResultStore's lock): any bench into it is refused
    with the holder's pid, before any job runs."""
    code = ("import sys, time; from pathlib import Path; from matap.bench.store import lock_folder;"
            "lock_folder(Path(sys.argv[1])); print('locked', flush=True); time.sleep(600)")
    (tmp_path / "b").mkdir()
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "b")],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = matap("bench", preset, "--out", "b", "--limit-instances", "1", "--no-progress",
                  "--instance-cache", "cache", cwd=tmp_path)
        assert_one_line_error(r, str(holder.pid))
        assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [".lock"]
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.skipif(not Path("/dev/null").exists(), reason="needs /dev/null")
def test_writing_to_a_device_or_through_a_link(work: Path):
    """Atomic writes replace regular files only: a device is written to (never replaced, even
    as root), a symbolic link keeps pointing at the file it names."""
    import stat

    r = matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "/dev/null",
              cwd=work)
    assert r.returncode == 0, r.stderr
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    (work / "link.json").symlink_to("real.json")
    r = matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "link.json",
              cwd=work)
    assert r.returncode == 0, r.stderr
    assert (work / "link.json").is_symlink() and json.loads((work / "real.json").read_text())


def test_a_damaged_plan_file_is_recomputed_and_a_missing_one_is_no_crash(insts: Path,
                                                                         tmp_path: Path):
    args = ("bench", "--instances", str(insts), "--methods", "fcfs,spt", "--objective", "cmax",
            "--out", "b", "--no-progress")
    assert matap(*args, cwd=tmp_path).returncode == 0
    plans = tmp_path / "b" / "plans"
    (plans / "s0.spt.cmax.json").write_text("{broken")
    for p in plans.glob("s1.*.json"):
        p.unlink()  # e.g. plans left out of git
    r = matap(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((plans / "s0.spt.cmax.json").read_text())["format"] == "matap-plan/1"
    assert len(_csv_rows(tmp_path / "b" / "results.csv")) == 4


def test_result_store_as_a_study_uses_it(tmp_path: Path):
    """The generic writer: rows by key, survive a reopen, settings compared, torn rows dropped."""
    from matap.bench.store import ResultStore

    cols, key = ["instance", "seed", "value", "time_limit"], ["instance", "seed"]
    with ResultStore(tmp_path, cols, key) as st:
        st.add({"instance": "a", "seed": 1, "value": 0.1 + 0.2, "time_limit": 5})
        st.add({"instance": "b", "seed": 1, "value": 2.0, "time_limit": 5})
    with (tmp_path / "results.csv").open("a") as f:
        f.write("c,1,3.0,5")  # torn: no commit marker
    with ResultStore(tmp_path, cols, key) as st:
        assert sorted(st.rows) == [("a", "1"), ("b", "1")]
        row = st.get(("a", "1"))
        assert row["value"] == "0.3"
        assert ResultStore.mismatch(row, {"time_limit": 5}) is None
        assert "time_limit=5 (now 7)" in ResultStore.mismatch(row, {"time_limit": 7})


def test_duplicate_rows_left_by_an_old_concurrent_run_are_merged(insts: Path, tmp_path: Path):
    args = ("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
            "--out", "b", "--no-progress", "--no-gantt")
    assert matap(*args, cwd=tmp_path).returncode == 0
    p = tmp_path / "b" / "results.csv"
    lines = p.read_text().splitlines()
    p.write_text("\n".join(lines + lines[1:]) + "\n")  # every row twice
    assert matap(*args, cwd=tmp_path).returncode == 0
    rows = _csv_rows(p)
    assert sorted(r["instance"] for r in rows) == ["s0", "s1"]


# --------------------------------------------------------------------------- outputs onto inputs
OVERWRITES = [
    (["solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "i.json"], "--out", "INSTANCE"),
    (["solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "lnk.json"], "--out",
     "INSTANCE"),
    (["solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "sub/../i.json"], "--out",
     "INSTANCE"),
    (["solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--timetable", "i.json"], "--timetable",
     "INSTANCE"),
    (["solve", "i.json", "--method", "cpsat", "--objective", "cmax", "--hint", "p.json", "--out", "p.json"],
     "--out", "--hint"),
    (["simulate", "i.json", "--method", "fcfs", "--objective", "cmax", "--realized-out", "i.json"],
     "--realized-out", "INSTANCE"),
    (["simulate", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "a.json", "--realized-out",
      "a.json"], "--realized-out", "--out"),
    (["export", "i.json", "--objective", "cmax", "--out", "i.json"], "--out", "INSTANCE"),
    (["gantt", "i.json", "p.json", "--out", "p.json"], "--out", "PLAN"),
    (["solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", ""], "--out", "empty"),
]


@pytest.mark.parametrize("args,flag,other", OVERWRITES,
                         ids=[" ".join(a[:1] + a[-2:]) for a, _, _ in OVERWRITES])
def test_an_output_onto_an_input_is_refused_and_the_input_kept(work: Path, args, flag, other):
    (work / "lnk.json").symlink_to(work / "i.json")
    before = {p: (work / p).read_bytes() for p in ("i.json", "p.json")}
    r = matap(*args, cwd=work)
    assert_one_line_error(r, flag, other)
    assert {p: (work / p).read_bytes() for p in before} == before
    assert not (work / "a.json").exists()


def test_distinct_outputs_and_special_files_still_work(work: Path):
    r = matap("solve", "i.json", "--method", "fcfs", "--objective", "cmax", "--out", "/dev/null",
              cwd=work)
    assert r.returncode == 0, r.stderr
    # a --hint that is a method name is not a file: an --out of that name is fine
    r = matap("solve", "i.json", "--method", "cpsat", "--objective", "cmax", "--time-limit", "1",
              "--hint", "fcfs", "--out", "fcfs", cwd=work)
    assert r.returncode == 0, r.stderr
    assert json.loads((work / "fcfs").read_text())["format"] == "matap-plan/1"


@pytest.mark.parametrize("ext", ["png", "svg", "pdf"])
def test_draw_writes_every_picture_format(tmp_path: Path, ext: str):
    r = matap("generate", "--tickets", "2", "--agents", "DR=1,HW=1,WR=1,WS=1", "--out", "g.json",
              "--draw", f"g.{ext}", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = matap("draw", "g.json", "--out", f"d.{ext}", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / f"g.{ext}").stat().st_size > 0 and (tmp_path / f"d.{ext}").stat().st_size > 0
    r = matap("draw", "g.json", "--out", "g.json", cwd=tmp_path)
    assert_one_line_error(r, "--out", "INSTANCE")
    r = matap("draw", "g.json", "--out", "d.gif", cwd=tmp_path)
    assert_one_line_error(r, "--out", ".png")


def test_small_messages_name_what_is_wrong(work: Path):
    (work / "np.json").write_text(json.dumps({"instance": "x", "sequences": []}))
    assert_one_line_error(matap("evaluate", "i.json", "np.json", cwd=work), "format: missing")
    r = matap("simulate", "i.json", "--method", "fcfs", "--objective", "cmax", "--replan-threshold",
              "inf", cwd=work)
    assert_one_line_error(r, "--replan-threshold", "finite")
    r = matap("generate", "--tickets", "2", "--count", "2", "--seed", "2147483647", "--out", "g",
              cwd=work)
    assert_one_line_error(r, "--seed", "--count 2", "2147483647")
    assert not (work / "g").exists()


def test_a_truth_file_with_other_structure_names_the_key_and_where(work: Path):
    doc = json.loads((work / "i.json").read_text())
    t = json.loads(json.dumps(doc))
    t["agents"][0]["ready"] = float(t["agents"][0].get("ready", 0.0)) + 1.0
    _write(work / "t.json", t)
    r = matap("simulate", "i.json", "--truth", "t.json", "--method", "fcfs", "--objective", "cmax",
              cwd=work)
    assert_one_line_error(r, "true times: agents[].ready", repr(doc["agents"][0]["id"]))
    t = json.loads(json.dumps(doc))
    t["agents"][0]["id"], t["agents"][1]["id"] = t["agents"][1]["id"], t["agents"][0]["id"]
    _write(work / "t.json", t)
    r = matap("simulate", "i.json", "--truth", "t.json", "--method", "fcfs", "--objective", "cmax",
              cwd=work)
    assert r.returncode == 2 and "true times:" in r.stderr and "Traceback" not in r.stderr


def test_an_unreachable_scheduler_leaves_no_folder(insts: Path, tmp_path: Path):
    """The bench connects to --scheduler before it touches its output folder."""
    r = matap("bench", "--instances", str(insts), "--methods", "fcfs", "--objective", "cmax",
              "--out", "bs", "--scheduler", "tcp://127.0.0.1:1", "--no-progress", cwd=tmp_path)
    assert_one_line_error(r, "--scheduler", "cannot reach")
    assert not (tmp_path / "bs").exists()
