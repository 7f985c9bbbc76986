"""Evaluate the learned policy against every constructive baseline; writes ``reports/policy.md``.

Measures, on fresh data-center instances of the default (calibrated, ``paper``) generator
profile, seeds ``EVAL_SEED0 + i`` (never used in training: training uses 1,000,000+,
self-improvement 2,000,000+, validation 900,000+):

1. the training distribution (40 tickets, DR/HW/WR/WS = 8/8/3/2, ``--n`` instances): mean
   change of the objective against FCFS (the default, gap-insertion reading) for every
   constructive method (all readings of fcfs/spt/lpt and ``greedy``) and the policy (greedy
   decoding), C_sum and C_max, total wall time of each (the policy batched). Target 1: the
   policy beats the best of them by at least 2 points;
2. ``policy-sample`` against ``ls`` with 2 s per instance on the first ``--n-ls`` instances
   (target 2: no worse on average, in less total time);
3. the ``gaps`` preset's small instances (2-6 tickets, 2/2/1/1 agents): mean gap of the
   policy and of the best constructive method to the CP-SAT optimum (proven instances only;
   target 3: at most 5 %);
4. the other rows of Table 1 without retraining (other sizes and agent counts,
   ``--n-gen`` instances each): the policy against the best constructive method;
5. the teachers of ``matap train`` on ``--n-teachers`` instances (what each adds before any
   training).

``--compare DIR`` instead compares the policy of ``DIR/<objective>.pt`` with the shipped one on
the main set (paired: mean change against FCFS of each, the mean paired difference and its
standard error; and the paired margin of each over the objective's ``-nd`` rule, ``lpt-nd``
for C_max and ``spt-nd`` for C_sum, the best constructive method at 40 tickets) and, unless
``--no-gaps``, the mean gaps of both to the CP-SAT optimum on the ``gaps`` preset
(``--cpsat-time``); the shipping rule of ``learned/checkpoints/MODEL_CARD.md``. ``--offset K``
moves the main set to seeds ``EVAL_SEED0 + K + i``: another fresh set (``K`` of 500,000 and
more is used by nothing else), to confirm on instances a choice was not made on; ``--tickets
T`` and ``--agents DR=..,HW=..,WR=..,WS=..`` move it to another row of Table 1 (40 tickets on
8/8/3/2 by default), to check that a candidate chosen at paper size keeps the other rows;
``--small-gaps N`` adds both gaps on N fresh instances of each of 2-6 tickets on 2/2/1/1
(seeds 3,300,000 + 100 x tickets + i), to check a choice made on the preset's 20 instances.

Usage: ``python -m matap.bench.studies.eval_policy [--n 64] [--n-ls 16] [--n-gen 16]
[--checkpoint-dir D]``; ``--report-from reports/policy.json`` rewrites the report from stored
results without measuring anything.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from matap.bench.header import cores, cpu_model, report_header, study_command

ROOT = Path(__file__).resolve().parents[2]
REPORT = ROOT / "reports" / "policy.md"
EVAL_SEED0 = 5_000_000
DEFAULT = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
CONSTRUCTIVE = ("fcfs", "spt", "lpt", "fcfs-nd", "spt-nd", "lpt-nd", "fcfs-append",
                "spt-append", "lpt-append", "greedy")
GEN = (("20 tickets", 20, DEFAULT), ("100 tickets", 100, DEFAULT),
       ("agents 4/4/2/1", 40, {"DR": 4, "HW": 4, "WR": 2, "WS": 1}),
       ("agents 6/6/2/2", 40, {"DR": 6, "HW": 6, "WR": 2, "WS": 2}),
       ("agents 10/10/3/2", 40, {"DR": 10, "HW": 10, "WR": 3, "WS": 2}))


def _instances(n: int, tickets: int, agents: dict, offset: int = 0):
    from matap.datacenter import generate

    return [generate(tickets, agents=dict(agents), seed=EVAL_SEED0 + offset + i) for i in range(n)]


def _values(method: str, insts, objective: str, **kw) -> tuple[np.ndarray, float]:
    from matap import methods as registry

    t0 = time.perf_counter()
    v = np.array([registry.solve(method, i, objective, **kw).value for i in insts])
    return v, time.perf_counter() - t0


#: the decoding of every policy run of the study (``--decoding``; ``nondelay``: the shipped
#: ``policy``; ``plain``: ``policy-paper``)
DECODING = {"nondelay": False}


def _policy(insts, objective: str, samples: int | None, checkpoint=None) -> tuple[np.ndarray, float]:
    from matap.learned.inference import solve_many

    t0 = time.perf_counter()
    res = solve_many(insts, objective, samples=samples, checkpoint=checkpoint,
                     nondelay=DECODING["nondelay"])
    return np.array([r.value for r in res]), time.perf_counter() - t0


def _change(v: np.ndarray, f: np.ndarray) -> float:
    return float(100 * np.mean(v / f - 1))


def evaluate_set(insts, objective: str, checkpoint=None, methods=CONSTRUCTIVE) -> dict:
    """Mean change vs FCFS (%) and total time (s) of every method and the policy on one set,
    and which constructive method is best."""
    out: dict[str, dict] = {}
    vals = {}
    for m in methods:
        vals[m], t = _values(m, insts, objective)
        out[m] = {"time_s": t}
    vals["policy"], t = _policy(insts, objective, None, checkpoint)
    out["policy"] = {"time_s": t}
    f = vals["fcfs"]
    for m, v in vals.items():
        out[m]["change_pct"] = _change(v, f)
    best = min(methods, key=lambda m: out[m]["change_pct"])
    return {"methods": out, "best": best,
            "margin": out[best]["change_pct"] - out["policy"]["change_pct"]}


def gaps_section(objectives: list[str], checkpoint_dir: str | None, cpsat_time: float) -> dict:
    """Policy and best constructive method against the CP-SAT optimum on the ``gaps`` preset."""
    insts = _gaps_instances()
    out = {"n": len(insts)}
    for obj in objectives:
        ck = _ck(checkpoint_dir, obj)
        opt = _optima(insts, obj, cpsat_time)
        pol, _ = _policy(insts, obj, None, ck)
        cons = {m: _values(m, insts, obj)[0] for m in CONSTRUCTIVE}
        best_each = np.min(np.stack(list(cons.values())), axis=0)
        by_method = {m: float(np.mean(_gaps(v, opt))) for m, v in cons.items()}
        best_m = min(by_method, key=by_method.get)
        out[obj] = {"proven": len(opt), "policy": float(np.mean(_gaps(pol, opt))),
                    "best_method": best_m, "best_method_gap": by_method[best_m],
                    "best_per_instance": float(np.mean(_gaps(best_each, opt))),
                    "policy_worst": float(max(_gaps(pol, opt)))}
        print("gaps", obj, out[obj], flush=True)
    return out


def _ck(checkpoint_dir: str | None, obj: str):
    """The checkpoint of ``obj`` in ``checkpoint_dir``: with non-delay decoding
    ``<obj>-nd.pt`` where the folder has one (as ``matap train --recipe ... --ship`` writes it),
    else ``<obj>.pt``."""
    if checkpoint_dir is None:
        return None
    nd = Path(checkpoint_dir) / f"{obj}-nd.pt"
    return str(nd if DECODING["nondelay"] and nd.is_file() else Path(checkpoint_dir) / f"{obj}.pt")


#: the ``-nd`` rule of each objective, the best constructive method at paper size
ND_RULE = {"cmax": "lpt-nd", "csum": "spt-nd"}


#: seeds of ``--small-gaps``: ``SMALL_SEED0 + 100 * tickets + i`` (used by nothing else)
SMALL_SEED0 = 3_300_000
SMALL_AGENTS = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}
SMALL_TICKETS = (2, 3, 4, 5, 6)  # the sizes of ``small_instances``, in their order


def small_instances(n: int) -> list:
    """``n`` fresh instances of each of 2-6 tickets on 2/2/1/1 agents (the ``gaps`` preset's
    shapes, other seeds: ``SMALL_SEED0 + 100 * tickets + i``)."""
    from matap.datacenter import generate

    return [generate(t, agents=dict(SMALL_AGENTS), seed=SMALL_SEED0 + 100 * t + i)
            for t in SMALL_TICKETS for i in range(n)]


def compare(dir_: str, n: int, objectives: list[str], cpsat_time: float | None = None,
            offset: int = 0, tickets: int = 40, agents: dict | None = None,
            small: int = 0, small_time: float = 20.0) -> dict:
    """The policy of ``dir_`` against the shipped one, paired, on the main set (seeds
    ``EVAL_SEED0 + offset + i``; ``tickets`` tickets on ``agents``, default 40 on 8/8/3/2),
    each with its paired margin over the objective's ``-nd`` rule; with ``cpsat_time``, also
    both policies' mean gaps to the CP-SAT optimum on the ``gaps`` preset (the instances CP-SAT
    proves within that limit) and, with ``small`` > 0, on :func:`small_instances` (``small``
    per size, CP-SAT ``small_time`` seconds each; fresh small instances, so that a choice made
    on the preset's 20 can be checked)."""
    from matap.bench.studies.table1_compare import _mean_se

    agents = dict(DEFAULT if agents is None else agents)
    insts = _instances(n, tickets, agents, offset=offset)
    out = {}
    for obj in objectives:
        f = _values("fcfs", insts, obj)[0]
        r = _values(ND_RULE[obj], insts, obj)[0]
        a, _ = _policy(insts, obj, None, None)
        b, _ = _policy(insts, obj, None, _ck(dir_, obj))
        diff, se = _mean_se(100 * (b / f - a / f))
        m_a, se_a = _mean_se(100 * (r / f - a / f))
        m_b, se_b = _mean_se(100 * (r / f - b / f))
        out[obj] = {"shipped": _change(a, f), "candidate": _change(b, f),
                    "diff": diff, "se": se, "n": n, "offset": offset,
                    "tickets": tickets, "agents": agents,
                    "rule": ND_RULE[obj], "rule_change": _change(r, f),
                    "margin_shipped": m_a, "margin_shipped_se": se_a,
                    "margin_candidate": m_b, "margin_candidate_se": se_b}
        print(obj, json.dumps(out[obj]), flush=True)
    sets = ([("gaps", _gaps_instances(), cpsat_time)] if cpsat_time else []) + (
        [("small_gaps", small_instances(small), small_time)] if small > 0 else [])
    for name, insts_s, limit in sets:
        for obj in objectives:
            opt = _optima(insts_s, obj, limit)
            row = {"proven": len(opt), "n": len(insts_s)}
            for who, ck in (("shipped", None), ("candidate", _ck(dir_, obj))):
                v, _ = _policy(insts_s, obj, None, ck)
                row[who] = float(np.mean(_gaps(v, opt)))
                row[f"{who}_worst"] = float(max(_gaps(v, opt), default=0.0))
            out[obj][name] = row
            print(name.replace("_", "-"), obj, json.dumps(row), flush=True)
    return out


def _optima(insts, objective: str, cpsat_time: float) -> dict[int, float]:
    """{index: optimum} of the instances CP-SAT proves within ``cpsat_time`` seconds."""
    from matap import methods as registry

    opt = {}
    for k, inst in enumerate(insts):
        r = registry.solve("cpsat", inst, objective, time_limit=cpsat_time)
        if str(r.status) == "optimal":
            opt[k] = r.value
    return opt


def _gaps(values, opt: dict[int, float]) -> list[float]:
    """100 (value - optimum) / optimum of each proven instance."""
    return [100 * (values[k] - o) / o for k, o in opt.items()]


def _gaps_instances() -> list:
    """The instances of the ``gaps`` preset (2-6 tickets, 2/2/1/1 agents), cached under out/."""
    from matap.bench.presets import gaps
    from matap.instance import Instance

    insts = []
    cache = ROOT / "out" / "instances"
    for part in gaps().parts:
        insts += [Instance.load(p) for p in part.instances.generate(cache)]
    return insts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--n-ls", type=int, default=16)
    ap.add_argument("--ls-time", type=float, default=2.0)
    ap.add_argument("--sample-k", type=int, default=16)
    ap.add_argument("--n-gen", type=int, default=16)
    ap.add_argument("--n-teachers", type=int, default=8)
    ap.add_argument("--teacher-time", type=float, default=0.3)
    ap.add_argument("--cpsat-time", type=float, default=30.0)
    ap.add_argument("--no-gaps", action="store_true")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads (1 by default: on the shared 2-core CPU, 2 threads under "
                         "load oversubscribe and run many times slower)")
    ap.add_argument("--objectives", default="csum,cmax")
    ap.add_argument("--checkpoint-dir", default=None,
                    help="folder with csum.pt / cmax.pt (with --decoding nondelay csum-nd.pt / "
                         "cmax-nd.pt where present)")
    ap.add_argument("--compare", default=None,
                    help="only compare DIR/<objective>.pt (with --decoding nondelay "
                         "<objective>-nd.pt where present) with the shipped checkpoints")
    ap.add_argument("--offset", type=int, default=0,
                    help="with --compare: the main set's seeds start at 5,000,000 + OFFSET")
    ap.add_argument("--small-gaps", type=int, default=0, metavar="N",
                    help="with --compare: also both policies' mean gaps to the CP-SAT optimum on "
                         "N fresh instances of each of 2-6 tickets on 2/2/1/1 agents (seeds "
                         "3,300,000 + 100 x tickets + i; --cpsat-time each)")
    ap.add_argument("--tickets", type=int, default=None,
                    help="with --compare: tickets per instance of the main set (default 40)")
    ap.add_argument("--agents", default=None, metavar="DR=8,HW=8,WR=3,WS=2",
                    help="with --compare: the main set's agents (default 8/8/3/2)")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--out", default=str(REPORT))
    ap.add_argument("--decoding", choices=("plain", "nondelay"), default="plain",
                    help="plain (default): the paper's action space (policy-paper); nondelay: "
                         "the shipped policy / policy-sample, e.g. with --out "
                         "reports/policy-nd.md")
    ap.add_argument("--report-from", default=None, metavar="JSON",
                    help="only rewrite the report from the results of an earlier run")
    args = ap.parse_args(argv)
    if args.report_from:
        res = json.loads(Path(args.report_from).read_text())
        write_report(res, Path(args.out), [o for o in args.objectives.split(",")
                                           if o in res["main"]])
        return 0
    import torch

    torch.set_num_threads(args.threads)
    DECODING["nondelay"] = args.decoding == "nondelay"
    objectives = args.objectives.split(",")
    for flag, val in (("--offset", args.offset), ("--tickets", args.tickets),
                      ("--agents", args.agents), ("--small-gaps", args.small_gaps)):
        if val and not args.compare:
            print(f"{flag}: only with --compare", file=sys.stderr)
            return 2
    if args.compare:
        from matap.commands._dcflags import parse_agents
        from matap.errors import MatapInputError

        try:
            agents = parse_agents(args.agents)
        except MatapInputError as e:
            print(e, file=sys.stderr)
            return 2
        if args.tickets is not None and args.tickets < 1:
            print(f"--tickets: must be >= 1, got {args.tickets}", file=sys.stderr)
            return 2
        if args.small_gaps < 0:
            print(f"--small-gaps: must be >= 0, got {args.small_gaps}", file=sys.stderr)
            return 2
        res = compare(args.compare, args.n, objectives,
                      None if args.no_gaps else args.cpsat_time, args.offset,
                      args.tickets or 40, agents, args.small_gaps, args.cpsat_time)
        if args.out != str(REPORT):  # the comparison goes to stdout; JSON only where asked
            Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
        return 0
    if args.quick:
        args.n, args.n_ls, args.n_gen, args.n_teachers, args.ls_time = 4, 2, 1, 1, 0.2
        args.sample_k, args.no_gaps = 2, True
    results: dict = {"main": {}, "ls": {}, "gen": {}, "threads": args.threads, "n": args.n,
                     "n_gen": args.n_gen, "n_ls": args.n_ls, "ls_time": args.ls_time,
                     "sample_k": args.sample_k, "load_start": os.getloadavg()[0],
                     "decoding": args.decoding,
                     "command": study_command("matap.bench.studies.eval_policy", argv),
                     "machine": f"{cores()} cores ({cpu_model()})"}
    main_set = _instances(args.n, 40, DEFAULT)
    for obj in objectives:
        _policy(main_set[:1], obj, None, _ck(args.checkpoint_dir, obj))  # model load, untimed
        results["main"][obj] = evaluate_set(main_set, obj, _ck(args.checkpoint_dir, obj))
        print(obj, json.dumps(results["main"][obj]), flush=True)
    for obj in objectives:
        insts = main_set[: args.n_ls]
        f = _values("fcfs", insts, obj)[0]
        ls, t_ls = _values("ls", insts, obj, time_limit=args.ls_time)
        ps, t_ps = _policy(insts, obj, args.sample_k, _ck(args.checkpoint_dir, obj))
        results["ls"][obj] = {"ls": {"change_pct": _change(ls, f), "time_s": t_ls},
                              "policy-sample": {"change_pct": _change(ps, f), "time_s": t_ps}}
        print("ls", obj, results["ls"][obj], flush=True)
    if not args.no_gaps:
        results["gaps"] = gaps_section(objectives, args.checkpoint_dir, args.cpsat_time)
    for label, tk, ag in GEN:
        insts = _instances(args.n_gen, tk, ag, offset=100_000)
        results["gen"][label] = {obj: evaluate_set(insts, obj, _ck(args.checkpoint_dir, obj))
                                 for obj in objectives}
        print(label, {o: (r["best"], r["margin"]) for o, r in results["gen"][label].items()},
              flush=True)
    results["teachers"] = {}
    if args.n_teachers:
        from matap.learned.train import POLICY_TEACHERS, TEACHERS, teacher_plan

        insts = _instances(args.n_teachers, 40, DEFAULT, offset=300_000)
        for obj in objectives:
            f = _values("fcfs", insts, obj)[0]
            results["teachers"][obj] = {}
            for tch in TEACHERS:
                if tch in POLICY_TEACHERS:  # need a policy (train.sample_teacher, ...)
                    continue
                t0 = time.perf_counter()
                v = np.array([teacher_plan(i, obj, tch, args.teacher_time)[1] for i in insts])
                results["teachers"][obj][tch] = {"change_pct": _change(v, f),
                                                 "time_s": time.perf_counter() - t0}
            print("teachers", obj, results["teachers"][obj], flush=True)
    results["load_end"] = os.getloadavg()[0]
    write_report(results, Path(args.out), objectives)
    Path(args.out).with_suffix(".json").write_text(json.dumps(results, indent=1))
    return 0


def _met(ok: bool) -> str:
    return "**met**" if ok else "**NOT met**"


def write_report(res: dict, path: Path, objectives: list[str]) -> None:
    command = res.get("command", "python -m matap.bench.studies.eval_policy")
    L = report_header("Learned policy vs every constructive baseline", command, note=(
         "Protocol: the docstring of `matap.bench.studies.eval_policy`. Mean change of the "
         "objective against FCFS (gap-insertion reading) over "
         "fresh instances of the default generator profile (seeds 5,000,000+, never used in "
         "training); negative is better. Times: total wall time of each method on the set, "
         f"{res['threads']} torch thread(s), {res['machine']}, shared with other jobs (1-minute "
         f"load average {res['load_start']:.1f} at the start, {res['load_end']:.1f} at the end), "
         "so times are pessimistic."
         + (" **Decoding: non-delay**, the methods `policy` / `policy-sample` (the shipped "
            "`-nd` weights, each task chosen among the valid tasks that can start earliest; "
            "named `policy-nd` / `policy-nd-sample` before session 9)."
            if res.get("decoding") == "nondelay" else
            " **Decoding: the paper's action space** (every valid task), the methods "
            "`policy-paper` / `policy-paper-sample` (named `policy` / `policy-sample` before "
            "session 9; the shipped `policy` is the non-delay decoding, "
            "`reports/policy-nd.md`): every `policy` and `policy-sample` figure below is "
            "that decoding.")))
    L += [f"## Training distribution: 40 tickets, 8/8/3/2 agents, {res['n']} instances", "",
          "| objective | method | change vs FCFS | total time (s) |", "| --- | --- | ---: | ---: |"]
    for obj in objectives:
        for m, r in res["main"][obj]["methods"].items():
            L.append(f"| {obj} | {m} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
    L += ["", "## Targets", "",
          "| target | objective | measured | verdict |", "| --- | --- | --- | --- |"]
    for obj in objectives:
        r = res["main"][obj]
        best = r["best"]
        L.append(f"| 1. policy beats the best constructive method by >= 2 points (40 tickets) | "
                 f"{obj} | best `{best}` {r['methods'][best]['change_pct']:+.2f}%, policy "
                 f"{r['methods']['policy']['change_pct']:+.2f}%: margin {r['margin']:+.2f} | "
                 f"{_met(r['margin'] >= 2)} |")
    for obj in objectives:
        rows = [(label, per[obj]) for label, per in res["gen"].items()]
        won = sum(r["margin"] > 0 for _, r in rows)
        worst = min(rows, key=lambda x: x[1]["margin"]) if rows else None
        if worst:
            L.append(f"| 1. policy beats the best constructive method in every other Table 1 "
                     f"row | {obj} | {won} of {len(rows)} rows; worst {worst[0]}: margin "
                     f"{worst[1]['margin']:+.2f} | {_met(won == len(rows))} |")
    for obj in objectives:
        r = res["ls"].get(obj)
        if r:
            ps, ls = r["policy-sample"], r["ls"]
            ok = ps["change_pct"] <= ls["change_pct"] and ps["time_s"] < ls["time_s"]
            L.append(f"| 2. policy-sample ({res['sample_k']} samples) no worse than ls "
                     f"({res['ls_time']:g} s) in less time, first {res['n_ls']} instances | {obj} | "
                     f"policy-sample {ps['change_pct']:+.2f}% in {ps['time_s']:.0f} s, ls "
                     f"{ls['change_pct']:+.2f}% in {ls['time_s']:.0f} s | {_met(ok)} |")
    g = res.get("gaps")
    if g:
        for obj in objectives:
            r = g[obj]
            L.append(f"| 3. mean gap of policy to the proven optimum <= 5 % (gaps preset) | {obj} "
                     f"| {r['policy']:.2f}% on {r['proven']} of {g['n']} proven (worst "
                     f"{r['policy_worst']:.1f}%); best method `{r['best_method']}` "
                     f"{r['best_method_gap']:.2f}% | {_met(r['policy'] <= 5)} |")
    L.append("")
    L += [f"## Other rows of Table 1, without retraining ({res['n_gen']} instances each)", "",
          "| set | objective | best constructive | its change | greedy | policy | margin | "
          "policy time (s) |", "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for label, per in res["gen"].items():
        for obj in objectives:
            r = per[obj]
            m = r["methods"]
            L.append(f"| {label} | {obj} | {r['best']} | {m[r['best']]['change_pct']:+.2f}% | "
                     f"{m['greedy']['change_pct']:+.2f}% | {m['policy']['change_pct']:+.2f}% | "
                     f"{r['margin']:+.2f} | {m['policy']['time_s']:.1f} |")
    L.append("")
    if res.get("ls"):
        L += [f"## policy-sample against ls (first {res['n_ls']} instances of the main set)", "",
              "| objective | method | change vs FCFS | total time (s) |",
              "| --- | --- | ---: | ---: |"]
        for obj, per in res["ls"].items():
            for m, r in per.items():
                L.append(f"| {obj} | {m} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
        L.append("")
    if g:
        L += [f"## Gaps to the CP-SAT optimum (gaps preset: 2-6 tickets, 2/2/1/1 agents, "
              f"{g['n']} instances)", "",
              "| objective | proven | policy | best method | its gap | best per instance |",
              "| --- | ---: | ---: | --- | ---: | ---: |"]
        for obj in objectives:
            r = g[obj]
            L.append(f"| {obj} | {r['proven']} | {r['policy']:.2f}% | {r['best_method']} | "
                     f"{r['best_method_gap']:.2f}% | {r['best_per_instance']:.2f}% |")
        L.append("")
    if res.get("teachers"):
        L += ["## Teachers (what a teacher gives before any training)", "",
              "| objective | teacher | change vs FCFS | time (s, all instances) |",
              "| --- | --- | ---: | ---: |"]
        for obj, per in res["teachers"].items():
            for tch, r in per.items():
                L.append(f"| {obj} | {tch} | {r['change_pct']:+.2f}% | {r['time_s']:.1f} |")
        L.append("")
    L += ["Time against instance size and through `matap bench`: `reports/policy-timing.md` "
          "(`python bench/studies/policy_timing.py`). Training: `learned/checkpoints/MODEL_CARD.md`.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(L) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
