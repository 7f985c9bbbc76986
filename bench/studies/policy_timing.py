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
3. ``--profile``: where the CPU time of one 200-ticket construction goes (cProfile, process
   CPU time as timer), per part (backbone passes, attention, features, env, decoder, cache).
4. ``--ab REV``: the learned package of git revision REV against the working tree's,
   interleaved: CPU seconds per instance and whether every plan is identical.
5. ``--quality N``: the re-encoding interval k (``--quality-k``, the first is the reference;
   with ``--decoding nondelay`` its growth with the tasks left, ``reencode_tasks`` R,
   ``--quality-r``) on N instances of each size of ``--quality-tickets`` (default 200), one
   instance at a time: paired objective difference (mean, standard error) and time.

Seeds 5,200,000+ (never used in training). Torch threads: 1 (``$MATAP_TORCH_THREADS``). On
the shared 2-core CPU the figures are pessimistic; the load average is reported.

``--decoding nondelay`` measures the shipped ``policy`` (its ``-nd`` checkpoints, the
non-delay mask, lazy backbone passes, the default ``reencode_tasks``) instead of
``policy-paper`` (the paper's action space, the default here).

Usage: ``python bench/studies/policy_timing.py [--n 64] [--n-single 8] [--n-large 2]
[--profile] [--ab REV] [--quality 8 --quality-k 2,4] [--decoding nondelay --quality-r 16,0
--quality-tickets 200,100,40 --out F]``.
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
#: the decoding of every policy run (``--decoding``; ``nondelay``: the shipped ``policy``, whose
#: checkpoints pick agents by the join rule, so its backbone passes are lazy; ``plain``:
#: ``policy-paper``)
DECODING = {"nondelay": False}


def _method() -> str:
    return "policy" if DECODING["nondelay"] else "policy-paper"


def _instances(n: int, tickets: int, offset: int = 0) -> dict:
    from matap.datacenter import generate

    return {f"t{tickets}-{SEED0 + offset + i}": generate(tickets, agents=dict(AGENTS),
                                                        seed=SEED0 + offset + i)
            for i in range(n)}


def bench_runner(insts: dict, objective: str, n_single: int) -> dict:
    """Wall time of the runner on all ``insts`` (batched policy jobs) and of ``n_single`` of
    them one job at a time."""
    from matap.bench.runner import Job, Runner, run_job

    jobs = [Job(name, _method(), objective) for name in insts]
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
    solve_many(insts, "cmax", nondelay=DECODING["nondelay"])
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"tickets": tickets, "n": n, "tasks": statistics.mean(i.n_tasks for i in insts),
            "per_instance_s": dt / n, "cpu_per_instance_s": cpu / n}


def reencode_quality(n: int, ks: list[int | None], tickets: int = 200,
                     param: str = "reencode") -> dict:
    """Greedy plans of ``n`` fresh instances of ``tickets`` tickets (seeds SEED0 + 20,000+ at
    200 tickets, SEED0 + 20,000 + 1,000 x tickets+ otherwise) for every value in ``ks`` of the
    decoding parameter ``param`` (``reencode``: the interval k, None the default;
    ``reencode_tasks``: its growth R with the tasks left,
    :func:`matap.learned.rollout.construct`), both objectives: per-instance objective values,
    CPU and wall seconds per instance (one instance at a time, as a re-plan runs), and the
    paired relative difference of each value against the first (mean and standard error, in
    %)."""
    from matap.learned.inference import solve_many

    off = 20_000 if tickets == 200 else 20_000 + 1000 * tickets  # 200: the earlier reports'
    insts = list(_instances(n, tickets, offset=off).values())
    out: dict = {"tickets": tickets, "n": n, "tasks": statistics.mean(i.n_tasks for i in insts),
                 "ks": [str(k) for k in ks], "param": param, "seed0": SEED0 + off,
                 "objectives": {}}
    for obj in ("csum", "cmax"):
        rows = {}
        for k in ks:
            t0, c0 = time.perf_counter(), time.process_time()
            vals = [solve_many([i], obj, nondelay=DECODING["nondelay"], **{param: k})[0].value
                    for i in insts]
            rows[str(k)] = {"values": vals, "wall_per_instance_s": (time.perf_counter() - t0) / n,
                            "cpu_per_instance_s": (time.process_time() - c0) / n}
            print(tickets, obj, param, k, rows[str(k)], flush=True)
        base = rows[str(ks[0])]["values"]
        for k in ks[1:]:
            d = [100.0 * (v / b - 1.0) for v, b in zip(rows[str(k)]["values"], base, strict=True)]
            rows[str(k)]["diff_mean_pct"] = statistics.mean(d)
            rows[str(k)]["diff_se_pct"] = (statistics.stdev(d) / len(d) ** 0.5) if len(d) > 1 else 0.0
        out["objectives"][obj] = rows
    return out


