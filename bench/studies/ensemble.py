"""Greedy decoding of an ensemble of policy checkpoints against the shipped file (a study,
session 27).

Usage::

    python -m matap.bench.studies.ensemble [--objective cmax] [--n 128] [--offset K] CKPT...

The ensemble's task logits at a step are the mean of its members' (each member runs its own
backbone on the same inputs and the same random node ids, :mod:`matap.learned.rng`), so its
greedy non-delay plan takes the task that the members' summed log-probabilities rank first.
It is measured as ``eval_policy --compare`` measures a candidate, paired with the shipped
file on ``--n`` fresh 40-ticket instances on 8/8/3/2 (seeds ``EVAL_SEED0 + K + i``): the
mean change against FCFS of both, their paired difference (negative: the ensemble better) and
each one's margin over the objective's ``-nd`` rule. Weight averages of the same members
("soups", ``bench/studies/soup.py``) are one network; an ensemble costs one backbone per
member. Not a method of the registry: a measurement of what averaging the members'
decisions, rather than their weights, would give.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import torch
from torch import nn


class Ensemble(nn.Module):
    """The members' mean task logits, behind :class:`~matap.learned.model.PolicyNet`'s
    interface for :func:`matap.learned.rollout.construct` with the ``join`` agent rule (the
    embeddings of the members side by side; the agent head is not used)."""

    def __init__(self, members: list[nn.Module]):
        super().__init__()
        first = members[0].cfg
        for m in members[1:]:
            c = m.cfg
            if (c.features, c.n_skills, c.agents, c.random_ids) != (
                    first.features, first.n_skills, first.agents, first.random_ids):
                raise ValueError("ensemble members must share features, skills, agent rule "
                                 "and random ids")
        self.members = nn.ModuleList(members)
        self.dims = [m.cfg.dim for m in members]
        self.cfg = dataclasses.replace(first, dim=sum(self.dims), agents="join")
        self.objective = getattr(members[0], "objective", None)

    def tt_cache(self, tt_static: torch.Tensor) -> list:
        return [m.tt_cache(tt_static) for m in self.members]

    def encode(self, obs, tt_static, inst_of, generator=None, cache=None, ids=None):
        caches = cache if cache is not None else [None] * len(self.members)
        hs = [m.encode(obs, tt_static, inst_of, generator, cache=c, ids=ids)
              for m, c in zip(self.members, caches, strict=True)]
        return torch.cat([h[0] for h in hs], dim=2), torch.cat([h[1] for h in hs], dim=2)

    def task_logits(self, ht: torch.Tensor, obs) -> torch.Tensor:
        parts = torch.split(ht, self.dims, dim=2)
        return sum(m.task_logits(p, obs) for m, p in zip(self.members, parts, strict=True)) \
            / len(self.members)


def load_ensemble(paths: list[str]) -> Ensemble:
    from matap.learned.train import load_model

    members = []
    for p in paths:
        m, ck = load_model(p)
        m.objective = ck.get("objective")
        members.append(m)
    return Ensemble(members).eval()


def compare(paths: list[str], objective: str = "cmax", n: int = 128, offset: int = 0) -> dict:
    """``eval_policy.compare`` of the ensemble of ``paths`` (non-delay decoding)."""
    import matap.learned.inference as inference
    from matap.bench.studies import eval_policy

    dev = "cuda" if torch.cuda.is_available() else "cpu"  # solve_many's default device
    ens = load_ensemble(paths).to(dev)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"{objective}-nd.pt"
        path.touch()  # get_model finds the ensemble in its cache under this name
        key = (str(path.resolve()), dev)
        inference._MODELS[key] = ens
        before = eval_policy.DECODING["nondelay"]
        eval_policy.DECODING["nondelay"] = True
        try:
            return eval_policy.compare(d, n, [objective], offset=offset)[objective]
        finally:
            eval_policy.DECODING["nondelay"] = before
            inference._MODELS.pop(key, None)


def main(argv: list[str] | None = None) -> int:
    from matap.errors import MatapInputError

    ap = argparse.ArgumentParser(prog="python -m matap.bench.studies.ensemble",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--objective", choices=("cmax", "csum"), default="cmax")
    ap.add_argument("--n", type=int, default=128)
    ap.add_argument("--offset", type=int, default=0)
    ap.add_argument("checkpoints", nargs="+", help="the members")
    args = ap.parse_args(argv)
    if args.n < 1:
        raise MatapInputError(f"--n: must be >= 1, got {args.n}")
    for p in args.checkpoints:
        if not Path(p).is_file():
            raise MatapInputError(f"checkpoint: no such file {p!r}")
    res = compare(args.checkpoints, args.objective, args.n, args.offset)
    print("ensemble", json.dumps({"members": args.checkpoints, **res}), flush=True)
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run as run_study

    raise SystemExit(run_study(main, "ensemble"))
