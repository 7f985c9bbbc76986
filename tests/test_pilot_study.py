"""The pilot study (bench/studies/pilot.py): its summary's margins are those computed here
from its rows and Table 1's, a torn row is solved again and the others kept, a folder held by
another run is refused in one line."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

from matap.bench.studies import pilot
from matap.bench.studies.table1_summary import CONSTRUCTIVE

TABLE1 = Path(__file__).resolve().parents[1] / "reports" / "table1" / "results.csv"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_pilot_study_summary_torn_row_and_lock(tmp_path: Path, capsys):
    out, cache = tmp_path / "p", tmp_path / "cache"
    args = ["--counts", "20:2", "--widths", "all,2", "--out", str(out), "--instance-cache",
            str(cache), "--workers", "1", "--no-progress"]
    assert pilot.main(args) == 0
    rows = _rows(out / "results.csv")
    assert len(rows) == 8 and {r["end"] for r in rows} == {"ok"}
    assert sorted(r["width"] for r in rows) == ["2"] * 4 + ["all"] * 4
    t1 = {(r["instance"], r["method"], r["objective"]): float(r["value"])
          for r in _rows(TABLE1) if r["value"]}
    text = (out / "summary.md").read_text()
    for obj in ("cmax", "csum"):
        mine = {r["instance"]: float(r["value"]) for r in rows
                if r["objective"] == obj and r["width"] == "all"}
        f = {i: t1[(i, "fcfs", obj)] for i in mine}
        ch = {m: np.array([100 * (t1[(i, m, obj)] / f[i] - 1) for i in sorted(mine)])
              for m in CONSTRUCTIVE}
        best = min(ch, key=lambda m: ch[m].mean())
        p = np.array([100 * (mine[i] / f[i] - 1) for i in sorted(mine)])
        section = text.split(f"## {obj}")[1].split("##")[0]
        line = next(ln for ln in section.splitlines() if ln.startswith("| 20 tickets"))
        assert f"| {best} | {ch[best].mean():+.2f}% |" in line
        assert f"| {p.mean():+.2f}% | {(ch[best] - p).mean():+.2f} (" in line
        assert (ch[best] - p).mean() >= -1e-9  # never worse than its rule, here the best
        w2 = {r["instance"]: float(r["value"]) for r in rows
              if r["objective"] == obj and r["width"] == "2"}
        q = np.array([100 * (w2[i] / f[i] - 1) for i in sorted(mine)])
        wline = next(ln for ln in text.split(f"### {obj}")[1].splitlines()
                     if ln.startswith("| 20 tickets") and "| pilot-w2 |" in ln)
        assert f"| {q.mean():+.2f}% | {(ch[best] - q).mean():+.2f} (" in wline
    # a kill in the middle of the last write: that row is solved again, the others kept
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    first = lines[1]
    lines[-1] = lines[-1][: len(lines[-1]) // 2]
    (out / "results.csv").write_text("".join(lines))
    capsys.readouterr()
    assert pilot.main(args) == 0
    assert "pilot: 1 runs" in capsys.readouterr().err
    again = _rows(out / "results.csv")
    def same(rs):  # everything but the time
        return sorted(tuple(v for k, v in r.items() if k != "time_s") for r in rs)

    assert same(again) == same(rows)
    assert (out / "results.csv").read_text().splitlines(keepends=True)[1] == first
    # another run holding the folder: one line naming its pid, exit 2, nothing changed
    code = ("import sys, time; from pathlib import Path; from matap.bench.store import lock_folder;"
            "lock_folder(Path(sys.argv[1])); print('locked', flush=True); time.sleep(600)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        r = subprocess.run([sys.executable, "-m", "matap.bench.studies.pilot", *args],
                           capture_output=True, text=True, timeout=120)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1 and str(holder.pid) in lines[0], r.stderr
    finally:
        holder.kill()
        holder.wait()
    assert _rows(out / "results.csv") == again
