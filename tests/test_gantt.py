"""matap gantt: a PNG with one panel per plan; infeasible plans are refused."""

from __future__ import annotations

import json
import subprocess
import sys

import matplotlib.image as mpimg

from matap import datacenter as dc
from matap import methods as registry
from matap.cli import main


def test_gantt_one_and_two_plans(tmp_path):
    inst = dc.generate(4, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=2)
    inst.save(tmp_path / "i.json")
    for m in ("fcfs", "spt"):
        registry.solve(m, inst, "cmax").plan.save(tmp_path / f"{m}.json", inst)
    assert main(["gantt", str(tmp_path / "i.json"), str(tmp_path / "fcfs.json"),
                 "--out", str(tmp_path / "one.png")]) == 0
    assert main(["gantt", str(tmp_path / "i.json"), str(tmp_path / "fcfs.json"),
                 str(tmp_path / "spt.json"), "--out", str(tmp_path / "two.png")]) == 0
    one, two = mpimg.imread(tmp_path / "one.png"), mpimg.imread(tmp_path / "two.png")
    assert one.shape[1] == two.shape[1] and two.shape[0] > 1.8 * one.shape[0]
    assert one.std() > 0.05  # not a blank canvas


def test_gantt_refuses_infeasible_plan(tmp_path):
    inst = dc.generate(2, agents={"DR": 1, "HW": 1, "WR": 1, "WS": 1}, seed=0)
    inst.save(tmp_path / "i.json")
    (tmp_path / "p.json").write_text(json.dumps({"format": "matap-plan/1", "sequences": {}}))
    r = subprocess.run([sys.executable, "-m", "matap", "gantt", str(tmp_path / "i.json"),
                        str(tmp_path / "p.json"), "--out", str(tmp_path / "g.png")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "infeasible" in r.stderr and "Traceback" not in r.stderr
