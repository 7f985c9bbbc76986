"""One look for every chart of every report: a fixed colour and marker per method, font sizes
that read at the saved size, integer ticks where an axis counts.

The palette is the only place where a method gets its colour: a method keeps its colour in every
chart, whichever other methods share the chart and in whatever order they come. Methods not
listed get a colour from a reserve list, chosen by a stable hash of the name (the same in every
run).
"""

from __future__ import annotations

import zlib
from typing import Any

# Colour-blind-safe base (Okabe-Ito), grouped: rules warm (a rule's -append and -nd
# readings in a darker and a lighter shade, dashed and dotted), constructive/search blue-green,
# learned purple, exact dark.
METHOD_COLOURS: dict[str, str] = {
    "fcfs": "#E69F00",          # orange
    "spt": "#D55E00",           # vermilion
    "lpt": "#F0E442",           # yellow
    "fcfs-append": "#A86F00", "spt-append": "#8F3A00", "lpt-append": "#A89C00",  # darker
    "fcfs-nd": "#F3C466", "spt-nd": "#F09A66", "lpt-nd": "#C9BE2E",  # lighter / olive
    "greedy": "#56B4E9",        # sky blue
    "pilot": "#17BECF",         # cyan (a rollout of the -nd rule)
    "insertion": "#66C2A5",     # teal
    "ls": "#0072B2",            # blue
    "lns": "#009E73",           # green
    "policy": "#E7298A",        # magenta (the shipped policy, non-delay decoding)
    "policy-sample": "#54278F",  # dark purple
    "policy-pilot": "#BC80BD",  # lilac (the policy's plan + a rollout along its order)
    "policy-paper": "#CC79A7",  # pink (the paper's action space)
    "policy-paper-sample": "#7B3294",  # purple
    "cpsat": "#000000",         # black
    "mip": "#7F7F7F",           # grey
    "mip-highs": "#8C564B",     # brown
    "enum": "#B8860B",          # dark gold
    "bnb": "#1F78B4",           # mid blue (branch and bound with state dominance)
    "seq-exact": "#6A3D9A",     # dark violet (single-agent sequencing)
    "seq-ls": "#FDBF6F",        # light orange (single-agent sequencing)
    "pooled": "#4D4D4D",        # dark grey (exact/relaxation, one pool per skill)
}
METHOD_MARKERS: dict[str, str] = {
    "fcfs": "o", "spt": "v", "lpt": "^", "greedy": "s", "insertion": "P", "ls": "D", "lns": "X",
    "policy": "*", "policy-sample": "h", "pilot": "8", "policy-pilot": "H",
    "policy-paper": "*", "policy-paper-sample": "h", "cpsat": "o", "mip": "s", "mip-highs": "d", "enum": "x",
    "bnb": "+", "seq-exact": "p", "seq-ls": "<", "pooled": ">",
}
_RESERVE = ("#1B9E77", "#D95F02", "#7570B3", "#E7298A", "#66A61E", "#E6AB02", "#A6761D",
            "#1F78B4", "#B2DF8A", "#FB9A99")

FONT = {"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "xtick.labelsize": 8.5,
        "ytick.labelsize": 8.5, "legend.fontsize": 8.5}


def method_colour(method: str) -> str:
    """The colour of ``method`` in every chart (an alias, :data:`matap.methods.ALIASES`, has
    its method's)."""
    from matap.methods import ALIASES

    method = ALIASES.get(method, method)
    base = method.split("+")[0]
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    if base in METHOD_COLOURS:
        return METHOD_COLOURS[base]
    return _RESERVE[zlib.crc32(method.encode()) % len(_RESERVE)]


def method_marker(method: str) -> str:
    from matap.methods import ALIASES

    method = ALIASES.get(method, method)
    base = method.split("+")[0].removesuffix("-append").removesuffix("-nd")
    return METHOD_MARKERS.get(method, METHOD_MARKERS.get(base, "o"))


def method_style(method: str) -> dict[str, Any]:
    """Keyword arguments of ``Axes.plot`` for one method's line."""
    dash = "--" if method.endswith("-append") else ":" if method.endswith("-nd") else "-"
    return {"color": method_colour(method), "marker": method_marker(method), "label": method,
            "markersize": 5, "linewidth": 1.6, "linestyle": dash,
            "markeredgecolor": "0.2" if method == "lpt" else method_colour(method)}


def integer_axis(axis: Any) -> None:
    """Ticks on whole numbers only (an axis that counts tasks, tickets, instances)."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def ticket_colours(tickets: list[str]) -> dict[str, tuple[float, float, float]]:
    """Distinct, light-enough colours for ``tickets`` (in their order): 20 qualitative colours,
    then the same hues lightened and darkened for more tickets."""
    import matplotlib

    base = [matplotlib.colormaps["tab20"](i)[:3] for i in range(20)]
    base = base[0::2] + base[1::2]  # the strong ten first, then the light ten
    out = {}
    for i, t in enumerate(tickets):
        r, g, b = base[i % 20]
        shade = (i // 20) % 3  # 0: as is, 1: lighter, 2: darker
        if shade == 1:
            r, g, b = (0.55 * r + 0.45, 0.55 * g + 0.45, 0.55 * b + 0.45)
        elif shade == 2:
            r, g, b = (0.7 * r, 0.7 * g, 0.7 * b)
        out[t] = (r, g, b)
    return out
