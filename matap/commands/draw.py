"""matap draw INSTANCE --out FILE.png"""

from __future__ import annotations

NAME = "draw"
HELP = "picture of a generated data-center instance: the facility and the ticket racks"
ORDER = 45


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file made by matap generate")
    p.add_argument("--out", required=True, help="PNG file")


def run(args) -> int:
    from matap import datacenter as dc
    from matap.errors import MatapInputError
    from matap.instance import Instance

    if not str(args.out).lower().endswith(".png"):
        raise MatapInputError(f"--out: must name a .png file, got {args.out}")
    inst = Instance.load(args.instance)
    dc.params_of(inst)  # not a generated instance: one line, exit 2
    from matap.datacenter_draw import draw

    draw(inst, args.out)
    print(f"wrote {args.out}")
    return 0
