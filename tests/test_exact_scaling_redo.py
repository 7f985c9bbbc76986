"""``python -m matap.bench.studies.exact_scaling --redo``: the requested rows run again, the
other stored rows stay."""

from __future__ import annotations

import csv
from pathlib import Path

from matap.bench.studies import exact_scaling

ARGS = ["--seeds", "1", "--methods", "cpsat", "--objectives", "cmax", "--time-limit", "5",
        "--workers", "1"]


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_redo_runs_the_requested_rows_again(tmp_path: Path) -> None:
    out = ["--csv", str(tmp_path / "r.csv"), "--out", str(tmp_path / "r.md")]
    assert exact_scaling.main([*ARGS, "--sizes", "1-2", *out]) == 0
    before = _rows(tmp_path / "r.csv")
    assert [r["tickets"] for r in before] == ["1", "2"]
    # a plain restart runs nothing: the rows stay as they are
    assert exact_scaling.main([*ARGS, "--sizes", "1-2", *out]) == 0
    assert _rows(tmp_path / "r.csv") == before
    # --redo on size 1 only: that row is dropped and run again (appended), size 2 is kept
    assert exact_scaling.main([*ARGS, "--sizes", "1", "--redo", *out]) == 0
    after = _rows(tmp_path / "r.csv")
    assert [r["tickets"] for r in after] == ["2", "1"]
    assert after[0] == before[1]
    assert after[1]["status"] == before[0]["status"] == "optimal"
