"""``bench/store.py`` reads its table as CSV: quoted newlines are one row, a torn last record is
dropped, damaged records are dropped and never misread as other rows."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from matap import datacenter as dc
from matap.bench.runner import read_results
from matap.bench.store import ResultStore, parse_table
from matap.cli import main

COLS, KEY = ["instance", "method", "value"], ["instance", "method"]
ODD = ["new\nline", 'q"uote', "a,b", "cr\rhere", "plain"]


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _store(tmp_path: Path) -> Path:
    with ResultStore(tmp_path, COLS, KEY) as st:
        for k, name in enumerate(ODD):
            st.add({"instance": name, "method": "fcfs", "value": float(k)})
    return tmp_path / "results.csv"


def test_names_with_newlines_quotes_and_commas_are_one_row_each(tmp_path: Path):
    p = _store(tmp_path)
    before = p.read_bytes()
    with ResultStore(tmp_path, COLS, KEY) as st:
        assert sorted(k[0] for k in st.rows) == sorted(ODD)
        assert st.get(("new\nline", "fcfs"))["value"] == "0"
    assert p.read_bytes() == before  # read as it was: nothing to repair, not rewritten
    assert sorted(r["instance"] for r in _rows(p)) == sorted(ODD)


@pytest.mark.parametrize("tail", ['"new\nli', '"new\nline",fcfs,9', '"new\nline",fcfs,9,ok',
                                  "plain2,fcfs,9,o"],
                         ids=["in-quotes", "short", "no-newline", "no-marker"])
def test_a_torn_last_record_is_dropped(tmp_path: Path, tail: str):
    p = _store(tmp_path)
    with p.open("a", newline="") as f:
        f.write(tail)
    with ResultStore(tmp_path, COLS, KEY) as st:
        assert sorted(k[0] for k in st.rows) == sorted(ODD)
        assert st.get(("new\nline", "fcfs"))["value"] == "0"
        st.add({"instance": "later", "method": "fcfs", "value": 7})
    rows = _rows(p)
    assert sorted(r["instance"] for r in rows) == sorted([*ODD, "later"])
    assert all(r["end"] == "ok" for r in rows)


@pytest.mark.parametrize("at,damage", [(2, '"broken,fcfs,1,ok'), (2, 'x"y'), (1, "short,row"),
                                       (3, "z," + "w" * 200_000)],
                         ids=["quoted-line-inside-a-multiline-record",
                              "stray-quote-inside-a-multiline-record", "short-row", "huge-field"])
def test_damage_drops_rows_and_never_makes_one_up(tmp_path: Path, at: int, damage: str):
    """Damage inside a record that spans lines (here "new<newline>line") must not turn its
    second line (``line",fcfs,0,ok``) into a made-up row ``line"``; the rows after the damage
    are read again from the first one in the writer's own form."""
    p = _store(tmp_path)
    text = p.read_bytes().decode()
    lines = text.split("\n")
    lines.insert(at, damage)
    p.write_bytes("\n".join(lines).encode())
    with ResultStore(tmp_path, COLS, KEY) as st:
        kept = {k: r["value"] for k, r in st.rows.items()}
        st.add({"instance": "later", "method": "fcfs", "value": 9})
    original = {(name, "fcfs"): str(k) for k, name in enumerate(ODD)}
    assert kept and all(original.get(k) == v for k, v in kept.items()), kept  # only real rows
    assert ("plain", "fcfs") in kept  # the rows after the damage are read again
    with ResultStore(tmp_path, COLS, KEY) as st:
        assert {**kept, ("later", "fcfs"): "9"} == {k: r["value"] for k, r in st.rows.items()}


def test_a_table_saved_with_other_quoting_and_crlf_is_read(tmp_path: Path):
    """Rows before any damage may be written differently from the store's own form (a file
    saved by another program): quoted where they need not be, ``\\r\\n`` line ends."""
    p = tmp_path / "results.csv"
    p.write_bytes(b'instance,method,value,end\r\n"s0","fcfs","1",ok\r\ns1,fcfs,2,ok\r\n')
    with ResultStore(tmp_path, COLS, KEY) as st:
        assert {k: r["value"] for k, r in st.rows.items()} == {("s0", "fcfs"): "1",
                                                               ("s1", "fcfs"): "2"}


def test_parse_table_counts_damaged_records():
    header, records, n = parse_table('a,b\n1,2\n"x\ny",3\n' + "z," + "w" * 200_000 + "\n4,5\n6")
    assert header == ["a", "b"]
    assert records == [["1", "2"], ["x\ny", "3"], ["4", "5"]]  # the huge field and "6" (torn) out
    assert n == 5
    assert parse_table("") == (None, [], 0)


def test_read_results_reads_quoted_newlines(tmp_path: Path):
    from matap.bench.runner import COLUMNS

    with ResultStore(tmp_path, COLUMNS, ("instance", "method", "objective")) as st:
        st.add({"instance": "new\nline", "method": "fcfs", "objective": "cmax", "value": 3.5,
                "status": "feasible", "time_s": 0.1})
    rows = read_results(tmp_path / "results.csv")
    assert [r["instance"] for r in rows] == ["new\nline"]


def test_bench_twice_on_an_instance_named_with_a_newline(tmp_path: Path):
    d = tmp_path / "odd"
    d.mkdir()
    for seed, name in enumerate(["new\nline", 'q"uote', "a,b", "plain"]):
        dc.generate(2, agents={"DR": 1, "HW": 1, "WR": 1, "WS": 1}, seed=seed,
                    name=f"i{seed}").save(d / f"{name}.json")
    args = ["bench", "--instances", str(d), "--methods", "fcfs", "--objective", "csum",
            "--workers", "1", "--out", str(tmp_path / "b"), "--no-progress", "--no-gantt"]
    assert main(args) == 0
    first = _rows(tmp_path / "b" / "results.csv")
    assert main(args) == 0
    rows = _rows(tmp_path / "b" / "results.csv")
    assert sorted(r["instance"] for r in rows) == sorted(["new\nline", 'q"uote', "a,b", "plain"])
    assert rows == first
