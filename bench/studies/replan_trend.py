"""Does re-planning pay? Mean regret and re-plans against the threshold (issue 8's check).

    python -m matap.bench.studies.replan_trend [--instances 12] [--tickets 40] [--variance high]
        [--method lpt] [--objective cmax] [--thresholds once,20,15,10,7.5] [--seed 0]
        [--plain-rules] [--json] [--check]

Simulates ``--method`` on the first ``--instances`` instances of the ``table2`` preset's set of
``--tickets`` tickets (same seeds, same true-time draws as ``matap bench table2``, generated in
memory), planning once and at each threshold, and prints the mean regret and the mean number of
re-plans per setting, then whether the regret falls and the re-plans rise from planning once to
20 min to 7.5 min (exit status 0 either way; ``--check`` exits 1 when not).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def measure(n_instances: int = 12, tickets: int = 40, variance: str = "high",
            method: str = "lpt", objective: str = "cmax",
            thresholds: tuple[float | None, ...] = (None, 20.0, 15.0, 10.0, 7.5),
            seed: int = 0, stable_tickets: bool = True) -> dict:
    """Per threshold: mean regret (%), mean re-plans, per-instance regrets; and the trend."""
    from matap import datacenter as dc
    from matap import methods
    from matap.plan import evaluate
    from matap.simulate import objective_of, simulate
    from matap.uncertainty import realize

    from ..presets import PAPER_AGENTS
    from ..table2 import SEED0, threshold_label, truth_seed

    agents = dict(PAPER_AGENTS)
    per: dict[str, dict[str, list[float]]] = {threshold_label(t): {"regret": [], "replans": []}
                                             for t in thresholds}
    t0 = time.perf_counter()
    future = methods.solver(method, seed=seed)
    for k in range(n_instances):
        s = SEED0 + 1000 * tickets + k
        name = dc.instance_name(tickets, agents, s)
        est = dc.generate(tickets, agents=agents, seed=s, name=name)
        true = realize(est, variance, truth_seed(name, seed))
        h = objective_of(true, evaluate(true, future(true, objective)).end, objective)
        solver, _ = methods.replanning_solvers(method, est, stable_tickets=stable_tickets, seed=seed)
        for t in thresholds:
            r = simulate(est, true, solver, objective, threshold=t, hindsight=h)
            per[threshold_label(t)]["regret"].append(float(r.regret))
            per[threshold_label(t)]["replans"].append(float(r.n_replans))
    rows = {lab: {"regret": float(np.mean(v["regret"])), "replans": float(np.mean(v["replans"])),
                  "regrets": [round(x, 4) for x in v["regret"]]} for lab, v in per.items()}
    out = {"instances": n_instances, "tickets": tickets, "variance": variance, "method": method,
           "objective": objective, "seed": seed, "stable_tickets": stable_tickets,
           "thresholds": rows,
           "time_s": round(time.perf_counter() - t0, 2)}
    path = [lab for lab in ("once", "20", "7.5") if lab in rows]
    if len(path) == 3:
        reg = [rows[lab]["regret"] for lab in path]
        rep = [rows[lab]["replans"] for lab in path]
        out["trend"] = {"path": path, "regret_falls": reg[0] > reg[1] > reg[2],
                        "replans_rise": rep[0] < rep[1] < rep[2]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="replan_trend", description=__doc__.splitlines()[0])
    p.add_argument("--instances", type=int, default=12)
    p.add_argument("--tickets", type=int, default=40)
    p.add_argument("--variance", default="high")
    p.add_argument("--method", default="lpt")
    p.add_argument("--objective", default="cmax")
    p.add_argument("--thresholds", default="once,20,15,10,7.5")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.add_argument("--plain-rules", action="store_true",
                   help="rules re-rank a ticket in progress by what is left of it")
    p.add_argument("--check", action="store_true", help="exit 1 unless the trend holds")
    a = p.parse_args(argv)
    ths = tuple(None if x.strip() == "once" else float(x) for x in a.thresholds.split(","))
    res = measure(a.instances, a.tickets, a.variance, a.method, a.objective, ths, a.seed,
                  stable_tickets=not a.plain_rules)
    if a.json:
        print(json.dumps(res))
    else:
        print(f"{a.method} {a.objective}, {a.instances} instances of {a.tickets} tickets, "
              f"{a.variance} variance ({res['time_s']} s)")
        print("threshold  mean regret  mean re-plans")
        for lab, r in res["thresholds"].items():
            print(f"{lab:>9}  {r['regret']:10.2f}%  {r['replans']:13.1f}")
        if "trend" in res:
            tr = res["trend"]
            print(f"regret falls once -> 20 -> 7.5: {tr['regret_falls']}; "
                  f"re-plans rise: {tr['replans_rise']}")
    ok = res.get("trend", {}).get("regret_falls", False) and res["trend"]["replans_rise"]
    return 1 if a.check and not ok else 0


if __name__ == "__main__":
    sys.exit(main())
