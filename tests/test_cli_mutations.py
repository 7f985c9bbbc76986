"""Randomly mutated instance and plan files through the command line (property-based).

Whatever a file holds, ``validate``, ``evaluate`` and ``solve`` answer in one of the contract's
ways (``../shared/spec/cli.md``, ``docs/formats.md``): exit 0; exit 2 with one line on stderr;
or, for ``evaluate``, a non-zero exit with ``{"feasible": false, "reason": ...}`` as its JSON.
Never a traceback. And where ``solve`` accepts a mutated instance, the plan it writes is
feasible and ``evaluate`` re-scores it to the value ``solve`` reported (the independent
evaluator as the oracle of every method's claim).
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from matap.cli import main  # noqa: E402

#: replacement values: wrong types, out of range, non-finite, ids of the wrong kind
VALUES = [None, -1, 0, 1e308, math.nan, math.inf, -1e-9, "x", "", [], {}, True, 3.5, 10**30,
          [1, 2], {"a": 1}, "DR", "k0.L", "k1.P", "HW0"]
OPS = ("replace", "delete", "duplicate")


def _paths(doc, pre=()):
    if pre:
        yield pre
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*pre, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*pre, i))


def _mutate(doc, edits):
    """Apply ``edits`` (path index, op, value index) to a copy of ``doc``."""
    doc = copy.deepcopy(doc)
    for where, op, what in edits:
        paths = list(_paths(doc))
        if not paths:
            break
        path = paths[where % len(paths)]
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "delete":
            del parent[key]
        elif op == "duplicate" and isinstance(parent, list):
            parent.append(copy.deepcopy(parent[key]))
        else:
            parent[key] = copy.deepcopy(VALUES[what % len(VALUES)])
    return doc


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse's own exits
            rc = e.code if isinstance(e.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def _answered(argv, rc, out, err):
    """The contract's answers; raises with the command and its output otherwise."""
    if rc == 0:
        if "--json" in argv:
            json.loads(out)
        return
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, (argv, err)
        return
    if argv[0] == "evaluate":
        assert json.loads(out)["feasible"] is False, (argv, out, err)
        return
    if argv[0] == "validate" and "--instance" in argv:  # an invalid plan: one line, non-zero
        assert len(err.strip().splitlines()) == 1, (argv, err)
        return
    raise AssertionError(f"{argv}: exit {rc}\n{err[-2000:]}")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("mut")
    inst = d / "inst.json"
    assert _run(["generate", "--tickets", "3", "--agents", "DR=2,HW=2,WR=1,WS=1", "--seed", "7",
                 "--out", str(inst)])[0] == 0
    plan = d / "plan.json"
    assert _run(["solve", str(inst), "--method", "fcfs", "--objective", "cmax",
                 "--out", str(plan)])[0] == 0
    return d, json.loads(inst.read_text()), json.loads(plan.read_text())


EDITS = st.lists(st.tuples(st.integers(0, 10_000), st.sampled_from(OPS), st.integers(0, 100)),
                 min_size=1, max_size=3)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=EDITS, on_plan=st.booleans(),
       method=st.sampled_from(["fcfs", "lpt-nd", "spt", "greedy"]),
       objective=st.sampled_from(["cmax", "csum"]))
def test_mutated_files_get_a_contract_answer(files, edits, on_plan, method, objective) -> None:
    d, inst0, plan0 = files
    inst, plan = (inst0, _mutate(plan0, edits)) if on_plan else (_mutate(inst0, edits), plan0)
    mi, mp, out = d / "m_inst.json", d / "m_plan.json", d / "m_out.json"
    mi.write_text(json.dumps(inst))
    mp.write_text(json.dumps(plan))
    for argv in (["validate", str(mi)], ["validate", str(mp), "--instance", str(mi)],
                 ["evaluate", str(mi), str(mp), "--json"]):
        _answered(argv, *_run(argv))
    if on_plan:
        return
    out.unlink(missing_ok=True)
    argv = ["solve", str(mi), "--method", method, "--objective", objective, "--out", str(out),
            "--json"]
    rc, so, se = _run(argv)
    _answered(argv, rc, so, se)
    if rc == 0:  # the plan it wrote re-scores to the value it reported
        claimed = json.loads(so)
        rc, eo, ee = _run(["evaluate", str(mi), str(out), "--json"])
        assert rc == 0, (eo, ee)
        assert json.loads(eo)[objective] == pytest.approx(claimed["value"], rel=1e-9, abs=1e-6)
