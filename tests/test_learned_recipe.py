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
        names += ["regret40", "small"]
        ships = [*ships[:4], None, None, "{objective}-nd.pt"]
    assert [s.name for s in plan] == names
    assert [s.ships for s in plan] == ships
    parser = build_parser()
    argvs = [recipe.stage_argv(objective, tmp_path, i, plan, []) for i in range(len(plan))]
    for i, argv in enumerate(argvs):
        ns = parser.parse_args(argv)  # every flag is one `matap train` knows
        assert ns.objective == objective and ns.out == str(recipe.stage_dir(tmp_path, i, plan[i]))
        assert not ns.resume
    assert _flag(argvs[0], "--init") is None and _flag(argvs[0], "--profile") == "spec"
    assert _flag(argvs[1], "--init") == str(tmp_path / "1-layout1" / "best.pt")
    assert _flag(argvs[2], "--init") == str(tmp_path / "2-layout2" / "best.pt")
    assert _flag(argvs[3], "--init") == str(tmp_path / "3-opt" / "last.pt")
    for argv in argvs[1:]:  # the shipped policy's decoding from stage 2 on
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
        assert [_flag(a, "--teacher") for a in argvs[5:]] == ["regret-nd", "regret-nd"]
        assert [_flag(a, "--tickets") for a in argvs[5:]] == ["40", "4,6"]
        assert plan[6].ship_from == "last"
    assert all(st.ship_from in ("best", "last") for st in plan)
    (tmp_path / "3-opt").mkdir()
    (tmp_path / "3-opt" / "last.pt").write_bytes(b"")
    assert "--resume" in recipe.stage_argv(objective, tmp_path, 2, plan, [])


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
            recipe.Stage("mix", (*_TINY[:-6], "--tickets", "4", *_TINY[-4:], *_ND, "--teacher",
                                 "sample-nd", "--samples", "2"), init=(3, "last"),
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
    for d in dirs:
        marker = json.loads((d / "stage.json").read_text())
        ck = torch.load(d / "best.pt", weights_only=False)
        assert ck["command"] == marker["command"]  # each checkpoint records its own stage
        assert marker["command"][1:6] == ["train", "--objective", "csum", "--out", str(d)]
    assert (dirs[3] / "teacher.jsonl").read_text() == (dirs[2] / "teacher.jsonl").read_text()
    paper, _ = load_model(ship / "csum.pt")
    nd, ck = load_model(ship / "csum-nd.pt")
    assert paper.cfg.features == 1 and nd.cfg.features == 2 and nd.cfg.agents == "join"
    assert ck["train_config"]["init"] == str(dirs[3] / "last.pt")
    assert ck["train_config"]["mix_teacher"] == [str(dirs[2])]
    assert ck["train_config"]["tickets"] == 4
    last, _ = load_model(dirs[4] / "last.pt")  # the stage ships its last weights
    assert all(torch.equal(a, b) for a, b in zip(nd.state_dict().values(),
                                                 last.state_dict().values(), strict=True))
    assert "optimizer" not in ck
    capsys.readouterr()
    stamps = [(d / "best.pt").stat().st_mtime_ns for d in dirs]
    assert main(argv) == 0  # a rerun: every stage is done, nothing trains again
    err = capsys.readouterr().err
    assert err.count("done, skipped") == 5
    assert [(d / "best.pt").stat().st_mtime_ns for d in dirs] == stamps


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
