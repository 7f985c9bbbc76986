"""Agreement sweep of the exact methods: ``cpsat``, ``mip``, ``mip-highs`` and ``enum`` must find
the same optimal value (or all say infeasible) on random small instances, and every plan must
pass the evaluator.

Instances come from :func:`matap.randgen.random_instance` with shapes cycling through: any shape,
chains on several skills with many links and initial ``next`` dependencies, chains on one skill,
zero times (circular waits cost nothing there, so only the models' ordering constraints exclude
them), times with two decimals, and agent-specific transfers. Each instance runs with both
objectives,
and the models run once with the completability pre-check and heuristic upper bound and once
without (so that their own infeasibility proofs and safe big-M values are exercised too).

Run the full sweep (a few minutes on 2 cores)::

    python -m matap.bench.studies.agreement --instances 200

Exit status 0 when everything agrees, 1 otherwise (each disagreement is printed).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from typing import Any

from matap.instance import Instance
from matap.randgen import random_instance, random_instance_dict

EXACT = ("enum", "cpsat", "mip", "mip-highs")

SHAPES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("any", {}),
    ("several-chains", {"chain_skills": "several", "p_link": 0.8, "p_next": 0.5}),
    ("one-chain", {"chain_skills": "one", "p_link": 0.7}),
    ("zero-times", {"zero_times": True, "chain_skills": "several", "p_next": 0.4}),
    ("two-decimals", {"integer": False, "zero_times": False}),
    ("agent-transfer", {"p_agent_transfer": 0.8, "p_ready": 0.9}),
)


def sweep_instance(k: int, *, n_tasks: tuple[int, int] = (3, 7), base_seed: int = 0
                   ) -> tuple[str, Instance]:
    """The k-th instance of the sweep: (shape name, instance)."""
    name, kw = SHAPES[k % len(SHAPES)]
    if name == "two-decimals":
        return name, Instance.from_dict(_round_times(random_instance_dict(
            base_seed + k, n_tasks=n_tasks, **kw), 2))
    return name, random_instance(base_seed + k, n_tasks=n_tasks, **kw)


def _round_times(doc: dict[str, Any], digits: int) -> dict[str, Any]:
    """Round every time of an instance document to ``digits`` decimals (CP-SAT scales such
    data exactly; arbitrary floats only give it a bound, see :mod:`matap.formulations.cpsat`)."""

    def r(x: Any) -> Any:
        return [r(v) for v in x] if isinstance(x, list) else round(float(x), digits)

    for t in doc["tasks"]:
        t["duration"] = r(t["duration"])
    for a in doc["agents"]:
        a["ready"] = r(a["ready"])
    for key in ("transfer", "agent_transfer", "initial_transfer"):
        for k in doc.get(key, {}) or {}:
            doc[key][k] = r(doc[key][k])
    return doc


@dataclass
class Outcome:
    """What one instance and objective gave."""

    k: int
    shape: str
    objective: str
    results: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def check(inst: Instance, objective: str, *, methods: tuple[str, ...] = EXACT,
          prechecks: tuple[bool, ...] = (True, False), tol: float = 1e-6) -> tuple[dict, list]:
    """Run every method (every pre-check setting for the models) and compare with ``enum``.

    Returns (results by label, list of problems); no problem means agreement.
    """
    from matap import methods as registry
    from matap.plan import evaluate

    res: dict[str, Any] = {}
    problems: list[str] = []
    for m in methods:
        for pc in (prechecks if m != "enum" else (True,)):
            label = m if m == "enum" else f"{m}{'' if pc else '/no-precheck'}"
            opts: dict[str, Any] = {} if m == "enum" else {"precheck": pc}
            if m == "cpsat":
                opts["workers"] = 1
            r = registry.solve(m, inst, objective, **opts)
            res[label] = r
            if r.plan is not None and not evaluate(inst, r.plan).feasible:
                problems.append(f"{label}: plan rejected by the evaluator")
            if r.status not in ("optimal", "infeasible"):
                problems.append(f"{label}: status {r.status} without a time limit")
    ref = res["enum"]
    for label, r in res.items():
        if r.status != ref.status:
            problems.append(f"{label}: status {r.status}, enum {ref.status}")
        elif ref.value is not None and abs(r.value - ref.value) > tol * max(1.0, abs(ref.value)):
            problems.append(f"{label}: value {r.value}, enum {ref.value}")
        elif r.bound is not None and ref.value is not None and r.bound > ref.value + tol * max(
                1.0, abs(ref.value)):
            problems.append(f"{label}: bound {r.bound} above the optimum {ref.value}")
    return res, problems


def run(n_instances: int, *, base_seed: int = 0, n_tasks: tuple[int, int] = (3, 7),
        objectives: tuple[str, ...] = ("cmax", "csum"), verbose: bool = False) -> list[Outcome]:
    out = []
    for k in range(n_instances):
        shape, inst = sweep_instance(k, n_tasks=n_tasks, base_seed=base_seed)
        for obj in objectives:
            res, problems = check(inst, obj)
            o = Outcome(k, shape, obj, {lab: (r.status, r.value) for lab, r in res.items()},
                        problems)
            out.append(o)
            if problems or verbose:
                print(f"instance {k} ({shape}, {inst.n_tasks} tasks) {obj}: "
                      + ("; ".join(problems) if problems else f"agree {o.results['enum']}"),
                      flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m matap.bench.studies.agreement", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--instances", type=int, default=200)
    p.add_argument("--seed", type=int, default=0, help="first random seed")
    p.add_argument("--max-tasks", type=int, default=7)
    p.add_argument("-v", "--verbose", action="store_true")
    a = p.parse_args(argv)
    t0 = time.time()
    outs = run(a.instances, base_seed=a.seed, n_tasks=(3, a.max_tasks), verbose=a.verbose)
    bad = [o for o in outs if o.problems]
    n_inf = sum(1 for o in outs if o.results["enum"][0] == "infeasible")
    print(f"{len(outs)} (instance, objective) pairs from {a.instances} instances, "
          f"{n_inf} infeasible; {len(bad)} disagreements; {time.time() - t0:.0f} s")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
