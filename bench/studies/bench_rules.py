"""Speed and quality of the dispatching rules on data-center-sized instances.

Usage::

    python -m matap.bench.studies.bench_rules [--count 128] [--tickets 40] [--seed 0]
        [--source auto|datacenter|local|DIR] [--methods M1,M2,...] [--repeat 1]
        [--agent-choice join|arrival]

Methods default to the nine readings of the rules (``fcfs``, ``spt``, ``lpt``: idle-gap
insertion; ``*-append``; ``*-nd``) and greedy. ``--agent-choice`` is passed to the rules (their
default otherwise: ``join`` for insertion and non-delay, ``arrival`` for append).

Instances: ``datacenter`` generates them with :mod:`matap.datacenter` (the project's
data-center generator: the instances of ``matap generate --tickets N --seed S --count K``),
``local`` with the small builder below (tickets of load(DR+WR+WS) -> process(HW+DR) ->
unload(DR+WR+WS) chained on one DR, 8/8/3/2 agents, travel times from random positions),
``DIR`` reads every ``*.json``/``*.json.gz`` in a folder, ``auto`` (default) uses the generator
when it is installed and the local builder otherwise.

For every method and objective it prints the total solve time over all instances (the solve
call, ``State`` construction included, instance loading and evaluation excluded), the mean
C_max and C_sum, and the mean change against FCFS (as in Table 1 of the paper). Every plan
is checked by the evaluator.
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

import numpy as np

from matap.instance import INSTANCE_FORMAT, Instance
from matap.plan import evaluate

AGENTS = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
# ticket kinds and shares (docs/datacenter.md)
KINDS = (
    (("load", "process"), 0.45),
    (("load", "process", "unload"), 0.30),
    (("load", "process", "unload"), 0.20),
    (("process", "unload"), 0.05),
)
SKILLS_OF = {"load": ["DR", "WR", "WS"], "process": ["DR", "HW"], "unload": ["DR", "WR", "WS"]}


def local_instance(
    seed: int, n_tickets: int = 40, agents: dict[str, int] | None = None
) -> Instance:
    """A data-center-like instance of ``n_tickets`` tickets (not the real generator).

    Load and unload happen at one of two workstations, processing at one of 12 racks; travel
    times are distances between random positions (minutes), handling times random.
    """
    agents = dict(agents or AGENTS)
    rng = np.random.default_rng(seed)
    ws_pos = rng.uniform(0, 3, size=(2, 2))
    rack_pos = rng.uniform(0, 10, size=(12, 2))
    tasks: list[dict] = []
    loc: list[np.ndarray] = []
    precedence: list[dict] = []
    shares = np.array([s for _, s in KINDS])
    for k in range(n_tickets):
        kinds = KINDS[int(rng.choice(len(KINDS), p=shares / shares.sum()))][0]
        rack = rack_pos[int(rng.integers(12))]
        ws = ws_pos[int(rng.integers(2))]
        servers = int(rng.choice([1, 2, 3, 4], p=[0.5, 0.25, 0.15, 0.10]))
        prev = None
        for kind in kinds:
            tid = f"{kind[0].upper()}{k}"
            if kind == "process":
                dur = float(rng.lognormal(np.log(10 + 5 * servers), 0.3))
                loc.append(rack)
            else:
                dur = float(2.0 * servers + rng.uniform(0, 2))
                loc.append(ws)
            tasks.append({"id": tid, "duration": round(dur, 2), "skills": SKILLS_OF[kind],
                          "ticket": f"k{k}", "kind": kind})
            if prev is not None:
                precedence.append({"skill": "DR", "before": prev, "after": tid})
            prev = tid
    P = np.asarray(loc)
    dist = np.sqrt(((P[:, None, :] - P[None, :, :]) ** 2).sum(-1))
    speed = {"DR": 1.0, "HW": 0.8, "WR": 1.5, "WS": 100.0}
    transfer = {s: np.round(dist / v, 2).tolist() for s, v in speed.items()}
    ag = []
    init = {}
    for s, n in agents.items():
        for i in range(n):
            aid = f"{s}{i}"
            ag.append({"id": aid, "skill": s, "ready": float(round(rng.uniform(0, 5), 2)),
                       "next": None})
            start = rng.uniform(0, 10, size=2)
            init[aid] = np.round(np.sqrt(((P - start) ** 2).sum(-1)) / speed[s], 2).tolist()
    doc = {
        "format": INSTANCE_FORMAT, "name": f"local-{n_tickets}t-seed{seed}", "time_unit": "min",
        "skills": list(agents), "agents": ag, "tasks": tasks, "transfer": transfer,
        "initial_transfer": init, "precedence": precedence,
        "meta": {"generator": "matap.bench.studies.bench_rules.local_instance", "seed": seed},
    }
    return Instance.from_dict(doc)


def load_instances(source: str, count: int, tickets: int, seed: int) -> tuple[list[Instance], str]:
    """The instances of ``source`` (see the module docstring) and a label saying what they are."""
    if source == "auto":
        source = "datacenter" if importlib.util.find_spec("matap.datacenter") else "local"
    if source == "local":
        return [local_instance(seed + i, tickets) for i in range(count)], "local builder"
    if source == "datacenter":
        from matap.datacenter import generate

        # the seeds of ``matap generate --tickets N --seed S --count K``: S .. S+K-1
        return [generate(tickets, seed=seed + i) for i in range(count)], "matap.datacenter"
    return _read_dir(Path(source))[:count], f"folder {source}"


def _read_dir(d: Path) -> list[Instance]:
    files = sorted(list(d.glob("*.json")) + list(d.glob("*.json.gz")))
    return [Instance.load(f) for f in files]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=128)
    ap.add_argument("--tickets", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--source", default="auto")
    ap.add_argument("--methods", default="fcfs,spt,lpt,fcfs-append,spt-append,lpt-append,"
                    "fcfs-nd,spt-nd,lpt-nd,greedy")
    ap.add_argument("--agent-choice", default=None, choices=["join", "arrival"])
    ap.add_argument("--repeat", type=int, default=1, help="time each method this many times, "
                    "report the fastest")
    ap.add_argument("--time-limit", type=float, default=None, help="for ls")
    args = ap.parse_args(argv)
    from matap import methods as registry

    insts, label = load_instances(args.source, args.count, args.tickets, args.seed)
    sizes = np.array([i.n_tasks for i in insts])
    print(f"{len(insts)} instances ({label}), {args.tickets} tickets, tasks {sizes.min()}-"
          f"{sizes.max()} (mean {sizes.mean():.1f}), agents {insts[0].n_agents}")
    methods = args.methods.split(",")
    values: dict[str, dict[str, np.ndarray]] = {}
    print(f"{'method':11s} {'s cmax':>8s} {'s csum':>8s} {'mean cmax':>10s} {'mean csum':>10s}")
    for m in methods:
        fn = registry.get(m)
        is_rule = m.split("-")[0] in ("fcfs", "spt", "lpt")
        opts = {"agent_choice": args.agent_choice} if is_rule and args.agent_choice else {}
        best = {"cmax": np.inf, "csum": np.inf}
        vals: dict[str, list[float]] = {"cmax": [], "csum": []}
        for _ in range(args.repeat):
            vals = {"cmax": [], "csum": []}
            for obj in ("cmax", "csum"):
                tot = 0.0
                for inst in insts:
                    t0 = time.perf_counter()
                    res = fn(inst, obj, time_limit=args.time_limit, seed=0, **opts)
                    tot += time.perf_counter() - t0
                    sch = evaluate(inst, res.plan)
                    if not sch.feasible:
                        raise RuntimeError(f"{m} on {inst.name}: infeasible plan: {sch.reason}")
                    vals[obj].append(sch.objective(obj))
                best[obj] = min(best[obj], tot)
        values[m] = {k: np.asarray(v) for k, v in vals.items()}
        print(f"{m:11s} {best['cmax']:8.3f} {best['csum']:8.3f} "
              f"{values[m]['cmax'].mean():10.2f} {values[m]['csum'].mean():10.1f}")
    if "fcfs" in values:
        ref = values["fcfs"]
        print("mean change against fcfs (per instance, then averaged):")
        for m in methods:
            ch = {o: 100 * np.mean(values[m][o] / ref[o] - 1) for o in ("cmax", "csum")}
            print(f"  {m:11s} cmax {ch['cmax']:+7.2f}%   csum {ch['csum']:+7.2f}%")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
