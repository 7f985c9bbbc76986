"""matap export INSTANCE --objective cmax|csum [--format lp|mps] [--paper-form] [--upper-bound]
--out FILE

The file holds the objective's constant (``ready_sum``, csum), so any LP/MIP solver reading it
reports matap's value; docs/formulation.md ("Exporting the model") says what each row adds."""

from __future__ import annotations

NAME = "export"
HELP = "write the MIP of an instance (paper section 3.1, constraints a-e) as an LP or MPS file"
ORDER = 35


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file")
    p.add_argument("--objective", required=True, help="cmax or csum")
    p.add_argument("--format", default=None, help="lp (default, readable) or mps")
    p.add_argument("--out", required=True, help="model file to write")
    p.add_argument("--paper-form", action="store_true",
                   help="only the paper's constraints (a)-(e) (with the path and no-circular-wait "
                        "rows): no valid inequalities, no symmetry rows, no heuristic bound")
    p.add_argument("--upper-bound", action="store_true",
                   help="tighten the big-M values and the variable bounds with a quick heuristic "
                        "plan's value (default: the safe horizon, no heuristic in the file)")
    p.add_argument("--no-upper-bound", action="store_true",
                   help="the default since the file no longer carries a heuristic bound unless "
                        "--upper-bound asks; kept for old scripts")
    p.add_argument("--no-symmetry", action="store_true", help="leave out the sym_ rows")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from matap.commands._common import emit_json
    from matap.errors import MatapInputError
    from matap.instance import Instance
    from matap.mdp import InfeasibleInstance, check_objective

    check_objective(args.objective)
    if args.upper_bound and (args.no_upper_bound or args.paper_form):
        other = "--paper-form" if args.paper_form else "--no-upper-bound"
        raise MatapInputError(f"--upper-bound: cannot be combined with {other}")
    fmt = args.format or ("mps" if str(args.out).endswith(".mps") else "lp")
    if fmt not in ("lp", "mps"):
        raise MatapInputError(f"--format: must be lp or mps, got {fmt!r}")
    from matap.jsonio import check_distinct, check_output_path

    check_distinct({"--out": args.out}, {"INSTANCE": args.instance})
    check_output_path(args.out)
    inst = Instance.load(args.instance)
    from matap.formulations import mip

    try:
        m = mip.build(inst, args.objective, upper_bound=bool(args.upper_bound),
                      symmetry=not args.no_symmetry, paper_form=args.paper_form,
                      objective_constant=True)
    except InfeasibleInstance as e:
        raise MatapInputError(f"{args.instance}: the instance has no feasible plan ({e})") from None
    from matap.jsonio import atomic_write

    # atomic: parent folders created, a failed write leaves nothing behind
    if fmt == "mps":
        atomic_write(args.out, lambda tmp: m.prob.writeMPS(str(tmp)))
    else:
        atomic_write(args.out, lambda tmp: m.prob.writeLP(str(tmp)))
    info = {"model": args.out, "format": fmt, "variables": m.prob.numVariables(),
            "constraints": m.prob.numConstraints(), "objective_constant": m.const, **m.info}
    if args.json:
        emit_json(info)
    else:
        print(f"{args.out}: {info['variables']} variables, {info['constraints']} constraints "
              f"({fmt})")
    return 0
