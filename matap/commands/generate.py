"""matap generate [--tickets N] [--agents DR=8,HW=8,WR=3,WS=2] [--seed N] [--count K]
[--variance low|high] [--mix ...] [--stagger MAX] [--draw FILE.png] --out PATH"""

from __future__ import annotations

NAME = "generate"
HELP = "data-center instances (docs/datacenter.md): one file, or K seeds into a folder"
ORDER = 40


def add_arguments(p) -> None:
    p.add_argument("--tickets", type=int, default=40, help="tickets per instance (default 40)")
    p.add_argument("--tickets-file", default=None, metavar="DAY.csv",
                   help="build the instance from these tickets instead of drawing them: CSV with "
                        "the header ticket,kind,room,aisle,position,items (matap/tickets.py, "
                        "docs/datacenter.md); --tickets and --mix do not apply")
    p.add_argument("--agents", default="DR=8,HW=8,WR=3,WS=2",
                   help="agents per skill (default DR=8,HW=8,WR=3,WS=2; skills left out keep "
                        "their default)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0); with --count the first")
    p.add_argument("--count", type=int, default=None,
                   help="write K instances, seeds N..N+K-1, into the folder --out "
                        "(files dc-<N>t-s<seed>.json)")
    p.add_argument("--variance", default=None,
                   help="low or high: write one draw of the true times (matap.uncertainty) "
                        "instead of the estimates; meta.realized says so")
    p.add_argument("--profile", default="paper",
                   help="generator parameters: paper (default; calibrated to the paper's Table 1) "
                        "or spec (the specification's figures); docs/datacenter.md")
    p.add_argument("--mix", default=None,
                   help="ticket shares, default install=45,replace=30,repair=20,decommission=5 "
                        "(types left out get 0)")
    p.add_argument("--stagger", type=float, default=0.0,
                   help="ready times uniform in [0, MAX] minutes (default 0: all idle at 0)")
    p.add_argument("--draw", default=None, metavar="FILE.png",
                   help="also draw the facility and the ticket racks (the first instance; "
                        ".png, .pdf or .svg)")
    p.add_argument("--out", required=True, help="instance file (.json or .json.gz), or the "
                                                "folder with --count")
    p.add_argument("--json", action="store_true", help="print one JSON object (files written)")


def run(args) -> int:
    import dataclasses
    from pathlib import Path

    from matap import datacenter as dc
    from matap.commands._common import MAX_SEED, emit_json, seed_arg, tickets_arg
    from matap.commands._dcflags import parse_agents, parse_mix, parse_profile
    from matap.errors import MatapInputError
    from matap.instance import Instance
    from matap.jsonio import write_json

    tickets_arg("--tickets", args.tickets)
    seed_arg("--seed", args.seed)
    if args.count is not None and args.count < 1:
        raise MatapInputError(f"--count: must be >= 1, got {args.count}")
    if not (args.stagger >= 0 and args.stagger < float("inf")):
        raise MatapInputError(f"--stagger: must be a number >= 0, got {args.stagger}")
    from matap.instance import MAX_TIME

    if args.stagger > MAX_TIME / 2:  # ready times stay below the largest time value
        raise MatapInputError(f"--stagger: at most {MAX_TIME / 2:g}, got {args.stagger}")
    agents = parse_agents(args.agents)
    params = parse_profile(args.profile)
    if args.mix is not None:
        params = params.replace(mix=parse_mix(args.mix))
    if args.variance is not None:
        from matap.uncertainty import realize, spread

        spread(args.variance)  # bad level: exit 2 before writing anything
    out = Path(args.out)
    if args.count is None:
        if out.is_dir():
            raise MatapInputError(f"--out: {out} is a folder (give a file, or --count K)")
        seeds = [args.seed]
    else:
        if out.exists() and not out.is_dir():
            raise MatapInputError(f"--out: {out} is a file (--count writes a folder)")
        seeds = list(range(args.seed, args.seed + args.count))
    from matap.jsonio import check_distinct

    check_distinct({"--out": args.out, "--draw": args.draw}, {"--tickets-file": args.tickets_file})
    if args.draw is not None:
        from matap.jsonio import check_image_path

        check_image_path(args.draw, "--draw")  # before any instance is written
    if args.count is not None:
        if args.seed + args.count - 1 > MAX_SEED:  # the last seed of the folder
            raise MatapInputError(f"--seed: with --count {args.count} at most "
                                  f"{MAX_SEED - args.count + 1} (seeds up to {MAX_SEED}), got {args.seed}")
    rows = None
    if args.tickets_file is not None:  # every row checked before anything is written
        from matap.tickets import instance_dict, read_tickets

        if args.mix is not None:
            raise MatapInputError("--mix: does not apply with --tickets-file")
        rows = read_tickets(args.tickets_file, params=params)

    written, tasks, first = [], [], None
    for seed in seeds:
        if rows is None:
            doc = dc.generate_dict(args.tickets, agents=agents, seed=seed, params=params,
                                   stagger=args.stagger)
        else:
            stem = Path(args.tickets_file).name.split(".")[0] or "tickets"
            doc = instance_dict(rows, agents=agents, seed=seed, params=params, stagger=args.stagger,
                                name=stem if args.count is None else f"{stem}-s{seed}")
        if args.variance is not None:
            inst = realize(Instance.from_dict(doc), args.variance, seed)
            name = (dc.instance_name(args.tickets, agents, seed, args.variance, args.profile)
                    if rows is None
                    else f"{doc['name']}-{args.variance}")
            doc = dataclasses.replace(inst, name=name).to_dict()
        name = doc["name"]
        path = out if args.count is None else out / f"{name}.json"
        write_json(doc, path, indent=None)  # compact: the matrices make up most of the file
        written.append(str(path))
        tasks.append(len(doc["tasks"]))
        if first is None:
            first = doc
    if args.draw is not None:
        from matap.datacenter_draw import draw

        try:
            draw(Instance.from_dict(first), args.draw)
        except BaseException:  # a failed picture leaves no instance behind either
            for w in written:
                Path(w).unlink(missing_ok=True)
            raise
    if args.json:
        emit_json({"files": written, "tasks": tasks, "draw": args.draw})
    else:
        where = written[0] if len(written) == 1 else f"{len(written)} files in {out}"
        print(f"wrote {where} ({min(tasks)}-{max(tasks)} tasks)"
              + (f", picture {args.draw}" if args.draw else ""))
    return 0
