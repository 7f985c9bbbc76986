"""matap draw INSTANCE --out FILE.png|.pdf|.svg"""

from __future__ import annotations

NAME = "draw"
HELP = "picture of a generated data-center instance: the facility and the ticket racks"
ORDER = 45


def add_arguments(p) -> None:
    p.add_argument("instance", help="matap-instance/1 file made by matap generate")
    p.add_argument("--out", required=True, help="picture file (.png, .pdf or .svg)")


def run(args) -> int:
    from matap import datacenter as dc
    from matap.instance import Instance
    from matap.jsonio import check_distinct, check_image_path

    check_distinct({"--out": args.out}, {"INSTANCE": args.instance})
    check_image_path(args.out)  # a known picture format, a path that can be written
    inst = Instance.load(args.instance)
    dc.params_of(inst)  # not a generated instance: one line, exit 2
    from matap.datacenter_draw import draw

    draw(inst, args.out)
    print(f"wrote {args.out}")
    return 0
