"""Small-instance gaps to the proven optimum, by size, for several checkpoints (a study,
session 24).

Usage::

    python -m matap.bench.studies.small_gaps [--objective cmax] [--n 40] [--cpsat-time 20]
        CKPT...

On ``eval_policy``'s fresh small instances (:func:`matap.bench.studies.eval_policy.
small_instances`: ``--n`` of each of 2-6 tickets on 2/2/1/1, seeds 3,300,000 + 100 x tickets +
i), prints for each checkpoint (greedy non-delay decoding, the default ``policy``) its mean gap
to the CP-SAT optimum per ticket count and overall, the instances it solves to the optimum,
and, against the first checkpoint, on how many instances it is better and worse. The optima
are cached in ``out/small_optima_<objective>_<n>_<cpsat_time>s.json`` (CP-SAT is run once per
instance; only proven optima are kept; ``--cache DIR`` puts the file elsewhere), so that
several calls compare on the same instances cheaply. A gap below 0 (a plan better than a proven optimum)
stops the study with an error.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from matap.bench.studies.eval_policy import ROOT, SMALL_TICKETS, _optima, small_instances

TICKETS = SMALL_TICKETS


def optima(objective: str, n: int, cpsat_time: float,
           cache: Path = ROOT / "out") -> tuple[list, dict[int, float]]:
    """The small instances and {index: proven optimum}, read from (or written at once to) the
    file ``small_optima_<objective>_<n>_<cpsat_time>s.json`` in ``cache`` (the limit is in the
    name: a shorter one may prove fewer instances). A damaged file is one line naming it."""
    from matap.errors import MatapInputError
    from matap.jsonio import atomic_write

    insts = small_instances(n)
    path = Path(cache) / f"small_optima_{objective}_{n}_{cpsat_time:g}s.json"
    if path.is_file():
        try:
            opt = {int(k): float(v) for k, v in json.loads(path.read_text()).items()}
        except (ValueError, AttributeError):
            raise MatapInputError(f"{path}: not an optima cache (delete it to recompute)") \
                from None
    else:
        opt = _optima(insts, objective, cpsat_time)
        atomic_write(path, json.dumps({str(k): v for k, v in opt.items()}).encode())
    return insts, opt


def gaps_by_size(checkpoints: list[str], objective: str = "cmax", n: int = 40,
                 cpsat_time: float = 20.0, cache: Path = ROOT / "out") -> tuple[np.ndarray,
                                                                               list]:
    """(tickets of each proven instance, [(checkpoint, its gaps in %, its values)]): the gap
    of each checkpoint's greedy non-delay plan to the proven optimum on every proven instance
    of :func:`optima`. A gap below 0 (a plan better than a proven optimum) raises
    ``RuntimeError``: the optimum or the evaluator would be wrong."""
    from matap.learned.inference import solve_many

    insts, opt = optima(objective, n, cpsat_time, cache)
    keys = sorted(opt)
    size = np.array([TICKETS[k // n] for k in keys], dtype=int)
    o = np.array([opt[k] for k in keys])
    rows = []
    for ck in checkpoints:
        res = solve_many([insts[k] for k in keys], objective, checkpoint=ck, nondelay=True)
        v = np.array([r.value for r in res])
        gap = 100 * (v - o) / o
        if (gap < -1e-6).any():
            k = keys[int(np.argmin(gap))]
            raise RuntimeError(f"{ck}: a plan below the proven optimum on small instance {k}")
        rows.append((ck, gap, v))
    return size, rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.small_gaps",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--objective", choices=("cmax", "csum"), default="cmax")
    ap.add_argument("--n", type=int, default=40, help="instances per ticket count")
    ap.add_argument("--cpsat-time", type=float, default=20.0)
    ap.add_argument("--cache", default=str(ROOT / "out"), help="folder of the optima file")
    ap.add_argument("checkpoints", nargs="+", help="policy files (the first is the reference)")
    args = ap.parse_args(argv)
    if args.n < 1:
        from matap.errors import MatapInputError

        raise MatapInputError(f"--n: must be >= 1, got {args.n}")
    size, rows = gaps_by_size(args.checkpoints, args.objective, args.n, args.cpsat_time,
                              Path(args.cache))
    print(f"{len(size)} of {5 * args.n} proven; mean gap % by tickets "
          + " ".join(f"t{t}" for t in TICKETS) + " | all | optimal | vs first: better worse")
    ref = rows[0][2] if rows else None
    for i, (ck, gap, v) in enumerate(rows):
        per = " ".join(f"{gap[size == t].mean():5.2f}" if (size == t).any() else "    -"
                       for t in TICKETS)
        line = f"{ck}: {per} | {gap.mean():5.2f} | {int((gap < 1e-9).sum())}"
        if i:
            line += f" | {int((v < ref - 1e-9).sum())} {int((v > ref + 1e-9).sum())}"
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    raise SystemExit(run_study(main, "small_gaps"))
