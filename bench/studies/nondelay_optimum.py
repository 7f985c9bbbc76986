"""How far the best non-delay plan is from the optimum; writes ``reports/nondelay-optimum.md``.

On the instances of the ``gaps`` preset (2-6 tickets, 2/2/1/1 agents, seeds 5000 + 100 x
tickets + i; ``--sizes`` adds larger sets with the same seed rule),
per objective: CP-SAT with ``--cpsat-time`` seconds (proven optima where its status is
``optimal``), :func:`matap.heuristics.nd_search.best_nondelay` (the best plan a non-delay
construction with the ``join`` agents can build; search nodes and time), the best ``-nd`` rule
and the shipped ``policy`` (non-delay decoding; ``policy-nd`` before session 9; when torch is
installed). Gap = 100 (value - optimum) / optimum, mean over the proven instances.

Usage: ``python -m matap.bench.studies.nondelay_optimum [--cpsat-time 30] [--count 4]``.
Besides the report it writes its results as JSON (``reports/nondelay-optimum.json``, with the
command and the machine). ``--policy-from JSON`` re-solves only the policy column from those
results (after a new checkpoint ships; seconds instead of CP-SAT's minutes) and rewrites the
report, whose header then names both commands.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "nondelay-optimum.md"


def run(count: int, cpsat_time: float, node_limit: int, sizes: list[int]) -> dict:
    from matap import methods
    from matap.heuristics.nd_search import best_nondelay

    insts = _instances(count, sizes)
    try:
        from matap.learned.inference import solve_many
    except ImportError:  # pragma: no cover - torch missing
        solve_many = None
    out: dict = {"n": len(insts), "count": count, "sizes": list(sizes), "objectives": {}}
    for obj in ("csum", "cmax"):
        rows = []
        pol = ([r.value for r in solve_many(insts, obj, nondelay=True)]
               if solve_many else [None] * len(insts))
        for inst, pv in zip(insts, pol, strict=True):
            cp = methods.solve("cpsat", inst, obj, time_limit=cpsat_time)
            t0 = time.perf_counter()
            nd = best_nondelay(inst, obj, node_limit=node_limit)
            dt = time.perf_counter() - t0
            rule = min(methods.solve(m, inst, obj).value for m in ("fcfs-nd", "spt-nd", "lpt-nd"))
            rows.append({"instance": inst.name, "tasks": inst.n_tasks,
                         "optimal": str(cp.status) == "optimal", "cpsat": cp.value,
                         "nd": nd.value, "nd_complete": nd.complete, "nodes": nd.nodes,
                         "nd_s": dt, "rule": rule, "policy": pv})
            print(obj, rows[-1], flush=True)
        out["objectives"][obj] = rows
    return out


def _instances(count: int, sizes: list[int]) -> list:
    """The instances of the study: the ``gaps`` preset's sets (the same seeds) of ``sizes``."""
    from matap.bench.presets import gaps_set
    from matap.instance import Instance

    insts = []
    for tickets in sizes:
        s = gaps_set(tickets, count)
        insts += [Instance.load(p) for p in s.generate(ROOT / "out" / "instances")]
    return insts


def resolve_policy(res: dict) -> dict:
    """``res`` (the study's results) with the policy column solved again by the shipped
    checkpoints (non-delay decoding, batched); every other column is kept."""
    from matap.learned.inference import solve_many

    insts = {i.name: i for i in _instances(res["count"], res["sizes"])}
    for obj, rows in res["objectives"].items():
        missing = [r["instance"] for r in rows if r["instance"] not in insts]
        if missing:
            raise SystemExit(f"--policy-from: instance {missing[0]} is not in the study's sets")
        vals = solve_many([insts[r["instance"]] for r in rows], obj, nondelay=True)
        for r, v in zip(rows, vals, strict=True):
            r["policy"] = v.value
    return res


def write_report(res: dict, path: Path, command: str, machine: str | None = None) -> None:
    from matap.bench.header import machine_line, report_header

    L = [*report_header("The best non-delay plan against the proven optimum", command,
                        machine=machine or machine_line(),
                        note="Protocol: the module's docstring (`matap.bench.studies."
                             "nondelay_optimum`).")]
    L += ["| objective | instances | proven | best non-delay plan: mean gap % | max gap % | "
          "equal to the optimum | search complete | max nodes | max s | best -nd rule: mean "
          "gap % | policy: mean gap % |",
          "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for obj, rows in res["objectives"].items():
        pr = [r for r in rows if r["optimal"]]

        def gap(key, pr=pr):
            g = [100 * (r[key] / r["cpsat"] - 1) for r in pr if r[key] is not None]
            return g

        g_nd, g_rule, g_pol = gap("nd"), gap("rule"), gap("policy")
        eq = sum(abs(r["nd"] - r["cpsat"]) <= 1e-6 * max(1.0, r["cpsat"]) for r in pr)
        pol = f"{statistics.mean(g_pol):.2f}" if g_pol else "-"
        L.append(f"| {obj} | {len(rows)} | {len(pr)} | {statistics.mean(g_nd):.2f} | "
                 f"{max(g_nd):.2f} | {eq} of {len(pr)} | "
                 f"{sum(r['nd_complete'] for r in rows)} of {len(rows)} | "
                 f"{max(r['nodes'] for r in rows)} | {max(r['nd_s'] for r in rows):.2f} | "
                 f"{statistics.mean(g_rule):.2f} | {pol} |")
    L += ["", "Per instance:", "", "| objective | instance | tasks | optimum (CP-SAT) | best "
          "non-delay | nodes | best -nd rule | policy |",
          "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for obj, rows in res["objectives"].items():
        for r in rows:
            opt = f"{r['cpsat']:.2f}" + ("" if r["optimal"] else " (not proven)")
            pol = "-" if r["policy"] is None else f"{r['policy']:.2f}"
            L.append(f"| {obj} | {r['instance']} | {r['tasks']} | {opt} | {r['nd']:.2f} | "
                     f"{r['nodes']} | {r['rule']:.2f} | {pol} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import study_command

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=4, help="instances per size (gaps preset)")
    ap.add_argument("--cpsat-time", type=float, default=30.0)
    ap.add_argument("--node-limit", type=int, default=200_000)
    ap.add_argument("--sizes", default="2,3,4,5,6",
                    help="tickets per set (default: the gaps preset's 2-6)")
    ap.add_argument("--out", default=str(REPORT))
    ap.add_argument("--policy-from", default=None, metavar="JSON",
                    help="re-solve only the policy column of these stored results")
    args = ap.parse_args(argv)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    from matap.bench.header import machine_line

    command = study_command("matap.bench.studies.nondelay_optimum", argv)
    out = Path(args.out)
    if args.policy_from:
        src = Path(args.policy_from)
        try:
            res = json.loads(src.read_text())
        except (OSError, ValueError) as e:
            raise SystemExit(f"--policy-from {src}: {e}") from None
        res = resolve_policy(res)
        res["policy_command"] = command
        command = f"{res['command']}\n{command}"
    else:
        res = run(args.count, args.cpsat_time, args.node_limit,
                  [int(x) for x in args.sizes.split(",")])
        res["command"], res["machine"] = command, machine_line()
    write_report(res, out, command, res.get("machine"))
    out.with_suffix(".json").write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
