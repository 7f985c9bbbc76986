"""What a run's lookahead teacher data holds, per shape of its curriculum (a study; prints only).

For a ``matap train`` run folder with ``--teacher lookahead-nd`` (its ``config.json`` and
``teacher.jsonl``, whose entries carry ``fcfs``, ``greedy``: the starting policy's greedy plan,
``value``: the lookahead's plan, and ``focus``: the steps it changed), per (tickets, agents)
shape (:func:`matap.learned.train.shape_of`): the number of instances, the mean change against
FCFS of the greedy and of the lookahead plans, and the mean number of changed steps; with an
``improved.jsonl`` (``--improve-passes``) also the mean change of the improved entries and how
many of them the improvement changed.
``--index LO:HI`` keeps the instances ``TRAIN_SEED0 + LO`` .. ``TRAIN_SEED0 + HI - 1`` only
(e.g. the entries one teacher added to a joined file).

Usage: ``python -m matap.bench.studies.teacher_data out/train/cmax_la3 [--index 256:384]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np


def summarise(run: Path, lo: int = 0, hi: int | None = None) -> list[dict]:
    """One row per shape of the run's curriculum that has entries in ``[lo, hi)``."""
    from matap.learned.train import TRAIN_SEED0, _by_seed, shape_of

    cfg = json.loads((run / "config.json").read_text())
    improved = _by_seed(run / "improved.jsonl")
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for line in (run / "teacher.jsonl").read_text().splitlines():
        if not line.strip():
            continue
        d = json.loads(line)
        i = d["seed"] - TRAIN_SEED0
        if i < lo or (hi is not None and i >= hi) or "greedy" not in d:
            continue
        t, a = shape_of(cfg["tickets"], cfg["agents"], d["seed"])
        groups[(t, "/".join(str(a[k]) for k in sorted(a, key="DR HW WR WS".split().index)))] \
            .append(d)
    rows = []
    for (t, a), ds in groups.items():
        f = np.array([d["fcfs"] for d in ds])
        rows.append({"tickets": t, "agents": a, "n": len(ds),
                     "greedy": float(100 * np.mean(np.array([d["greedy"] for d in ds]) / f - 1)),
                     "lookahead": float(100 * np.mean(np.array([d["value"] for d in ds]) / f - 1)),
                     "focus": float(np.mean([len(d.get("focus") or []) for d in ds]))})
        imp = [improved[d["seed"]] for d in ds if d["seed"] in improved]
        if len(imp) == len(ds):
            rows[-1]["improved"] = float(100 * np.mean([e["value"] / e["fcfs"] - 1 for e in imp]))
            rows[-1]["n_improved"] = sum(e.get("improved", 0) > 0 for e in imp)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--index", default=None, metavar="LO:HI")
    args = ap.parse_args(argv)
    run = Path(args.run)
    lo, hi = 0, None
    if args.index:
        try:
            a, b = args.index.split(":")
            lo, hi = int(a), int(b)
        except ValueError:
            print(f"--index {args.index}: expected LO:HI (two integers)", file=sys.stderr)
            return 2
    for name in ("config.json", "teacher.jsonl"):
        if not (run / name).is_file():
            print(f"{run}: no {name} (not a matap train run folder)", file=sys.stderr)
            return 2
    rows = summarise(run, lo, hi)
    imp = bool(rows) and all("improved" in r for r in rows)
    print("| tickets | agents | instances | greedy vs FCFS | lookahead vs FCFS | changed steps |"
          + (" improved vs FCFS | entries improved |" if imp else ""))
    print("| ---: | --- | ---: | ---: | ---: | ---: |" + (" ---: | ---: |" if imp else ""))
    for r in rows:
        print(f"| {r['tickets']} | {r['agents']} | {r['n']} | {r['greedy']:+.2f} % | "
              f"{r['lookahead']:+.2f} % | {r['focus']:.2f} |"
              + (f" {r['improved']:+.2f} % | {r['n_improved']} |" if imp else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
