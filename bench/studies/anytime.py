"""Anytime study: best value and best bound against time, per method, on paper-sized instances.

Each method runs once per instance and objective with its anytime trace (the option
``trace=True`` of ``cpsat``, ``lns`` and ``ls``: :mod:`matap.anytime`); a method without that
option (e.g. ``mip``, ``mip-highs``: their solvers give no callback here) contributes its final
point only. The rows go to ``OUT/results.csv`` (a :class:`matap.bench.store.ResultStore`: a
rerun computes only the missing rows and refuses rows made with other settings); ``OUT/report.md``
has a table of the mean value over the instances at a few times and one chart per objective
(``OUT/anytime-OBJECTIVE.png``).

Values and bounds are divided by the instance's best known value: the ``value`` of matap-lib's
``bks.csv`` when the instances come from a matap-lib set (``benchmarks/matap-lib/v1/SET``), else
the best value any method of the study found. The combinatorial lower bound
(:func:`matap.formulations.bounds.lower_bound`) is drawn as a reference line.

Default: the first 3 instances of the 40-ticket, 8/8/3/2-agent set of matap-lib v1 (generator
profile ``paper``), both objectives, ``cpsat`` (1 worker), ``lns`` and ``ls``, 60 s each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SET = ROOT / "benchmarks" / "matap-lib" / "v1" / "t1-40t-8x8x3x2"
FIELDS = ["instance", "objective", "method", "seed", "time_limit", "workers", "value", "bound",
          "status", "time_s", "comb_bound", "bks", "traced", "trace"]
KEY = ("instance", "objective", "method")
PROG = "python -m matap.bench.studies.anytime"


# ---------------------------------------------------------------------- instances
def find_instances(spec: str, count: int | None) -> list[tuple[str, Path, dict[str, float]]]:
    """``(name, path, {objective: best known value})`` for each instance of ``spec``:
    comma-separated matap-lib set folders (``instances/`` and ``bks.csv``), folders of instance
    files (``*.json``, ``*.json.gz``) or instance files; the first ``count`` of them (sorted by
    name within each part), all when None.

    Raises MatapInputError naming a part that is none of these or holds no instance.
    """
    from matap.bench.bks import instance_names, instance_path, read_bks
    from matap.errors import MatapInputError

    out: list[tuple[str, Path, dict[str, float]]] = []
    for part in [p for p in spec.split(",") if p.strip()]:
        p = Path(part.strip())
        if (p / "instances").is_dir():
            best: dict[str, dict[str, float]] = {}
            for r in read_bks(p / "bks.csv"):
                best.setdefault(r.instance, {})[r.objective] = r.value
            found = [(n, instance_path(p, n), best.get(n, {})) for n in instance_names(p)]
        elif p.is_dir():
            files = sorted([*p.glob("*.json"), *p.glob("*.json.gz")])
            found = [(_stem(f), f, {}) for f in files]
        elif p.is_file():
            found = [(_stem(p), p, {})]
        else:
            raise MatapInputError(f"instances: {part!r} is not a matap-lib set, a folder of "
                                  f"instances or an instance file")
        if not found:
            raise MatapInputError(f"instances: {part!r} holds no instance")
        out += found
    if count is not None:
        out = out[:count]
    names = [n for n, _, _ in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise MatapInputError(f"instances: the name {dup[0]!r} occurs twice")
    return out


def _stem(path: Path) -> str:
    name = path.name
    for suf in (".json.gz", ".json"):
        if name.endswith(suf):
            return name[: -len(suf)]
    return path.stem


# ---------------------------------------------------------------------- one run
def run_one(inst: Any, name: str, objective: str, method: str, time_limit: float, seed: int,
            workers: int, bks: float | None) -> dict[str, Any]:
    """One traced run of ``method`` as a row (``trace`` as JSON ``[[time_s, value, bound],
    ...]``; a method without the trace option gives its final point only, ``traced`` 0)."""
    from matap import methods
    from matap.formulations import bounds

    m = methods.method(method)
    opts: dict[str, Any] = {}
    traced = "trace" in m.options
    if traced:
        opts["trace"] = True
    if "workers" in m.options:
        opts["workers"] = workers
    res = methods.solve(method, inst, objective, time_limit=time_limit, seed=seed, **opts)
    if traced and "trace" in res.meta:
        pts = res.meta["trace"]
    elif res.value is not None:
        pts = [[res.time_s, res.value, res.bound]]
        traced = False
    else:
        pts = []
        traced = False
    pts = [[round(t, 4), v, b] for t, v, b in pts]
    return {"instance": name, "objective": objective, "method": method, "seed": seed,
            "time_limit": time_limit, "workers": workers, "value": res.value, "bound": res.bound,
            "status": str(res.status), "time_s": round(res.time_s, 3),
            "comb_bound": bounds.lower_bound(inst, objective), "bks": bks,
            "traced": int(traced), "trace": json.dumps(pts, separators=(",", ":"))}


# ---------------------------------------------------------------------- curves
def _f(x: str) -> float | None:
    return float(x) if x not in ("", None) else None


def step_at(points: Sequence[Sequence[float | None]], times: Sequence[float], col: int
            ) -> list[float | None]:
    """The trace's column ``col`` (1 value, 2 bound) at each time: the last point at or
    before it (None before the first point or where that column is None)."""
    out: list[float | None] = []
    k = -1
    for t in times:
        while k + 1 < len(points) and points[k + 1][0] <= t + 1e-12:
            k += 1
        out.append(None if k < 0 else points[k][col])
    return out


def references(rows: Sequence[dict[str, str]],
               current: dict[tuple[str, str], float] | None = None
               ) -> dict[tuple[str, str], tuple[float, str]]:
    """(instance, objective) -> (reference value, source): matap-lib's best known, else the best
    value of the study's rows. ``current``: the library's best known values now (its
    ``bks.csv`` when the report is written), preferred to the one a row stored when it ran
    (the library may have improved since)."""
    ref: dict[tuple[str, str], tuple[float, str]] = {}
    for k, v in (current or {}).items():
        ref[k] = (float(v), "bks")
    for r in rows:
        if (r["instance"], r["objective"]) in ref:
            continue
        k = (r["instance"], r["objective"])
        b = _f(r["bks"])
        if b is not None:
            ref[k] = (b, "bks")
    for r in rows:
        k = (r["instance"], r["objective"])
        v = _f(r["value"])
        if k in ref and ref[k][1] == "bks" or v is None:
            continue
        if k not in ref or v < ref[k][0]:
            ref[k] = (v, "study")
    return ref


def mean_curve(rows: Sequence[dict[str, str]], ref: dict, times: Sequence[float], col: int
               ) -> list[float]:
    """Mean over ``rows`` (one method, one objective) of column ``col`` / reference at each
    time; NaN where some instance has no value yet (or no bound)."""
    per = []
    for r in rows:
        pts = json.loads(r["trace"])
        rv = ref[(r["instance"], r["objective"])][0]
        per.append([None if x is None else x / rv for x in step_at(pts, times, col)])
    out = []
    for k in range(len(times)):
        xs = [p[k] for p in per]
        out.append(math.nan if not xs or any(x is None for x in xs) else sum(xs) / len(xs))
    return out


def checkpoints(limit: float) -> list[float]:
    """The times of the report's table: 1/60, 1/20, 1/6, 1/2 and all of the limit."""
    return [limit * f for f in (1 / 60, 1 / 20, 1 / 6, 1 / 2, 1.0)]


