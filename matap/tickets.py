"""A day's real tickets (a CSV file) as an instance of the generator's facility.

``matap generate --tickets-file day.csv`` reads a file such as::

    ticket,kind,room,aisle,position,items
    T-1041,install,3,5,12,2
    T-1042,repair,0,0,7,1
    T-1043,decommission,11,7,29,4

one row per ticket: ``kind`` is install, replace, repair or decommission; ``room`` 0-11 (rooms
0-3 on floor 0, 4-7 on floor 1, 8-11 on floor 2), ``aisle`` 0-7 and ``position`` 0-29 (the rack
along the aisle) locate the rack as in docs/datacenter.md; ``items`` is the number of servers (or
parts, for a repair) to move, 1 to the delivery robot's capacity (4). The ranges are those of
the generator's parameters (:class:`matap.datacenter.DatacenterParams`). Columns may come in any
order; blank lines are skipped; a UTF-8 byte-order mark (spreadsheet export) is accepted.

Each ticket becomes the generator's task chain (``<ticket>.L``, ``.P``, ``.U``) with the
generator's durations for its kind and items (their random parts, the shelf a robot fetches from
and the spread of the repair time, drawn from ``--seed``) and every travel time from the
facility graph. A bad row is one :class:`~matap.errors.MatapInputError` naming the file, the line
number and the column, e.g. ``day.csv line 3, column room: must be an integer 0-11, got "12"``.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import datacenter as dc
from .errors import MatapInputError

COLUMNS = ("ticket", "kind", "room", "aisle", "position", "items")
KINDS = tuple(dc.TICKET_TYPES)


@dataclass(frozen=True)
class TicketRow:
    """One ticket of a tickets file (``line``: its line number in the file, 1 = the header)."""

    ticket: str
    kind: str
    room: int
    aisle: int
    position: int
    items: int
    line: int = 0

    def as_generator_ticket(self) -> dict[str, Any]:
        """The dict that :func:`matap.datacenter.generate_dict` takes in ``tickets``."""
        return {"id": self.ticket, "type": self.kind, "room": self.room, "aisle": self.aisle,
                "rack": self.position, "items": self.items}


def _limits(params: dc.DatacenterParams) -> dict[str, tuple[int, int]]:
    return {"room": (0, params.rooms - 1), "aisle": (0, params.aisles_per_room - 1),
            "position": (0, params.racks_per_aisle - 1), "items": (1, params.dr_capacity_servers)}


def parse_tickets(text: str, *, source: str = "tickets",
                  params: dc.DatacenterParams | None = None) -> list[TicketRow]:
    """Parse the CSV ``text`` of a tickets file; ``source`` names it in messages.

    Raises
    ------
    MatapInputError
        One line: ``<source> line N, column C: ...`` for the first bad field (or ``line N`` for
        a row with the wrong number of fields, ``line 1`` for a bad header).
    """
    p = params or dc.DatacenterParams()
    lim = _limits(p)
    text = text.lstrip("\ufeff")
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    rows: list[TicketRow] = []
    seen: dict[str, int] = {}
    for fields in reader:
        line = reader.line_num
        if not any(f.strip() for f in fields):
            continue
        if header is None:
            header = [f.strip().lower() for f in fields]
            missing = [c for c in COLUMNS if c not in header]
            extra = [c for c in header if c not in COLUMNS]
            if missing or extra or len(set(header)) != len(header):
                what = (f'missing column "{missing[0]}"' if missing else
                        f'unknown column "{extra[0]}"' if extra else "a column is repeated")
                raise MatapInputError(f"{source} line {line}: header must be "
                                      f"{','.join(COLUMNS)} (any order): {what}")
            continue
        if len(fields) != len(header):
            raise MatapInputError(f"{source} line {line}: {len(fields)} fields, expected "
                                  f"{len(header)} ({','.join(header)})")
        cell = {c: f.strip() for c, f in zip(header, fields, strict=True)}

        def bad(col: str, msg: str, line: int = line, cell: dict = cell) -> MatapInputError:
            return MatapInputError(f'{source} line {line}, column {col}: {msg}, got "{cell[col]}"')

        tid = cell["ticket"]
        if not tid or any(ch.isspace() for ch in tid):
            raise bad("ticket", "must be a non-empty id without spaces")
        if tid in seen:
            raise bad("ticket", f"duplicate ticket (first on line {seen[tid]})")
        kind = cell["kind"].lower()
        if kind not in KINDS:
            raise bad("kind", f"must be one of {', '.join(KINDS)}")
        nums = {}
        for col, (lo, hi) in lim.items():
            try:
                v = int(cell[col])
            except ValueError:
                v = None
            if v is None or not lo <= v <= hi:
                raise bad(col, f"must be an integer {lo}-{hi}" if col != "items" else
                          f"must be an integer {lo}-{hi} (a delivery robot carries at most {hi})")
            nums[col] = v
        seen[tid] = line
        rows.append(TicketRow(tid, kind, line=line, **nums))
    if header is None:
        raise MatapInputError(f"{source}: empty file (expected the header {','.join(COLUMNS)})")
    if not rows:
        raise MatapInputError(f"{source}: no tickets (only the header)")
    return rows


def read_tickets(path: str | Path, *, params: dc.DatacenterParams | None = None) -> list[TicketRow]:
    """Read and check a tickets file (see :func:`parse_tickets`)."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise MatapInputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise MatapInputError(f"{p}: is a directory, expected a CSV file") from None
    except UnicodeDecodeError:
        raise MatapInputError(f"{p}: not UTF-8 text") from None
    except OSError as e:
        raise MatapInputError(f"{p}: cannot read ({e.strerror})") from None
    return parse_tickets(text, source=str(p), params=params)


def instance_dict(rows: list[TicketRow], *, agents: dict[str, int] | None = None, seed: int = 0,
                  params: dc.DatacenterParams | None = None, stagger: float = 0.0,
                  name: str = "tickets") -> dict[str, Any]:
    """The ``matap-instance/1`` document of the generator's facility with these tickets (in file
    order), ``agents`` per skill (default ``DR=8,HW=8,WR=3,WS=2``); ``meta.tickets`` records each
    ticket's place and ``meta.tickets_file`` says that the tickets were given, not drawn."""
    if not rows:
        raise MatapInputError("tickets: no tickets")
    doc = dc.generate_dict(len(rows), agents=agents, seed=seed, params=params, stagger=stagger,
                           name=name, tickets=[r.as_generator_ticket() for r in rows])
    doc["meta"]["tickets_file"] = True
    return doc
