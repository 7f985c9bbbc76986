"""Diagnostics behind the layout-2 policy (issue 12, session 4): the figures of
``learned/README.md`` and ``learned/checkpoints/MODEL_CARD.md`` that no benchmark prints.

``python bench/studies/policy_diagnostics.py`` prints, as JSON lines:

* ``nd_set``: replaying ``lpt-nd`` (C_max) and ``spt-nd`` (C_sum) on 6 instances of 40 tickets
  (8/8/3/2, seeds 900-905): the share of steps whose non-delay set holds more than one task, its
  mean size, and on those steps how often the task's own duration (longest / shortest) and the
  rule's priority position pick a task the rule's plan takes there;
* ``agent_targets``: replaying ``lpt-nd`` plans (3 instances, seeds 777-779) with set-valued
  targets (a random consistent task each step), the share of agent targets that differ from
  the ``join`` agents of the replayed state;
* ``constructive``: the change against FCFS of the ``-nd`` readings on the 64 instances of
  ``eval_policy.py --compare`` (seeds 5,000,000+);
* ``samples``: with ``--samples K`` (default 16), best of K non-delay samples of the shipped
  ``policy-nd`` weights against its greedy plan on 8 fresh instances (seeds 2,500,000+);
* ``agents``: with ``--agents-checkpoint CKPT``, that network with its agent head and with the
  ``join`` agents on the 16 instances of ``reports/policy-nd.md``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

AG = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}


def _change(v, f) -> float:
    return round(float(100 * np.mean(np.asarray(v) / np.asarray(f) - 1)), 2)


def nd_set() -> dict:
    import torch

    from matap.datacenter import generate
    from matap.heuristics.rules import priority_order
    from matap.learned.env import BatchedEnv
    from matap.learned.rollout import nondelay_set
    from matap.learned.train import PlanTargets
    from matap.methods import solve

    out = {}
    for obj, rule in (("cmax", "lpt-nd"), ("csum", "spt-nd")):
        sizes, dur_hit, rank_hit = [], 0, 0
        for s in range(6):
            inst = generate(40, agents=AG, seed=900 + s)
            plan = solve(rule, inst, obj).plan
            order, _ = priority_order(inst, rule.split("-")[0])
            rank = np.empty(inst.n_tasks, int)
            rank[order] = np.arange(len(order))
            env = BatchedEnv([inst])
            tgt = PlanTargets(env, [plan])
            while not env.all_done:
                v = env.valid_tasks()
                nd = nondelay_set(env, v)
                cons = tgt.consistent(v) & nd
                c = torch.nonzero(nd[0]).flatten().numpy()
                sizes.append(len(c))
                if len(c) > 1:
                    d = env.dur[0, c].numpy()
                    pick = c[np.argmax(d)] if rule.startswith("lpt") else c[np.argmin(d)]
                    dur_hit += bool(cons[0, pick])
                    rank_hit += bool(cons[0, c[np.argmin(rank[c])]])
                t = torch.nonzero(cons[0]).flatten()[:1]
                env.step(t, tgt.agents(t))
                tgt.advance(t, torch.ones(1, dtype=torch.bool))
        sz = np.array(sizes)
        multi = int((sz > 1).sum())
        out[obj] = {"rule": rule, "steps": len(sz), "share_several": round(multi / len(sz), 2),
                    "mean_size": round(float(sz.mean()), 2),
                    "duration_explains": round(dur_hit / multi, 2),
                    "position_explains": round(rank_hit / multi, 2)}
    return out


def agent_targets() -> dict:
    import torch

    from matap.datacenter import generate
    from matap.learned.env import BatchedEnv
    from matap.learned.rollout import nondelay_set
    from matap.learned.train import PlanTargets
    from matap.methods import solve

    insts = [generate(40, agents=AG, seed=777 + i) for i in range(3)]
    env = BatchedEnv(insts)
    tgt = PlanTargets(env, [solve("lpt-nd", i, "cmax").plan for i in insts])
    gen = torch.Generator().manual_seed(0)
    differ, total = 0, 0
    while not env.all_done:
        valid = env.valid_tasks()
        cons = tgt.consistent(valid) & nondelay_set(env, valid)
        t = (cons.float() * torch.rand(cons.shape, generator=gen)).argmax(1)
        live = ~env.done
        ta, cm = tgt.agents(t), env.agent_choice_mask(t)
        choice = (ta >= 0) & (cm.sum(2) > 1) & live[:, None]  # a real choice of agent
        differ += int((choice & (env.join_agents(t) != ta)).sum())
        total += int(choice.sum())
        env.step(t, ta)
        tgt.advance(t, live)
    return {"agent_choices": total, "differ_from_join": round(differ / total, 3)}


def constructive() -> dict:
    from matap.datacenter import generate
    from matap.methods import solve

    insts = [generate(40, agents=AG, seed=5_000_000 + i) for i in range(64)]
    out = {}
    for obj in ("csum", "cmax"):
        f = [solve("fcfs", i, obj).value for i in insts]
        out[obj] = {m: _change([solve(m, i, obj).value for i in insts], f)
                    for m in ("spt-nd", "lpt-nd", "fcfs-nd")}
    return out


def samples(k: int) -> dict:
    import torch

    from matap.datacenter import generate
    from matap.learned.inference import get_model
    from matap.learned.rollout import construct

    insts = [generate(40, agents=AG, seed=2_500_000 + i) for i in range(8)]
    out = {}
    for obj in ("csum", "cmax"):
        m = get_model(None, obj, nondelay=True)
        with torch.inference_mode():
            g = construct(m, insts, nondelay=True).objective(obj).numpy()
            v = construct(m, insts, repeat=k, greedy=False, nondelay=True, seed=1
                          ).objective(obj).numpy().reshape(len(insts), k)
        out[obj] = {"best_of_k_vs_greedy_pct": _change(v.min(1), g),
                    "share_better": round(float(np.mean(v.min(1) < g - 1e-9)), 2)}
    return out


def agents(checkpoint: str) -> dict:
    from matap.datacenter import generate
    from matap.learned.rollout import construct
    from matap.learned.train import load_model
    from matap.methods import solve

    model, ck = load_model(checkpoint)
    obj = ck["objective"]
    insts = [generate(40, agents=AG, seed=5_000_000 + i) for i in range(16)]
    f = [solve("fcfs", i, obj).value for i in insts]
    return {"objective": obj, **{a: _change(construct(model, insts, nondelay=True, agent_rule=a)
                                            .objective(obj).numpy(), f)
                                 for a in ("model", "join")}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--agents-checkpoint", default=None)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    parts = {"nd_set": nd_set, "agent_targets": agent_targets, "constructive": constructive,
             "samples": lambda: samples(args.samples)}
    if args.agents_checkpoint:
        parts["agents"] = lambda: agents(args.agents_checkpoint)
    for name, fn in parts.items():
        print(json.dumps({name: fn()}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
