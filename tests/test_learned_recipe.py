"""``matap train --recipe shipped``: the shipped checkpoints' lineage as one command
(``learned/recipe.py``). The real stages are checked as commands; a scaled-down plan of the
same shape runs end to end (chained inits, reused teacher data, resume, shipping)."""

from __future__ import annotations

import json

import pytest

from matap.cli import build_parser, main
from matap.learned import recipe

torch = pytest.importorskip("torch")


def _flag(argv: list[str], name: str) -> str | None:
    return argv[argv.index(name) + 1] if name in argv else None


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_the_shipped_stages_are_train_commands_chained(objective: str, tmp_path) -> None:
    plan = recipe.stages(objective)
    names = ["layout1", "layout2", "opt", "settle",
             "layout3" if objective == "csum" else "lookahead"]
    ships = ["{objective}.pt", None, None, None, "{objective}-nd.pt"]
    if objective == "cmax":
        names += ["regret40", "small", "regret60", "regret60-small", "regret60-small8",
                  "regret60-smallmix", "regret40b", "regret40b-best-small",
                  "regret40b-last-small", "regret40b-lowlr", "regret40b-lowlr-small", "soup",
                  "small23", "label200", "tail200"]
        ships = [*ships[:4], *[None] * 15, "{objective}-nd.pt"]
    assert [s.name for s in plan] == names
    assert [s.ships for s in plan] == ships
    parser = build_parser()
    argvs = [None if st.soup else recipe.stage_argv(objective, tmp_path, i, plan, [])
             for i, st in enumerate(plan)]
    for i, argv in enumerate(argvs):
        if argv is None:
            with pytest.raises(ValueError, match="soup"):
                recipe.stage_argv(objective, tmp_path, i, plan, [])
            continue
        ns = parser.parse_args(argv)  # every flag is one `matap train` knows
        assert ns.objective == objective and ns.out == str(recipe.stage_dir(tmp_path, i, plan[i]))
        assert not ns.resume
    assert _flag(argvs[0], "--init") is None and _flag(argvs[0], "--profile") == "spec"
    assert _flag(argvs[1], "--init") == str(tmp_path / "1-layout1" / "best.pt")
    assert _flag(argvs[2], "--init") == str(tmp_path / "2-layout2" / "best.pt")
    assert _flag(argvs[3], "--init") == str(tmp_path / "3-opt" / "last.pt")
    for argv in filter(None, argvs[1:]):  # the shipped policy's decoding from stage 2 on
        assert {"--nondelay", "--follow"} <= set(argv)
        assert _flag(argv, "--agent-choice") == "join"
    assert [_flag(a, "--features") for a in argvs[1:4]] == ["2", "2", "2"]
    assert [_flag(a, "--teacher") for a in argvs[:4]] == ["ls", "best-nd", "sample-nd",
                                                          "sample-nd"]
    assert [_flag(a, "--lr") for a in argvs[1:4]] == ["1e-4", "3e-4", "1e-4"]
    assert plan[3].teacher_from == 2
    assert (_flag(argvs[1], "--tickets") is not None) == (objective == "csum")
    assert _flag(argvs[4], "--init") == str(tmp_path / "4-settle" / "best.pt")
    assert _flag(argvs[4], "--features") == "3"
    assert plan[4].teacher_from is None  # its teacher starts from the stage-4 policy
    if objective == "csum":
        assert _flag(argvs[4], "--teacher") == "sample-nd" and _flag(argvs[4], "--samples") == "16"
    else:
        assert _flag(argvs[4], "--teacher") == "lookahead-nd"
        assert _flag(argvs[5], "--init") == str(tmp_path / "5-lookahead" / "best.pt")
        assert _flag(argvs[6], "--init") == str(tmp_path / "6-regret40" / "last.pt")
        assert [_flag(a, "--teacher") for a in argvs[5:7]] == ["regret-nd", "regret-nd"]
        assert [_flag(a, "--tickets") for a in argvs[5:7]] == ["40", "4,6"]
        _check_cmax_soup_stages(plan, argvs, tmp_path)
    assert all(st.ship_from in ("best", "last") for st in plan)
    (tmp_path / "3-opt").mkdir()
    (tmp_path / "3-opt" / "last.pt").write_bytes(b"")
    assert "--resume" in recipe.stage_argv(objective, tmp_path, 2, plan, [])


