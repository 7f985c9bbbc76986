"""``bench/studies/regret_fit.py``: replayed with the network that built the entries, its
arg max is the entries' own task at every step."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

from matap.bench.studies import regret_fit  # noqa: E402


def test_the_network_that_built_the_entries_picks_their_own_tasks(tmp_path, capsys) -> None:
    import torch

    from matap.errors import MatapInputError
    from matap.learned.model import PolicyNet, make_config
    from matap.learned.train import TrainConfig, save_checkpoint, train

    torch.manual_seed(0)
    init = tmp_path / "init.pt"
    save_checkpoint(init, PolicyNet(make_config("tiny", n_skills=4, features=3, agents="join")),
                    TrainConfig(objective="cmax"), {"step": 0}, None, None, ["test"])
    cfg = TrainConfig(objective="cmax", model="tiny", tickets=[4, 5],
                      agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, teacher="regret-nd",
                      instances=3, epochs=1, batch=2, val=1, val_every=1, threads=1,
                      nondelay=True, follow=True, init=str(init), regret_loss="expected",
                      model_overrides={"features": 3, "agents": "join"})
    run = tmp_path / "run"
    train(cfg, run, progress=False, log=lambda *_: None)
    rows = regret_fit.fit_rows(run, str(init), 3)
    assert rows
    assert [net for _, net, _, _ in rows] == [own for *_, own in rows]  # its own choices
    assert regret_fit.main([str(run), str(run / "last.pt"), "--n", "2"]) == 0
    assert "| 0- |" in capsys.readouterr().out
    with pytest.raises(MatapInputError, match="run folder"):
        regret_fit.main([str(tmp_path), str(init)])