# ---------------------------------------------------------------------- report
def chart(rows: Sequence[dict[str, str]], ref: dict, objective: str, methods: Sequence[str],
          limit: float, path: Path) -> None:
    """One PNG, two panels with a log time axis: per method, the mean best value / best known
    (left) and the mean best bound / best known (right, for the methods whose bound moves; the
    combinatorial bound as a dotted line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from matap.style import FONT, method_style

    sel = [r for r in rows if r["objective"] == objective]
    insts = sorted({r["instance"] for r in sel})
    lo = max(1e-3, min([json.loads(r["trace"])[0][0] for r in sel if r["trace"] != "[]"]
                       or [limit / 1000]) * 0.8)
    times = list(np.geomspace(lo, limit * 1.05, 240))
    src = {ref[(i, objective)][1] for i in insts}
    best_label = ("best known (matap-lib bks.csv)" if src == {"bks"} else
                  "best known (best of this study)" if src == {"study"} else "best known")
    with plt.rc_context(FONT):
        fig, (ax, axb) = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
        for k, m in enumerate(methods):
            rs = [r for r in sel if r["method"] == m]
            if not rs:
                continue
            style = method_style(m)
            if all(r["traced"] == "1" for r in rs):
                v = mean_curve(rs, ref, times, 1)
                ax.plot(times, v, **{**style, "markevery": (7 * k % 40, 40),
                                     "drawstyle": "steps-post"})
                b = mean_curve(rs, ref, times, 2)
                if any(not math.isnan(x) for x in b) and not all(_fixed_bound(r) for r in rs):
                    axb.plot(times, b, **{**style, "linestyle": "--", "markevery": (7 * k % 40, 40),
                                          "drawstyle": "steps-post", "label": f"{m} bound"})
            else:  # final point only
                ok = [r for r in rs if r["value"]]
                if ok:
                    t = [sum(float(r["time_s"]) for r in ok) / len(ok)]
                    ax.plot(t, [_mean([float(r["value"]) / ref[(r["instance"], objective)][0]
                                       for r in ok])],
                            **{**style, "linestyle": "none", "markersize": 7,
                               "label": f"{m} (final point only)"})
                    bs = [float(r["bound"]) / ref[(r["instance"], objective)][0] for r in ok
                          if r["bound"]]
                    if len(bs) == len(ok):
                        axb.plot(t, [_mean(bs)], **{**style, "linestyle": "none",
                                                    "markersize": 7,
                                                    "label": f"{m} bound (final only)"})
        cb = [float(r["comb_bound"]) / ref[(r["instance"], objective)][0]
              for r in {r["instance"]: r for r in sel}.values()]
        if cb:
            axb.axhline(_mean(cb), color="0.45", linestyle=":", linewidth=1.5,
                        label="combinatorial bound (lns's bound)")
        for a_ in (ax, axb):
            a_.axhline(1.0, color="0.2", linewidth=0.8, label=best_label)
            a_.set_xscale("log")
            a_.set_xlabel("time since the solve started, s (log scale)")
            a_.grid(True, which="both", alpha=0.25)
            a_.legend(loc="best", frameon=False)
        ax.set_ylabel("mean over instances of value / best known")
        axb.set_ylabel("mean over instances of bound / best known")
        n = f"{len(insts)} instance{'s' if len(insts) != 1 else ''}"
        ax.set_title(f"{objective}: best value so far ({n})")
        axb.set_title(f"{objective}: best bound so far ({n})")
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=130)
        plt.close(fig)


def _fixed_bound(row: dict[str, str]) -> bool:
    """Every bound of the row's trace is its combinatorial bound (``lns``): the reference line
    already shows it."""
    cb = float(row["comb_bound"])
    return all(b is None or abs(b - cb) <= 1e-9 * max(1.0, abs(cb))
               for _, _, b in json.loads(row["trace"]))


def write_report(rows: Sequence[dict[str, str]], out: Path, *, command: str, note: str,
                 methods: Sequence[str], objectives: Sequence[str], limit: float,
                 workers: int, niceness: int | None = None,
                 bks: dict[tuple[str, str], float] | None = None) -> Path:
    """``OUT/report.md`` and one chart per objective from the stored rows; ``bks``: the
    library's best known values now (:func:`references`)."""
    from matap.bench.header import report_header

    ref = references(rows, bks)
    cps = checkpoints(limit)
    lines = report_header("Anytime: best value and bound against time", command)
    if note:
        lines += [note, ""]
    lines += [
        f"Each method ran once per instance and objective with a {limit:g} s limit, one run at a "
        f"time, in one process{'' if niceness is None else f' at niceness {niceness}'}; CP-SAT "
        f"(`cpsat` and the repairs of `lns`) with "
        f"{workers} worker{'s' if workers != 1 else ''}. The machine line above gives the load "
        "when the report was written; where the machine was shared, every time is pessimistic "
        "and a run on an idle machine would reach each value earlier.",
        "",
        "Value = the evaluator's objective of the best plan found so far; bound = the best lower "
        "bound known so far (`cpsat`: CP-SAT's bound, never below its static bound; `lns`: the "
        "combinatorial bound of `formulations/bounds.py` throughout; `ls`: none). Time counts "
        "from the start of the method's call, the start heuristics and the model building "
        "included: `lns` has no incumbent until its `ls` start (a fifth of the limit) has "
        "ended. Both are divided by the instance's best known value (matap-lib `bks.csv` as it "
        "is when the report is written, which may be better than when a row ran; below 1: "
        "better than the library's best known) and averaged over the instances.",
        "",
        "The library's best known values and bounds: [reports/bks/report.md](../bks/report.md).",
        ""]
    for obj in objectives:
        sel = [r for r in rows if r["objective"] == obj]
        if not sel:
            continue
        insts = sorted({r["instance"] for r in sel})
        png = out / f"anytime-{obj}.png"
        chart(rows, ref, obj, methods, limit, png)
        lines += [f"## Objective `{obj}`", "",
                  f"Instances: {', '.join(insts)}.", "",
                  "| method | instances | " + " | ".join(f"value at {t:.3g} s" for t in cps)
                  + f" | bound at {limit:g} s | points per run |",
                  "| --- | --- | " + " | ".join("---" for _ in cps) + " | --- | --- |"]
        for m in methods:
            rs = [r for r in sel if r["method"] == m]
            if not rs:
                continue
            if all(r["traced"] == "1" for r in rs):
                v = mean_curve(rs, ref, cps, 1)
                b = mean_curve(rs, ref, [limit * 1.05], 2)[0]
                pts = sum(len(json.loads(r["trace"])) for r in rs) / len(rs)
                cells = [_fmt(x) for x in v] + [_fmt(b), f"{pts:.1f}"]
            else:
                cells = ["-"] * (len(cps) - 1) + [
                    _fmt(_mean([float(r["value"]) / ref[(r["instance"], obj)][0] for r in rs
                                if r["value"]])),
                    _fmt(_mean([float(r["bound"]) / ref[(r["instance"], obj)][0] for r in rs
                                if r["bound"]])), "1 (final only)"]
            lines.append(f"| {m} | {len(rs)} | " + " | ".join(cells) + " |")
        cb = _mean([float(r["comb_bound"]) / ref[(r["instance"], obj)][0]
                    for r in {r["instance"]: r for r in sel}.values()])
        lines += ["", f"Combinatorial bound / best known: {_fmt(cb)} (mean). A dash: some "
                  "instance had no incumbent yet at that time.", "",
                  f"![anytime {obj}]({png.name})", ""]
    lines += [f"Raw rows: `{(out / 'results.csv').name}` (one per instance, objective and "
              "method; `trace` holds the points `[time_s, value, bound]`).", ""]
    p = out / "report.md"
    p.write_text("\n".join(lines))
    return p


