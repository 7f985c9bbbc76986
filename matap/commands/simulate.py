"""matap simulate INSTANCE --method M --objective cmax|csum [--variance low|high]
[--replan-threshold T | --plan-once] [--seed N] [--arrivals FILE] [--truth FILE] [--out PLAN]
[--realized-out FILE] [--json]"""

from __future__ import annotations

NAME = "simulate"
HELP = ("execute a method's plan under uncertainty, re-planning on deviations (paper 5.4); "
        "regret against looking into the future")
ORDER = 35
DEFAULT_THRESHOLD = 10.0


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file: its times are the estimates")
    p.add_argument("--method", required=True,
                   help="any method of matap solve (fcfs, spt, lpt, greedy, pilot, ls, cpsat, "
                        "...); it plans, re-plans and gives the hindsight value")
    p.add_argument("--objective", required=True, help="cmax or csum")
    p.add_argument("--variance", default="high",
                   help="low or high: spread of the true times around the estimates "
                        "(docs/datacenter.md; default high)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--replan-threshold", type=float, default=None, metavar="T",
                   help="re-plan when a finished task's completion deviates from the plan by more "
                        f"than T (instance time unit; 0 = at every deviation; default "
                        f"{DEFAULT_THRESHOLD:g})")
    g.add_argument("--plan-once", action="store_true",
                   help="never re-plan on deviations (released tickets are still planned)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the true times (realize) and of the method (default 0)")
    p.add_argument("--truth", default=None, metavar="FILE",
                   help="take the true times from this instance file (e.g. an earlier "
                        "--realized-out) instead of drawing them")
    p.add_argument("--arrivals", default=None, metavar="FILE",
                   help='JSON list of {"time": t, "ticket": id}: tickets of the instance held '
                        "back until t, then planned by a re-plan (docs/replanning.md)")
    p.add_argument("--time-limit", type=float, default=None,
                   help="seconds per solve (exact and anytime methods)")
    p.add_argument("--checkpoint", help="learned policy weights (policy, policy-sample)")
    p.add_argument("--samples", type=int, default=None, help="samples for policy-sample")
    p.add_argument("--plain-rules", action="store_true",
                   help="rules re-rank a ticket in progress by what is left of it (default: by "
                        "the whole ticket, docs/replanning.md)")
    p.add_argument("--out", help="write the executed plan (matap-plan/1, meta.schedule = "
                                 "{task: [start, end]})")
    p.add_argument("--realized-out", help="write the instance with the true times")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--timetable", default=None, metavar="OUT.csv",
                   help="write the executed times, one row per agent and task: agent,task,ticket,"
                        "kind,location,start,end (- : stdout; matap/timetable.py)")
    p.add_argument("--start", default=None, metavar="HH:MM",
                   help="with --timetable: clock times from this start of the day (time 0)")


def run(args) -> int:
    from matap import methods
    from matap.commands._common import emit_json, seed_arg, time_limit_arg
    from matap.commands._methods import check_method
    from matap.errors import MatapInputError
    from matap.instance import Instance
    from matap.jsonio import check_distinct, check_output_path
    from matap.mdp import check_objective
    from matap.simulate import check_same_structure, load_arrivals, simulate
    from matap.uncertainty import realize, spread

    check_objective(args.objective)
    time_limit_arg("--time-limit", args.time_limit)
    seed_arg("--seed", args.seed)
    check_distinct({"--out": args.out, "--realized-out": args.realized_out,
                    "--timetable": args.timetable},
                   {"INSTANCE": args.instance, "--truth": args.truth, "--arrivals": args.arrivals,
                    "--checkpoint": args.checkpoint})
    for out in (args.out, args.realized_out):
        if out:
            check_output_path(out)  # before the run: a bad path wastes no time
    check_method(args.method, {})  # unknown method: exit 2 before reading anything
    if args.truth is None:
        spread(args.variance)
    if args.replan_threshold is not None and not 0 <= args.replan_threshold < float("inf"):
        raise MatapInputError(f"--replan-threshold: must be a finite number >= 0, "
                              f"got {args.replan_threshold}")
    threshold = None if args.plan_once else (
        DEFAULT_THRESHOLD if args.replan_threshold is None else args.replan_threshold)
    from matap import timetable

    day_start = timetable.parse_clock(args.start) if args.start is not None else None
    if day_start is not None and args.timetable is None:
        raise MatapInputError("--start: needs --timetable")
    timetable.check_output(args.timetable, json_too=args.json)
    est = Instance.load(args.instance)
    if args.truth is not None:
        true = Instance.load(args.truth)
        check_same_structure(est, true)
        variance = true.meta.get("realized", {}).get("variance", "file") \
            if isinstance(true.meta.get("realized"), dict) else "file"
    else:
        true = realize(est, args.variance, args.seed)
        variance = args.variance
    arrivals = load_arrivals(args.arrivals, est) if args.arrivals else ()
    opts = {}
    if args.checkpoint:
        opts["checkpoint"] = args.checkpoint
    if args.samples is not None:
        opts["samples"] = args.samples
    check_method(args.method, opts)  # an option the method does not take: exit 2
    solver, future = methods.replanning_solvers(
        args.method, est, stable_tickets=not args.plain_rules, time_limit=args.time_limit,
        seed=args.seed, **opts)
    try:
        res = simulate(est, true, solver, args.objective, threshold=threshold,
                       arrivals=arrivals, hindsight=future)
    except RuntimeError as e:  # the method found no plan (an infeasible instance)
        import sys

        sys.stderr.write(f"matap simulate: {e}\n")
        return 1
    res.meta.update(variance=variance, seed=args.seed, instance=est.name,
                    arrivals=len(arrivals))
    if args.realized_out:
        true.save(args.realized_out)
    if args.out:
        res.plan(est).save(args.out, est)
    if args.timetable is not None:
        timetable.write(args.timetable, est, res.sequences, res.start, res.end,
                        day_start=day_start)
    if args.json:
        emit_json({**res.summary(), "plan": args.out, "realized_instance": args.realized_out})
    else:
        when = "plan once" if threshold is None else f"threshold {threshold:g}"
        h = "-" if res.hindsight is None else f"{res.hindsight:.6g}"
        rg = "-" if res.regret is None else f"{res.regret:.2f}%"
        print(f"{args.method} {args.objective} ({variance} variance, {when}): realized "
              f"{res.realized:.6g}, hindsight {h}, regret {rg}, {res.n_replans} re-plans, "
              f"planned {res.planned:.6g}" + (f" -> {args.out}" if args.out else ""))
    return 0
