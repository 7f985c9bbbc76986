"""How well checkpoints fit a ``matap train`` run's own teacher plans (a study; prints only).

On the run's training instances of its first curriculum shape (``--index LO:HI`` keeps the
instances ``TRAIN_SEED0 + LO`` .. ``TRAIN_SEED0 + HI - 1``), against the plans the run imitates
(``improved.jsonl`` when there is one, else ``teacher.jsonl``; entries with an ``order``),
per checkpoint: the mean change against FCFS of its greedy non-delay plans (the plans': first
line), the steps per instance at which its greedy choice along a plan's own order is not the
plan's task (:func:`matap.learned.lookahead.deviations`), and with ``--windows`` the share of
steps at which it takes the plan's task teacher-forced in windows of its own ``reencode`` steps
at depths 0, k, 2k, ... (:func:`matap.learned.train.imitation_loss` with ``depth``, as training
scores them).

Usage: ``python -m matap.bench.studies.fit_check out/train/cmax_imp512 CKPT [CKPT ...]
[--index 0:16] [--windows]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def entries(run: Path, lo: int = 0, hi: int | None = None) -> tuple[dict, list, list[dict]]:
    """The run's config, its training instances of the first shape in ``[lo, hi)`` and their
    imitated entries (those with an order)."""
    from matap.learned.train import TRAIN_SEED0, _by_seed, make_instances, shape_of, shapes

    cfg = json.loads((run / "config.json").read_text())
    imp = run / "improved.jsonl"
    data = _by_seed(imp if imp.exists() else run / "teacher.jsonl")
    first = shapes(cfg["tickets"], cfg["agents"])[0]
    seeds = [s for s in sorted(data) if s - TRAIN_SEED0 >= lo and (hi is None or s - TRAIN_SEED0 < hi)
             and shape_of(cfg["tickets"], cfg["agents"], s) == first
             and data[s].get("order") is not None]
    insts = make_instances(seeds, cfg["tickets"], cfg["agents"], cfg.get("profile", "paper"))
    return cfg, insts, [data[s] for s in seeds]


def fit(model, insts: list, ents: list[dict], objective: str, windows: bool = False) -> dict:
    """The figures of one checkpoint (module docstring): ``greedy`` (mean change against FCFS,
    %), ``deviations`` (per instance) and, with ``windows``, ``teacher_forced`` (a share)."""
    import torch

    from matap.learned.lookahead import deviations
    from matap.learned.rollout import construct
    from matap.learned.train import imitation_loss
    from matap.plan import Plan

    f = np.array([e["fcfs"] for e in ents])
    v = np.concatenate([construct(model, insts[i : i + 32], greedy=True, nondelay=True)
                        .objective(objective).cpu().numpy() for i in range(0, len(insts), 32)])
    out = {"greedy": float(100 * np.mean(v / f - 1)),
           "deviations": float(np.mean([len(deviations(model, i, e["order"]))
                                        for i, e in zip(insts, ents, strict=True)]))}
    if windows:
        k, hits, n = model.cfg.reencode, 0.0, 0
        for inst, e in zip(insts, ents, strict=True):
            for depth in range(0, inst.n_tasks, k):
                with torch.no_grad():
                    _, st = imitation_loss(model, [inst], [Plan.from_lists(e["sequences"])],
                                           torch.Generator().manual_seed(depth), k,
                                           nondelay=True, follow=[e["order"]],
                                           depth=torch.tensor([depth]))
                hits, n = hits + st["task_acc"] * st["samples"], n + st["samples"]
        out["teacher_forced"] = hits / max(n, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--index", default=None, metavar="LO:HI")
    ap.add_argument("--windows", action="store_true")
    args = ap.parse_args(argv)
    lo, hi = 0, None
    if args.index:
        try:
            a, b = args.index.split(":")
            lo, hi = int(a), int(b)
        except ValueError:
            print(f"--index {args.index}: expected LO:HI (two integers)", file=sys.stderr)
            return 2
    run = Path(args.run)
    if not (run / "config.json").is_file():
        print(f"{run}: no config.json (not a matap train run folder)", file=sys.stderr)
        return 2
    import torch

    from matap.learned.train import load_model

    torch.set_num_threads(1)
    cfg, insts, ents = entries(run, lo, hi)
    if not ents:
        print(f"{run}: no entry with an order on its first shape in that range", file=sys.stderr)
        return 2
    f = np.array([e["fcfs"] for e in ents])
    plans = float(100 * np.mean(np.array([e["value"] for e in ents]) / f - 1))
    print(f"{len(ents)} instances; their plans {plans:+.2f} % against FCFS, "
          f"{np.mean([len(e['order']) for e in ents]):.0f} steps each")
    for ck in args.checkpoints:
        r = fit(load_model(ck)[0], insts, ents, cfg["objective"], args.windows)
        print(f"{ck}: greedy {r['greedy']:+.2f} %, deviations {r['deviations']:.2f} per instance"
              + (f", teacher-forced {r['teacher_forced']:.3f}" if args.windows else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