def _check_cmax_soup_stages(plan, argvs, root) -> None:
    """Stages 8-20: six fine-tunes of stage 7, their soup, and the two tail rounds after it
    (the lineage of the model card's sessions 22-24)."""
    d = [recipe.stage_dir(root, i, st) for i, st in enumerate(plan)]
    small = [i for i, st in enumerate(plan) if st.name.endswith(("-small", "-small8",
                                                                    "-smallmix"))]
    assert small == [8, 9, 10, 12, 13, 15]
    soup = plan.index(next(st for st in plan if st.soup))
    assert soup == 16 and plan[soup].soup == tuple(small) and not plan[soup].flags
    base, members = recipe.soup_inputs(root, soup, plan)
    assert base == d[6] / "last.pt"  # stage 7, the file shipped in sessions 21-24
    assert members == [d[i] / "last.pt" for i in small]
    for i in small:  # each small round is stage 7's round (its epochs aside)
        fixed = {k: v for k, v in _pairs(argvs[i]) if k not in ("--init", "--out", "--epochs",
                                                                  "--mix-teacher")}
        assert fixed == {k: v for k, v in _pairs(argvs[6]) if k not in ("--init", "--out",
                                                                         "--epochs")}
    assert [_flag(argvs[i], "--epochs") for i in small] == ["3", "8", "6", "3", "3", "3"]
    assert plan[9].teacher_from == plan[10].teacher_from == 8 and plan[10].mix_from == (7,)
    assert plan[14].teacher_from == 11 and _flag(argvs[14], "--lr") == "1e-4"
    for i in (7, 11, 14, 18):  # each from stage 7's last weights, on its own fresh instances
        assert _flag(argvs[i], "--init") == str(d[6] / "last.pt")
    assert [_flag(argvs[i], "--instance-offset") for i in (7, 11, 14, 18)] == [
        "10000", "20000", "20000", "50000"]
    assert _flag(argvs[17], "--init") == str(d[soup] / "last.pt")
    assert _flag(argvs[17], "--tickets") == "2,3"
    assert _flag(argvs[19], "--init") == str(d[17] / "last.pt") and plan[19].teacher_from == 18
    assert {_flag(argvs[i], "--tickets") for i in (18, 19)} == {"200"}
    assert plan[19].ship_from == "last"


@pytest.mark.parametrize("objective", ["csum", "cmax"])
def test_the_last_stage_is_the_command_of_the_shipped_nd_file(objective: str) -> None:
    """The flags of the stage that ships ``<objective>-nd.pt`` are those recorded in the shipped
    file (its command less the run folder, the init, the mixed runs' folders and
    --no-progress)."""
    from matap.learned.inference import CHECKPOINT_DIR

    ck = torch.load(CHECKPOINT_DIR / f"{objective}-nd.pt", map_location="cpu",
                    weights_only=False)
    cmd = list(ck["command"][2:])
    for flag in ("--out", "--init", "--mix-teacher"):
        while flag in cmd:
            i = cmd.index(flag)
            del cmd[i : i + 2]
    cmd = [a for a in cmd if a != "--no-progress"]
    st = next(s for s in recipe.stages(objective) if s.ships == "{objective}-nd.pt")
    mixed = ck["train_config"].get("mix_teacher", [])
    assert len(mixed) == len(st.mix_from)
    assert cmd[:2] == ["--objective", objective]
    assert sorted(_pairs(cmd[2:])) == sorted(_pairs(list(st.flags)))


def _pairs(argv: list[str]) -> list[tuple[str, str | None]]:
    """Flags with their values (None for a switch), order-free."""
    out, i = [], 0
    while i < len(argv):
        if i + 1 < len(argv) and not argv[i + 1].startswith("--"):
            out.append((argv[i], argv[i + 1]))
            i += 2
        else:
            out.append((argv[i], None))
            i += 1
    return out


_TINY = ("--model", "tiny", "--instances", "4", "--epochs", "1", "--batch", "2", "--val", "2",
         "--val-every", "1", "--tickets", "3", "--agents", "DR=2,HW=2,WR=1,WS=1",
         "--threads", "1")
_ND = ("--features", "2", "--agent-choice", "join", "--nondelay", "--follow")


def _tiny_plan(objective: str) -> list[recipe.Stage]:
    sample = (*_TINY, *_ND, "--teacher", "sample-nd", "--samples", "2")
    return [recipe.Stage("layout1", (*_TINY, "--teacher", "rule"), ships="{objective}.pt"),
            recipe.Stage("layout2", (*_TINY, *_ND, "--teacher", "best-nd"), init=(0, "best")),
            recipe.Stage("opt", (*sample, "--lr", "3e-4"), init=(1, "best")),
            recipe.Stage("settle", (*sample, "--lr", "1e-4"), init=(2, "last"), teacher_from=2),
            recipe.Stage("soup", (), init=(3, "last"), soup=(2,)),
            recipe.Stage("mix", (*_TINY[:-6], "--tickets", "4", *_TINY[-4:], *_ND, "--teacher",
                                 "sample-nd", "--samples", "2"), init=(4, "last"),
                         mix_from=(2,), ships="{objective}-nd.pt", ship_from="last")]