# (label, file suffix, function name): the parts of a construction the profile reports
PROFILE_PARTS = [
    ("construction (whole)", "learned/rollout.py", "construct"),
    ("backbone passes (encode: compaction, gathers, layers)", "learned/model.py", "encode"),
    ("  layers (attention + feed-forward)", "learned/model.py", "forward"),
    ("    attention blocks", "learned/model.py", "attend"),
    ("      of which scores (node-node, node-edge, edge-edge terms)", "learned/model.py",
     "scores"),
    ("    agent-task edge biases (per layer)", "learned/model.py", "edge_bias"),
    ("task-task cache (once per construction)", "learned/model.py", "tt_cache"),
    ("features (observe)", "learned/features.py", "observe"),
    ("env transition (step)", "learned/env.py", "step"),
    ("decoder: task logits", "learned/model.py", "task_logits"),
    ("decoder: agent logits", "learned/model.py", "agent_logits"),
    ("env: agent choice mask", "learned/env.py", "agent_choice_mask"),
]


def profile_breakdown(tickets: int = 200, objective: str = "cmax") -> dict:
    """cProfile (timer: process CPU time) of the greedy construction of one fresh instance
    (seed SEED0 + 30,000): cumulative CPU seconds of the parts in :data:`PROFILE_PARTS`, the
    number of backbone passes and of steps. cProfile's own overhead inflates the total."""
    import cProfile
    import pstats

    from matap.learned.inference import solve_many

    inst = next(iter(_instances(1, tickets, offset=30_000).values()))
    pr = cProfile.Profile(time.process_time)
    c0 = time.process_time()
    pr.enable()
    solve_many([inst], objective, nondelay=DECODING["nondelay"])
    pr.disable()
    total = time.process_time() - c0
    st = pstats.Stats(pr).stats  # (file, line, name) -> (cc, nc, tt, ct, callers)
    parts = []
    for label, suffix, name in PROFILE_PARTS:
        hits = [v for (f, _, fn), v in st.items() if fn == name and f.endswith(suffix)]
        parts.append({"part": label, "calls": sum(h[1] for h in hits),
                      "cpu_s": sum(h[3] for h in hits)})
    return {"tickets": tickets, "tasks": inst.n_tasks, "objective": objective,
            "cpu_s": total, "parts": parts}


def ab_compare(rev: str, reps: int, n200: int, n40: int) -> dict:
    """The learned package of git revision ``rev`` (exported to a temporary folder) against the
    working tree's, interleaved ``reps`` times, greedy ``cmax`` and ``csum``: CPU seconds per
    instance (the minimum over the repetitions: the least disturbed by other processes) on
    ``n200`` instances of 200 tickets (one at a time) and ``n40`` of 40 tickets (one batch),
    and whether every plan (each agent's task sequence) is identical."""
    import importlib
    import subprocess
    import sys

    from matap.learned.inference import solve_many

    tmp = Path(tempfile.mkdtemp(prefix="policy_ab_"))
    pkg = tmp / "learned_rev"
    pkg.mkdir()
    files = subprocess.run(["git", "-C", str(ROOT), "ls-tree", "--name-only", rev, "learned/"],
                           capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if f.endswith(".py"):
            src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{f}"],
                                 capture_output=True, text=True, check=True).stdout
            (pkg / Path(f).name).write_text(src)
    (pkg / "checkpoints").symlink_to(ROOT / "learned" / "checkpoints")
    sys.path.insert(0, str(tmp))
    old = importlib.import_module("learned_rev.inference")
    sets = {"200": list(_instances(n200, 200, offset=40_000).values()),
            "40": list(_instances(n40, 40, offset=40_000).values())}
    out: dict = {"rev": rev, "reps": reps, "sets": {}}
    for name, insts in sets.items():
        for obj in ("csum", "cmax"):
            cpu: dict = {"rev": [], "tree": []}
            plans: dict = {}
            for _ in range(reps):
                for who, fn in (("rev", old.solve_many), ("tree", solve_many)):
                    c0 = time.process_time()
                    kw = {"nondelay": True} if DECODING["nondelay"] else {}
                    if name == "200":
                        res = [fn([i], obj, **kw)[0] for i in insts]
                    else:
                        res = fn(insts, obj, **kw)
                    cpu[who].append((time.process_time() - c0) / len(insts))
                    plans[who] = [[[int(x) for x in q] for q in r.plan.sequences] for r in res]
            out["sets"][f"{name}/{obj}"] = {
                "n": len(insts), "tasks": statistics.mean(i.n_tasks for i in insts),
                "rev_cpu_s": min(cpu["rev"]), "tree_cpu_s": min(cpu["tree"]),
                "identical": plans["rev"] == plans["tree"]}
            print("ab", name, obj, out["sets"][f"{name}/{obj}"], flush=True)
    sys.path.remove(str(tmp))
    return out


