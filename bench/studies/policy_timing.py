"""How long the learned policy takes through ``matap bench`` (batched) and how it scales; writes
``reports/policy-timing.md``.

1. ``matap bench``'s runner (:class:`bench.runner.Runner`, results written as by ``matap
   bench``) on ``--n`` instances of 40 tickets, DR/HW/WR/WS = 8/8/3/2, per objective, for
   ``policy``: the policy jobs go through the batched inference (``bench/batched.py``); the
   wall time of the whole run and the per-instance ``time_s`` the rows report (the batch's
   time shared out). For comparison, ``--n-single`` of the same instances one job at a time
   (:func:`bench.runner.run_job`, the path of a method without a batch solve).
2. Scaling: greedy decoding per instance at 100 and 200 tickets (``--n-large`` instances each,
   batched), mean tasks and seconds per instance.

Seeds 5,200,000+ (never used in training). Torch threads: 1 (``$MATAP_TORCH_THREADS``). On
the shared 2-core CPU the figures are pessimistic; the load average is reported.

Usage: ``python bench/studies/policy_timing.py [--n 64] [--n-single 8] [--n-large 2]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "policy-timing.md"
SEED0 = 5_200_000
AGENTS = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}


def _instances(n: int, tickets: int, offset: int = 0) -> dict:
    from matap.datacenter import generate

    return {f"t{tickets}-{SEED0 + offset + i}": generate(tickets, agents=dict(AGENTS),
                                                        seed=SEED0 + offset + i)
            for i in range(n)}


def bench_runner(insts: dict, objective: str, n_single: int) -> dict:
    """Wall time of the runner on all ``insts`` (batched policy jobs) and of ``n_single`` of
    them one job at a time."""
    from matap.bench.runner import Job, Runner, run_job

    jobs = [Job(name, "policy", objective) for name in insts]
    with tempfile.TemporaryDirectory() as d:
        t0, c0 = time.perf_counter(), time.process_time()
        rows = Runner(Path(d), progress=False).run(jobs, insts)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    shares = [float(r["time_s"]) for r in rows]
    out = {"n": len(jobs), "wall_s": wall, "cpu_s": cpu, "row_time_s": statistics.mean(shares),
           "row_time_sum_s": sum(shares)}
    if n_single:
        t0, c0 = time.perf_counter(), time.process_time()
        for j in jobs[:n_single]:
            run_job(j, insts[j.instance])
        out["single"] = {"n": n_single, "wall_s": time.perf_counter() - t0,
                         "cpu_s": time.process_time() - c0}
    return out


def scaling(tickets: int, n: int) -> dict:
    from matap.learned.inference import solve_many

    insts = list(_instances(n, tickets, offset=10_000).values())
    t0, c0 = time.perf_counter(), time.process_time()
    solve_many(insts, "cmax")
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"tickets": tickets, "n": n, "tasks": statistics.mean(i.n_tasks for i in insts),
            "per_instance_s": dt / n, "cpu_per_instance_s": cpu / n}


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import command_line, load_average, machine_line

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--n-single", type=int, default=8)
    ap.add_argument("--n-large", type=int, default=2)
    ap.add_argument("--out", default=str(REPORT))
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    from matap.datacenter import generate
    from matap.learned.inference import solve_many

    res: dict = {"command": command_line(None if argv is None else
                                         ["python", "bench/studies/policy_timing.py", *argv]),
                 "load_start": load_average(), "bench": {}, "scaling": []}
    for obj in ("csum", "cmax"):
        solve_many([generate(3, seed=1)], obj)  # model load outside the timed part
    insts = _instances(args.n, 40)
    for obj in ("csum", "cmax"):
        res["bench"][obj] = bench_runner(insts, obj, args.n_single)
        print(obj, res["bench"][obj], flush=True)
    for tk in (100, 200):
        res["scaling"].append(scaling(tk, args.n_large))
        print(res["scaling"][-1], flush=True)
    res["load_end"] = load_average()
    res["machine"] = machine_line()
    Path(args.out).with_suffix(".json").write_text(json.dumps(res, indent=1))
    write_report(res, Path(args.out))
    return 0


def write_report(res: dict, path: Path) -> None:
    def load(x):
        return "n/a" if not x else f"{x[0]:.1f}"

    L = ["# Learned policy: time through `matap bench` and scaling", "",
         f"Produced by `{res['command']}` (protocol: its docstring). {res['machine']} "
         f"1 torch thread; 1-minute load average {load(res['load_start'])} at the start, "
         f"{load(res['load_end'])} at the end.", "",
         "## `matap bench` runner, 40 tickets, 8/8/3/2 agents (policy jobs batched)", "",
         "CPU time = the process's CPU seconds (1 thread): what the run costs on one free core; "
         "wall time = what it took on the shared machine. The targets are read on both.", "",
         "| objective | instances | wall (s) | CPU (s) | time_s per row (s) | "
         "one job at a time: wall / CPU per instance (s) | 64 in <= 20 s |",
         "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for obj, r in res["bench"].items():
        s = r.get("single")
        single = (f"{s['wall_s'] / s['n']:.2f} / {s['cpu_s'] / s['n']:.2f} (on {s['n']})"
                  if s else "-")
        f = 64 / r["n"]
        ok = (f"wall {'met' if r['wall_s'] * f <= 20 else 'NOT met'}, CPU "
              f"{'met' if r['cpu_s'] * f <= 20 else 'NOT met'}")
        L.append(f"| {obj} | {r['n']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                 f"{r['row_time_s']:.3f} | {single} | {ok} |")
    L += ["", "The rows' `time_s` add up to the batches' wall time (model loading, the safe-mode "
          "checks and the evaluator included); the run's wall time adds writing the rows and "
          "plans.", "", "## Scaling (greedy decoding, batched)", "",
          "| tickets | mean tasks | instances | wall s per instance | CPU s per instance | "
          "target |", "| ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in res["scaling"]:
        tgt = ("<= 2 s: " + ("met" if r["cpu_per_instance_s"] <= 2 else "NOT met") + " (CPU)"
               if r["tickets"] == 200 else "")
        L.append(f"| {r['tickets']} | {r['tasks']:.0f} | {r['n']} | {r['per_instance_s']:.2f} | "
                 f"{r['cpu_per_instance_s']:.2f} | {tgt} |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
