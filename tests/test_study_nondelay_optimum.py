"""``matap.bench.studies.nondelay_optimum``: its JSON results and ``--policy-from``, which
re-solves the policy column only."""

from __future__ import annotations

import json

import pytest

from matap.bench.studies import nondelay_optimum as study

pytest.importorskip("torch")


def test_policy_from_resolves_only_the_policy_column(tmp_path) -> None:
    first = tmp_path / "first.md"
    assert study.main(["--sizes", "2", "--count", "2", "--cpsat-time", "5",
                       "--out", str(first)]) == 0
    res = json.loads(first.with_suffix(".json").read_text())
    assert res["count"] == 2 and res["sizes"] == [2] and "--cpsat-time 5" in res["command"]
    assert {len(rows) for rows in res["objectives"].values()} == {2}
    solved = {o: [r["policy"] for r in rows] for o, rows in res["objectives"].items()}
    assert all(v is not None and v > 0 for vals in solved.values() for v in vals)
    for rows in res["objectives"].values():  # a stale policy column, every other one kept
        for r in rows:
            r["policy"] = -1.0
    stale = tmp_path / "stale.json"
    stale.write_text(json.dumps(res))
    second = tmp_path / "second.md"
    assert study.main(["--policy-from", str(stale), "--out", str(second)]) == 0
    again = json.loads(second.with_suffix(".json").read_text())
    assert {o: [r["policy"] for r in rows] for o, rows in again["objectives"].items()} == solved
    for o, rows in again["objectives"].items():
        for r, old in zip(rows, res["objectives"][o], strict=True):
            assert {k: v for k, v in r.items() if k != "policy"} == \
                   {k: v for k, v in old.items() if k != "policy"}
    text = second.read_text()
    assert res["command"] in text and "--policy-from" in text and "-1.00" not in text
    assert res["machine"] in text  # the machine of the measured run, not of the re-solve


def test_policy_from_a_missing_file_is_one_line(tmp_path) -> None:
    with pytest.raises(SystemExit, match="--policy-from"):
        study.main(["--policy-from", str(tmp_path / "none.json"), "--out",
                    str(tmp_path / "r.md")])
