"""Two runs of ``matap bench table2`` compared pair by pair (a study; prints only).

Each of OLD and NEW is a ``results.csv`` of the benchmark, given as a path or as
``REV:PATH`` (the file as committed at git revision REV, ``git show REV:PATH``: e.g. the
rows before a checkpoint was replaced). A pair is the same simulation in both: same
instance, method, objective, variance, threshold and truth seed, finished (``end`` ok, no
error) in both. Per pair the change of the realized objective, ``100 (new / old - 1)`` %;
printed: the mean change and its standard error over the pairs, overall and per
``--by`` group (default: tickets, variance, threshold), for ``--method`` and
``--objective``. Since the truth seeds are shared, the noise of the true times cancels in
a pair and what is left is the methods' difference (and the re-planning's).

Usage: ``python -m matap.bench.studies.table2_paired 481b944:reports/table2/results.csv
reports/table2/results.csv --method policy --objective cmax``.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
from pathlib import Path

import numpy as np

KEY = ("instance", "method", "objective", "variance", "threshold", "truth_seed")
GROUPS = ("tickets", "variance", "threshold")


def read_rows(spec: str):
    """The rows of ``spec`` (a path, or ``REV:PATH`` read from git) as a DataFrame.

    Raises
    ------
    ValueError
        The file does not exist (on disk or at that revision) or lacks a needed column.
    """
    import pandas as pd

    path = Path(spec)
    if path.is_file():
        text = path.read_text()
    elif ":" in spec:
        rev, _, rel = spec.partition(":")
        root = Path(__file__).resolve().parents[2]
        r = subprocess.run(["git", "show", f"{rev}:{rel}"], cwd=root, capture_output=True,
                           text=True)
        if r.returncode != 0:
            raise ValueError(f"{spec}: not a file, nor {rel!r} at git revision {rev!r}")
        text = r.stdout
    else:
        raise ValueError(f"{spec}: no such file")
    df = pd.read_csv(io.StringIO(text), dtype={"truth_seed": str, "threshold": str})
    missing = [c for c in (*KEY, "realized", "end", "error", *GROUPS) if c not in df.columns]
    if missing:
        raise ValueError(f"{spec}: not a table2 results.csv (no column {missing[0]!r})")
    ok = (df["end"].astype(str) == "ok") & df["error"].isna()
    return df[ok]


def paired(old, new, method: str, objective: str, by=GROUPS) -> list[dict]:
    """Rows ``{group..., n, mean, se}`` (the mean change % and its standard error), the
    overall row first (its group values ``all``); empty when no simulation is in both."""
    sel = [d[(d["method"] == method) & (d["objective"] == objective)] for d in (old, new)]
    m = sel[0].merge(sel[1], on=list(KEY), suffixes=("_old", "_new"))
    if m.empty:
        return []
    m["change"] = 100 * (m["realized_new"] / m["realized_old"] - 1)
    for g in by:
        if g not in KEY:
            m[g] = m[f"{g}_old"]

    def row(part, labels: dict) -> dict:
        v = part["change"].to_numpy(float)
        se = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan")
        return {**labels, "n": len(v), "mean": float(v.mean()), "se": se}

    rows = [row(m, {g: "all" for g in by})]
    for labels, part in m.groupby(list(by), sort=True):
        labels = labels if isinstance(labels, tuple) else (labels,)
        rows.append(row(part, dict(zip(by, map(str, labels), strict=True))))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.table2_paired",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("old", help="results.csv, or REV:PATH (git)")
    ap.add_argument("new", help="results.csv, or REV:PATH (git)")
    ap.add_argument("--method", default="policy")
    ap.add_argument("--objective", default="cmax", choices=("cmax", "csum"))
    ap.add_argument("--by", default=",".join(GROUPS),
                    help=f"grouping columns, comma-separated (of {', '.join(GROUPS)})")
    args = ap.parse_args(argv)
    by = tuple(g for g in args.by.split(",") if g.strip())
    bad = [g for g in by if g not in GROUPS]
    if bad:
        print(f"--by: must name columns of {', '.join(GROUPS)}, got {bad[0]!r}",
              file=sys.stderr)
        return 2
    try:
        old, new = read_rows(args.old), read_rows(args.new)
    except ValueError as e:
        print(e, file=sys.stderr)
        return 2
    rows = paired(old, new, args.method, args.objective, by)
    if not rows:
        print(f"no simulation of --method {args.method} --objective {args.objective} is in "
              f"both files", file=sys.stderr)
        return 2
    print(f"{args.method}, {args.objective}: realized objective, new against old "
          f"(100 (new / old - 1) %, paired by instance, variance, threshold, truth seed)\n")
    print("| " + " | ".join(by) + " | pairs | mean change | SE |")
    print("|" + " --- |" * (len(by) + 3))
    for r in rows:
        cells = [r[g] for g in by] + [str(r["n"]), f"{r['mean']:+.2f} %", f"{r['se']:.2f}"]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
