"""matap gantt INSTANCE PLAN [PLAN2] --out FILE.png"""

from __future__ import annotations

NAME = "gantt"
HELP = "Gantt chart of a plan (a second plan is drawn below the first, same time axis)"
ORDER = 70


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file")
    p.add_argument("plans", nargs="+", metavar="PLAN", help="one or two matap-plan/1 files")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--title", action="append", help="panel title (repeat for the second plan)")


def run(args) -> int:
    from matap.commands._common import warn_plan_instance
    from matap.errors import MatapInputError
    from matap.instance import Instance
    from matap.jsonio import check_distinct, check_image_path
    from matap.plan import Plan
    from matap.plotting import draw

    if len(args.plans) > 2:
        raise MatapInputError(f"PLAN: at most two plans, got {len(args.plans)}")
    check_distinct({"--out": args.out},
                   {"INSTANCE": args.instance, **{f"PLAN {p}": p for p in args.plans}})
    check_image_path(args.out)  # before any drawing: a bad --out is one line, nothing written
    inst = Instance.load(args.instance)
    plans = [Plan.load(p, inst) for p in args.plans]
    warn_plan_instance(args.plans, plans, inst)
    path = draw(inst, plans, args.out, titles=args.title)
    print(f"wrote {path}")
    return 0
