"""The data-center flags of the commands: ``--agents DR=8,HW=8,WR=3,WS=2``, ``--mix
install=45,...`` and ``--profile NAME`` (the text forms; :mod:`matap.datacenter` takes the
parsed values and names its own keys in its errors)."""

from __future__ import annotations

import math

from matap import datacenter as dc
from matap.errors import MatapInputError


def parse_profile(name: str, where: str = "--profile") -> dc.DatacenterParams:
    """The parameters of generator profile ``name``; an unknown name is one line naming the
    known profiles."""
    if name not in dc.PROFILES:
        raise MatapInputError(
            f"{where}: unknown profile {name!r} (known: {', '.join(dc.PROFILES)})")
    return dc.PROFILES[name]


def _pairs(text: str, where: str, form: str, what: str, known: tuple[str, ...], case):
    """The ``KEY=VALUE`` items of a comma-separated flag, each key checked: known (``case``
    normalises it first) and given once. Yields (key, value text)."""
    seen: set[str] = set()
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        key, eq, val = item.partition("=")
        key = case(key.strip())
        if not eq:
            raise MatapInputError(f'{where}: expected {form}, got "{item}"')
        if key not in known:
            raise MatapInputError(f'{where}: unknown {what} "{key}" (expected {", ".join(known)})')
        if key in seen:
            raise MatapInputError(f'{where}: {what} "{key}" given twice')
        seen.add(key)
        yield key, val


def parse_agents(text: str | None, where: str = "--agents") -> dict[str, int]:
    """``"DR=8,HW=8,WR=3,WS=2"`` -> counts per skill (skills left out keep their default).

    ``where`` labels the messages (the flag, or a configuration key).

    Raises
    ------
    MatapInputError
        Unknown skill, repeated skill, malformed item, or a count below 1.
    """
    out = dict(dc.DEFAULT_AGENTS)
    if text is None:
        return out
    for key, val in _pairs(text, where, "SKILL=COUNT", "skill", tuple(dc.SKILLS), str.upper):
        try:
            n = int(val.strip())
        except ValueError:
            raise MatapInputError(f'{where}: {key} must be an integer, got "{val}"') from None
        if n < 1:
            raise MatapInputError(f"{where}: {key} must be >= 1 (every ticket needs it), got {n}")
        out[key] = n
    return out


def parse_mix(text: str, where: str = "--mix") -> tuple[float, float, float, float]:
    """``"install=45,replace=30,repair=20,decommission=5"`` -> shares (ticket types left out: 0).

    ``where`` labels the messages (the flag, or a configuration key).

    Raises
    ------
    MatapInputError
        Unknown ticket type, repeated type, a negative or non-numeric share, or all shares 0.
    """
    share = dict.fromkeys(dc.TICKET_TYPES, 0.0)
    for key, val in _pairs(text, where, "TYPE=SHARE", "ticket type", tuple(dc.TICKET_TYPES),
                           str.lower):
        try:
            x = float(val)
        except ValueError:
            raise MatapInputError(f'{where}: {key} must be a number, got "{val}"') from None
        if not (math.isfinite(x) and x >= 0):
            raise MatapInputError(f"{where}: {key} must be a number >= 0, got {val.strip()}")
        share[key] = x
    if not sum(share.values()) > 0:
        raise MatapInputError(f"{where}: the shares must not all be 0")
    return tuple(share[k] for k in dc.TICKET_TYPES)  # type: ignore[return-value]
