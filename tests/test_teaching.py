"""The teaching notebook (docs/teaching.py, jupytext percent format, and docs/teaching.ipynb):
it runs from start to end, its checks hold, and the notebook file holds the same code."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _code_cells_of_script(text: str) -> list[str]:
    """The code cells of a percent-format script (the jupytext header and markdown left out)."""
    cells, cur, kind = [], None, None
    for line in text.splitlines():
        if line.startswith("# %%"):
            if cur is not None and kind == "code":
                cells.append("\n".join(cur).strip("\n"))
            cur, kind = [], "markdown" if "[markdown]" in line else "code"
        elif cur is not None:
            cur.append(line)
    if cur is not None and kind == "code":
        cells.append("\n".join(cur).strip("\n"))
    return cells


def test_notebook_runs_and_its_results_hold(tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, str(DOCS / "teaching.py")], capture_output=True,
                       text=True, env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    out = r.stdout
    # eq. (1): the script asserts by hand == evaluator; the exported LP solved by HiGHS and
    # exhaustive search agree on the optimum of formulation.md (49)
    assert "HiGHS on the exported file: C_sum = 49.0" in out
    assert "exhaustive search:          C_sum = 49.0 optimal" in out
    assert "C_sum from the rewards: 49.0 = evaluator: 49.0" in out
    # the dead end and the safe mode
    assert "after C: valid [] with 2 tasks left: a dead end" in out
    assert "safe:  valid ['B']" in out
    gaps = dict(re.findall(r"^(cpsat|fcfs|spt|lpt|greedy|ls)\s+[\d.]+\s+(-?[\d.]+)%", out, re.M))
    assert gaps["cpsat"] == "0.0" and all(float(g) >= 0 for g in gaps.values())
    assert re.search(r"^Gantt chart: .*gantt\.png$", out, re.M)


def test_ipynb_holds_the_scripts_code():
    nb = json.loads((DOCS / "teaching.ipynb").read_text())
    cells = ["".join(c["source"]).strip("\n") for c in nb["cells"] if c["cell_type"] == "code"]
    assert cells == _code_cells_of_script((DOCS / "teaching.py").read_text()), \
        "docs/teaching.ipynb is out of date: jupytext --sync docs/teaching.py (then execute it)"
