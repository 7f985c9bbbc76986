"""Out-of-range sizes are one-line errors, exit 2 (audit B7): arrival times above the largest
time value, importer headers that would allocate huge arrays, ``--samples`` beyond its cap."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import assert_one_line_error, base_doc, matap

from matap.arrivals import parse_arrivals
from matap.errors import MatapInputError
from matap.formulations import importers
from matap.instance import MAX_TIME, Instance


@pytest.fixture
def work(tmp_path: Path) -> Path:
    (tmp_path / "i.json").write_text(json.dumps(base_doc()))
    return tmp_path


# ------------------------------------------------------------------ (a) arrival times
@pytest.mark.parametrize("text", ["1e300", "1e20", "1000000001", "1" + "0" * 400, "1e9000"])
@pytest.mark.parametrize("method", ["cpsat", "mip-highs"])
def test_huge_arrival_time_is_one_line(work: Path, text: str, method: str) -> None:
    (work / "a.json").write_text(f'[{{"time": {text}, "ticket": "k0"}}]')
    r = matap("simulate", "i.json", "--method", method, "--objective", "csum", "--time-limit",
              "1", "--arrivals", "a.json", "--json", cwd=work)
    assert_one_line_error(r, "arrivals[0].time")
    assert "RuntimeWarning" not in r.stderr and r.stdout == ""


def test_the_largest_arrival_time_is_accepted(work: Path) -> None:
    (work / "a.json").write_text(f'[{{"time": {MAX_TIME:.0f}, "ticket": "k0"}}]')
    r = matap("simulate", "i.json", "--method", "cpsat", "--objective", "csum", "--time-limit",
              "1", "--arrivals", "a.json", "--json", cwd=work)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["arrivals"] == 1


def test_parse_arrivals_cap_names_the_entry() -> None:
    inst = Instance.from_dict(base_doc())
    assert parse_arrivals([{"time": 1e9, "ticket": "k0"}], inst)[0].time == 1e9
    assert parse_arrivals([{"time": 10**9, "ticket": "k0"}], inst)[0].time == 1e9
    for bad in (1e9 + 1, 10**9 + 1, 10**400):
        with pytest.raises(MatapInputError, match=r"arrivals\[1\]\.time: must be at most 1e\+09"):
            parse_arrivals([{"time": 0, "ticket": "k1"}, {"time": bad, "ticket": "k0"}], inst)
    for bad in (float("nan"), float("inf"), -1, True, "5"):
        with pytest.raises(MatapInputError, match=r"arrivals\[0\]\.time"):
            parse_arrivals([{"time": bad, "ticket": "k0"}], inst)


# ------------------------------------------------------------------ (b) importer headers
@pytest.mark.parametrize("text, key", [
    ("200000 100000 0\n100000\n", "header n (jobs)"),  # the audit's file
    (f"{importers.MAX_TASKS + 1} 2 0\n2\n", "header n (jobs)"),
    (f"3 {importers.MAX_AGENTS + 1} 0\n{importers.MAX_AGENTS + 1}\n", "header m (machines)"),
    ("5000 2 0\n2\n", "header n=5000 m=2"),  # 2 x 5000^2 setup entries
    ("2000 3 0\n3\n", "file ends early: header n=2000 m=3"),  # within the caps, no data
])
def test_vallada_ruiz_huge_header(tmp_path: Path, text: str, key: str) -> None:
    (tmp_path / "v.txt").write_text(text)
    r = matap("import", "vallada-ruiz", "v.txt", "--out", "o.json", cwd=tmp_path)
    assert_one_line_error(r, "v.txt", key)
    assert not (tmp_path / "o.json").exists()


@pytest.mark.parametrize("dim, fmt, key", [
    (100_000_000, "FULL_MATRIX", "DIMENSION must be at most"),  # the audit's file
    (importers.MAX_TASKS + 1, "FULL_MATRIX", "DIMENSION must be at most"),
    (importers.MAX_TASKS, "UPPER_ROW", "UPPER_ROW with dimension 5000 needs"),
    (importers.MAX_TASKS, "FULL_MATRIX", "FULL_MATRIX needs"),
])
def test_tsplib_huge_dimension(tmp_path: Path, dim: int, fmt: str, key: str) -> None:
    (tmp_path / "t.tsp").write_text(
        f"NAME: t\nTYPE: TSP\nDIMENSION: {dim}\nEDGE_WEIGHT_TYPE: EXPLICIT\n"
        f"EDGE_WEIGHT_FORMAT: {fmt}\nEDGE_WEIGHT_SECTION\n0 1\nEOF\n")
    r = matap("import", "tsplib", "t.tsp", "--out", "o.json", cwd=tmp_path)
    assert_one_line_error(r, "t.tsp", key)
    assert not (tmp_path / "o.json").exists()


def test_tsplib_coordinates_huge_dimension(tmp_path: Path) -> None:
    (tmp_path / "t.tsp").write_text(
        "NAME: t\nTYPE: TSP\nDIMENSION: 4000\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n"
        "1 0 0\n2 1 1\nEOF\n")
    r = matap("import", "tsplib", "t.tsp", "--out", "o.json", cwd=tmp_path)
    assert_one_line_error(r, "t.tsp", "NODE_COORD_SECTION must list nodes 1..4000")


def test_small_imports_still_work(tmp_path: Path) -> None:
    (tmp_path / "v.txt").write_text("2 1 0\n1\n0 4\n0 3\nSSD\nM0\n0 1\n1 0\n")
    d = importers.from_vallada_ruiz(tmp_path / "v.txt")
    assert d["meta"]["jobs"] == 2 and d["agent_transfer"]["M0"] == [[0.0, 4.0], [5.0, 0.0]]
    (tmp_path / "t.tsp").write_text(
        "NAME: t\nTYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EXPLICIT\n"
        "EDGE_WEIGHT_FORMAT: UPPER_ROW\nEDGE_WEIGHT_SECTION\n1 2 3\nEOF\n")
    assert importers.read_tsplib(tmp_path / "t.tsp")["distance"].tolist() == [
        [0, 1, 2], [1, 0, 3], [2, 3, 0]]


# ------------------------------------------------------------------ (c) --samples
@pytest.mark.parametrize("cmd", ["solve", "simulate"])
def test_samples_cap_is_one_line(work: Path, cmd: str) -> None:
    r = matap(cmd, "i.json", "--method", "policy-sample", "--objective", "cmax", "--samples",
              "100000000", cwd=work)
    assert_one_line_error(r, "samples", "10000")


def test_samples_at_the_cap_is_accepted() -> None:
    from matap.learned.inference import MAX_SAMPLES, solve_many

    inst = Instance.from_dict(base_doc())
    with pytest.raises(MatapInputError, match="samples"):
        solve_many([inst], "cmax", samples=MAX_SAMPLES + 1, nondelay=True)
    # the policy needs its four skills: the data-center generator's smallest instance
    from matap.datacenter import generate

    dc = generate(2, agents={"DR": 1, "HW": 1, "WR": 1, "WS": 1}, seed=1)
    res = solve_many([dc], "cmax", samples=MAX_SAMPLES, nondelay=True)[0]
    assert res.status == "feasible"


@pytest.mark.parametrize("objective", ["cmax", "csum"])
def test_samples_in_blocks_give_the_same_plan(objective: str) -> None:
    """Samples beyond ``max_rows`` are built in blocks (bounded memory) with the same keys, so
    the chosen plan is the one of a single batch."""
    from matap.datacenter import generate
    from matap.learned.inference import solve_many

    inst = generate(8, agents={"DR": 3, "HW": 2, "WR": 2, "WS": 1}, seed=3)
    kw = dict(samples=30, seed=3, nondelay=True, temperature=1.0)
    one = solve_many([inst], objective, **kw)[0]
    blocks = solve_many([inst], objective, max_rows=4, **kw)[0]
    assert one.meta["chosen"] == blocks.meta["chosen"]
    assert one.value == blocks.value
    assert [s.tolist() for s in one.plan.sequences] == [s.tolist() for s in blocks.plan.sequences]


TRAIN = ["train", "--objective", "cmax", "--instances", "2", "--tickets", "2", "--agents",
         "DR=1,HW=1,WR=1,WS=1", "--epochs", "1", "--val", "0", "--no-progress", "--model", "tiny"]


@pytest.mark.parametrize("extra,name", [
    (["--threads", "0"], "--threads"), (["--heads", "3"], "--dim"), (["--layers", "0"], "--layers"),
    (["--dim", "0"], "--dim"), (["--reencode", "0"], "--reencode"), (["--val", "-1"], "--val"),
    (["--val-every", "0"], "--val-every"), (["--imitation-time", "nan"], "--imitation-time"),
    (["--polish-time", "-1"], "--polish-time"), (["--teacher-workers", "100000"], "--teacher-workers"),
    (["--agents", "DR=1,HW=1,WR=1,WS=1;"], "--agents"), (["--ship", "afile/x.pt"], "afile"),
    (["--ship", "."], "--ship"), (["--init", "notackpt.pt"], "--init")])
def test_bad_train_flags_are_one_line_before_anything_is_written(tmp_path, extra, name):
    pytest.importorskip("torch")
    (tmp_path / "afile").write_text("x")
    (tmp_path / "notackpt.pt").write_text("not a checkpoint")
    r = matap(*TRAIN, "--out", "run", *extra, cwd=tmp_path)
    assert_one_line_error(r, name)
    assert not (tmp_path / "run").exists()


def test_train_out_empty_is_refused(tmp_path):
    pytest.importorskip("torch")
    r = matap(*TRAIN, "--out", "", cwd=tmp_path)
    assert_one_line_error(r, "--out", "empty")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_pool_never_starts_more_workers_than_jobs(monkeypatch):
    """--teacher-workers 100000 on two entries started thousands of processes."""
    import matap.pool as pool

    seen = []
    real = pool.ProcessPoolExecutor

    def recording(*a, max_workers=None, **k):
        seen.append(max_workers)
        return real(*a, max_workers=max_workers, **k)

    monkeypatch.setattr(pool, "ProcessPoolExecutor", recording)
    assert sorted(pool.pool_map(abs, [(-1,), (-2,)], 64)) == [1, 2]
    assert seen == [2]


def test_train_init_from_another_objective_is_refused(tmp_path):
    pytest.importorskip("torch")
    ck = Path(__file__).resolve().parents[1] / "learned" / "checkpoints" / "cmax-nd.pt"
    args = [a if a != "cmax" else "csum" for a in TRAIN]
    r = matap(*args, "--out", "run", "--init", str(ck), cwd=tmp_path)
    assert_one_line_error(r, "--init", "objective cmax", "csum")
    assert not (tmp_path / "run").exists()
