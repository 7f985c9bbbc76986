"""Re-score every stored plan of a preset's output folder with the evaluator (a check).

A ``matap bench`` folder holds ``results.csv`` and ``plans/INSTANCE.METHOD.OBJECTIVE.json``.
This study regenerates the preset's instances (:class:`matap.bench.presets.InstanceSet`, the
same seeds and profile), evaluates each stored plan by equation (1)
(:func:`matap.plan.evaluate`, not the method that built it) and compares the plan's objective
with the row's ``value``: a plan that is infeasible, has no row, or differs by more than
``--tol`` is reported. Rows of a method without a plan file are not a mismatch (``results.csv``
keeps rows of failed or plan-less runs).

Usage: ``python -m matap.bench.studies.rescore_plans [--preset default] [--folder
reports/default] [--tol 0.011]``; prints one line per mismatch and a summary, exit 1 if any
(results.csv values carry two decimals, hence the default tolerance).
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from pathlib import Path

from matap.bench import presets
from matap.instance import Instance
from matap.plan import Plan, evaluate


def rescore(preset: str, folder: str | Path, tol: float = 0.011) -> tuple[int, list[str]]:
    """(plans re-scored, one line per mismatch) for the stored plans of ``folder``."""
    folder = Path(folder)
    with (folder / "results.csv").open(newline="") as fh:
        rows = {(r["instance"], r["method"], r["objective"]): r for r in csv.DictReader(fh)}
    with tempfile.TemporaryDirectory() as tmp:
        insts: dict[str, Instance] = {}
        for part in presets.get(preset).parts:
            for p in part.instances.generate(Path(tmp)):
                insts[p.stem] = Instance.load(p)
    n, bad = 0, []
    for f in sorted((folder / "plans").glob("*.json")):
        name = next((k for k in insts if f.name.startswith(k + ".")), None)
        if name is None:
            bad.append(f"{f.name}: no instance of preset {preset!r} by that name")
            continue
        method, obj = f.name[len(name) + 1: -len(".json")].rsplit(".", 1)
        sch = evaluate(insts[name], Plan.load(f, insts[name]))
        row = rows.get((name, method, obj))
        n += 1
        if not sch.feasible:
            bad.append(f"{f.name}: infeasible ({sch.reason})")
        elif row is None:
            bad.append(f"{f.name}: no row in results.csv")
        elif abs(float(row["value"]) - getattr(sch, obj)) > tol:
            bad.append(f"{f.name}: results.csv says {row['value']}, the evaluator "
                       f"{getattr(sch, obj):.6g}")
    return n, bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="default", choices=sorted(presets.PRESETS))
    ap.add_argument("--folder", default=None, help="the bench folder (default reports/PRESET)")
    ap.add_argument("--tol", type=float, default=0.011)
    args = ap.parse_args(argv)
    folder = Path(args.folder or f"reports/{args.preset}")
    if not (folder / "results.csv").is_file():
        print(f"--folder: no results.csv in {str(folder)!r}", file=sys.stderr)
        return 2
    n, bad = rescore(args.preset, folder, args.tol)
    for line in bad:
        print(line)
    print(f"{n} plans re-scored, {len(bad)} mismatches")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
