"""Speed of the core: the evaluator on a 500-task plan, and the MDP per step (plain vs safe mode).

Run:  python -m matap.bench.studies.bench_core [--tickets 200] [--mdp-tasks 100] [--repeat 50]

The evaluator runs on a 200-ticket data-center instance (about 500 tasks, 21 agents); the MDP on
100-task instances of :mod:`matap.randgen` (4 skills, multi-skill tasks, chains on one skill or
on several). Plans come from an earliest-completion rollout. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from matap.mdp import DeadEnd, FeasibilityUnknown, InfeasibleInstance, State
from matap.plan import evaluate
from matap.randgen import random_instance


def earliest_rollout(inst, *, safe: bool = True) -> tuple[State, list[float], list[float]]:
    """Roll out 'earliest completion among valid tasks'; returns the state and per-step times of
    the valid-task query and of the whole step."""
    s = State(inst, safe=safe)
    q_times, step_times = [], []
    while not s.done:
        t0 = time.perf_counter()
        v = np.flatnonzero(s.valid_tasks())
        t1 = time.perf_counter()
        best = None
        if not len(v):
            raise DeadEnd("no valid task")
        for t in v[:20].tolist():  # a cheap choice rule; the valid-task query is what we time
            ag = s.earliest_agents(t)
            z = s.completion_time(t, ag)
            if best is None or z < best[0]:
                best = (z, t, ag)
        s.step(best[1], best[2], check=False)
        t2 = time.perf_counter()
        q_times.append(t1 - t0)
        step_times.append(t2 - t0)
    return s, q_times, step_times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tickets", type=int, default=200, help="data-center tickets for the evaluator")
    ap.add_argument("--mdp-tasks", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    out: dict = {}

    kw = dict(n_skills=4, agents_per_skill=(4, 8), p_multi=0.6, p_link=0.6, p_next=0.1,
              p_agent_transfer=0.0, zero_times=False)
    from matap import datacenter as dc

    inst = dc.generate(args.tickets, seed=args.seed)  # 200 tickets: about 500 tasks
    s, _, _ = earliest_rollout(inst)
    plan = s.plan()
    evaluate(inst, plan)
    ts = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        sch = evaluate(inst, plan)
        ts.append(time.perf_counter() - t0)
    assert sch.feasible
    out["evaluator"] = {
        "tasks": inst.n_tasks, "agents": inst.n_agents, "assignments": inst.n_assignments,
        "median_ms": round(1e3 * float(np.median(ts)), 3), "min_ms": round(1e3 * min(ts), 3),
    }

    cases = {
        "chains_one_skill": dict(chain_skills="one", group_size=3),
        "chains_several_skills_tickets": dict(chain_skills="several", group_size=4),
        "chains_several_skills_unrestricted": dict(chain_skills="several"),
    }
    for label, extra in cases.items():
        inst = random_instance(args.seed, n_tasks=args.mdp_tasks, **extra, **kw)
        row = {"tasks": inst.n_tasks, "agents": inst.n_agents,
               "linked_skills": len(inst.linked_skills), **extra}
        for safe in (False, True):
            try:
                s, q, st = earliest_rollout(inst, safe=safe)
            except (DeadEnd, InfeasibleInstance, FeasibilityUnknown) as e:
                row["safe" if safe else "plain"] = {"outcome": type(e).__name__}
                continue
            row["safe" if safe else "plain"] = {
                "outcome": "complete", "withheld_undecided": s.inconclusive,
                "valid_tasks_ms_per_step": round(1e3 * float(np.mean(q)), 3),
                "valid_tasks_ms_max": round(1e3 * float(np.max(q)), 3),
                "step_ms": round(1e3 * float(np.mean(st)), 3),
            }
        out[f"mdp_{label}"] = row
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
