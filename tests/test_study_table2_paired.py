"""``bench/studies/table2_paired.py``: pairs the simulations of two table2 runs and averages
the change of the realized objective (checked against a hand computation on small files)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from matap.bench.studies import table2_paired as tp

COLS = ["instance", "tickets", "n_tasks", "method", "objective", "variance", "threshold",
        "realized", "hindsight", "regret", "replans", "replans_arrival", "diverted", "planned",
        "solve_calls", "time_s", "truth_seed", "error", "best_known", "end"]


def _write(path, rows) -> str:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, COLS)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in COLS})
    return str(path)


def _row(inst, tickets, method, realized, threshold="once", seed="11", end="ok", error=""):
    return {"instance": inst, "tickets": tickets, "method": method, "objective": "cmax",
            "variance": "low", "threshold": threshold, "realized": realized,
            "truth_seed": seed, "end": end, "error": error}


def test_pairs_means_and_groups(tmp_path, capsys) -> None:
    old = _write(tmp_path / "old.csv", [
        _row("a", 40, "policy", 100.0), _row("a", 40, "policy", 200.0, threshold="20"),
        _row("b", 60, "policy", 50.0), _row("c", 60, "policy", 80.0),
        _row("a", 40, "lpt", 100.0),  # another method: not read
        _row("d", 60, "policy", 10.0, end="interrupted"),  # unfinished: no pair
    ])
    new = _write(tmp_path / "new.csv", [
        _row("a", 40, "policy", 99.0), _row("a", 40, "policy", 204.0, threshold="20"),
        _row("b", 60, "policy", 55.0), _row("c", 60, "policy", 80.0, seed="12"),  # other truth
        _row("a", 40, "lpt", 150.0), _row("d", 60, "policy", 11.0),
    ])
    rows = tp.paired(tp.read_rows(old), tp.read_rows(new), "policy", "cmax", ("tickets",))
    ch = [-1.0, 2.0, 10.0]  # a once, a 20, b
    assert rows[0]["tickets"] == "all" and rows[0]["n"] == 3
    assert rows[0]["mean"] == pytest.approx(np.mean(ch))
    assert rows[0]["se"] == pytest.approx(np.std(ch, ddof=1) / np.sqrt(3))
    by = {r["tickets"]: r for r in rows[1:]}
    assert by["40"]["n"] == 2 and by["40"]["mean"] == pytest.approx(0.5)
    assert by["60"]["n"] == 1 and by["60"]["mean"] == pytest.approx(10.0)
    assert tp.main([old, new, "--by", "tickets,threshold"]) == 0
    out = capsys.readouterr().out
    assert "| all | all | 3 | +3.67 % |" in out
    # bad input: one line, exit 2
    for argv in ([old, str(tmp_path / "none.csv")], [old, new, "--by", "method"],
                 [old, new, "--method", "ls"], [old, "nosuchrev:reports/x.csv"]):
        assert tp.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
