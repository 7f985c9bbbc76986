"""The ``pilot`` method (a rollout of the ``-nd`` rule over every candidate) on Table 1's
instances, beside the rules, ``greedy``, ``ls`` and the shipped ``policy`` (a study; writes
``reports/pilot/results.csv`` and ``reports/pilot/summary.md``).

Why: target 1 of issue 12 asks the greedy ``policy`` to beat the best non-learned
*constructive* method (every reading of FCFS, SPT, LPT and ``greedy``) by 2 points. The policy
ranks the non-delay candidates of a step with a network; ``pilot``
(:mod:`matap.heuristics.pilot`) ranks the same candidates by completing the plan with the rule
after each one. This study measures what that costs and gains on the very instances of
``reports/table1`` (the ``table1`` preset's sets, its first ``COUNT`` instances per set,
``--instance-cache`` as ``matap bench``), the other methods' values read from Table 1's results
(``--table1``), so every column is paired.

Usage: ``python -m matap.bench.studies.pilot [--workers 2] [--counts 20:128,40:64,60:16,80:8,100:2]
[--widths all,2,4] [--policy-widths 2,4] [--table1 reports/table1/results.csv]
[--out reports/pilot] [--summary-only] [--redo policy-pilot:cmax]``. ``--redo``: the stored
rows of a method (of one objective) are dropped and solved again (after the shipped policy
changed, its ``policy-pilot`` rows are stale; the other rows resume). ``--widths``: the
option ``width`` of each ``pilot`` run (``all``: every candidate, the main tables; K: only
the rule's first K candidates are completed, a second table); ``--policy-widths``: the same
for ``policy-pilot`` (:mod:`matap.learned.pilot`: the rollout along the shipped policy's own
order), in the second table.
Resumable: ``OUT/results.csv`` is a :class:`~matap.bench.store.ResultStore` (each finished
row committed, a torn one dropped and solved again, the folder locked while a run holds it);
the method is deterministic, so a rerun writes the same values. The 200-ticket
set is left out by default: the method's cost grows like n^3 (about 45 s per instance at 100
tickets, measured here; several minutes at 200).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections import defaultdict
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "reports" / "pilot"
TABLE1 = ROOT / "reports" / "table1" / "results.csv"
DEFAULT_COUNTS = {20: 128, 40: 64, 60: 16, 80: 8, 100: 2}
FIELDS = ["instance", "objective", "method", "width", "value", "base_value", "time_s", "steps", "completions"]
OBJECTIVES = ("cmax", "csum")
METHODS = ("pilot", "policy-pilot")


def parse_counts(text: str) -> dict[int, int]:
    """``"20:128,40:64"`` -> {20: 128, 40: 64} (tickets: instances per set); ValueError naming
    the item otherwise (also a size named twice, or one no set of the ``table1`` preset has)."""
    from matap.bench.presets import table1

    sizes = sorted({part.instances.tickets for part in table1().parts})
    out = {}
    for item in text.split(","):
        try:
            t, n = (int(x) for x in item.split(":"))
        except ValueError:
            raise ValueError(f"--counts: expected TICKETS:COUNT, got {item!r}") from None
        if t < 1 or n < 1:
            raise ValueError(f"--counts: tickets and count must be >= 1, got {item!r}")
        if t in out:
            raise ValueError(f"--counts: {t} tickets named twice, in {text!r}")
        if t not in sizes:
            raise ValueError(f"--counts: no Table 1 set has {t} tickets (sets: "
                             f"{', '.join(map(str, sizes))}), got {item!r}")
        out[t] = n
    return out


def parse_width(text: str) -> str | None:
    """A width as stored and run: ``all``, or an integer >= 1 written in ASCII digits without
    leading zeros (``"02"`` is ``"2"``); None for anything else."""
    w = text.strip()
    if w == "all":
        return w
    if not (w.isascii() and w.isdigit()) or int(w) < 1:
        return None
    return str(int(w))


def read_table1(path: Path) -> list[dict[str, str]]:
    """The rows of Table 1's results file ``path``; MatapInputError naming ``--table1`` when it
    cannot be read as such a table (columns ``instance``, ``method``, ``objective``, ``status``,
    ``value``; every non-empty value a finite number >= 0), so that a bad file stops the study
    before it solves anything."""
    from matap.errors import MatapInputError

    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
            header = set(rows[0]) if rows else set()
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise MatapInputError(f"--table1: cannot read {str(path)!r} ({e})") from None
    need = ("instance", "method", "objective", "status", "value")
    missing = [c for c in need if c not in header]
    if missing:
        raise MatapInputError(f"--table1: {str(path)!r} has no column {missing[0]!r} (not a "
                              f"results.csv of matap bench)")
    for k, r in enumerate(rows, 2):
        v = r.get("value")
        try:
            ok = v in ("", None) or (np.isfinite(float(v)) and float(v) >= 0)
        except ValueError:
            ok = False
        if not ok:
            raise MatapInputError(f"--table1: {str(path)!r} line {k}: value {v!r} is not a "
                                  f"number >= 0")
    return rows


def instances(counts: dict[int, int], cache: Path) -> list[tuple[str, Path]]:
    """(set label, file) of the ``table1`` preset's first ``counts[tickets]`` instances of every
    set whose size is in ``counts`` (generated into ``cache`` where missing)."""
    from matap.bench.presets import table1

    out = []
    for part in table1().parts:
        s = part.instances
        if s.tickets in counts:
            out += [(part.label, p) for p in s.generate(cache, limit=counts[s.tickets])]
    return out


def _solve(job: tuple[str, str, str, str]) -> dict:
    from matap import methods as registry
    from matap.instance import Instance

    path, objective, method, width = job
    inst = Instance.load(path)
    res = registry.solve(method, inst, objective, width=None if width == "all" else int(width))
    return {"instance": Path(path).stem, "objective": objective, "method": method,
            "width": width, "value": res.value,
            "base_value": res.meta["base_value" if method == "pilot" else "policy_value"],
            "time_s": round(res.time_s, 4),
            "steps": res.meta["steps"], "completions": res.meta["completions"]}


def _valid(r: dict[str, str]) -> bool:
    """A stored row whose numbers parse (finite, non-negative counts and values) and keep the
    methods' promise (``value`` never above ``base_value``, both being fortified rollouts of
    their base): else it is dropped and solved again."""
    try:
        nums = [float(r["value"]), float(r["base_value"]), float(r["time_s"])]
        counts = [int(r["steps"]), int(r["completions"])]
    except (TypeError, ValueError, KeyError):
        return False
    if not (all(np.isfinite(x) and x >= 0 for x in nums) and min(counts) >= 0):
        return False
    if nums[0] > nums[1] + 1e-6 * max(1.0, nums[1]):
        return False
    return (
        parse_width(str(r.get("width"))) == r.get("width")) and \
        r.get("method") in METHODS


def _init_worker(parent: int) -> None:
    """In each pool worker: leave Ctrl-C to the parent (which stops the pool and says so in one
    line) and die with it."""
    import signal

    from matap.pool import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def run(store, jobs: list[tuple[str, str, str, str]], workers: int, progress: bool) -> int:
    """Solve every (file, objective, method, width) of ``jobs`` whose row ``store`` (a
    :class:`~matap.bench.store.ResultStore` keyed by instance, objective, method and width)
    lacks, adding each row as it comes; returns how many were solved."""
    from tqdm import tqdm

    todo = [j for j in jobs if (Path(j[0]).stem, j[1], j[2], j[3]) not in store]
    if not todo:
        return 0
    bar = tqdm(total=len(todo), desc="pilot", disable=not progress, file=sys.stderr)
    with get_context("spawn").Pool(min(workers, len(todo)), initializer=_init_worker,
                                   initargs=(os.getpid(),)) as pool:
        for row in pool.imap_unordered(_solve, todo):
            store.add({k: str(v) for k, v in row.items()})
            bar.update()
    bar.close()
    return len(todo)


def _mean(c: dict, m: str, insts: list[str]) -> str:
    """``m``'s mean change over ``insts`` ("-" unless it ran on all of them)."""
    xs = [c[m][i] for i in insts if i in c.get(m, {})]
    return f"{np.mean(xs):+.2f}%" if len(xs) == len(insts) else "-"


