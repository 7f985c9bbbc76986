"""``bench/studies/ensemble.py``: an ensemble of copies of one network is that network."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from matap.bench.studies import ensemble  # noqa: E402


def test_an_ensemble_of_copies_builds_the_members_plans_and_compares_even() -> None:
    from matap.datacenter import generate
    from matap.learned.inference import default_checkpoint
    from matap.learned.rollout import construct
    from matap.learned.train import load_model

    ck = str(default_checkpoint("cmax", nondelay=True))
    net = load_model(ck)[0]
    insts = [generate(t, agents={"DR": 3, "HW": 3, "WR": 2, "WS": 1}, seed=4_600_000 + t)
             for t in (3, 5, 8)]
    want = construct(net, insts, nondelay=True)
    for k in (1, 2):
        got = construct(ensemble.load_ensemble([ck] * k), insts, nondelay=True)
        assert [got.actions(b) for b in range(3)] == [want.actions(b) for b in range(3)]
    r = ensemble.compare([ck, ck], "cmax", n=2, offset=4_600_000)
    assert r["diff"] == 0.0 and r["candidate"] == r["shipped"]


def test_members_of_other_layouts_are_refused(tmp_path) -> None:
    from matap.learned.model import PolicyNet, make_config

    a = PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join"))
    b = PolicyNet(make_config("tiny", n_skills=4, features=2, agents="join"))
    with pytest.raises(ValueError, match="share"):
        ensemble.Ensemble([a, b])
    from matap.errors import MatapInputError

    with pytest.raises(MatapInputError, match="no such file"):
        ensemble.main([str(tmp_path / "none.pt")])
