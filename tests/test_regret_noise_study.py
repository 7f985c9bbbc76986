"""``bench/studies/regret_noise.py``: its figures on hand-made matrices, and a tiny run."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("torch")

from matap.bench.studies import regret_noise  # noqa: E402


def test_the_summary_figures_on_hand_made_steps() -> None:
    # step 0: three candidates, the policy took the second; the greedy list's best is the
    # third, both sampled lists put the third best too; step 70: the lists disagree
    a = np.array([[5.0, 3.0, 1.0], [4.0, 2.0, 0.0], [6.0, 4.0, 2.0]])
    b = np.array([[1.0, 2.0], [2.0, 1.0], [3.0, 1.0]])
    res = regret_noise.summarise([(1, 0, a, 1), (1, 70, b, 0)])
    first, last, overall = res[0], res[3], res[4]
    assert first["n"] == 1 and first["cands"] == 3
    assert first["agree"] == 1.0 and first["chance"] == pytest.approx(1 / 3)
    assert first["r_ss"] == pytest.approx(1.0) and first["r_gm"] == pytest.approx(1.0)
    assert first["own"] == 2.0 and first["random"] == 2.0 and first["others"] == 0.0
    assert first["own_best"] == 0.0
    assert last["agree"] == 0.0 and last["chance"] == 0.5
    assert last["r_ss"] == pytest.approx(1.0)  # both sampled lists: (1, 0) and (2, 0)
    assert last["r_gm"] == pytest.approx(-1.0)
    assert last["own"] == 0.0 and last["own_best"] == 1.0 and last["others"] == 1.0
    assert overall["n"] == 2 and overall["own"] == 1.0
    assert np.isnan(res[1]["cands"])  # no step in 10-29


def test_a_tiny_run_values_every_candidate_along_every_list(tmp_path, capsys) -> None:
    from matap.datacenter import generate
    from matap.learned.inference import default_checkpoint
    from matap.learned.keep import completions, replay_order
    from matap.learned.rollout import construct
    from matap.learned.train import load_model

    agents = {"DR": 2, "HW": 2, "WR": 1, "WS": 1}
    rows = regret_noise.step_matrices(None, 1, 3, 0.3, 4_500_000, 3, agents)
    inst = generate(3, agents=dict(agents), seed=4_500_000)
    model = load_model(default_checkpoint("cmax", nondelay=True))[0]
    order = [t for t, _ in construct(model, [inst], nondelay=True).actions(0)]
    sets, value = replay_order(inst, order, "cmax")
    branching = [i for i, nd in enumerate(sets) if len(nd) > 1]
    assert [i for _, i, _, _ in rows] == branching
    for _, i, M, own in rows:
        assert M.shape == (3, len(sets[i])) and sets[i][own] == order[i]
        assert M[0, own] == pytest.approx(value)  # the greedy list completes the own plan
        want = completions(inst, order, [(i, c) for c in sets[i]], "cmax").numpy()
        assert M[0] == pytest.approx(want)
    out = tmp_path / "f.json"
    assert regret_noise.main(["--n", "1", "--lists", "3", "--tickets", "3", "--agents",
                              "DR=2,HW=2,WR=1,WS=1", "--out", str(out)]) == 0
    assert "| 0-9 |" in capsys.readouterr().out
    assert len(json.loads(out.read_text())["ranges"]) == 5
    from matap.errors import MatapInputError

    with pytest.raises(MatapInputError, match="--lists"):
        regret_noise.main(["--lists", "2"])