def main(argv: list[str] | None = None) -> int:
    from matap.bench.header import command_line, load_average, machine_line

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--n-single", type=int, default=8)
    ap.add_argument("--n-large", type=int, default=2)
    ap.add_argument("--quality", type=int, default=8,
                    help="instances of 200 tickets for the re-encoding study (0: none)")
    ap.add_argument("--quality-k", default="2,4",
                    help="re-encoding intervals compared there (the first is the reference)")
    ap.add_argument("--quality-r", default="16,0",
                    help="--decoding nondelay: the reencode_tasks values compared (0: off; the "
                         "first is the reference)")
    ap.add_argument("--quality-tickets", default="200",
                    help="the sizes of the re-encoding study (comma-separated)")
    ap.add_argument("--profile", action="store_true",
                    help="profile one 200-ticket construction (CPU time per part)")
    ap.add_argument("--ab", default=None, metavar="REV",
                    help="compare the learned package of git revision REV with the working "
                         "tree (CPU time, identical plans)")
    ap.add_argument("--ab-reps", type=int, default=3)
    ap.add_argument("--decoding", choices=("plain", "nondelay"), default="plain",
                    help="plain: `policy-paper` (default); nondelay: the shipped `policy` and "
                         "its checkpoints")
    ap.add_argument("--out", default=str(REPORT))
    ap.add_argument("--report-from", metavar="JSON", default=None,
                    help="rewrite the report from a stored run (its .json) without measuring")
    args = ap.parse_args(argv)
    if args.report_from:
        write_report(json.loads(Path(args.report_from).read_text()), Path(args.out))
        return 0
    import torch

    torch.set_num_threads(1)
    DECODING["nondelay"] = args.decoding == "nondelay"
    from matap.datacenter import generate
    from matap.learned.inference import solve_many

    res: dict = {"command": command_line(None if argv is None else
                                         ["python", "bench/studies/policy_timing.py", *argv]),
                 "load_start": load_average(), "bench": {}, "scaling": [],
                 "method": _method(), "names": 2}
    for obj in ("csum", "cmax"):
        # model load outside the timed part
        solve_many([generate(3, seed=1)], obj, nondelay=DECODING["nondelay"])
    insts = _instances(args.n, 40)
    for obj in ("csum", "cmax"):
        res["bench"][obj] = bench_runner(insts, obj, args.n_single)
        print(obj, res["bench"][obj], flush=True)
    for tk in (100, 200):
        res["scaling"].append(scaling(tk, args.n_large))
        print(res["scaling"][-1], flush=True)
    if args.profile:
        res["profile"] = profile_breakdown()
        print(res["profile"], flush=True)
    if args.ab:
        res["ab"] = ab_compare(args.ab, args.ab_reps, 2, 8)
    if args.quality:
        param, vals = (("reencode_tasks", args.quality_r) if DECODING["nondelay"]
                       else ("reencode", args.quality_k))
        res["quality"] = [reencode_quality(args.quality, [int(k) for k in vals.split(",")],
                                           int(tk), param)
                          for tk in args.quality_tickets.split(",")]
    res["load_end"] = load_average()
    res["machine"] = machine_line()
    Path(args.out).with_suffix(".json").write_text(json.dumps(res, indent=1))
    write_report(res, Path(args.out))
    return 0


