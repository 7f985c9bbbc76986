"""matap evaluate INSTANCE PLAN [--json]"""

from __future__ import annotations

import sys

NAME = "evaluate"
HELP = "schedule and objectives (cmax, csum) of a plan, or why it is infeasible"
ORDER = 20


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file")
    p.add_argument("plan", help="matap-plan/1 file")
    p.add_argument("--json", action="store_true", help="print one JSON object (with the schedule)")


def run(args) -> int:
    from matap.commands._common import emit_json, warn_plan_instance
    from matap.instance import Instance
    from matap.plan import Plan, evaluate

    inst = Instance.load(args.instance)
    plan = Plan.load(args.plan, inst)
    warn_plan_instance([args.plan], [plan], inst)
    sch = evaluate(inst, plan)
    if args.json:
        emit_json(sch.to_json(inst))
    elif sch.feasible:
        print(f"feasible  cmax {sch.cmax:.6g}  csum {sch.csum:.6g}  ({inst.time_unit})")
    else:
        sys.stderr.write(f"infeasible: {sch.reason}\n")
    return 0 if sch.feasible else 1
