"""How far the exact methods get on data-center instances: ``reports/exact-scaling.md``.

For 2 to 12 tickets (agents DR=2, HW=2, WR=1, WS=1; seeds 0, 1, 2 of :mod:`matap.datacenter`)
each exact method runs with a time limit (60 s by default); the report gives, per size, how many
instances each method proved optimal, the median time to prove, and the gap
100 (value - bound) / value where it did not.

Resumable: the rows are a :class:`~matap.bench.store.ResultStore` (``--csv``; each finished
run is committed at once, a torn row of a killed run is dropped and run again), and a restart
with the same arguments skips the rows already there; a row stored with another
``--time-limit`` is refused (one line), never reused; ``--redo`` drops the stored rows of the
requested sizes, seeds, methods and objectives and runs them again (after a change to a model),
keeping the others. One run per CSV at a time. A method that
proves no instance of two consecutive sizes (``--stop-after``) is not run on larger ones for
that objective; the report says so.
The report is rewritten after every row, so partial results are always complete as far as
they go.

Run (about an hour at most on 2 cores)::

    nohup python -m matap.bench.studies.exact_scaling > /tmp/exact-scaling.log 2>&1 &
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

from matap.bench.header import cpu_model, report_header, study_command

FIELDS = ["tickets", "seed", "n_tasks", "method", "objective", "status", "value", "bound",
          "gap_pct", "time_s", "time_limit", "workers"]
AGENTS = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def _parse_sizes(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def _key(r: dict[str, Any]) -> tuple[int, int, str, str]:
    return int(r["tickets"]), int(r["seed"]), str(r["method"]), str(r["objective"])


def gap_pct(value: float | None, bound: float | None) -> float | None:
    """100 (value - bound) / value, None without both."""
    if value is None or bound is None or value <= 0:
        return None
    return max(0.0, 100.0 * (value - bound) / value)


PROFILE = "spec"  # the generator profile of the report's instances (pinned: rows stay comparable)


def run_one(n: int, seed: int, method: str, objective: str, time_limit: float,
            workers: int | None, profile: str = PROFILE) -> dict[str, Any]:
    from matap import datacenter
    from matap import methods as registry

    inst = datacenter.generate(n, agents=dict(AGENTS), seed=seed,
                               params=datacenter.profile(profile))
    opts: dict[str, Any] = {}
    if workers and method == "cpsat":
        opts["workers"] = workers
    res = registry.solve(method, inst, objective, time_limit=time_limit, seed=0, **opts)
    g = gap_pct(res.value, res.bound)
    return {
        "tickets": n, "seed": seed, "n_tasks": inst.n_tasks, "method": method,
        "objective": objective, "status": res.status,
        "value": "" if res.value is None else f"{res.value:.6f}",
        "bound": "" if res.bound is None else f"{res.bound:.6f}",
        "gap_pct": "" if g is None else f"{g:.4f}",
        "time_s": f"{res.time_s:.3f}", "time_limit": time_limit,
        "workers": workers or (os.cpu_count() if method == "cpsat" else 1),
    }


#: issue 15's targets: every seed proven up to this many tickets (60 s, this CPU)
TARGETS = {"cmax": 12, "csum": 10}


def largest_proven(by: dict, sizes: list[int], seeds: list[int], methods: list[str],
                   objective: str) -> int | None:
    """The largest N such that every size up to N (of ``sizes``) has every seed proven optimal
    by at least one of ``methods``; None when the first size already fails."""
    out = None
    for n in sizes:
        ok = all(any((n, s, m, objective) in by
                     and by[(n, s, m, objective)]["status"] == "optimal" for m in methods)
                 for s in seeds)
        if not ok:
            break
        out = n
    return out


def _fnum(x: str) -> float | None:
    return float(x) if x not in ("", None) else None


def write_report(rows: list[dict[str, str]], out: Path, *, command: str, note: str = "",
                 sizes: list[int],
                 seeds: list[int], methods: list[str], objectives: list[str],
                 time_limit: float, stopped: dict[tuple[str, str], int],
                 stop_after: int = 2, profile: str = PROFILE) -> None:
    """The markdown report of the rows so far (missing rows are named)."""
    by = {_key(r): r for r in rows}
    lines = [
        *report_header("Exact methods on data-center instances: time to prove optimality",
                       command, note=note),
        f"Instances: `matap.datacenter.generate(N, agents={AGENTS}, seed=S, "
        f"params=profile({profile!r}))` for N = "
        f"{sizes[0]}..{sizes[-1]} tickets and S in {seeds} (the same as `matap generate --tickets "
        f"N --agents DR=2,HW=2,WR=1,WS=1 --seed S --profile {profile}`); time limit "
        f"{time_limit:g} s per run; `cpsat` uses all cores (`num_workers` = {os.cpu_count()}), "
        "CBC and HiGHS their defaults.",
        "",
        "**Caveat on timings:** this machine has 2 cores "
        f"({cpu_model()}, Python {platform.python_version()}, "
        f"ortools {version('ortools')}, PuLP {version('pulp')}, highspy {version('highspy')}), "
        "shared with other engineers' work while this ran (and, for part of the run, with this "
        "project's other benchmarks; the script resumes from its CSV, so rows may come from "
        "different sittings of the same code), so times are noisy and pessimistic; compare "
        "orders of magnitude, not seconds.",
        "",
        "Columns per method: `proved` = instances proven optimal within the limit; `median s` = "
        "median time to prove over all seeds (a run that did not prove counts as over the "
        "limit, so the median is `>limit` when most did not); `gap %` = mean of "
        "100 (value - bound) / value over the runs that did not prove (own bound); "
        "`gap* %` = the same against the best bound any method proved on that instance.",
        "",
    ]
    missing: list[str] = []
    skipped: list[str] = []
    for obj in objectives:
        lines += [f"## Objective `{obj}`", ""]
        head = "| tickets | tasks |"
        sep = "| --- | --- |"
        for m in methods:
            head += f" {m} proved | {m} median s | {m} gap % | {m} gap* % |"
            sep += " --- | --- | --- | --- |"
        lines += [head, sep]
        for n in sizes:
            tasks = [by[(n, s, m, obj)]["n_tasks"] for s in seeds for m in methods
                     if (n, s, m, obj) in by]
            cells = [str(n), "/".join(sorted(set(tasks), key=int)) if tasks else "?"]
            best_bound = {}
            for s in seeds:
                bs = [_fnum(by[(n, s, m, obj)]["bound"]) for m in methods if (n, s, m, obj) in by]
                bs = [b for b in bs if b is not None]
                best_bound[s] = max(bs) if bs else None
            for m in methods:
                got = [by[(n, s, m, obj)] for s in seeds if (n, s, m, obj) in by]
                if not got:
                    if (m, obj) in stopped and n > stopped[(m, obj)]:
                        cells += [f"not run (stop rule, after {stopped[(m, obj)]})", "", "", ""]
                        skipped.append(f"{obj} {m} N={n}")
                    else:
                        cells += ["missing", "", "", ""]
                        missing += [f"{obj} {m} N={n} seed {s}" for s in seeds]
                    continue
                if len(got) < len(seeds):
                    missing += [f"{obj} {m} N={n} seed {s}" for s in seeds
                                if (n, s, m, obj) not in by]
                proved = [r for r in got if r["status"] == "optimal"]
                times = sorted(float(r["time_s"]) if r["status"] == "optimal" else float("inf")
                               for r in got)
                med = statistics.median(times)
                med_s = f">{time_limit:g}" if med == float("inf") else f"{med:.2f}"
                gaps = [_fnum(r["gap_pct"]) for r in got if r["status"] != "optimal"]
                gaps = [g for g in gaps if g is not None]
                gaps2 = []
                for r in got:
                    if r["status"] == "optimal":
                        continue
                    g2 = gap_pct(_fnum(r["value"]), best_bound[int(r["seed"])])
                    if g2 is not None:
                        gaps2.append(g2)
                cells += [
                    f"{len(proved)}/{len(got)}", med_s,
                    f"{statistics.mean(gaps):.1f}" if gaps else "-",
                    f"{statistics.mean(gaps2):.1f}" if gaps2 else "-",
                ]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        cp = [by[(6, s, "cpsat", obj)] for s in seeds if (6, s, "cpsat", obj) in by]
        if cp:
            times = sorted(float(r["time_s"]) if r["status"] == "optimal" else float("inf")
                           for r in cp)
            med = statistics.median(times)
            verdict = "met" if med < 10 else "not met"
            lines += [f"Target (CP-SAT proves 6-ticket instances in a median under 10 s): "
                      f"median {'>' + str(time_limit) if med == float('inf') else f'{med:.2f}'}"
                      f" s over {len(cp)} seeds, {verdict}.", ""]
        for m in methods:
            largest = largest_proven(by, sizes, seeds, [m], obj)
            if largest is not None:
                lines += [f"Largest size up to which `{m}` proved every seed: {largest} "
                          "tickets.", ""]
        if len(methods) > 1:
            largest = largest_proven(by, sizes, seeds, methods, obj)
            if largest is not None:
                lines += [f"Largest size up to which some method proved every seed: {largest} "
                          f"tickets (issue 15's target for `{obj}`: "
                          f"{TARGETS.get(obj, '?')} tickets).", ""]
    lines += ["## Rows not in this report", ""]
    lines += ([f"- {x}" for x in missing] if missing else ["None missing: every planned run "
                                                          "is here or was skipped by the stop "
                                                          "rule."])
    if skipped:
        lines += ["", f"Skipped by the stop rule (`--stop-after {stop_after}`: a method that "
                  f"proved no instance of {stop_after} consecutive sizes is not run on larger "
                  "ones; run with a larger `--stop-after` to fill them in): "
                  + ", ".join(skipped) + "."]
    lines += ["", "Raw rows: `reports/exact-scaling.csv` (one per tickets, seed, method, "
              "objective).", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m matap.bench.studies.exact_scaling", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="2-12", help="tickets, e.g. 2-12 or 2,4,6")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--methods", default="cpsat,bnb,mip-highs,mip")
    p.add_argument("--objectives", default="cmax,csum")
    p.add_argument("--time-limit", type=float, default=60.0)
    p.add_argument("--workers", type=int, default=None, help="cpsat threads (default: cores)")
    p.add_argument("--stop-after", type=int, default=2,
                   help="skip larger sizes after this many consecutive sizes with no proof")
    p.add_argument("--csv", default="reports/exact-scaling.csv")
    p.add_argument("--out", default="reports/exact-scaling.md")
    p.add_argument("--profile", default=PROFILE,
                   help="generator profile of the instances (default spec: the report's rows)")
    p.add_argument("--redo", action="store_true",
                   help="run the requested rows (sizes x seeds x methods x objectives) again: "
                   "their stored rows are dropped first (e.g. after a change to a model)")
    p.add_argument("--note", default="", help="a line for the report header (e.g. how rows "
                   "beyond the stop rule were filled in)")
    a = p.parse_args(argv)
    sizes = _parse_sizes(a.sizes)
    seeds = list(range(a.seeds))
    methods = [m for m in a.methods.split(",") if m]
    objectives = [o for o in a.objectives.split(",") if o]
    csv_path, out = Path(a.csv), Path(a.out)
    command = study_command("matap.bench.studies.exact_scaling", argv)
    stopped: dict[tuple[str, str], int] = {}
    fails: dict[tuple[str, str], int] = {}

    from matap.bench.store import ResultStore, as_number

    def requested(r: dict[str, str]) -> bool:
        try:
            return (int(r["tickets"]) in sizes and int(r["seed"]) in seeds
                    and r["method"] in methods and r["objective"] in objectives)
        except ValueError:
            return False

    with ResultStore(csv_path.parent, FIELDS, ("tickets", "seed", "method", "objective"),
                     name=csv_path.name, drop=requested if a.redo else None) as store:
        store.refuse_other_settings(
            (((n, s, m, o), {"time_limit": a.time_limit}) for n in sizes for s in seeds
             for m in methods for o in objectives), as_number,
            hint="choose another --csv, or the --time-limit it was made with")

        def report() -> None:
            write_report(list(store.rows.values()), out, command=command, note=a.note,
                         sizes=sizes, seeds=seeds, methods=methods, objectives=objectives,
                         time_limit=a.time_limit, stopped=stopped, stop_after=a.stop_after,
                         profile=a.profile)

        for n in sizes:
            for obj in objectives:
                for m in methods:
                    if (m, obj) in stopped:
                        continue
                    proved_any = False
                    for s in seeds:
                        r = store.get((str(n), str(s), m, obj))
                        if r is None:
                            t0 = time.time()
                            r = store.add({k: str(v) for k, v in
                                           run_one(n, s, m, obj, a.time_limit, a.workers,
                                                   a.profile).items()})
                            print(f"N={n} seed={s} {m} {obj}: {r['status']} {r['value']} "
                                  f"bound {r['bound']} in {r['time_s']} s "
                                  f"(wall {time.time() - t0:.1f})", flush=True)
                            report()
                        proved_any |= r["status"] == "optimal"
                    fails[(m, obj)] = 0 if proved_any else fails.get((m, obj), 0) + 1
                    if fails[(m, obj)] >= a.stop_after:
                        stopped[(m, obj)] = n
        report()
    print(f"wrote {out}", flush=True)
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run

    sys.exit(run(main, "exact_scaling"))
