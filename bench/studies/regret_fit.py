"""How well a network fits the regret labels of a regret run's own entries (a study,
session 27).

Usage::

    python -m matap.bench.studies.regret_fit RUN CKPT [--n 48]

RUN is a finished ``matap train --teacher regret-nd`` (or ``regret-rule``, ``regret-pilot``)
run folder; its ``teacher.jsonl`` holds, per instance, the states (the order the teacher's
plan took its tasks in) and the completion value of every candidate (``pairs``, ``vals``).
For the first ``--n`` entries, each with the instance of RUN's own curriculum
(``config.json``), the study replays the entry's order with CKPT's network (forced steps of
:func:`matap.learned.rollout.construct`, which records the logits the network would choose
from) and prints, per range of steps with two or more candidates: the regret (points of percent
of the entry's value, :func:`matap.learned.train.regret_matrix`) of CKPT's arg max, of a
uniformly random candidate, and of the task the entry's own order took there. With CKPT a
network trained on RUN, the first column is how far training fit its own labels.

Deterministic: the figures are a function of the arguments alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

RANGES = ((0, 10), (10, 30), (30, 60), (60, 10**9))


def fit_rows(run: Path, checkpoint: str, n: int) -> list[tuple[int, float, float, float]]:
    """(step, regret of the network's arg max, of a random candidate, of the order's own
    task) at every step with two or more candidates of the first ``n`` entries of ``run``."""
    import torch

    from matap.learned.rollout import construct
    from matap.learned.train import load_model, make_instances, regret_matrix

    cfg = json.loads((run / "config.json").read_text())
    net = load_model(checkpoint)[0]
    out = []
    with (run / "teacher.jsonl").open() as fh, torch.no_grad():
        for k, line in enumerate(fh):
            if k >= n:
                break
            d = json.loads(line)
            inst = make_instances([d["seed"]], cfg["tickets"], cfg["agents"],
                                  cfg.get("profile", "paper"))[0]
            R = regret_matrix(inst.n_tasks, d["order"], d["order_value"], d["pairs"],
                              d["vals"])
            trace: list = []
            construct(net, [inst], nondelay=True, forced=torch.tensor([d["order"]]),
                      trace=trace)
            for i, tl in enumerate(trace):
                ok = np.isfinite(R[i])
                if ok.sum() < 2:
                    continue
                lg = tl[0].double().numpy().copy()
                lg[~ok] = -np.inf
                out.append((i, float(R[i, int(np.argmax(lg))]), float(R[i, ok].mean()),
                            float(R[i, d["order"][i]])))
    return out


def main(argv: list[str] | None = None) -> int:
    from matap.errors import MatapInputError

    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.regret_fit",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a finished regret run folder")
    ap.add_argument("checkpoint", help="the network to replay its entries with")
    ap.add_argument("--n", type=int, default=48, help="entries (the first ones)")
    args = ap.parse_args(argv)
    run = Path(args.run)
    if not (run / "teacher.jsonl").is_file() or not (run / "config.json").is_file():
        raise MatapInputError(f"run: {args.run!r} is not a run folder with teacher data")
    if not Path(args.checkpoint).is_file():
        raise MatapInputError(f"checkpoint: no such file {args.checkpoint!r}")
    if args.n < 1:
        raise MatapInputError(f"--n: must be >= 1, got {args.n}")
    a = np.array(fit_rows(run, args.checkpoint, args.n))
    print("| steps | steps with a choice | network's task | random | the order's task |")
    print("| --- | --- | --- | --- | --- |")
    for lo, hi in (*RANGES, (0, 10**9)):
        m = (a[:, 0] >= lo) & (a[:, 0] < hi)
        name = f"{lo}-" + ("" if hi >= 10**9 else str(hi - 1))
        if m.any():
            print(f"| {name} | {int(m.sum())} | {a[m, 1].mean():.3f} | {a[m, 2].mean():.3f} "
                  f"| {a[m, 3].mean():.3f} |")
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    raise SystemExit(run_study(main, "regret_fit"))
