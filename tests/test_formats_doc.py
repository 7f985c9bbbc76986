"""docs/formats.md: its two examples are valid files and its worked schedule is the evaluator's."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from matap.errors import FormatError
from matap.instance import Instance
from matap.plan import Plan, evaluate

DOC = Path(__file__).resolve().parents[1] / "docs" / "formats.md"


def _examples() -> list[dict]:
    return [json.loads(b) for b in re.findall(r"```json\n(.*?)```", DOC.read_text(), re.S)]


def test_examples_validate_and_match_the_worked_schedule():
    inst_doc, plan_doc = _examples()
    inst = Instance.from_dict(inst_doc)
    plan = Plan.from_dict(plan_doc, inst)
    sch = evaluate(inst, plan)
    assert sch.feasible
    # the table of docs/formats.md: k0.L 1-4, k0.P 8-18, cmax 18, csum 4 + 18 + 2
    i = inst.task_index
    assert (sch.start[i["k0.L"]], sch.end[i["k0.L"]]) == (1.0, 4.0)
    assert (sch.start[i["k0.P"]], sch.end[i["k0.P"]]) == (8.0, 18.0)
    assert (sch.cmax, sch.csum) == (18.0, 24.0)


@pytest.mark.parametrize("edit, key", [
    (lambda d: d["tasks"][0].update(duration=-1), "tasks[0].duration"),
    (lambda d: d["agents"][1].update(id="k0.L"), "agents[1].id"),
    (lambda d: d["precedence"].append({"skill": "DR", "before": "k0.P", "after": "k0.L"}),
     "precedence"),
    (lambda d: d["transfer"]["DR"].pop(), "transfer.DR"),
    (lambda d: d.update(colour="red"), "colour"),
])
def test_rules_listed_in_the_doc_are_enforced(edit, key):
    doc = _examples()[0]
    edit(doc)
    with pytest.raises(FormatError) as e:
        Instance.from_dict(doc)
    assert e.value.where.startswith(key)


def test_the_documented_maximum_is_the_enforced_one():
    from matap.instance import MAX_TIME

    assert MAX_TIME == 1e9 and "at most 1e9" in DOC.read_text()
    doc = _examples()[0]
    doc["tasks"][0]["duration"] = MAX_TIME
    Instance.from_dict(doc)
    doc["tasks"][0]["duration"] = 2 * MAX_TIME
    with pytest.raises(FormatError, match="at most"):
        Instance.from_dict(doc)
