"""The deviations study (``python -m matap.bench.studies.deviations``): its summary of known
changes, and one instance end to end against ``keep.one_task_deviations`` on the rule's order
(checked by the numpy MDP in ``tests/test_learned_keep.py``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from matap.bench.studies import deviations  # noqa: E402


def test_summarise_counts_shares_quantiles_and_each_instances_best() -> None:
    s = deviations.summarise([np.array([-2.0, 0.0, 1.0]), np.array([3.0, -1.0])])
    assert s["deviations"] == 5 and s["instances"] == 2
    assert (s["improve"], s["tie"], s["worsen"]) == pytest.approx((0.4, 0.2, 0.4))
    assert s["mean"] == pytest.approx(0.2) and s["quantiles"]["0.5"] == 0.0
    assert s["best_mean"] == pytest.approx(-1.5)


def test_one_instance_end_to_end_and_bad_flags(capsys) -> None:
    from matap.datacenter import generate
    from matap.learned.keep import one_task_deviations

    assert deviations.main(["--n", "1", "--objectives", "csum", "--bases", "rule",
                            "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    inst = generate(40, agents=dict(deviations.AGENTS), seed=deviations.EVAL0 + 2_600_000)
    value, pairs, vals, _ = one_task_deviations(inst, deviations.rule_order(inst, "csum"), "csum")
    s = res["csum/rule"]
    assert s["deviations"] == len(pairs)
    assert s["best_mean"] == pytest.approx(float(100 * (vals.min() / value - 1)))
    assert s["improve"] + s["tie"] + s["worsen"] == pytest.approx(1.0)
    for bad in (["--n", "0"], ["--bases", "lpt"], ["--objectives", "tardiness"]):
        with pytest.raises(SystemExit) as e:
            deviations.main(bad)
        assert e.value.code == 2
