"""Exact methods on instances that other people wrote and solved: ``reports/external.md``.

The instance sets of ``shared/benchmarks/external/`` (MAPPING.md) become MATAP instances through
:mod:`matap.formulations.importers`:

* TSPLIB symmetric instances with the closing task RET: C_max is the TSP tour length and C_sum
  the minimum latency (traveling repairman) with the return counted;
* TSPLIB asymmetric instances with RET: C_max is the ATSP tour length;
* Vallada and Ruiz (2011) R | S_ijk | C_max: C_max is the makespan.

Each method runs with a time limit; the report puts its value, bound and status beside the
published optimum (TSPLIB's optimal tour lengths, Reinelt 1991/1995; the minimum-latency optima
of Abeledo et al. 2013 as reproduced by Silva et al. 2012 for the instances of 42+ nodes). The
source folders' SOURCE.md files store no values, so the table below is the one place they are
written down in this project; where none is known to us the column says so and our own proven
optimum (if any) is the reference. A method value below a published optimum, or a proven bound
above it, is flagged: either would mean a mapping error.

Beside the exact models, the constructive and anytime methods (``greedy``, ``ls``, ``lns``)
run with the same limit; on the minimum-latency instances of 42+ nodes every method gets
``--mlp-limit`` (60 s). Run (about 40 minutes on 2 cores)::

    python -m matap.bench.studies.external

Resumable: the rows are a :class:`~matap.bench.store.ResultStore` (``--csv``, one row per
instance, objective and method, committed one by one), so a killed run loses only the row in
flight and a restart computes only what is missing; a row stored with another ``time_limit``
than the run plans is refused (one line naming it), never reused. One run per CSV at a time.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from matap.bench.header import report_header, study_command

# TSPLIB optimal tour lengths (TSPLIB 95 "solutions" page, Reinelt).
TSP_OPT = {
    "burma14": 3323, "ulysses16": 6859, "gr17": 2085, "gr21": 2707, "ulysses22": 7013,
    "gr24": 1272, "fri26": 937, "bayg29": 1610, "bays29": 2020, "dantzig42": 699,
    "swiss42": 1273, "att48": 10628, "gr48": 5046, "hk48": 11461, "eil51": 426,
    "berlin52": 7542, "brazil58": 25395, "st70": 675, "eil76": 538, "pr76": 108159,
    "gr96": 55209, "rat99": 1211, "kroA100": 21282, "kroB100": 22141, "kroC100": 20749,
    "kroD100": 21294, "kroE100": 22068, "rd100": 7910, "eil101": 629, "lin105": 14379,
    "pr107": 44303,
}
ATSP_OPT = {
    "br17": 39, "ftv33": 1286, "ftv38": 1530, "ftv47": 1776, "ft53": 6905, "ftv55": 1608,
    "ftv64": 1839, "ft70": 38673, "ftv70": 1950, "kro124p": 36230, "p43": 5620,
}
# Minimum latency with the return counted (optimal, Abeledo et al. 2013; Silva et al. 2012).
MLP_OPT = {
    "dantzig42": 12528, "swiss42": 22327, "att48": 209320, "gr48": 102378, "hk48": 247926,
    "eil51": 10178, "berlin52": 143721, "brazil58": 512361, "st70": 20557, "eil76": 17976,
    "pr76": 3455242, "gr96": 2097170, "rat99": 57986, "kroA100": 983128, "kroB100": 986008,
    "kroC100": 961324, "kroD100": 976965, "kroE100": 971266, "rd100": 340047,
    "eil101": 27513, "lin105": 603910, "pr107": 2026626,
}

TSP_SMALL = ["burma14", "ulysses16", "gr17", "gr21", "ulysses22", "gr24", "fri26", "bayg29"]
TSP_LARGE = ["dantzig42", "att48", "eil51", "berlin52", "st70", "kroA100"]
# the other minimum-latency instances with a published optimum: csum, sequencing methods only
MLP_EXTRA = sorted((n for n in MLP_OPT if n not in TSP_LARGE),
                   key=lambda n: (int("".join(c for c in n if c.isdigit())), n))
ATSP_SET = ["br17", "ftv33", "p43", "ft53", "ftv70"]
VR_SET = [f"I_{n}_{m}_S_1-{s}_1" for n in (6, 8, 10, 12) for m, s in ((2, 9), (4, 124))]
VR_LARGE = ["I_50_10_S_1-9_1"]

FIELDS = ["set", "instance", "tasks", "objective", "method", "status", "value", "bound",
          "time_s", "time_limit", "published"]


def _ext_dir() -> Path:
    here = Path(__file__).resolve().parents[3] / "shared" / "benchmarks" / "external"
    return here if here.exists() else Path("/work/shared/benchmarks/external")


EXACT = ("cpsat", "mip-highs", "mip")
HEURISTICS = ("greedy", "ls", "lns")
# single-agent sequencing methods (issue 15): on the TSPLIB imports only (one agent)
SEQUENCING = ("seq-exact", "seq-ls")


def plan_runs(small_limit: float, large_limit: float, mip_limit: float,
              mip_max_tasks: int, heuristics: tuple[str, ...] = HEURISTICS,
              mlp_limit: float = 60.0, only: set[str] | None = None,
              sequencing: tuple[str, ...] = SEQUENCING) -> list[dict[str, Any]]:
    """Every (set, instance, objective, method, limit) the report runs: the exact models, and
    ``heuristics`` with the same limit as ``cpsat``; ``sequencing`` on the TSPLIB sets, and
    alone on the minimum-latency instances of :data:`MLP_EXTRA`; on the minimum-latency
    instances of 42+ nodes (``csum``) every method gets ``mlp_limit``, and ``seq-exact`` gets
    it on every minimum-latency instance."""
    runs: list[dict[str, Any]] = []

    def add(st: str, name: str, path: str, closing: bool, fmt: str, objs: list[str],
            tasks: int, limit: float, published: dict[str, float | None],
            alone: bool = False) -> None:
        if only is not None and name not in only:
            return
        for obj in objs:
            methods = ["cpsat"] + (["mip-highs", "mip"] if tasks <= mip_max_tasks else [])
            methods += list(heuristics)
            methods = (list(sequencing) if alone else
                       methods + (list(sequencing) if fmt == "tsplib" else []))
            mlp = st == "tsp+mlp" and obj == "csum" and (name in TSP_LARGE or name in MLP_EXTRA)
            for m in methods:
                lim = mlp_limit if mlp else (mip_limit if m.startswith("mip") else limit)
                if m == "seq-exact" and st == "tsp+mlp" and obj == "csum":
                    lim = mlp_limit  # the minimum-latency proofs are measured at 60 s (issue 15)
                runs.append({"set": st, "instance": name, "path": path, "closing": closing,
                             "fmt": fmt, "objective": obj, "method": m,
                             "time_limit": lim, "published": published.get(obj)})

    for name in TSP_SMALL + TSP_LARGE:
        n = int("".join(c for c in name if c.isdigit()))
        add("tsp+mlp", name, f"mlp-tsplib/{name}.tsp", True, "tsplib", ["cmax", "csum"], n,
            small_limit if name in TSP_SMALL else large_limit,
            {"cmax": TSP_OPT.get(name), "csum": MLP_OPT.get(name)})
    for name in MLP_EXTRA:
        n = int("".join(c for c in name if c.isdigit()))
        add("tsp+mlp", name, f"mlp-tsplib/{name}.tsp", True, "tsplib", ["csum"], n, large_limit,
            {"csum": MLP_OPT.get(name)}, alone=True)
    for name in ATSP_SET:
        n = int("".join(c for c in name if c.isdigit())) + 1
        add("atsp", name, f"atsp-tsplib/{name}.atsp", True, "tsplib", ["cmax"], n,
            small_limit if n <= 34 else large_limit, {"cmax": ATSP_OPT.get(name)})
    for name in VR_SET:
        n = int(name.split("_")[1])
        add("vallada-ruiz", name, f"vallada-ruiz-2011/small/{name}.txt", False, "vallada-ruiz",
            ["cmax"], n, small_limit, {})
    for name in VR_LARGE:
        add("vallada-ruiz", name, f"vallada-ruiz-2011/large/{name}.txt", False, "vallada-ruiz",
            ["cmax"], 50, large_limit, {})
    return runs


def run_one(r: dict[str, Any]) -> dict[str, Any]:
    from matap import methods as registry
    from matap.formulations import importers
    from matap.instance import Instance

    path = _ext_dir() / r["path"]
    if r["fmt"] == "tsplib":
        doc = importers.from_tsplib(path, closing=r["closing"])
    else:
        doc = importers.from_vallada_ruiz(path)
    inst = Instance.from_dict(doc)
    res = registry.solve(r["method"], inst, r["objective"], time_limit=float(r["time_limit"]))
    return {"set": r["set"], "instance": r["instance"], "tasks": inst.n_tasks,
            "objective": r["objective"], "method": r["method"], "status": res.status,
            "value": "" if res.value is None else f"{res.value:.4f}",
            "bound": "" if res.bound is None else f"{res.bound:.4f}",
            "time_s": f"{res.time_s:.2f}", "time_limit": r["time_limit"],
            "published": "" if r["published"] is None else r["published"]}


def _key(r: dict[str, Any]) -> tuple[str, str, str]:
    return str(r["instance"]), str(r["objective"]), str(r["method"])


def _f(x: Any) -> float | None:
    return None if x in ("", None) else float(x)


def write_report(rows: list[dict[str, str]], planned: list[dict[str, Any]], out: Path,
                 command: str, note: str = "") -> None:
    by = {_key(r): r for r in rows}
    lines = [
        *report_header("External benchmarks: classic problems as special cases of MATAP",
                       command, note=note),
        "Instances from `shared/benchmarks/external/` imported with `matap import` (MAPPING.md):"
        " TSPLIB with the closing task RET (`--return`): `cmax` = tour length (TSP/ATSP), "
        "`csum` = minimum latency with the return (traveling repairman); Vallada-Ruiz: `cmax` = "
        "makespan of R|S_ijk|C_max. `published` = the optimum known from the literature "
        "(TSPLIB optimal tour lengths; minimum-latency optima of Abeledo et al. 2013 as listed by "
        "Silva et al. 2012 for 42+ nodes); `-` where we know none (then our proven optimum is "
        "the reference). Cells: value (status, seconds) and, for unproven runs, the proven bound. "
        "`gap` = 100 (value - published) / published.",
        "",
        "**Caveat on timings:** 2 shared cores, other benchmarks running at the same time.",
        "",
    ]
    flags: list[str] = []
    sets = []
    for p in planned:
        if p["set"] not in sets:
            sets.append(p["set"])
    cols = list(EXACT) + [m for m in dict.fromkeys(p["method"] for p in planned) if m not in EXACT]
    mlp_gaps: dict[str, list[float]] = {}
    for st in sets:
        lines += [f"## {st}", "", "| instance | tasks | objective | published | "
                  + " | ".join(cols) + " | best gap % |",
                  "| --- | --- | --- | --- | " + " | ".join("---" for _ in cols) + " | --- |"]
        seen = []
        for p in planned:
            if p["set"] != st or (p["instance"], p["objective"]) in seen:
                continue
            seen.append((p["instance"], p["objective"]))
            cells = [p["instance"], "", p["objective"],
                     "-" if p["published"] is None else f"{p['published']:g}"]
            best = None
            for m in cols:
                r = by.get((p["instance"], p["objective"], m))
                planned_here = any(q["instance"] == p["instance"] and q["objective"] ==
                                   p["objective"] and q["method"] == m for q in planned)
                if r is None:
                    cells.append("missing" if planned_here else "not run")
                    continue
                cells[1] = r["tasks"]
                v, b = _f(r["value"]), _f(r["bound"])
                if v is None:
                    cells.append(f"{r['status']} ({float(r['time_s']):.1f} s)")
                    continue
                txt = f"{v:g} ({r['status']}, {float(r['time_s']):.1f} s)"
                if r["status"] != "optimal" and b is not None:
                    txt += f", bound {b:.6g}"
                cells.append(txt)
                best = v if best is None else min(best, v)
                pub = p["published"]
                if pub is not None and v < pub - 1e-6:
                    flags.append(f"{p['instance']} {p['objective']} {m}: value {v:g} below the "
                                 f"published optimum {pub:g}")
                if pub is not None and b is not None and b > pub + 1e-6:
                    flags.append(f"{p['instance']} {p['objective']} {m}: bound {b:g} above the "
                                 f"published optimum {pub:g}")
                if pub is None and r["status"] == "optimal":
                    cells[3] = f"- (ours: {v:g})"
            pub = p["published"]
            cells.append("-" if pub is None or best is None else f"{100 * (best - pub) / pub:.2f}")
            if st == "tsp+mlp" and p["objective"] == "csum" and pub is not None:
                for m in cols:
                    r = by.get((p["instance"], p["objective"], m))
                    if r is not None and _f(r["value"]) is not None:
                        mlp_gaps.setdefault(m, []).append(100 * (float(r["value"]) - pub) / pub)
                if best is not None:
                    mlp_gaps.setdefault("best", []).append(100 * (best - pub) / pub)
            lines.append("| " + " | ".join(str(c) for c in cells) + " |")
        lines.append("")
    proven = {}
    for r in rows:
        if r["status"] == "optimal":
            proven.setdefault(r["method"], []).append(r["instance"] + "/" + r["objective"])
    lines += ["## Summary", ""]
    for m in cols:
        n_run = sum(1 for r in rows if r["method"] == m)
        lines.append(f"- `{m}`: proved {len(proven.get(m, []))} of {n_run} runs optimal.")
    if mlp_gaps:
        parts = [f"`{m}` {sum(g) / len(g):.2f} % ({len(g)})" for m, g in mlp_gaps.items()
                 if m != "best"]
        if "best" in mlp_gaps:
            g = mlp_gaps["best"]
            parts.append(f"best matap method {sum(g) / len(g):.2f} % ({len(g)} instances)")
        lines.append("- Minimum latency (csum, 42+ nodes), mean gap to the published optimum "
                     "(instances with a value): " + "; ".join(parts) + ".")
    agree = []
    for r in rows:
        pub = _f(r["published"])
        if r["status"] == "optimal" and pub is not None:
            agree.append(abs(float(r["value"]) - pub) < 1e-6)
    if agree:
        lines.append(f"- Proven optima equal to the published optimum: {sum(agree)} of "
                     f"{len(agree)}.")
    lines += ["", "## Checks", ""]
    lines += [f"- FLAG: {f}" for f in flags] if flags else [
        "No value below a published optimum and no proven bound above one."]
    missing = [f"{p['instance']} {p['objective']} {p['method']}" for p in planned
               if _key(p) not in by]
    lines += ["", "## Rows not in this report", ""]
    lines += [f"- {x}" for x in missing] if missing else ["None."]
    lines += ["", "Raw rows: `reports/external.csv`.", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m matap.bench.studies.external", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--small-limit", type=float, default=10.0, help="cpsat seconds, small ones")
    p.add_argument("--large-limit", type=float, default=15.0, help="cpsat seconds, larger ones")
    p.add_argument("--mip-limit", type=float, default=8.0)
    p.add_argument("--mip-max-tasks", type=int, default=17,
                   help="run the MIPs only up to this many tasks")
    p.add_argument("--heuristics", default=",".join(HEURISTICS),
                   help="anytime/constructive methods run beside the exact ones (same limit as cpsat)")
    p.add_argument("--sequencing", default=",".join(SEQUENCING),
                   help="single-agent sequencing methods run on the TSPLIB sets ('' for none)")
    p.add_argument("--mlp-limit", type=float, default=60.0,
                   help="seconds for every method on the minimum-latency instances of 42+ nodes")
    p.add_argument("--only", default=None, help="comma-separated instance names (a subset)")
    p.add_argument("--note", default="", help="a line for the report header (how rows came)")
    p.add_argument("--redo", default="", help="comma-separated METHOD or METHOD:OBJECTIVE whose "
                   "stored rows are computed again (e.g. after a change of the method)")
    p.add_argument("--csv", default="reports/external.csv")
    p.add_argument("--out", default="reports/external.md")
    a = p.parse_args(argv)
    planned = plan_runs(a.small_limit, a.large_limit, a.mip_limit, a.mip_max_tasks,
                        tuple(m for m in a.heuristics.split(",") if m), a.mlp_limit,
                        set(a.only.split(",")) if a.only else None,
                        tuple(m for m in a.sequencing.split(",") if m))
    csv_path, out = Path(a.csv), Path(a.out)
    command = study_command("matap.bench.studies.external", argv)
    from matap.bench.store import ResultStore, as_number, parse_redo, redo_matches

    redo = parse_redo(a.redo)
    with ResultStore(csv_path.parent, FIELDS, ("instance", "objective", "method"),
                     name=csv_path.name, drop=lambda row: redo_matches(redo, row)) as store:
        store.refuse_other_settings(((_key(r), {"time_limit": r["time_limit"]}) for r in planned),
                                    as_number, hint="choose another --csv, or the limits it was "
                                    "made with")
        for r in planned:
            if _key(r) in store:
                continue
            t0 = time.time()
            row = store.add({k: str(v) for k, v in run_one(r).items()})
            print(f"{row['instance']} {row['objective']} {row['method']}: {row['status']} "
                  f"{row['value']} (bound {row['bound']}, published {row['published']}) "
                  f"{time.time() - t0:.1f} s", flush=True)
            write_report(list(store.rows.values()), planned, out, command, a.note)
        write_report(list(store.rows.values()), planned, out, command, a.note)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    from matap.bench.studies import run

    sys.exit(run(main, "external"))
