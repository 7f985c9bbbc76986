"""matap solve INSTANCE --method M --objective cmax|csum [...]"""

from __future__ import annotations

NAME = "solve"
HELP = "run one method on an instance and write its plan (matap-plan/1)"
ORDER = 30


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file")
    p.add_argument("--method", required=True, help="fcfs, spt, lpt, greedy, ls, enum, cpsat, mip, "
                   "mip-highs, policy, policy-sample")
    p.add_argument("--objective", required=True, help="cmax or csum")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (exact and anytime methods)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="write the plan here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--checkpoint", help="learned policy weights (policy, policy-sample)")
    p.add_argument("--samples", type=int, default=None, help="samples for policy-sample")
    p.add_argument("--workers", type=int, default=None, help="solver threads (cpsat)")


def run(args) -> int:
    from matap import methods as registry
    from matap.commands._common import emit_json, positive_float
    from matap.instance import Instance
    from matap.mdp import check_objective

    check_objective(args.objective)
    positive_float("--time-limit", args.time_limit)
    fn_check = registry.get(args.method)  # unknown method: exit 2 before reading anything else
    del fn_check
    inst = Instance.load(args.instance)
    opts = {}
    if args.checkpoint:
        opts["checkpoint"] = args.checkpoint
    if args.samples is not None:
        opts["samples"] = args.samples
    if args.workers is not None:
        opts["workers"] = args.workers
    res = registry.solve(args.method, inst, args.objective, time_limit=args.time_limit,
                         seed=args.seed, **opts)
    path = None
    if args.out and res.plan is not None:
        res.plan.save(args.out, inst)
        path = args.out
    if args.json:
        emit_json(res.to_json(path))
    else:
        val = "-" if res.value is None else f"{res.value:.6g}"
        bnd = "-" if res.bound is None else f"{res.bound:.6g}"
        print(f"{res.method} {res.objective}: {val} (bound {bnd}, {res.status}, {res.time_s:.3f} s)"
              + (f" -> {path}" if path else ""))
    return 0 if res.status != "infeasible" else 1
