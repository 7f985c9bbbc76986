"""Helpers shared by the tests, importable from any test module (``from helpers import ...``):
a small hand-made instance whose schedule is computed by hand in the tests."""

from __future__ import annotations

import copy
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "matap" / "examples"


def base_doc() -> dict:
    """Two skills, three agents, three tasks; a DR chain L -> P and an initial `next`."""
    return copy.deepcopy({
        "format": "matap-instance/1",
        "name": "hand",
        "time_unit": "min",
        "skills": ["DR", "HW"],
        "agents": [
            {"id": "DR0", "skill": "DR", "ready": 0.0, "next": None},
            {"id": "DR1", "skill": "DR", "ready": 2.0, "next": "Q"},
            {"id": "HW0", "skill": "HW", "ready": 1.0, "next": None},
        ],
        "tasks": [
            {"id": "L", "duration": 4.0, "skills": ["DR"], "ticket": "k0", "kind": "load"},
            {"id": "P", "duration": 10.0, "skills": ["DR", "HW"], "ticket": "k0", "kind": "process"},
            {"id": "Q", "duration": 5.0, "skills": ["DR", "HW"], "ticket": "k1", "kind": "process"},
        ],
        "transfer": {
            "DR": [[0, 3, 6], [3, 0, 2], [6, 2, 0]],
            "HW": [[0, 1, 1], [1, 0, 7], [1, 7, 0]],
        },
        "initial_transfer": {"DR0": [1, 5, 5], "DR1": [2, 4, 3], "HW0": [9, 2, 6]},
        "precedence": [{"skill": "DR", "before": "L", "after": "P"}],
        "meta": {},
    })
