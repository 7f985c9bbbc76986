"""matap validate FILE [--instance I]"""

from __future__ import annotations

NAME = "validate"
HELP = "check an instance file (or a plan file, with --instance) against docs/formats.md"
ORDER = 10


def add_arguments(p) -> None:
    p.add_argument("file", help="matap-instance/1 file, or matap-plan/1 file with --instance")
    p.add_argument("--instance", help="instance the plan belongs to (validates FILE as a plan)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from matap.commands._common import emit_json
    from matap.instance import Instance
    from matap.plan import Plan, evaluate

    if args.instance:
        inst = Instance.load(args.instance)
        plan = Plan.load(args.file, inst)
        sch = evaluate(inst, plan)
        out = {"valid": True, "kind": "plan", "feasible": sch.feasible}
        if not sch.feasible:
            out["reason"] = sch.reason
        if args.json:
            emit_json(out)
        else:
            state = "feasible" if sch.feasible else f"infeasible: {sch.reason}"
            print(f"{args.file}: valid plan, {state}")
        return 0
    inst = Instance.load(args.file)
    out = {
        "valid": True, "kind": "instance", "name": inst.name, "tasks": inst.n_tasks,
        "agents": inst.n_agents, "skills": list(inst.skills),
    }
    if args.json:
        emit_json(out)
    else:
        print(f"{args.file}: valid instance {inst.name!r} ({inst.n_tasks} tasks, "
              f"{inst.n_agents} agents, skills {', '.join(inst.skills)})")
    return 0