def test_a_recipe_runs_every_stage_resumes_and_ships(tmp_path, monkeypatch, capsys) -> None:
    from matap.learned.train import load_model

    monkeypatch.setattr(recipe, "stages", _tiny_plan)
    out, ship = tmp_path / "run", tmp_path / "ship"
    argv = ["train", "--recipe", "shipped", "--objective", "csum", "--out", str(out),
            "--ship", str(ship), "--no-progress"]
    assert main(argv) == 0
    plan = _tiny_plan("csum")
    dirs = [recipe.stage_dir(out, i, s) for i, s in enumerate(plan)]
    trained = [d for d, st in zip(dirs, plan, strict=True) if not st.soup]
    soup = json.loads((dirs[4] / "stage.json").read_text())
    assert soup["soup"] == [str(dirs[3] / "last.pt"), str(dirs[2] / "last.pt")]
    mean = [(a + b) / 2 for a, b in zip(load_model(dirs[3] / "last.pt")[0].state_dict().values(),
                                        load_model(dirs[2] / "last.pt")[0].state_dict().values(),
                                        strict=True)]
    got = load_model(dirs[4] / "last.pt")[0].state_dict().values()
    assert all(torch.allclose(a, b, atol=1e-6) for a, b in zip(got, mean, strict=True))
    assert not (dirs[4] / "best.pt").exists()
    for d in trained:
        marker = json.loads((d / "stage.json").read_text())
        ck = torch.load(d / "best.pt", weights_only=False)
        assert ck["command"] == marker["command"]  # each checkpoint records its own stage
        assert marker["command"][1:6] == ["train", "--objective", "csum", "--out", str(d)]
    assert (dirs[3] / "teacher.jsonl").read_text() == (dirs[2] / "teacher.jsonl").read_text()
    paper, _ = load_model(ship / "csum.pt")
    nd, ck = load_model(ship / "csum-nd.pt")
    assert paper.cfg.features == 1 and nd.cfg.features == 2 and nd.cfg.agents == "join"
    assert ck["train_config"]["init"] == str(dirs[4] / "last.pt")  # from the soup
    assert ck["train_config"]["mix_teacher"] == [str(dirs[2])]
    assert ck["train_config"]["tickets"] == 4
    last, _ = load_model(dirs[5] / "last.pt")  # the stage ships its last weights
    assert all(torch.equal(a, b) for a, b in zip(nd.state_dict().values(),
                                                 last.state_dict().values(), strict=True))
    assert "optimizer" not in ck
    capsys.readouterr()
    stamps = [(d / "last.pt").stat().st_mtime_ns for d in dirs]
    assert main(argv) == 0  # a rerun: every stage is done, nothing trains again
    err = capsys.readouterr().err
    assert err.count("done, skipped") == 6
    assert [(d / "last.pt").stat().st_mtime_ns for d in dirs] == stamps


@pytest.mark.parametrize("extra, named", [(["--lr", "0.1"], "--lr"),
                                          (["--teacher", "rule"], "--teacher"),
                                          (["--recipe", "nope"], "--recipe")])
def test_a_recipe_refuses_other_training_flags(extra, named, tmp_path, capsys) -> None:
    argv = ["train", "--recipe", "shipped", "--objective", "cmax", "--out",
            str(tmp_path / "r"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_a_recipe_passes_teacher_workers_through_to_every_stage(tmp_path, monkeypatch) -> None:
    """--teacher-workers changes no entry (tests/test_learned_improve.py), so a recipe takes
    it and hands it to each stage's command; 0 workers is one line, exit 2."""
    seen = {}

    def fake_run(objective, out, *, run_stage, extra=None, ship=None, **kw):
        seen["extra"] = list(extra or [])
        return []

    monkeypatch.setattr(recipe, "run", fake_run)
    argv = ["train", "--recipe", "shipped", "--objective", "cmax", "--out", str(tmp_path / "r")]
    assert main([*argv, "--teacher-workers", "2"]) == 0
    assert seen["extra"] == ["--teacher-workers", "2"]
    assert main([*argv, "--teacher-workers", "0"]) == 2
