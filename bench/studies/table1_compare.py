"""A candidate checkpoint on Table 1's instances, paired against the stored rows (a study).

Usage::

    python -m matap.bench.studies.table1_compare [--csum CKPT] [--cmax CKPT]
        [--sets t1-40t-8x8x3x2,...] [--results reports/table1/results.csv]

For each named set of the Table 1 grid (default: the paper size, 40 tickets on 8/8/3/2) it
builds the set's instances (the preset's seeds), solves them with the candidate checkpoint
(greedy non-delay decoding, the ``policy`` method's, batched) and prints, as mean change
against the stored ``fcfs`` rows: the candidate, the stored ``policy`` rows (the shipped
checkpoint of the run that wrote them) and the best non-learned constructive method of the set
(:data:`~matap.bench.studies.table1_summary.CONSTRUCTIVE`), with the paired margin over that
method (target 1 of issue 12) and the paired difference to the stored policy, each with its
standard error. Nothing is written. Use it to judge a training run before shipping it: the
checks of the shipping rule itself are ``eval_policy --compare``.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from matap.bench.studies.table1_summary import CONSTRUCTIVE


def _mean_se(x: np.ndarray) -> tuple[float, float]:
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else 0.0


def compare(checkpoints: dict[str, str], sets: list[str], results: Path,
            cache: Path) -> list[dict]:
    """One row per (set, objective): the figures the module docstring lists."""
    from matap.bench import presets
    from matap.instance import Instance
    from matap.learned.inference import solve_many

    stored: dict[tuple[str, str], dict[str, float]] = defaultdict(dict)
    with results.open() as f:
        for r in csv.DictReader(f):
            if r["value"] and r["status"] in ("feasible", "optimal"):
                stored[(r["instance"], r["objective"])][r["method"]] = float(r["value"])
    parts = {p.instances.name: p for p in presets.table1().parts}
    unknown = [s for s in sets if s not in parts]
    if unknown:
        raise SystemExit(f"--sets: unknown set(s) {', '.join(unknown)} "
                         f"(known: {', '.join(parts)})")
    out = []
    for name in sets:
        paths = parts[name].instances.generate(cache)
        insts = [Instance.load(p) for p in paths]
        names = [p.stem for p in paths]
        for obj, ck in checkpoints.items():
            t0 = time.perf_counter()
            res = solve_many(insts, obj, checkpoint=ck, nondelay=True)
            wall = time.perf_counter() - t0
            rows = [stored.get((n, obj), {}) for n in names]
            missing = [n for n, r in zip(names, rows, strict=True)
                       if "fcfs" not in r or "policy" not in r]
            if missing:
                raise SystemExit(f"{results}: no fcfs/policy row for {missing[0]} ({obj})")
            f = np.array([r["fcfs"] for r in rows])

            def change(v, f=f):
                return 100.0 * (np.asarray(v, dtype=float) - f) / f

            new = change([r.value for r in res])
            means = {m: float(change([r[m] for r in rows]).mean()) for m in CONSTRUCTIVE
                     if all(m in r for r in rows)}
            best = min(means, key=means.get)
            margin = _mean_se(change([r[best] for r in rows]) - new)
            vs = _mean_se(new - change([r["policy"] for r in rows]))
            out.append({"set": name, "objective": obj, "n": len(insts),
                        "candidate": float(new.mean()),
                        "stored_policy": float(change([r["policy"] for r in rows]).mean()),
                        "best": best, "best_change": means[best], "margin": margin[0],
                        "margin_se": margin[1], "vs_stored": vs[0], "vs_stored_se": vs[1],
                        "wall_s": wall})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--csum", default=None, help="candidate C_sum checkpoint")
    ap.add_argument("--cmax", default=None, help="candidate C_max checkpoint")
    ap.add_argument("--sets", default="t1-40t-8x8x3x2", help="comma-separated Table 1 sets")
    ap.add_argument("--results", default="reports/table1/results.csv")
    ap.add_argument("--instance-cache", default="out/instances")
    a = ap.parse_args(argv)
    cks = {o: c for o, c in (("csum", a.csum), ("cmax", a.cmax)) if c}
    if not cks:
        raise SystemExit("give --csum and/or --cmax")
    import torch

    torch.set_num_threads(1)
    sets = [s.strip() for s in a.sets.split(",") if s.strip()]
    for r in compare(cks, sets, Path(a.results), Path(a.instance_cache)):
        print(f"{r['set']} {r['objective']} (n={r['n']}): candidate {r['candidate']:+.2f}%, "
              f"stored policy {r['stored_policy']:+.2f}%, best constructive {r['best']} "
              f"{r['best_change']:+.2f}%; margin {r['margin']:+.2f} (SE {r['margin_se']:.2f}), "
              f"vs stored policy {r['vs_stored']:+.2f} (SE {r['vs_stored_se']:.2f}); "
              f"{r['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
