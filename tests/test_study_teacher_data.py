"""``matap.bench.studies.teacher_data``: the lookahead teacher's figures per curriculum shape."""

from __future__ import annotations

import json

import pytest

from matap.bench.studies import teacher_data

pytest.importorskip("torch")


def test_entries_are_grouped_by_shape_and_filtered_by_index(tmp_path, capsys) -> None:
    from matap.learned.train import TRAIN_SEED0

    A, B = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}, {"DR": 2, "HW": 2, "WR": 1, "WS": 1}
    (tmp_path / "config.json").write_text(json.dumps({"tickets": [40, 4], "agents": [A, B]}))
    # shapes by index mod 4: (40, A), (40, B), (4, A), (4, B)
    entries = [{"seed": TRAIN_SEED0 + i, "fcfs": 100.0, "greedy": 90.0 - i, "value": 80.0,
                "focus": [1] * i} for i in range(8)]
    (tmp_path / "teacher.jsonl").write_text("".join(json.dumps(d) + "\n" for d in entries))
    rows = {(r["tickets"], r["agents"]): r for r in teacher_data.summarise(tmp_path)}
    assert set(rows) == {(40, "8/8/3/2"), (40, "2/2/1/1"), (4, "8/8/3/2"), (4, "2/2/1/1")}
    r = rows[(40, "2/2/1/1")]  # indices 1 and 5
    assert r["n"] == 2 and r["greedy"] == pytest.approx(-13.0) and r["focus"] == 3.0
    assert r["lookahead"] == pytest.approx(-20.0)
    later = teacher_data.summarise(tmp_path, 4, 8)
    assert sum(x["n"] for x in later) == 4 and all(x["focus"] >= 4 for x in later)
    assert teacher_data.main([str(tmp_path), "--index", "4:8"]) == 0
    assert "| 40 | 8/8/3/2 | 1 | -14.00 % | -20.00 % | 4.00 |" in capsys.readouterr().out
    assert teacher_data.main([str(tmp_path), "--index", "4"]) == 2
    assert teacher_data.main([str(tmp_path / "none")]) == 2


def test_improved_entries_get_their_own_columns(tmp_path, capsys) -> None:
    from matap.learned.train import TRAIN_SEED0

    A = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
    (tmp_path / "config.json").write_text(json.dumps({"tickets": 40, "agents": A}))
    entries = [{"seed": TRAIN_SEED0 + i, "fcfs": 100.0, "greedy": 90.0, "value": 80.0}
               for i in range(2)]
    (tmp_path / "teacher.jsonl").write_text("".join(json.dumps(d) + "\n" for d in entries))
    assert teacher_data.main([str(tmp_path)]) == 0
    assert "improved" not in capsys.readouterr().out  # no improved.jsonl: no such column
    imp = [dict(entries[0], value=70.0, improved=2), dict(entries[1], improved=0)]
    (tmp_path / "improved.jsonl").write_text("".join(json.dumps(d) + "\n" for d in imp))
    (r,) = teacher_data.summarise(tmp_path)
    assert r["improved"] == pytest.approx(-25.0) and r["n_improved"] == 1
    assert teacher_data.main([str(tmp_path)]) == 0
    assert "| 40 | 8/8/3/2 | 2 | -10.00 % | -20.00 % | 0.00 | -25.00 % | 1 |" in \
        capsys.readouterr().out
