"""Every registered method on a valid instance without a feasible plan reports ``infeasible``
(audit B3: ``pooled`` raised ``InfeasibleInstance``, an internal error from the CLI)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import EXAMPLES

from matap import methods
from matap.errors import MatapInputError
from matap.instance import Instance

SEQUENCING = {"seq-exact", "seq-ls"}  # single-agent sequencing only: never infeasible there


def deadlock_doc() -> dict:
    """The E5 counterexample without its precedences, X0 bound to A and Y0 to B: A and B both
    need X0 and Y0, each agent must do its own one first, so no plan exists (a circular wait),
    yet ``validate`` accepts it."""
    doc = json.loads((EXAMPLES / "e5-counterexample.json").read_text())
    doc["name"] = "deadlock"
    doc["precedence"] = []
    doc["agents"][0]["next"] = "A"
    doc["agents"][1]["next"] = "B"
    doc["meta"] = {}
    return doc


def deadlock4_doc() -> dict:
    """The same deadlock with two more skills (one agent, one task each), so that the shipped
    policies (trained for four skills) apply."""
    doc = deadlock_doc()
    doc["name"] = "deadlock4"
    doc["skills"] += ["Z", "W"]
    doc["agents"] += [{"id": "Z0", "skill": "Z", "ready": 0.0, "next": None},
                      {"id": "W0", "skill": "W", "ready": 0.0, "next": None}]
    doc["tasks"] += [{"id": "D", "duration": 1.0, "skills": ["Z"]},
                     {"id": "E", "duration": 1.0, "skills": ["W"]}]
    n = len(doc["tasks"])
    ones = [[0.0 if i == j else 1.0 for j in range(n)] for i in range(n)]
    doc["transfer"] = {s: ones for s in doc["skills"]}
    doc["initial_transfer"] = {a["id"]: [1.0] * n for a in doc["agents"]}
    return doc


@pytest.mark.parametrize("name", list(methods.METHODS))
@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_every_method_reports_infeasible(name: str, objective: str) -> None:
    doc = deadlock4_doc() if name.startswith("policy") else deadlock_doc()
    inst = Instance.from_dict(doc)
    if name in SEQUENCING:
        # not of their form (tasks need two skills): a one-line input error, as on any such
        # instance (a single-agent sequencing instance always has a plan)
        with pytest.raises(MatapInputError, match="single-agent sequencing"):
            methods.solve(name, inst, objective, time_limit=1.0)
        return
    res = methods.solve(name, inst, objective, time_limit=1.0)
    assert res.status == "infeasible", (name, res)
    assert res.plan is None and res.value is None


@pytest.mark.parametrize("method", ["pooled", "lns", "cpsat", "mip-highs"])
def test_infeasible_from_the_command_line(tmp_path: Path, method: str) -> None:
    (tmp_path / "deadlock.json").write_text(json.dumps(deadlock_doc()))
    r = subprocess.run([sys.executable, "-m", "matap", "solve", "deadlock.json", "--method",
                        method, "--objective", "csum", "--time-limit", "1", "--json"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "internal error" not in r.stderr and "Traceback" not in r.stderr
    out = json.loads(r.stdout)
    assert out["status"] == "infeasible" and out["plan"] is None


def test_pooled_with_a_hint_method_on_the_deadlock() -> None:
    inst = Instance.from_dict(deadlock_doc())
    res = methods.solve("pooled", inst, "cmax", time_limit=1.0, hint="ls")
    assert res.status == "infeasible"