def _niceness() -> int | None:
    try:
        return os.nice(0)
    except (AttributeError, OSError):
        return None


def _mean(xs: Sequence[float]) -> float:
    return sum(xs) / len(xs) if xs else math.nan


def _fmt(x: float | None) -> str:
    return "-" if x is None or x != x else f"{x:.4f}"


# ---------------------------------------------------------------------- command
def main(argv: list[str] | None = None) -> int:
    from matap.errors import MatapInputError

    p = argparse.ArgumentParser(prog=PROG, description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--instances", default=str(DEFAULT_SET.relative_to(ROOT)),
                   help="comma-separated matap-lib set folders, folders of instance files or "
                        "instance files (default: %(default)s)")
    p.add_argument("--count", type=int, default=3,
                   help="the first COUNT instances (sorted by name; default 3; 0: all)")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds per run (default 60)")
    p.add_argument("--methods", default="cpsat,lns,ls",
                   help="registered methods (default cpsat,lns,ls: traced; others: final point)")
    p.add_argument("--objectives", default="cmax,csum")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1,
                   help="CP-SAT threads of methods that take `workers` (default 1)")
    p.add_argument("--out", default="reports/anytime", help="output folder (default %(default)s)")
    p.add_argument("--note", default="", help="a line for the report, below the command")
    p.add_argument("--redo", default="", help="comma-separated METHOD or METHOD:OBJECTIVE whose "
                   "stored rows are run again (e.g. after a change of the method)")
    a = p.parse_args(argv)
    from matap import methods as registry
    from matap.bench.header import study_command
    from matap.bench.store import ResultStore, as_number, parse_redo, redo_matches
    from matap.enums import as_objective
    from matap.instance import Instance

    if not (a.time_limit > 0 and math.isfinite(a.time_limit)):
        raise MatapInputError(f"--time-limit: must be a positive number of seconds, got {a.time_limit:g}")
    if a.count < 0:
        raise MatapInputError(f"--count: must be >= 0, got {a.count}")
    if a.workers < 1:
        raise MatapInputError(f"--workers: must be >= 1, got {a.workers}")
    meths = [m for m in a.methods.split(",") if m]
    if not meths:
        raise MatapInputError("--methods: name at least one method")
    for m in meths:
        try:
            registry.method(m)
        except MatapInputError as e:
            raise MatapInputError(f"--methods: {e}") from None
    objs = []
    for o in [o for o in a.objectives.split(",") if o]:
        try:
            objs.append(str(as_objective(o)))
        except (MatapInputError, ValueError):
            raise MatapInputError(f"--objectives: unknown objective {o!r} (cmax, csum)") from None
    if not objs:
        raise MatapInputError("--objectives: name at least one objective")
    found = find_instances(a.instances, a.count or None)
    out = Path(a.out)
    command = study_command("matap.bench.studies.anytime", argv)
    settings = {"seed": a.seed, "time_limit": a.time_limit, "workers": a.workers}
    from tqdm import tqdm

    redo = parse_redo(a.redo)
    with ResultStore(out, FIELDS, KEY, drop=(lambda row: redo_matches(redo, row)) if redo
                     else None) as store:
        store.refuse_other_settings(
            (((n, o, m), settings) for n, _, _ in found for o in objs for m in meths), as_number,
            hint="choose another --out, or the --time-limit/--seed/--workers it was made with")

        def report() -> Path:
            keep = {(n, o, m) for n, _, _ in found for o in objs for m in meths}
            rows = [r for k, r in store.rows.items() if k in keep]
            now = {(n, o): v for n, _, best in found for o, v in best.items()}
            return write_report(rows, out, command=command, note=a.note, methods=meths,
                                objectives=objs, limit=a.time_limit, workers=a.workers,
                                niceness=_niceness(), bks=now)

        jobs = [(n, path, best, o, m) for n, path, best in found for o in objs for m in meths]
        todo = [j for j in jobs if (j[0], j[3], j[4]) not in store]
        print(f"{len(jobs) - len(todo)} of {len(jobs)} runs stored; {len(todo)} to run "
              f"(about {len(todo) * a.time_limit / 60:.1f} min)", file=sys.stderr, flush=True)
        cache: dict[str, Instance] = {}
        for n, path, best, o, m in tqdm(todo, desc="anytime", unit="run", file=sys.stderr):
            if n not in cache:
                cache.clear()
                try:
                    cache[n] = Instance.load(path)
                except MatapInputError as e:
                    raise MatapInputError(f"instances: {path}: {e}") from None
            t0 = time.time()
            row = store.add(run_one(cache[n], n, o, m, a.time_limit, a.seed, a.workers,
                                    best.get(o)))
            tqdm.write(f"{n} {o} {m}: {row['value']} bound {row['bound'] or '-'} "
                       f"({len(json.loads(row['trace']))} points, wall {time.time() - t0:.1f} s)",
                       file=sys.stderr)
            report()
        p_ = report()
    print(f"wrote {p_}", flush=True)
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run

    sys.exit(run(main, "anytime"))