def write_report(res: dict, path: Path) -> None:
    from matap.bench.header import report_header

    def load(x):
        return "n/a" if not x else f"{x[0]:.1f}"

    method = res.get("method", "policy")
    if "names" not in res:  # a run from before session 9, when policy-paper was policy
        method = {"policy": "policy-paper", "policy-nd": "policy"}.get(method, method)
    L = [*report_header(f"Learned policy (`{method}`): time through `matap bench` and scaling",
                        res["command"],
                        machine=res["machine"],
                        note=f"Protocol: the module's docstring. 1 torch thread; 1-minute load "
                             f"average {load(res['load_start'])} at the start, "
                             f"{load(res['load_end'])} at the end (the machine line below is "
                             f"the end's)."),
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
          "plans.", "", f"## Scaling (`{method}`: greedy decoding, batched)", "",
          "| tickets | mean tasks | instances | wall s per instance | CPU s per instance | "
          "target |", "| ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in res["scaling"]:
        tgt = ("<= 2 s: " + ("met" if r["cpu_per_instance_s"] <= 2 else "NOT met") + " (CPU)"
               if r["tickets"] == 200 else "")
        L.append(f"| {r['tickets']} | {r['tasks']:.0f} | {r['n']} | {r['per_instance_s']:.2f} | "
                 f"{r['cpu_per_instance_s']:.2f} | {tgt} |")
    if "profile" in res:
        pr = res["profile"]
        L += ["", f"## Where the time goes: one construction, {pr['tickets']} tickets "
              f"({pr['tasks']} tasks), greedy {pr['objective']}", "",
              f"cProfile with the process CPU time as timer (its overhead included): "
              f"{pr['cpu_s']:.2f} s CPU in all; cumulative CPU seconds per part (a part "
              "includes the indented parts below it).", "",
              "| part | calls | CPU (s) | share |", "| --- | ---: | ---: | ---: |"]
        for q in pr["parts"]:
            L.append(f"| {q['part']} | {q['calls']} | {q['cpu_s']:.2f} | "
                     f"{100 * q['cpu_s'] / pr['cpu_s']:.0f} % |")
    if "ab" in res:
        ab = res["ab"]
        L += ["", f"## Before / after: the learned package of `{ab['rev']}` against this tree", "",
              f"Interleaved, {ab['reps']} repetitions, the minimum CPU seconds per instance "
              "(the repetition least disturbed by the other processes); plans compared agent "
              "by agent, task by task (seeds 5,240,000+; 200 tickets one instance at a time, "
              "40 tickets as one batch).", "",
              "| tickets / objective | instances | mean tasks | before CPU s / instance | "
              "after | after / before | plans identical |",
              "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
        for key, r in ab["sets"].items():
            L.append(f"| {key} | {r['n']} | {r['tasks']:.0f} | {r['rev_cpu_s']:.2f} | "
                     f"{r['tree_cpu_s']:.2f} | {r['tree_cpu_s'] / r['rev_cpu_s']:.2f} | "
                     f"{'yes' if r['identical'] else 'NO'} |")
    quality = res.get("quality") or []
    for qu in [quality] if isinstance(quality, dict) else quality:  # (older runs: one dict)
        L += _quality_section(qu)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


def _quality_section(qu: dict) -> list[str]:
    """The report lines of one :func:`reencode_quality` result."""
    k0, param = qu["ks"][0], qu.get("param", "reencode")
    name = "k" if param == "reencode" else "R"
    seed0 = qu.get("seed0", SEED0 + 20_000)
    if param == "reencode":
        what = ("the backbone re-run every k steps (the shipped checkpoints were trained with "
                "k = 2)")
    else:
        what = ("after a pass with r tasks left the next one max(k, r // R) steps later "
                "(`reencode_tasks` R; R = 0: every k steps, the checkpoint's k = 2)")
    L = ["", f"## Re-encoding at {qu['tickets']} tickets: quality and time", "",
         f"{qu['n']} fresh instances (seeds {seed0:,}+, mean {qu['tasks']:.0f} tasks), greedy, "
         f"one at a time, {what}; paired relative difference of the objective against "
         f"{name} = {k0} (positive: worse), mean and standard error over the instances.", "",
         f"| objective | {name} | mean objective | vs {name} = {k0}: mean (%) | SE (%) | "
         "CPU s / instance | wall s / instance |",
         "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for obj, rows in qu["objectives"].items():
        for k, r in rows.items():
            diff = "- | -" if k == k0 else f"{r['diff_mean_pct']:+.2f} | {r['diff_se_pct']:.2f}"
            L.append(f"| {obj} | {k} | {statistics.mean(r['values']):.1f} | {diff} | "
                     f"{r['cpu_per_instance_s']:.2f} | {r['wall_per_instance_s']:.2f} |")
    return L


if __name__ == "__main__":
    raise SystemExit(main())
