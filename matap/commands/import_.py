"""matap import vallada-ruiz|tsplib FILE [--return] --out FILE"""

from __future__ import annotations

NAME = "import"
HELP = ("convert a classic instance file (Vallada-Ruiz R|S_ijk|C_max, TSPLIB TSP/ATSP) into "
        "matap-instance/1")
ORDER = 25


def add_arguments(p) -> None:
    p.add_argument("format", help="vallada-ruiz or tsplib")
    p.add_argument("file", help="the classic instance file")
    p.add_argument("--return", dest="closing", action="store_true",
                   help="tsplib: add the closing depot task RET (tour length / latency with "
                        "the return, as published)")
    p.add_argument("--out", required=True, help="where to write the matap-instance/1 file")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from matap.commands._common import emit_json
    from matap.errors import MatapInputError
    from matap.formulations import importers
    from matap.instance import Instance
    from matap.jsonio import check_distinct, check_output_path

    check_distinct({"--out": args.out}, {"FILE": args.file})
    check_output_path(args.out)
    if args.format not in importers.FORMATS:
        raise MatapInputError(f"format: must be vallada-ruiz or tsplib, got {args.format!r}")
    if args.closing and args.format != "tsplib":
        raise MatapInputError("--return: only for tsplib files")
    if args.format == "tsplib":
        doc = importers.from_tsplib(args.file, closing=args.closing)
    else:
        doc = importers.from_vallada_ruiz(args.file)
    inst = Instance.from_dict(doc)  # the importers' output obeys docs/formats.md
    inst.save(args.out)
    if args.json:
        emit_json({"instance": args.out, "name": inst.name, "tasks": inst.n_tasks,
                   "agents": inst.n_agents, "format": args.format})
    else:
        print(f"{args.format} {args.file} -> {args.out} ({inst.n_tasks} tasks, "
              f"{inst.n_agents} agents)")
    return 0
