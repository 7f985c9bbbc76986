"""matap solve INSTANCE --method M --objective cmax|csum [...]"""

from __future__ import annotations

import sys

NAME = "solve"
HELP = "run one method on an instance and write its plan (matap-plan/1)"
ORDER = 30


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file")
    p.add_argument("--method", required=True, help="fcfs, spt, lpt, greedy, pilot, ls, lns, "
                   "enum, bnb, cpsat, mip, mip-highs, policy, policy-sample, policy-paper, ... "
                   "(every name: matap.methods.METHODS; README)")
    p.add_argument("--objective", required=True, help="cmax or csum")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (exact and anytime methods)")
    p.add_argument("--seed", type=int, default=0, help="seed of the method (0..2**31-1)")
    p.add_argument("--iterations", type=int, default=None,
                   help="iteration budget of methods that have one (ls): the run is then "
                        "reproducible bit for bit and the time limit does not apply")
    p.add_argument("--out", help="write the plan here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--timetable", default=None, metavar="OUT.csv",
                   help="also write one row per agent and task: agent,task,ticket,kind,location,"
                        "start,end (- : stdout; matap/timetable.py)")
    p.add_argument("--start", default=None, metavar="HH:MM",
                   help="with --timetable: clock times from this start of the day (time 0)")
    p.add_argument("--checkpoint", help="learned policy weights (policy, policy-sample)")
    p.add_argument("--samples", type=int, default=None, help="samples for policy-sample")
    p.add_argument("--workers", type=int, default=None, help="solver threads (cpsat)")
    p.add_argument("--hint", default=None,
                   help="starting plan of cpsat, mip, mip-highs, lns: a method name (run with a fifth "
                        "of the time limit) or a matap-plan/1 file (default: the best fast method)")


def _hint_file(hint: str | None) -> str | None:
    """The --hint value when it names an existing file (else it is a method name)."""
    from pathlib import Path

    return hint if hint and Path(hint).is_file() else None


def run(args) -> int:
    from matap import methods as registry
    from matap.commands._common import emit_json, int_range, seed_arg, time_limit_arg
    from matap.commands._methods import check_method
    from matap.instance import Instance
    from matap.jsonio import check_distinct, check_output_path
    from matap.mdp import check_objective

    check_objective(args.objective)
    time_limit_arg("--time-limit", args.time_limit)
    seed_arg("--seed", args.seed)
    int_range("--workers", args.workers, 1, 1024)
    int_range("--samples", args.samples, 1)
    int_range("--iterations", args.iterations, 1)
    check_distinct({"--out": args.out, "--timetable": args.timetable},
                   {"INSTANCE": args.instance, "--hint": _hint_file(args.hint),
                    "--checkpoint": args.checkpoint})
    if args.out:
        check_output_path(args.out)  # before the solve: a bad --out wastes no time
    check_method(args.method, {})  # unknown method: exit 2 before reading anything else
    from matap import timetable

    day_start = timetable.parse_clock(args.start) if args.start is not None else None
    if day_start is not None and args.timetable is None:
        from matap.errors import MatapInputError

        raise MatapInputError("--start: needs --timetable")
    timetable.check_output(args.timetable, json_too=args.json)
    inst = Instance.load(args.instance)
    opts = {}
    if args.checkpoint:
        opts["checkpoint"] = args.checkpoint
    if args.samples is not None:
        opts["samples"] = args.samples
    if args.workers is not None:
        opts["workers"] = args.workers
    if args.iterations is not None:
        opts["iterations"] = args.iterations
    if args.hint is not None:
        opts["hint"] = _hint(args.hint, inst)
    check_method(args.method, opts)  # an option the method does not take: exit 2
    res = registry.solve(args.method, inst, args.objective, time_limit=args.time_limit,
                         seed=args.seed, **opts)
    path = None
    if args.out and res.plan is not None:
        res.plan.save(args.out, inst)
        path = args.out
    if args.timetable is not None and res.plan is not None:
        from matap.plan import evaluate

        sch = evaluate(inst, res.plan)
        timetable.write(args.timetable, inst, res.plan.sequences, sch.start, sch.end,
                        day_start=day_start)
    wanted = [f"{flag} {v}" for flag, v in (("--out", args.out), ("--timetable", args.timetable))
              if v]
    if res.plan is None and wanted:
        wanted = " and ".join(wanted)
        sys.stderr.write(f"matap solve: warning: {res.method} found no plan ({res.status}, "
                         f"{res.time_s:.3g} s); {wanted} not written\n")
    if args.json:
        emit_json(res.to_json(path))
    else:
        val = "-" if res.value is None else f"{res.value:.6g}"
        bnd = "-" if res.bound is None else f"{res.bound:.6g}"
        print(f"{res.method} {res.objective}: {val} (bound {bnd}, {res.status}, {res.time_s:.3f} s)"
              + (f" -> {path}" if path else ""))
    return 0 if res.status != "infeasible" else 1


def _hint(value: str, inst):
    """``--hint``: a registered method's name, or a plan file of this instance."""
    import os

    from matap import methods as registry
    from matap.errors import MatapInputError
    from matap.jsonio import read_json
    from matap.plan import Plan, evaluate

    if value in registry.METHODS or value in registry.ALIASES:
        return value
    if not os.path.isfile(value):
        raise MatapInputError(f"--hint: unknown method or missing plan file {value!r} "
                              f"(methods: {', '.join(registry.METHODS)})")
    doc = read_json(value)
    name = doc.get("instance") if isinstance(doc, dict) else None
    if name is not None and name != inst.name:
        raise MatapInputError(f"--hint: {value} is a plan for instance {name!r}, not {inst.name!r}")
    try:
        plan = Plan.from_dict(doc, inst)
    except MatapInputError as e:
        raise MatapInputError(f"--hint: {value}: {e}") from None
    sch = evaluate(inst, plan)
    if not sch.feasible:
        raise MatapInputError(f"--hint: {value} is not a feasible plan of {inst.name!r}: {sch.reason}")
    return plan
