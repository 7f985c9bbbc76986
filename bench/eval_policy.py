"""Evaluate the learned policy against the dispatching rules; writes ``reports/policy.md``.

Measures, on fresh data-center instances (seeds ``EVAL_SEED0 + i``, never used in training:
training uses 1,000,000+, self-improvement 2,000,000+, validation 900,000+):

1. the training distribution (40 tickets, DR/HW/WR/WS = 8/8/3/2, ``--n`` instances): mean
   change of the objective against FCFS for fcfs, spt, lpt, greedy, ls (``--ls-time`` s per
   instance) and the policy (greedy decoding; ``--samples`` K > 0 adds policy-sample), for
   C_sum and C_max, and the total wall time of greedy inference on the whole set (batched);
2. generalisation without retraining: 20 and 100 tickets; 4/4/2/1 and 10/10/3/2 agents
   (``--n-gen`` instances each);
3. how inference time grows with the number of tickets (20, 40, 100, 200; ``--n-time``
   instances each, time per instance).

Usage: ``python bench/eval_policy.py [--n 64] [--n-gen 32] [--samples 0] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from matap.bench.header import command_line, cores, cpu_model

ROOT = Path(__file__).resolve().parent.parent
REPORT = ROOT / "reports" / "policy.md"
EVAL_SEED0 = 5_000_000
DEFAULT = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
PAPER = {"csum": {"rule": -7.87, "policy": -21.19}, "cmax": {"rule": -4.98, "policy": -11.93}}


def _instances(n: int, tickets: int, agents: dict, offset: int = 0):
    from matap.datacenter import generate

    return [generate(tickets, agents=dict(agents), seed=EVAL_SEED0 + offset + i) for i in range(n)]


def _values(method: str, insts, objective: str, **kw) -> tuple[np.ndarray, float]:
    from matap import methods as registry

    t0 = time.perf_counter()
    v = np.array([registry.solve(method, i, objective, **kw).value for i in insts])
    return v, time.perf_counter() - t0


def _policy(insts, objective: str, samples: int | None,
            checkpoint=None, reencode: int | None = None) -> tuple[np.ndarray, float]:
    from matap.learned.inference import solve_many

    t0 = time.perf_counter()
    res = solve_many(insts, objective, samples=samples, checkpoint=checkpoint, reencode=reencode)
    dt = time.perf_counter() - t0
    return np.array([r.value for r in res]), dt


def _change(v: np.ndarray, f: np.ndarray) -> float:
    return float(100 * np.mean(v / f - 1))


def evaluate_set(insts, objective: str, *, ls_time: float, samples: int, checkpoint=None,
                 methods=("fcfs", "spt", "lpt", "greedy")) -> dict:
    """Mean change vs FCFS (%) and total time (s) of every method on one set."""
    out: dict[str, dict] = {}
    vals = {}
    for m in methods:
        vals[m], t = _values(m, insts, objective)
        out[m] = {"time_s": t}
    if ls_time > 0:
        vals["ls"], t = _values("ls", insts, objective, time_limit=ls_time)
        out["ls"] = {"time_s": t}
    vals["policy"], t = _policy(insts, objective, None, checkpoint)
    out["policy"] = {"time_s": t}
    if samples:
        vals["policy-sample"], t = _policy(insts, objective, samples, checkpoint)
        out["policy-sample"] = {"time_s": t}
    f = vals["fcfs"]
    for m, v in vals.items():
        out[m]["change_pct"] = _change(v, f)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--n-gen", type=int, default=32)
    ap.add_argument("--n-time", type=int, default=8)
    ap.add_argument("--samples", type=int, default=0)
    ap.add_argument("--ls-time", type=float, default=0.25)
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1 by default: on the shared 2-core CPU, 2 threads under "
                         "load oversubscribe and run many times slower)")
    ap.add_argument("--objectives", default="csum,cmax")
    ap.add_argument("--checkpoint-dir", default=None, help="folder with csum.pt / cmax.pt")
    ap.add_argument("--n-reencode", type=int, default=32,
                    help="instances for the re-encoding interval comparison (0: skip)")
    ap.add_argument("--n-teachers", type=int, default=16,
                    help="instances for the teacher comparison (0: skip)")
    ap.add_argument("--teacher-time", type=float, default=0.2)
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--out", default=str(REPORT))
    ap.add_argument("--n-sample", type=int, default=0,
                    help="policy-sample on the first N instances of the main set (0: skip)")
    ap.add_argument("--sample-k", type=int, default=16)
    ap.add_argument("--from-json", default=None,
                    help="only rewrite the report from a results file of an earlier run")
    args = ap.parse_args(argv)
    if args.from_json:
        res = json.loads(Path(args.from_json).read_text())
        if args.n_sample:
            import torch

            torch.set_num_threads(args.threads)
            res["sample"] = _sample_section(args.n_sample, args.sample_k, list(res["main"]),
                                            args.checkpoint_dir)
            Path(args.from_json).write_text(json.dumps(res, indent=1))
        write_report(res, Path(args.out), list(res["main"]))
        return 0
    import torch

    torch.set_num_threads(args.threads)
    if args.quick:
        args.n, args.n_gen, args.n_time, args.n_reencode, args.n_teachers = 4, 2, 1, 2, 2
    objectives = args.objectives.split(",")

    def ck(obj: str):
        return None if args.checkpoint_dir is None else str(Path(args.checkpoint_dir) / f"{obj}.pt")

    import os

    results: dict = {"main": {}, "gen": {}, "time": {}, "host": platform.machine(),
                     "threads": args.threads, "n": args.n, "n_gen": args.n_gen,
                     "load_start": os.getloadavg()[0],
                     "command": command_line(None if argv is None else
                                             ["python", "bench/eval_policy.py", *argv]),
                     "machine": f"{cores()} cores ({cpu_model()})"}
    main_set = _instances(args.n, 40, DEFAULT)
    for obj in objectives:
        # warm-up (model load), not timed
        _policy(main_set[:1], obj, None, ck(obj))
        results["main"][obj] = evaluate_set(main_set, obj, ls_time=args.ls_time,
                                            samples=args.samples, checkpoint=ck(obj))
        print(obj, json.dumps(results["main"][obj]), flush=True)
    gens = [("20 tickets", 20, DEFAULT), ("100 tickets", 100, DEFAULT),
            ("agents 4/4/2/1", 40, {"DR": 4, "HW": 4, "WR": 2, "WS": 1}),
            ("agents 10/10/3/2", 40, {"DR": 10, "HW": 10, "WR": 3, "WS": 2})]
    for label, tk, ag in gens:
        insts = _instances(args.n_gen, tk, ag, offset=100_000)
        results["gen"][label] = {obj: evaluate_set(insts, obj, ls_time=0.0, samples=0,
                                                   checkpoint=ck(obj)) for obj in objectives}
        print(label, json.dumps(results["gen"][label]), flush=True)
    for tk in (20, 40, 100, 200):
        n_t = args.n_time if tk <= 100 else max(1, args.n_time // 4)
        insts = _instances(n_t, tk, DEFAULT, offset=200_000)
        _, t = _policy(insts, objectives[0], None, ck(objectives[0]))
        results["time"][tk] = {"instances": len(insts), "time_s": t,
                               "tasks": float(np.mean([i.n_tasks for i in insts]))}
        print(tk, results["time"][tk], flush=True)
    results["reencode"] = {}
    if args.n_reencode:
        insts = main_set[: args.n_reencode]
        for obj in objectives:
            f = _values("fcfs", insts, obj)[0]
            results["reencode"][obj] = {}
            for k in (1, 2, 4, 8):
                v, t = _policy(insts, obj, None, ck(obj), reencode=k)
                results["reencode"][obj][k] = {"change_pct": _change(v, f), "time_s": t}
            print("reencode", obj, results["reencode"][obj], flush=True)
    results["teachers"] = {}
    if args.n_teachers:
        from matap.learned.train import TEACHERS, teacher_plan

        insts = _instances(args.n_teachers, 40, DEFAULT, offset=300_000)
        for obj in objectives:
            f = _values("fcfs", insts, obj)[0]
            results["teachers"][obj] = {}
            for tch in TEACHERS:
                t0 = time.perf_counter()
                v = np.array([teacher_plan(i, obj, tch, args.teacher_time)[1] for i in insts])
                results["teachers"][obj][tch] = {"change_pct": _change(v, f),
                                                 "time_s": time.perf_counter() - t0}
            print("teachers", obj, results["teachers"][obj], flush=True)
    if args.n_sample:
        results["sample"] = _sample_section(args.n_sample, args.sample_k, objectives,
                                            args.checkpoint_dir)
    results["load_end"] = os.getloadavg()[0]
    write_report(results, Path(args.out), objectives)
    Path(args.out).with_suffix(".json").write_text(json.dumps(results, indent=1))
    return 0


def _sample_section(n: int, k: int, objectives: list[str], ck_dir: str | None) -> dict:
    """policy (greedy) and policy-sample (best of greedy + k samples) on the first n main
    instances."""
    insts = _instances(n, 40, DEFAULT)
    out = {"n": n, "k": k}
    for obj in objectives:
        ck = None if ck_dir is None else str(Path(ck_dir) / f"{obj}.pt")
        f = _values("fcfs", insts, obj)[0]
        g, tg = _policy(insts, obj, None, ck)
        s, ts = _policy(insts, obj, k, ck)
        out[obj] = {"policy": {"change_pct": _change(g, f), "time_s": tg},
                    "policy-sample": {"change_pct": _change(s, f), "time_s": ts}}
        print("sample", obj, out[obj], flush=True)
    return out


def _reading(res: dict, objectives: list[str]) -> list[str]:
    """A short computed reading of the tables (no hand-written numbers)."""
    L = ["## Reading", ""]
    for obj in objectives:
        r = res["main"][obj]
        p = r["policy"]["change_pct"]
        txt = (f"* {obj}: policy {p:+.2f}% against greedy {r['greedy']['change_pct']:+.2f}% "
               f"({p - r['greedy']['change_pct']:+.2f} points)")
        if "ls" in r:
            txt += (f" and ls {r['ls']['change_pct']:+.2f}% ({p - r['ls']['change_pct']:+.2f} "
                    f"points; ls took {r['ls']['time_s']:.0f} s, the policy "
                    f"{r['policy']['time_s']:.0f} s)")
        L.append(txt + ".")
    t = {int(k): v for k, v in res["time"].items()}
    ks = sorted(t)
    for a, b in zip(ks, ks[1:], strict=False):
        ta, tb = t[a]["time_s"] / t[a]["instances"], t[b]["time_s"] / t[b]["instances"]
        if ta > 0 and tb > 0:
            e = np.log(tb / ta) / np.log(t[b]["tasks"] / t[a]["tasks"])
            L.append(f"* time per instance from {a} to {b} tickets grows like tasks^{e:.1f}.")
    L += ["* The paper's rules are weak on this generator (they schedule tickets one by one), so "
          "the margins over the best rule are far larger than the paper's; the informative "
          "comparison is with `greedy` and with the teacher `ls`. See "
          "`learned/checkpoints/MODEL_CARD.md` for the training budget and what limits it.", ""]
    return L


def write_report(res: dict, path: Path, objectives: list[str]) -> None:
    L = ["# Learned policy vs dispatching rules", "",
         f"Produced by `{res.get('command', 'python bench/eval_policy.py')}` (see its docstring "
         "for the protocol). Mean "
         "change of the objective against FCFS over fresh instances (seeds 5,000,000+, never "
         "used in training); negative is better. `greedy` (earliest completion) and `ls` "
         "(local search, the training teacher) are stronger constructive/improvement baselines "
         "than the paper's rules and are listed for honesty. Times: total wall time of each "
         f"method on the set, {res['threads']} torch thread(s), "
         f"{res.get('machine', res['host'] + ', a 2-core CPU')}, shared "
         f"with other jobs (1-minute load average {res['load_start']:.1f} at the start, "
         f"{res.get('load_end', float('nan')):.1f} at the end).", ""]
    L += [f"## Training distribution: 40 tickets, 8/8/3/2 agents, {res['n']} instances", ""]
    L += ["| objective | method | change vs FCFS | total time (s) |", "| --- | --- | ---: | ---: |"]
    for obj in objectives:
        for m, r in res["main"][obj].items():
            L.append(f"| {obj} | {m} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
    L.append("")
    L += ["Targets (issue 7): the greedy policy beats the best rule (fcfs/spt/lpt) by at least 3 "
          "points on C_sum and 2 points on C_max (the paper's margins: 13 and 7 points); greedy "
          "inference on 64 instances in at most 60 s.", ""]
    L += ["| objective | best rule | policy | margin (points) | target | paper margin |",
          "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for obj in objectives:
        r = res["main"][obj]
        best = min(("fcfs", "spt", "lpt"), key=lambda m: r[m]["change_pct"])
        margin = r[best]["change_pct"] - r["policy"]["change_pct"]
        tgt = 3 if obj == "csum" else 2
        pm = PAPER[obj]["rule"] - PAPER[obj]["policy"]
        ok = "met" if margin >= tgt else "NOT met"
        L.append(f"| {obj} | {best} {r[best]['change_pct']:+.2f}% | "
                 f"{r['policy']['change_pct']:+.2f}% | {margin:.2f} | >= {tgt} ({ok}) | {pm:.2f} |")
    L.append("")
    L += [f"## Generalisation without retraining ({res['n_gen']} instances each)", "",
          "| set | objective | fcfs | spt | lpt | greedy | policy | policy time (s) |",
          "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for label, per in res["gen"].items():
        for obj in objectives:
            r = per[obj]
            L.append(f"| {label} | {obj} | " + " | ".join(
                f"{r[m]['change_pct']:+.2f}%" for m in ("fcfs", "spt", "lpt", "greedy", "policy"))
                + f" | {r['policy']['time_s']:.1f} |")
    L.append("")
    L += ["## Inference time against instance size (greedy decoding, batched)", "",
          "| tickets | mean tasks | instances | total (s) | per instance (s) |",
          "| ---: | ---: | ---: | ---: | ---: |"]
    for tk, r in res["time"].items():
        L.append(f"| {tk} | {r['tasks']:.0f} | {r['instances']} | {r['time_s']:.1f} | "
                 f"{r['time_s'] / r['instances']:.2f} |")
    L.append("")
    L += _reading(res, objectives)
    if res.get("reencode"):
        L += ["## Re-encoding interval (backbone every k construction steps; the decoder always "
              "sees the current features)", "",
              "| objective | k | policy change vs FCFS | total time (s) |",
              "| --- | ---: | ---: | ---: |"]
        for obj, per in res["reencode"].items():
            for k, r in per.items():
                L.append(f"| {obj} | {k} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
        L.append("")
    if res.get("sample"):
        sm = res["sample"]
        L += [f"## Sampling (first {sm['n']} instances of the main set; policy-sample = best of "
              f"the greedy plan and {sm['k']} sampled ones)", "",
              "Sampling temperature: `matap.learned.inference.DEFAULT_TEMPERATURE`; the value "
              "0.3 was chosen among 1.0 / 0.3 / 0.1 on the first 8 of these instances, so these "
              "figures are slightly optimistic. At temperature 1 no sample beat the greedy plan "
              "on C_sum.", "",
              "| objective | method | change vs FCFS | total time (s) |",
              "| --- | --- | ---: | ---: |"]
        for obj in objectives:
            for m, r in sm[obj].items():
                L.append(f"| {obj} | {m} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
        L.append("")
    if res.get("teachers"):
        L += ["## Teachers (what a better teacher adds before any training)", "",
              "| objective | teacher | change vs FCFS | time (s, all instances) |",
              "| --- | --- | ---: | ---: |"]
        for obj, per in res["teachers"].items():
            for tch, r in per.items():
                L.append(f"| {obj} | {tch} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
        L.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
