"""Average checkpoints' weights into one ("model soup"; a study, session 23).

Usage::

    python -m matap.bench.studies.soup --base CKPT --out DIR/cmax-nd.pt [--lam L] MEMBER...

Writes ``base + L * (mean(base, MEMBER...) - base)`` (:func:`matap.learned.train.
average_checkpoints`; L = 1, the uniform mean, by default). The members must be fine-tunes of
one architecture (in practice: of the same start, so that their weights lie in one basin);
measure the result with ``eval_policy --compare DIR`` like any candidate.
"""

from __future__ import annotations

import argparse


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.soup",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the checkpoint the average starts from")
    ap.add_argument("--out", required=True, help="the file written")
    ap.add_argument("--lam", type=float, default=1.0,
                    help="how far from the base towards the mean (default 1: the mean)")
    ap.add_argument("members", nargs="+", help="the other checkpoints averaged")
    args = ap.parse_args(argv)
    from matap.learned.train import average_checkpoints

    print(average_checkpoints(args.base, args.members, args.out, args.lam))
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    raise SystemExit(run_study(main, "soup"))
