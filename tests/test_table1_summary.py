"""The Table 1 summary study: the target-1 margins of the policies, from synthetic rows."""

from __future__ import annotations

import csv
import random

from matap.bench.studies import table1_summary as ts


def _rows(rng: random.Random) -> tuple[list[dict], dict]:
    """Rows of two sets (40 tickets 8/8/3/2 and 20 tickets), random values per method; and the
    expected margins computed here from the definition."""
    methods = ["fcfs", *ts.CONSTRUCTIVE[1:], *ts.POLICIES]
    rows, vals = [], {}
    for name, key in (("dc-40t-s{}", (40, (8, 8, 3, 2))), ("dc-20t-s{}", (20, (8, 8, 3, 2)))):
        for i in range(5):
            inst = name.format(60000 + i)
            for obj in ("cmax", "csum"):
                for m in methods:
                    v = rng.uniform(80, 120)
                    vals[(key, obj, m, inst)] = v
                    rows.append({"instance": inst, "method": m, "objective": obj,
                                 "value": f"{v:.6f}", "status": "feasible"})
    def mean_change(key: tuple, obj: str, m: str) -> float:
        pre = "dc-40t-s{}" if key[0] == 40 else "dc-20t-s{}"
        xs = []
        for i in range(5):
            inst = pre.format(60000 + i)
            v = float(f"{vals[(key, obj, m, inst)]:.6f}")
            f = float(f"{vals[(key, obj, 'fcfs', inst)]:.6f}")
            xs.append(100.0 * (v - f) / f)
        return sum(xs) / len(xs)

    want = {}
    for key in ((40, (8, 8, 3, 2)), (20, (8, 8, 3, 2))):
        for obj in ("cmax", "csum"):
            best = min(ts.CONSTRUCTIVE, key=lambda m, k=key, o=obj: mean_change(k, o, m))
            want[(key, obj)] = (best, {p: mean_change(key, obj, best) - mean_change(key, obj, p)
                                       for p in ts.POLICIES})
    return rows, want


def test_target1_margins_match_the_definition(tmp_path) -> None:
    rng = random.Random(3)
    rows, want = _rows(rng)
    res = tmp_path / "results.csv"
    with res.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out = tmp_path / "summary.md"
    assert ts.main(["--results", str(res), "--out", str(out)]) == 0
    text = out.read_text()
    section = text[text.index("## Target 1"):]
    for (key, obj), (best, margins) in want.items():
        block = section[section.index(f"### {obj}"):]
        line = next(ln for ln in block.splitlines()
                    if ln.startswith(f"| {key[0]} | 8/8/3/2 | 5 |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[3] == f"`{best}`"
        got = [float(cells[6 + 2 * j].split()[0]) for j in range(len(ts.POLICIES))]
        assert got == [round(margins[p], 2) for p in ts.POLICIES]