def _margin(c: dict, m: str | None, insts: list[str], ref: str = "pilot") -> str:
    """``m``'s change minus ``ref``'s, mean over ``insts`` and its paired standard error."""
    if m is None or any(i not in c.get(m, {}) or i not in c.get(ref, {}) for i in insts):
        return "-"
    d = np.array([c[m][i] - c[ref][i] for i in insts])
    se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
    return f"{d.mean():+.2f} ({se:.2f})"


def _name(method: str, width: str) -> str:
    """The column of a run: ``pilot`` (every candidate), ``pilot-wK``, ``policy-pilot-wK``."""
    return method if width == "all" else f"{method}-w{width}"


def summary(rows: list[dict], table1_rows: list[dict], label_of: dict[str, str],
            counts: dict[int, int], runs: list[tuple[str, str]], command: str,
            commands: list[str] | None = None) -> str:
    """The report: per objective and set, mean change against FCFS of the best non-learned
    constructive method, ``ls``, ``policy`` and ``pilot``, the paired margins and the time;
    then the same for each width."""
    from matap.bench.header import report_header
    from matap.bench.studies.table1_summary import CONSTRUCTIVE, best_constructive

    val: dict[tuple, float] = {}
    for r in table1_rows:
        if r.get("status") in ("feasible", "optimal") and r.get("value"):
            val[(r["instance"], r["method"], r["objective"])] = float(r["value"])
    secs: dict[tuple, float] = {}
    for r in rows:
        if (r["method"], r["width"]) in runs:
            name = _name(r["method"], r["width"])
            val[(r["instance"], name, r["objective"])] = float(r["value"])
            secs[(r["instance"], name, r["objective"])] = float(r["time_s"])
    names = [_name(m, w) for m, w in runs]
    methods = (*CONSTRUCTIVE, "ls", "policy", *names)
    cells: dict = defaultdict(lambda: defaultdict(dict))  # (label, obj) -> method -> inst -> %
    for (inst, m, obj), v in val.items():
        if m not in methods or inst not in label_of:
            continue
        f = val.get((inst, "fcfs", obj))
        if f:
            cells[(label_of[inst], obj)][m][inst] = 100.0 * (v - f) / f
    labels = list(dict.fromkeys(label_of.values()))
    L = report_header("The pilot method on Table 1's instances", command,
                      commands=commands or ())
    L += ["Mean change against FCFS (insertion reading), % (lower is better), over the instances "
          "of each set where `pilot` ran (the first ones of `reports/table1`'s sets; counts: "
          + ", ".join(f"{n} at {t} tickets" for t, n in sorted(counts.items()))
          + "). `best constructive`: the non-learned constructive method of target 1 (issue 12: "
          "every reading of FCFS, SPT and LPT, and `greedy`) with the lowest mean on these "
          "instances; `ls`: Table 1's local search (100 iterations); `policy`: the shipped "
          "policy, greedy non-delay decoding. Margins in points, positive where `pilot` is "
          "better, with the paired standard error. s: mean time per instance (one process per "
          "instance, the workers in parallel).", ""]

    def block(lab: str, obj: str):
        c = cells.get((lab, obj))
        ref = names[0]
        if not c or ref not in c:
            return None
        insts = sorted(c[ref])
        best = best_constructive({m: [c[m][i] for i in insts] for m in CONSTRUCTIVE
                                  if all(i in c.get(m, {}) for i in insts)})
        return c, insts, best

    for obj in OBJECTIVES:
        L += [f"## {obj}", "",
              f"| set | instances | best constructive | its change | ls | policy | {names[0]} | "
              f"{names[0]} vs best (SE) | {names[0]} vs policy (SE) | {names[0]} s |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for lab in labels:
            got = block(lab, obj)
            if got is None:
                continue
            c, insts, best = got
            t = np.mean([secs[(i, names[0], obj)] for i in insts])
            b = f"{best[0]} | {best[1]:+.2f}%" if best else "- | -"
            L.append(f"| {lab} | {len(insts)} | {b} | {_mean(c, 'ls', insts)} | "
                     f"{_mean(c, 'policy', insts)} | {_mean(c, names[0], insts)} | "
                     f"{_margin(c, best[0] if best else None, insts, names[0])} | "
                     f"{_margin(c, 'policy', insts, names[0])} | {t:.2f} |")
        L.append("")
    if len(names) > 1:
        L += ["## The option `width`, and `policy-pilot`", "",
              "Same instances; `pilot-wK` is `pilot` with option `width` K (only the rule's "
              "first K candidates of a step are completed; `pilot` completes every candidate); "
              "`policy-pilot-wK` completes along the shipped policy's own greedy order instead "
              "of the rule (learned/pilot.py; never worse than `policy`).", ""]
        for obj in OBJECTIVES:
            L += [f"### {obj}", "",
                  "| set | method | instances | change | vs best constructive (SE) | "
                  "vs policy (SE) | s |", "| --- | --- | --- | --- | --- | --- | --- |"]
            for lab in labels:
                got = block(lab, obj)
                if got is None:
                    continue
                c, insts, best = got
                for m in names:
                    if any(i not in c.get(m, {}) for i in insts):
                        continue
                    t = np.mean([secs[(i, m, obj)] for i in insts])
                    L.append(f"| {lab} | {m} | {len(insts)} | {_mean(c, m, insts)} | "
                             f"{_margin(c, best[0] if best else None, insts, m)} | "
                             f"{_margin(c, 'policy', insts, m)} | {t:.2f} |")
            L.append("")
    return "\n".join(L) + "\n"


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are :class:`~matap.errors.MatapInputError` (one line, exit 2 from
    the command), not the usage and the message."""

    def error(self, message: str):  # type: ignore[override]
        from matap.errors import MatapInputError

        raise MatapInputError(message)


def parse_redo(text: str) -> set[tuple[str, str | None]]:
    """``--redo``: ``METHOD[:OBJECTIVE],...`` (:func:`matap.bench.store.parse_redo`) of the
    study's methods, ``pilot`` and ``policy-pilot``; another method is one line naming it."""
    from matap.bench.store import parse_redo as parse
    from matap.errors import MatapInputError

    out = parse(text)
    other = sorted(m for m, _ in out if m not in ("pilot", "policy-pilot"))
    if other:
        raise MatapInputError(f"--redo: {other[0]!r} is not a method of this study (pilot, "
                              f"policy-pilot)")
    return out


def main(argv: list[str] | None = None) -> int:
    """The study (module docstring); bad flags raise :class:`~matap.errors.MatapInputError`
    naming the flag, before anything is solved or written."""
    ap = _Parser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--counts", default=",".join(f"{t}:{n}" for t, n in DEFAULT_COUNTS.items()),
                    help="TICKETS:COUNT,...: instances per Table 1 set size (default "
                         "%(default)s; sizes not named are left out)")
    ap.add_argument("--widths", default="all,2,4",
                    help="the option width of each pilot run, 'all' for every candidate "
                         "(default %(default)s; the first is the main table's)")
    ap.add_argument("--policy-widths", default="2,4",
                    help="the same for policy-pilot ('' for none; default %(default)s)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--table1", type=Path, default=TABLE1,
                    help="Table 1's results (default reports/table1/results.csv)")
    ap.add_argument("--out", type=Path, default=OUT, help="folder (default reports/pilot)")
    ap.add_argument("--instance-cache", type=Path, default=Path("out/instances"),
                    help="where the preset's instances are generated (default out/instances)")
    ap.add_argument("--summary-only", action="store_true",
                    help="rewrite summary.md from the stored rows, solve nothing")
    ap.add_argument("--redo", default="",
                    help="METHOD[:OBJECTIVE],...: drop the stored rows of pilot or policy-pilot "
                         "(of one objective) and solve them again, e.g. after the shipped "
                         "policy changed: policy-pilot:cmax")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    a = ap.parse_args(argv)
    redo = parse_redo(a.redo)
    try:
        counts = parse_counts(a.counts)
    except ValueError as e:
        ap.error(str(e))
    runs = []
    for flag, method, text, need in (("--widths", "pilot", a.widths, True),
                                     ("--policy-widths", "policy-pilot", a.policy_widths, False)):
        ws = [parse_width(w) for w in text.split(",")] if text.strip() else []
        if (need and not ws) or len(set(ws)) != len(ws) or None in ws:
            ap.error(f"{flag}: expected distinct 'all' or integers >= 1, got {text!r}")
        runs += [(method, w) for w in ws]
    if a.workers < 1:
        ap.error(f"--workers: must be >= 1, got {a.workers}")
    if not a.table1.is_file():
        ap.error(f"--table1: no such file: {a.table1}")
    t1 = read_table1(a.table1)
    from matap.bench.header import study_command
    from matap.bench.store import ResultStore, redo_matches

    files = instances(counts, a.instance_cache)
    label_of = {p.stem: lab for lab, p in files}
    command = study_command("matap.bench.studies.pilot",
                            [x for x in (argv if argv is not None else sys.argv[1:])
                             if x != "--summary-only"])
    with ResultStore(a.out, FIELDS, ("instance", "objective", "method", "width"),
                     valid=_valid, drop=lambda r: redo_matches(redo, r)) as store:
        if not a.summary_only:
            t0 = time.perf_counter()
            n = run(store, [(str(p), o, m, w) for m, w in runs for _, p in files
                            for o in OBJECTIVES], a.workers, not a.no_progress)
            print(f"pilot: {n} runs in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        from matap.bench.header import command_log

        text = summary(list(store.rows.values()), t1, label_of, counts, runs, command,
                       command_log(a.out, command, "summary.md"))
    (a.out / "summary.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    sys.exit(run_study(main, "pilot"))
