"""``bench/studies/greedy_seeds.py``: each seed's values are the ``policy`` method's with that
seed, one instance at a time; the best of k seeds never gets worse with k; the report is
written with its command."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from matap import methods  # noqa: E402
from matap.bench.studies import greedy_seeds  # noqa: E402

AG = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}


def test_seed_values_are_the_policy_methods_and_best_of_k_is_monotone(tmp_path) -> None:
    from matap.bench.studies.eval_policy import _instances

    res = greedy_seeds.run(3, 3, ["cmax"], tickets=4, agents=AG)
    insts = _instances(3, 4, AG)
    r = res["objectives"]["cmax"]
    for s, vals in enumerate(r["values"]):
        single = [methods.solve("policy", i, "cmax", seed=s).value for i in insts]
        assert vals == pytest.approx(single)
    assert r["fcfs"] == pytest.approx([methods.solve("fcfs", i, "cmax").value for i in insts])
    rows = greedy_seeds.summary(res)["cmax"]
    assert [x["k"] for x in rows] == [1, 2, 3]
    f = np.array(r["fcfs"])
    assert rows[0]["change"] == pytest.approx(100 * np.mean(np.array(r["values"][0]) / f - 1))
    for a, b in zip(rows, rows[1:], strict=False):
        assert b["change"] <= a["change"] + 1e-12
        assert b["margin"] >= a["margin"] - 1e-12
    rule = 100 * np.mean(np.array(r["rule_values"]) / f - 1)
    for x in rows:
        assert x["margin"] == pytest.approx(rule - x["change"])
    out = tmp_path / "g.md"
    greedy_seeds.write_report(res, out, ["--n", "3"])
    text = out.read_text()
    assert "python -m matap.bench.studies.greedy_seeds --n 3" in text and "## cmax" in text


def test_bad_sizes_are_one_line_exit_2(capsys) -> None:
    from matap.bench.studies import greedy_seeds

    assert greedy_seeds.main(["--seeds", "0"]) == 2
    err = capsys.readouterr().err
    assert "--seeds" in err and err.count("\n") == 1
