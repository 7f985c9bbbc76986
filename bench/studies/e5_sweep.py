"""Claim E5 by exhaustive search: do the four valid-action conditions ever dead-end?

For each random small instance, every state reachable from the initial state through valid
actions (all tasks, all agent choices; no symmetry reduction) is explored on the *concrete*
MDP, and each state is marked completable or not by exhaustive search. A reachable state that is
not completable while the initial state is, is a dead end: a counterexample to E5.

The same sweep checks the dead-end-safe mode against this independent oracle: in every
reachable state, ``State(safe=True).valid_tasks()`` must offer exactly the tasks that have an
action leading to a completable state (so it never dead-ends and never cuts off a feasible plan,
hence never an optimal one).

Run:  python -m matap.bench.studies.e5_sweep --instances 500 [--out reports/e5-sweep.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from matap.instance import Instance
from matap.mdp import State
from matap.randgen import random_instance


@dataclass
class InstanceReport:
    seed: int
    n_tasks: int
    n_agents: int
    n_skills: int
    linked_skills: int
    feasible: bool
    states: int
    dead_states: int
    safe_mismatches: int = 0
    examples: list = field(default_factory=list)


def _key(st: State) -> tuple:
    return (st.remaining.tobytes(), st.pos.tobytes())


def explore(inst: Instance, *, state_limit: int = 200_000) -> InstanceReport:
    """Exhaustively explore the plain MDP of ``inst`` (see the module docstring)."""
    memo: dict[tuple, bool] = {}
    safe_bad = [0]
    agent_dep = [0]
    dead_examples: list = []

    def completable(st: State) -> bool:
        k = _key(st)
        if k in memo:
            return memo[k]
        if len(memo) > state_limit:
            raise RuntimeError("state limit exceeded")
        if st.done:
            memo[k] = True
            return True
        good_tasks = set()
        plain = np.flatnonzero(st.plain_valid_tasks()).tolist()
        for t in plain:
            outcomes = []
            for agents in itertools.product(*[c.tolist() for c in st.skill_candidates(t)]):
                child = st.copy()
                child.step(t, agents, check=True)
                outcomes.append(completable(child))
            if any(outcomes):
                good_tasks.add(t)
                if not all(outcomes):
                    agent_dep[0] += 1
        ok = bool(good_tasks)
        memo[k] = ok
        if not ok and len(dead_examples) < 3:
            dead_examples.append([(inst.task_ids[t], [inst.agent_ids[a] for a in ag])
                                  for t, ag in st.actions])
        # the safe mode must offer exactly the good tasks (checked where the state is completable)
        if ok:
            safe = _as_safe(st)
            offered = set(np.flatnonzero(safe.valid_tasks()).tolist())
            if offered != good_tasks:
                safe_bad[0] += 1
        return ok

    root = State(inst, safe=False)
    feasible = completable(root)
    dead = sum(1 for v in memo.values() if not v) if feasible else 0
    return InstanceReport(
        seed=-1, n_tasks=inst.n_tasks, n_agents=inst.n_agents, n_skills=inst.n_skills,
        linked_skills=len(inst.linked_skills), feasible=feasible, states=len(memo),
        dead_states=dead, safe_mismatches=safe_bad[0] + agent_dep[0],
        examples=dead_examples if feasible else [],
    )


def completable(st: State, memo: dict | None = None) -> bool:
    """Exhaustive oracle on the concrete MDP: does ``st`` have a feasible completion?"""
    memo = {} if memo is None else memo
    k = _key(st)
    if k not in memo:
        if st.done:
            memo[k] = True
        else:
            memo[k] = bool(good_tasks(st, memo))
    return memo[k]


def good_tasks(st: State, memo: dict | None = None) -> set[int]:
    """Tasks with at least one agent choice that leads to a completable state."""
    memo = {} if memo is None else memo
    out = set()
    for t in np.flatnonzero(st.plain_valid_tasks()).tolist():
        for agents in itertools.product(*[c.tolist() for c in st.skill_candidates(t)]):
            child = st.copy()
            child.safe = False
            child._witness = None
            child.step(t, agents, check=True)
            if completable(child, memo):
                out.add(t)
                break
    return out


def _as_safe(st: State) -> State:
    """A safe-mode copy of a plain state (the witness is recomputed on demand)."""
    s = st.copy()
    s.safe = True
    s._witness = None
    return s


def sweep_kwargs(seed: int) -> dict:
    """The random-instance shape for sweep instance ``seed`` (3-7 tasks, 1-3 skills, ...)."""
    rng = np.random.default_rng(10_000 + seed)
    return {
        "n_tasks": (3, 7),
        "n_skills": (1, 3),
        "agents_per_skill": (1, 3),
        "p_multi": float(rng.choice([0.5, 0.8])),
        "p_link": float(rng.choice([0.4, 0.7])),
        "chain_skills": "one" if seed % 3 == 0 else "several",
        "p_next": 0.3,
        "p_agent_transfer": 0.2,
        "zero_times": False,
    }


def run(n: int, *, start: int = 0, verbose: bool = True) -> dict:
    t0 = time.perf_counter()
    reports = []
    for seed in range(start, start + n):
        inst = random_instance(seed, **sweep_kwargs(seed))
        r = explore(inst)
        r.seed = seed
        reports.append(r)
        if verbose and (seed - start + 1) % 50 == 0:
            print(f"  {seed - start + 1}/{n} instances, {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr)
    feas = [r for r in reports if r.feasible]
    with_dead = [r for r in feas if r.dead_states]
    by_linked: dict[int, dict[str, int]] = {}
    for r in feas:
        b = by_linked.setdefault(r.linked_skills, {"instances": 0, "with_dead_ends": 0})
        b["instances"] += 1
        b["with_dead_ends"] += int(r.dead_states > 0)
    smallest = min(with_dead, key=lambda r: (r.n_tasks, r.n_agents, r.n_skills, r.seed),
                   default=None)
    return {
        "instances": n,
        "feasible": len(feas),
        "infeasible": len(reports) - len(feas),
        "states_explored": sum(r.states for r in reports),
        "instances_with_dead_ends": len(with_dead),
        "dead_states": sum(r.dead_states for r in feas),
        "by_linked_skills": {str(k): v for k, v in sorted(by_linked.items())},
        "safe_mode_mismatches": sum(r.safe_mismatches for r in reports),
        "smallest_counterexample": None if smallest is None else {
            "seed": smallest.seed, "kwargs": sweep_kwargs(smallest.seed),
            "n_tasks": smallest.n_tasks, "n_agents": smallest.n_agents,
            "dead_end_prefix": smallest.examples[0] if smallest.examples else None,
        },
        "seconds": round(time.perf_counter() - t0, 1),
    }


def two_agent_census(max_tasks: int = 3) -> dict:
    """Every instance with one X and one Y agent and 2..max_tasks tasks (all skill sets, all
    precedence links, all ``next`` choices; zero times): how many are valid, how many dead-end."""
    from matap.errors import FormatError

    total = dead = 0
    example = None
    for n in range(2, max_tasks + 1):
        pairs = [(u, v) for u in range(n) for v in range(n) if u != v]

        def link_sets(members, pairs=pairs):
            cand = [p for p in pairs if p[0] in members and p[1] in members]
            for k in range(len(cand) + 1):
                for sub in itertools.combinations(cand, k):
                    if len({u for u, _ in sub}) == k and len({v for _, v in sub}) == k:
                        yield sub

        for req in itertools.product([("X",), ("Y",), ("X", "Y")], repeat=n):
            mx = [t for t in range(n) if "X" in req[t]]
            my = [t for t in range(n) if "Y" in req[t]]
            if not mx or not my:
                continue
            for lx in link_sets(mx):
                for ly in link_sets(my):
                    hx, hy = {v for _, v in lx}, {v for _, v in ly}
                    for nx in [None] + [t for t in mx if t not in hx]:
                        for ny in [None] + [t for t in my if t not in hy]:
                            doc = {
                                "format": "matap-instance/1", "skills": ["X", "Y"],
                                "agents": [
                                    {"id": "X0", "skill": "X", "next": None if nx is None else f"t{nx}"},
                                    {"id": "Y0", "skill": "Y", "next": None if ny is None else f"t{ny}"},
                                ],
                                "tasks": [{"id": f"t{t}", "duration": 0, "skills": list(req[t])}
                                          for t in range(n)],
                                "transfer": {"X": [[0] * n] * n, "Y": [[0] * n] * n},
                                "initial_transfer": {"X0": [0] * n, "Y0": [0] * n},
                                "precedence": [
                                    {"skill": sk, "before": f"t{u}", "after": f"t{v}"}
                                    for sk, links in (("X", lx), ("Y", ly)) for u, v in links
                                ],
                            }
                            try:
                                inst = Instance.from_dict(doc)
                            except FormatError:
                                continue
                            total += 1
                            r = explore(inst)
                            if r.feasible and r.dead_states:
                                dead += 1
                                if example is None or inst.n_tasks < example["n_tasks"]:
                                    example = {"n_tasks": inst.n_tasks, "doc": doc}
    return {"valid_instances": total, "with_dead_ends": dead, "smallest": example}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--instances", type=int, default=500)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--out", help="write the summary JSON here")
    ap.add_argument("--census", action="store_true",
                    help="instead: every 2-3 task instance with one X and one Y agent")
    args = ap.parse_args(argv)
    if args.census:
        c = two_agent_census()
        print(json.dumps({k: v for k, v in c.items() if k != "smallest"}))
        print("smallest:", json.dumps(c["smallest"]))
        return 0
    summary = run(args.instances, start=args.start)
    text = json.dumps(summary, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
