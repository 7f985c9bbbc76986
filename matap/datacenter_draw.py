"""Drawing of a data-center instance: the facility, one panel per floor, and the tickets' racks.

Kept apart from :mod:`matap.datacenter` so that the generator never needs matplotlib; it is
imported only here, inside :func:`draw` (``matap generate --draw``, ``matap draw``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from matap import datacenter as dc
from matap.instance import Instance

_TYPE_COLOURS = {"install": "tab:green", "replace": "tab:blue", "repair": "tab:orange",
                 "decommission": "tab:red"}


def draw(inst: Instance, path: str | Path, *, dpi: int = 110) -> Path:
    """Draw the facility (one panel per floor) and the ticket racks of ``inst`` to a PNG.

    Imports matplotlib (Agg backend) here only.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    p = dc.params_of(inst)
    fac = dc.facility(p)
    tickets = inst.meta.get("tickets", [])
    depth = p.room_door_depth_m + p.aisle_length_m + 2.0
    fig, axes = plt.subplots(p.floors, 1, figsize=(13, 1.9 * p.floors + 0.9), squeeze=False)
    half = p.aisles_per_room * p.aisle_pitch_m / 2
    for f in range(p.floors):
        ax = axes[p.floors - 1 - f, 0]  # top floor on top
        ax.plot([0, p.floor_length_m], [0, 0], color="0.6", lw=6, solid_capstyle="butt",
                zorder=1)
        for r in np.flatnonzero(fac.room_floor == f):
            x0 = fac.room_x[r] - p.room_width_m / 2
            ax.add_patch(Rectangle((x0 + 0.5, -depth), p.room_width_m - 1, depth - 1.5,
                                   fill=False, ec="0.3", lw=1))
            for a in range(p.aisles_per_room):
                xa = fac.room_x[r] - half + (a + 0.5) * p.aisle_pitch_m
                ax.plot([xa, xa], [-p.room_door_depth_m, -p.room_door_depth_m - p.aisle_length_m],
                        color="0.85", lw=1, zorder=0)
            ax.text(fac.room_x[r], -depth + 1.0, f"R{r}", ha="center", va="bottom", fontsize=8)
        if f == 0:
            ax.add_patch(Rectangle((0.5, -depth), p.warehouse_length_m - 1, depth - 1.5,
                                   fc="0.93", ec="0.3", lw=1))
            ax.text(p.warehouse_length_m / 2, -depth + 1.0, "warehouse", ha="center",
                    va="bottom", fontsize=8)
            ax.plot(fac.x[dc.WS_NODE], fac.y[dc.WS_NODE], "s", color="k", ms=8)
            ax.annotate("WS x2", (fac.x[dc.WS_NODE], fac.y[dc.WS_NODE]), xytext=(-26, 4),
                        textcoords="offset points", fontsize=7)
            ax.plot(fac.x[dc.DR_HOME_NODE], fac.y[dc.DR_HOME_NODE], "D", color="tab:purple", ms=6)
            ax.annotate("DR bays", (fac.x[dc.DR_HOME_NODE], fac.y[dc.DR_HOME_NODE]), xytext=(4, -10),
                        textcoords="offset points", fontsize=7)
        if f == p.staging_floor:
            ax.plot(fac.x[dc.STAGING_NODE], fac.y[dc.STAGING_NODE], "^", color="tab:brown", ms=8)
            ax.annotate("HW staging", (fac.x[dc.STAGING_NODE], fac.y[dc.STAGING_NODE]),
                        xytext=(-52, -2), textcoords="offset points", fontsize=7)
        for x in p.elevator_x_m:
            ax.add_patch(Rectangle((x - 2.5, 0.8), 5, 4, fc="tab:gray", ec="k", lw=0.8))
            ax.text(x + 3.5, 2.8, "elev.", ha="left", va="center", fontsize=7)
        for t in tickets:
            if t.get("floor") != f:
                continue
            r = int(str(t["room"])[1:])
            xr = fac.room_x[r] - half + (t["aisle"] + 0.5) * p.aisle_pitch_m
            yr = -p.room_door_depth_m - (t["rack"] + 0.5) * p.rack_width_m
            ax.plot(xr, yr, "o", color=_TYPE_COLOURS.get(t["type"], "k"), ms=5, zorder=3)
            ax.annotate(t["id"], (xr, yr), xytext=(2, 2), textcoords="offset points",
                        fontsize=5, zorder=3)
        ax.set_xlim(-2, p.floor_length_m + 2)
        ax.set_ylim(-depth - 1, 12)
        ax.set_aspect("equal")
        ax.set_ylabel(f"floor {f}")
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("m along the corridor")
    handles = [plt.Line2D([], [], marker="o", ls="", color=c, label=k)
               for k, c in _TYPE_COLOURS.items()]
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.legend(handles=handles, loc="upper right", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(f"{inst.name}: {len(tickets)} tickets at their racks", fontsize=10, x=0.01,
                 ha="left")
    out = Path(path)
    from matap.jsonio import save_figure

    save_figure(fig, out, dpi=dpi)  # atomic: whole or nothing
    plt.close(fig)
    return out
