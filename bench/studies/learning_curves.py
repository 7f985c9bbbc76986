"""Learning curves of ``matap train`` runs: validation change against FCFS per step, and the gap
in points to the best known plans of the validation instances; writes ``reports/policy-curves.png``
(and ``.json`` with the figures).

For each run folder (``log.csv``, ``config.json``): the rows with a validation value give the
curve of mean change against FCFS (greedy decoding on the run's validation instances, seeds
900,000+, the first shape of its curriculum). The best known value of each validation instance
is the ``best+ls`` teacher (best of every constructive method, polished by ``ls`` for
``--polish`` seconds; :func:`matap.learned.train.teacher_plan`), and the second panel shows
``validation change - best known change`` (points; 0 = as good as the best known plans). A
fine-tuning run (``--init``) starts with its initial checkpoint's value at step 0; where that
file has been replaced since the run (a shipped checkpoint retrained), ``--init-as PATH=FILE``
evaluates ``FILE`` (the old file, e.g. from ``git show REV:PATH``) for every run started from
``PATH``.

Usage: ``python -m matap.bench.studies.learning_curves out/train/csum_v2 out/train/cmax_v2 [--polish 0.3]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "reports" / "policy-curves.png"


def best_known_change(cfg: dict, polish: float) -> float:
    """Mean change against FCFS (%) of the best known plans of a run's validation instances."""
    from matap.learned.train import VAL_SEED0, fcfs_value, make_instances, shapes, teacher_plan

    t, a = shapes(cfg["tickets"], cfg["agents"])[0]
    insts = make_instances([VAL_SEED0 + i for i in range(cfg["val"])], t, a,
                           cfg.get("profile", "paper"))
    ch = [teacher_plan(i, cfg["objective"], "best+ls", polish)[1] / fcfs_value(i, cfg["objective"])
          - 1 for i in insts]
    return float(100 * np.mean(ch))


def init_change(cfg: dict, init: str | None = None) -> float:
    """Validation change (%) of the checkpoint a fine-tuning run started from (``init``: the
    file to read in place of ``cfg["init"]``)."""
    from matap.learned.train import (
        VAL_SEED0,
        evaluate_policy,
        fcfs_value,
        load_model,
        make_instances,
        shapes,
    )

    t, a = shapes(cfg["tickets"], cfg["agents"])[0]
    insts = make_instances([VAL_SEED0 + i for i in range(cfg["val"])], t, a,
                           cfg.get("profile", "paper"))
    model, _ = load_model(init or cfg["init"])
    f = np.array([fcfs_value(i, cfg["objective"]) for i in insts])
    # the run's own decoding (a non-delay run validates with the non-delay mask)
    return evaluate_policy(model, insts, cfg["objective"], f, nondelay=cfg.get("nondelay", False))


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import study_command

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--polish", type=float, default=0.3)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--init-as", action="append", default=[], metavar="PATH=FILE",
                    help="step 0 of a run started from PATH evaluates FILE (PATH replaced since)")
    args = ap.parse_args(argv)
    init_as = {}
    for item in args.init_as:
        path, sep, file = item.partition("=")
        if not sep or not path or not Path(file).is_file():
            print(f"--init-as {item}: expected PATH=FILE with FILE an existing checkpoint",
                  file=sys.stderr)
            return 2
        init_as[path] = file
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = {"command": study_command("matap.bench.studies.learning_curves", argv), "runs": {}}
    for run in args.runs:
        d = Path(run)
        cfg = json.loads((d / "config.json").read_text())
        with (d / "log.csv").open() as f:
            rows = [r for r in csv.DictReader(f) if r.get("val_change_pct")]
        steps = [int(r["step"]) for r in rows]
        val = [float(r["val_change_pct"]) for r in rows]
        best = best_known_change(cfg, args.polish)
        if cfg.get("init"):  # a fine-tuning run: its starting weights are step 0
            steps, val = [0, *steps], [init_change(cfg, init_as.get(cfg["init"])), *val]
            rows = [{"time_s": 0.0}, *rows]
        res["runs"][d.name] = {"objective": cfg["objective"], "steps": steps, "val": val,
                               "best_known": best, "time_s": [float(r["time_s"]) for r in rows],
                               "init": cfg.get("init", ""),
                               "init_read": init_as.get(cfg.get("init", ""), cfg.get("init", ""))}
        print(d.name, best, list(zip(steps, val, strict=True)), flush=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, r in res["runs"].items():
        ax[0].plot(r["steps"], r["val"], marker="o", label=f"{name} ({r['objective']})")
        ax[0].axhline(r["best_known"], linestyle=":", linewidth=1)
        ax[1].plot(r["steps"], [v - r["best_known"] for v in r["val"]], marker="o", label=name)
    ax[0].set(xlabel="gradient step", ylabel="validation change vs FCFS (%)",
              title="greedy policy on the validation set (dotted: best known)")
    ax[1].set(xlabel="gradient step", ylabel="points behind the best known plans",
              title="gap to the best known (best+ls)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    out.with_suffix(".json").write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
