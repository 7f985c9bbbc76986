"""``matap generate --tickets-file``: a CSV of real tickets becomes an instance of the generator's
facility. Oracle: the generator itself; a tickets file that lists the tickets a seed draws must
give the same instance as that seed (same durations, travel times, precedence), ticket ids
aside. Bad rows: one line naming the line and column, exit 2, nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from matap import datacenter as dc
from matap.cli import main
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.tickets import COLUMNS, instance_dict, parse_tickets

AGENTS = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}
HEADER = ",".join(COLUMNS)


def _csv_of(doc: dict) -> str:
    lines = [HEADER]
    for t in doc["meta"]["tickets"]:
        lines.append(f"{t['id'].upper()},{t['type']},{t['room'][1:]},{t['aisle']},{t['rack']},"
                     f"{t['items']}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", range(6))
def test_tickets_file_reproduces_the_generators_draw(seed):
    ref = dc.generate_dict(7, agents=AGENTS, seed=seed, stagger=5.0 * (seed % 2))
    rows = parse_tickets(_csv_of(ref))
    got = instance_dict(rows, agents=AGENTS, seed=seed, stagger=5.0 * (seed % 2), name="day")
    a, b = Instance.from_dict(ref), Instance.from_dict(got)
    assert [t.upper() for t in a.task_ids] == list(b.task_ids)
    for key in ("duration", "required", "transfer", "initial_transfer", "succ", "ready"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert b.kinds == a.kinds and got["meta"]["tickets_file"] is True


def test_each_kind_gets_its_chain_and_place():
    text = (f"{HEADER}\nA,install,3,5,12,2\nB,replace,4,0,0,1\nC,repair,11,7,29,1\n"
            "D,decommission,0,1,2,4\n")
    inst = Instance.from_dict(instance_dict(parse_tickets(text), agents=AGENTS))
    assert inst.task_ids == ("A.L", "A.P", "B.L", "B.P", "B.U", "C.L", "C.P", "C.U", "D.P", "D.U")
    meta = {t["id"]: t for t in inst.meta["tickets"]}
    assert (meta["A"]["room"], meta["A"]["aisle"], meta["A"]["rack"], meta["A"]["items"]) == \
        ("R3", 5, 12, 2)
    assert meta["C"]["floor"] == 2 and meta["B"]["floor"] == 1 and meta["D"]["floor"] == 0
    # the far rack (room 11, floor 2) is further from the staging point than room 3 on floor 0
    hw = inst.agent_index["HW0"]
    assert inst.initial_transfer[hw, inst.task_index["C.P"]] > \
        inst.initial_transfer[hw, inst.task_index["A.P"]]


def test_header_in_any_order_blank_lines_and_bom():
    text = "\ufeffitems,position,aisle,room,kind,ticket\n\n2,12,5,3,INSTALL,X1\n"
    (r,) = parse_tickets(text)
    assert (r.ticket, r.kind, r.room, r.aisle, r.position, r.items, r.line) == \
        ("X1", "install", 3, 5, 12, 2, 3)


BAD = [
    ("A,install,12,0,0,1", "line 2, column room"),
    ("A,install,-1,0,0,1", "line 2, column room"),
    ("A,install,0,8,0,1", "line 2, column aisle"),
    ("A,install,0,0,30,1", "line 2, column position"),
    ("A,install,0,0,0,0", "line 2, column items"),
    ("A,install,0,0,0,5", "line 2, column items"),
    ("A,install,0,0,0,two", "line 2, column items"),
    ("A,upgrade,0,0,0,1", "line 2, column kind"),
    (",install,0,0,0,1", "line 2, column ticket"),
    ("A,install,0,0,0,1\nA,repair,0,0,0,1", "line 3, column ticket"),
    ("A,install,0,0,0,1\nB,repair,0,0,1", "line 3: 5 fields"),
]


@pytest.mark.parametrize("row, where", BAD)
def test_bad_row_names_line_and_column(tmp_path, capsys, row, where):
    f = tmp_path / "day.csv"
    f.write_text(f"{HEADER}\n{row}\n")
    out = tmp_path / "day.json"
    rc = main(["generate", "--tickets-file", str(f), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"day.csv {where}" in err
    assert not out.exists()


@pytest.mark.parametrize("text, msg", [
    ("ticket,kind,room,aisle,position\nA,install,0,0,0\n", 'missing column "items"'),
    (f"{HEADER},colour\nA,install,0,0,0,1,red\n", 'unknown column "colour"'),
    (f"{HEADER}\n", "no tickets"),
    ("", "empty file"),
])
def test_bad_header_or_empty(text, msg):
    with pytest.raises(MatapInputError, match=msg):
        parse_tickets(text, source="day.csv")


def test_cli_writes_a_valid_instance_with_agents(tmp_path, capsys):
    f = tmp_path / "day.csv"
    f.write_text(f"{HEADER}\nT1,install,3,5,12,2\nT2,repair,0,0,7,1\n")
    out = tmp_path / "day.json"
    assert main(["generate", "--tickets-file", str(f), "--agents", "DR=3,HW=1", "--seed", "4",
                 "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    inst = Instance.load(out)
    assert info["tasks"] == [inst.n_tasks] == [5] and inst.name == "day"
    counts = {s: len(inst.agents_of_skill[i]) for i, s in enumerate(inst.skills)}
    assert counts == {"DR": 3, "HW": 1, "WR": 3, "WS": 2}
    assert main(["generate", "--tickets-file", str(f), "--mix", "install=1",
                 "--out", str(tmp_path / "x.json")]) == 2
