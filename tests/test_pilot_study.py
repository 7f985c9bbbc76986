"""The pilot study (bench/studies/pilot.py): its summary's margins are those computed here
from its rows and Table 1's, a torn row is solved again and the others kept, a folder held by
another run is refused in one line."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")  # policy-pilot

from matap.bench.studies import pilot  # noqa: E402
from matap.bench.studies.table1_summary import CONSTRUCTIVE  # noqa: E402

TABLE1 = Path(__file__).resolve().parents[1] / "reports" / "table1" / "results.csv"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_pilot_study_summary_torn_row_and_lock(tmp_path: Path, capsys):
    out, cache = tmp_path / "p", tmp_path / "cache"
    args = ["--counts", "20:2", "--widths", "all,2", "--policy-widths", "2", "--out", str(out),
            "--instance-cache", str(cache), "--workers", "1", "--no-progress"]
    assert pilot.main(args) == 0
    rows = _rows(out / "results.csv")
    assert len(rows) == 12 and {r["end"] for r in rows} == {"ok"}
    assert sorted((r["method"], r["width"]) for r in rows) == \
        [("pilot", "2")] * 4 + [("pilot", "all")] * 4 + [("policy-pilot", "2")] * 4
    t1 = {(r["instance"], r["method"], r["objective"]): float(r["value"])
          for r in _rows(TABLE1) if r["value"]}
    text = (out / "summary.md").read_text()
    for obj in ("cmax", "csum"):
        mine = {r["instance"]: float(r["value"]) for r in rows
                if r["objective"] == obj and r["method"] == "pilot" and r["width"] == "all"}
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
              if r["objective"] == obj and r["method"] == "pilot" and r["width"] == "2"}
        for r in rows:  # policy-pilot starts from the policy's plan, stored in Table 1
            if r["objective"] == obj and r["method"] == "policy-pilot":
                pol = t1[(r["instance"], "policy", obj)]
                assert float(r["base_value"]) == pytest.approx(pol, abs=0.006)
                assert float(r["value"]) <= float(r["base_value"]) + 1e-9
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
    # --redo: only the named method's rows of the named objective are solved again
    assert pilot.main([*args, "--redo", "policy-pilot:cmax"]) == 0
    assert "pilot: 2 runs" in capsys.readouterr().err
    again = _rows(out / "results.csv")
    assert same(again) == same(rows)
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


def test_pilot_study_bad_flags_are_one_line_before_anything_is_written(tmp_path: Path):
    """Each bad flag is one line naming it (MatapInputError; exit 2 from the command), before
    an instance is generated or the folder made: widths in non-ASCII digits (a traceback
    from the pool before), sizes named twice or of no Table 1 set (silently nothing before),
    a garbled ``--table1`` (a traceback once every run was solved, before)."""
    from matap.errors import MatapInputError

    out, cache = tmp_path / "p", tmp_path / "cache"
    base = ["--out", str(out), "--instance-cache", str(cache), "--workers", "1",
            "--no-progress", "--policy-widths", ""]
    bad_t1 = tmp_path / "t1.csv"
    bad_t1.write_text("instance,method,objective,value,status\ndc-20t-s40021,fcfs,cmax,abc,"
                      "feasible\n")
    cases = [(["--counts", "20"], "--counts"), (["--counts", "20:2,20:3"], "--counts"),
             (["--counts", "7:2"], "--counts"), (["--widths", "0"], "--widths"),
             (["--widths", "all,all"], "--widths"), (["--widths", "\u00b2"], "--widths"),
             (["--widths", "02,2"], "--widths"), (["--workers", "0"], "--workers"),
             (["--redo", "policy"], "--redo"), (["--redo", "pilot:makespan"], "--redo"),
             (["--table1", str(tmp_path / "none.csv")], "--table1"),
             (["--table1", str(bad_t1)], "--table1"), (["--bogus"], "--bogus")]
    for extra, flag in cases:
        argv = ["--counts", "20:1", *base, *extra]
        with pytest.raises(MatapInputError, match=flag):
            pilot.main(argv)
    assert not out.exists() and not cache.exists()
    r = subprocess.run([sys.executable, "-m", "matap.bench.studies.pilot", "--counts", "20",
                        *base], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--counts" in r.stderr, r.stderr
    assert pilot.parse_width("02") == "2" and pilot.parse_width("0") is None
    good = {"value": "1", "base_value": "1", "time_s": "0", "steps": "1", "completions": "1",
            "method": "pilot", "width": "2"}
    assert pilot._valid(good)
    for key, bad in (("width", "0"), ("value", "1.01"), ("steps", "-1"), ("time_s", "nan"),
                     ("method", "policy")):
        assert not pilot._valid(dict(good, **{key: bad})), key


def _children(pid: int) -> list[int]:
    """The pids of the live child processes of ``pid`` (Linux /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def test_pilot_study_ctrl_c_is_left_to_the_parent(tmp_path: Path):
    """The pool's workers leave Ctrl-C to the study: a SIGINT that reaches only the workers
    changes nothing (before, a worker printed its KeyboardInterrupt and its job was lost, the
    pool waiting on it for ever), and one to the whole process group, as a terminal sends it,
    is one line, exit 130, the rows stored before kept."""
    import os
    import signal
    import time

    if not Path("/proc/self/stat").exists():
        pytest.skip("needs Linux /proc")
    out = tmp_path / "p"
    # 16 runs: after the third row enough are left that the group's SIGINT finds the study
    # still running however fast the machine (with 6, a fast one could finish first)
    p = subprocess.Popen([sys.executable, "-m", "matap.bench.studies.pilot", "--counts", "20:8",
                          "--widths", "all", "--policy-widths", "", "--out", str(out),
                          "--instance-cache", str(tmp_path / "cache"), "--workers", "1",
                          "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)

    def wait_rows(n: int) -> None:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and p.poll() is None:
            if (out / "results.csv").exists() and len(_rows(out / "results.csv")) >= n:
                return
            time.sleep(0.05)
        raise AssertionError(f"no {n} rows within 60 s (ended: {p.poll()})")

    try:
        wait_rows(1)
        for c in _children(p.pid):
            os.kill(c, signal.SIGINT)
        wait_rows(3)
        assert p.poll() is None, "the study ended before it could be interrupted"
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert p.returncode == 130 and len(lines) == 1 and "interrupted" in lines[0], err
    rows = _rows(out / "results.csv")
    assert 3 <= len(rows) < 16 and {r["end"] for r in rows} == {"ok"}
