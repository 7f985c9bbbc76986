"""matap bench [PRESET|CONFIG] [--instances DIR] [--methods M1,M2] [--objective O] [...]"""

from __future__ import annotations

NAME = "bench"
HELP = "run methods over instances: results.csv, plans/, report.md with charts (default preset)"
ORDER = 60


def add_arguments(p) -> None:
    p.add_argument("preset", nargs="?", default=None,
                   help="default (no argument), table1, gaps, table2 (re-planning under uncertainty), "
                        "bks (improve the benchmark library benchmarks/matap-lib: --instances SET|VERSION), "
                        "or a JSON config file")
    p.add_argument("--instances", help="a folder of instance files instead of a preset")
    p.add_argument("--methods", help="comma-separated methods (default: the preset's; "
                                     "fcfs,spt,lpt with --instances)")
    p.add_argument("--objective", help="cmax or csum (default: both)")
    p.add_argument("--time-limit", type=float, default=None, help="seconds per method run")
    p.add_argument("--out", help="output folder (default reports/PRESET, or out/bench)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: 1 with --instances, else 2 or the "
                        "CPU count if smaller)")
    p.add_argument("--scheduler", default=None,
                   help="Dask distributed scheduler address (tcp://host:8786) instead of local")
    p.add_argument("--seed", type=int, default=0, help="seed passed to every method (0..2**31-1)")
    p.add_argument("--iterations", type=int, default=None,
                   help="iteration budget for the methods that have one (ls): reproducible bit "
                        "for bit, the time limit does not apply to them; recorded as mode")
    p.add_argument("--limit-instances", type=int, default=None,
                   help="at most N instances per preset set (stated in the report)")
    p.add_argument("--instance-cache", default="out/instances",
                   help="where preset instances are generated (default out/instances)")
    p.add_argument("--redo", default=None,
                   help="comma-separated methods whose stored rows are dropped and run again")
    p.add_argument("--from-best", action="store_true",
                   help="bks only: the methods that take a hint (cpsat, lns, pooled, mip) start "
                        "from the stored best plan")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-gantt", action="store_true", help="no Gantt chart in the report")


def run(args) -> int:
    if args.preset == "bks":  # the benchmark library (benchmarks/matap-lib, bench/bks.py)
        from matap.bench.bks import run as run_bks

        return run_bks(args)
    from matap.bench.suite import run as run_bench

    return run_bench(args)
