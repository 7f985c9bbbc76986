"""matap train --objective csum|cmax --out DIR [...]: train a learned policy (imports torch)."""

from __future__ import annotations

NAME = "train"
HELP = "train the learned policy (imitation of a teacher, then self-improvement)"
ORDER = 80


#: ``matap.learned.train.TEACHERS`` (repeated here so that a bad flag fails before torch loads;
#: ``tests/test_learned_train.py`` checks that the two agree)
TEACHERS = ("rule", "rules", "rules+ls", "ls", "best+ls", "best-nd", "sample-nd", "opt-nd",
            "lookahead-nd", "regret-nd", "regret-pilot", "regret-rule")
#: ``matap.learned.train.REGRET_TEACHERS`` (likewise)
REGRET_TEACHERS = ("regret-nd", "regret-pilot", "regret-rule")
#: ``matap.learned.train.POLICY_TEACHERS`` (likewise): the teachers that need ``--init``
POLICY_TEACHERS = ("sample-nd", "lookahead-nd", "regret-nd", "regret-rule")
#: ``matap.learned.train.REGRET_LOSSES`` (likewise; checked in the same test)
REGRET_LOSSES = ("soft", "expected")
#: ``matap.learned.train.MAX_TRAIN_SEEDS`` (likewise)
MAX_TRAIN_SEEDS = 1_000_000


def add_arguments(p) -> None:
    p.add_argument("--objective", required=True, help="cmax or csum")
    p.add_argument("--out", required=True, help="run folder (checkpoints, log.csv, teacher data)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--model", default="cpu", help="model configuration: cpu, paper, paper-lowedge, "
                   "tiny (default cpu)")
    p.add_argument("--layers", type=int, default=None,
                   help="backbone layers; with --init, more than the checkpoint's deepens it "
                        "(the new layers start as the identity)")
    p.add_argument("--dim", type=int, default=None)
    p.add_argument("--heads", type=int, default=None)
    p.add_argument("--reencode", type=int, default=None, help="backbone every k steps")
    p.add_argument("--features", type=int, default=None,
                   help="feature layout: 1 (default), 2 (adds the rules' priority positions), 3 "
                        "(2 plus the remaining work of the ticket and per skill), 4 (3 plus "
                        "where the makespan is heading) or 5 (4 plus the counts of tasks and "
                        "agents: learned/README.md); --init from "
                        "a narrower checkpoint widens it with zero weights")
    p.add_argument("--nondelay", action="store_true",
                   help="non-delay decoding in training, validation and self-improvement (for "
                        "the shipped policy's decoding; pair with --teacher best-nd, whose plans "
                        "it can replay)")
    p.add_argument("--agent-choice", default=None, dest="agent_choice",
                   help="who picks the agents of a chosen task: model (the agent head, default) "
                        "or join (the -nd rules' choice; no agent loss)")
    p.add_argument("--follow", action="store_true",
                   help="with --nondelay --teacher best-nd: replay each teacher plan in the order "
                        "of the rule that built it (the plan's agents then match the state)")
    p.add_argument("--tickets", default="40",
                   help="tickets per instance, or a comma list (curriculum; the first one validates)")
    p.add_argument("--agents", default="DR=8,HW=8,WR=3,WS=2",
                   help="agents per skill, or several separated by ';' (curriculum)")
    p.add_argument("--profile", default="paper",
                   help="data-center generator profile: paper (default) or spec (the profile of "
                        "the checkpoints shipped before the calibration)")
    p.add_argument("--teacher", default="ls",
                   help="rule, rules, rules+ls, ls, best+ls, best-nd, sample-nd (the best of best-nd "
                        "and --samples non-delay samples of the --init policy), opt-nd (best-nd, "
                        "and on small instances the best non-delay plan), lookahead-nd (the "
                        "better of opt-nd and the --init policy's greedy plan improved by "
                        "one-step lookahead), regret-nd (the --init policy's greedy plan and the "
                        "completion value of every one-task deviation from its order: training "
                        "on the regret of each candidate at each of its steps), regret-pilot "
                        "(the same data from the pilot search: the states along pilot's plan and "
                        "the rule's completion value of every candidate; no --init), regret-rule "
                        "(regret-nd's states, every candidate valued by the rule's completion); "
                        "default ls)")
    p.add_argument("--teacher-time", type=float, default=0.25, help="seconds of ls per instance")
    p.add_argument("--instances", type=int, default=400, help="imitation instances")
    p.add_argument("--instance-offset", type=int, default=0, metavar="K",
                   help="imitation instances' seeds start at 1,000,000 + K (default 0; another K "
                        "gives fresh instances, e.g. for a second round; K + --instances at "
                        "most 1,000,000)")
    p.add_argument("--epochs", type=float, default=4.0)
    p.add_argument("--imitation-time", type=float, default=0.0,
                   help="stop the imitation phase after this many seconds (0: no limit)")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--self-rounds", type=int, default=0)
    p.add_argument("--self-instances", type=int, default=4)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--temperature", type=float, default=1.0,
                   help="sampling temperature of self-improvement")
    p.add_argument("--lookahead-width", type=int, default=4,
                   help="lookahead-nd: tasks tried per step besides the greedy one (0: all)")
    p.add_argument("--lookahead-passes", type=int, default=6,
                   help="lookahead-nd: improving passes at most")
    p.add_argument("--focus", type=float, default=0.0,
                   help="probability that a training row is replayed to one of the steps "
                        "the lookahead changed (lookahead-nd; 0: random depths only)")
    p.add_argument("--focus-weight", type=float, default=1.0,
                   help="weight of a step the lookahead changed in the imitation loss, the "
                        "other steps weighing 1 (lookahead-nd; default 1)")
    p.add_argument("--keep-sets", action="store_true",
                   help="imitation: the task target of each step is its keeping set, every "
                        "task after which the teacher's order still reaches the teacher's "
                        "value (learned/keep.py; needs --nondelay --follow; cached in the run "
                        "folder's keep.jsonl)")
    p.add_argument("--improve-passes", type=int, default=0,
                   help="improve each teacher entry's non-delay order by up to N steepest-descent "
                        "passes over one-task deviations (learned/keep.py improve_order; needs "
                        "--nondelay --follow; cached in the run folder's improved.jsonl; "
                        "default 0: none)")
    p.add_argument("--regret-temp", type=float, default=0.5,
                   help="regret-nd, regret-pilot, regret-rule: temperature of the soft targets "
                        "softmax(-regret / T), the "
                        "regret in points of percent of the plan's value (default 0.5)")
    p.add_argument("--mix-teacher", action="append", default=[], metavar="RUN",
                   help="also train on the teacher data of the finished run folder RUN (its "
                        "instances from its own --tickets/--agents/--profile; same --objective, "
                        "--teacher, --nondelay and --follow); may be given more than once")
    p.add_argument("--regret-loss", default="soft",
                   help="regret-nd, regret-pilot, regret-rule: soft (cross-entropy against the soft "
                        "targets, default) or "
                        "expected (the expected regret of the step's task distribution)")
    p.add_argument("--regret-lists", type=int, default=1,
                   help="regret-nd: value each candidate by the mean of K completions, by the "
                        "greedy order and by K - 1 non-delay samples of the --init policy "
                        "(default 1: the greedy order alone)")
    p.add_argument("--regret-list-temp", type=float, default=0.3,
                   help="regret-nd with --regret-lists above 1: the samples' temperature "
                        "(default 0.3)")
    p.add_argument("--teacher-workers", type=int, default=1,
                   help="processes computing the teacher data and its improvement (one thread "
                        "each, on the CPU; the same entries for any number; default 1)")
    p.add_argument("--polish-time", type=float, default=0.0,
                   help="seconds of ls on each round's best sample (0: none)")
    p.add_argument("--round-steps", type=int, default=2)
    p.add_argument("--pg-steps", type=int, default=0,
                   help="phase 3, policy gradient (REINFORCE, the mean of each instance's "
                        "samples as its baseline): steps (0: none)")
    p.add_argument("--pg-instances", type=int, default=16,
                   help="policy gradient: fresh instances per step")
    p.add_argument("--pg-samples", type=int, default=8,
                   help="policy gradient: samples per instance (at --temperature)")
    p.add_argument("--pg-windows", type=int, default=3,
                   help="policy gradient: decoding windows per sample and step (0: every "
                        "step, the whole sample's log-likelihood)")
    p.add_argument("--val", type=int, default=16, help="validation instances")
    p.add_argument("--val-every", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--init", default="",
                   help="start from the weights of this checkpoint (fine-tuning; same --model)")
    p.add_argument("--ship", default=None,
                   help="at the end, write the best checkpoint's slim form here (no optimiser); "
                        "with --recipe a folder, which gets every shipped file of the recipe")
    p.add_argument("--recipe", default=None,
                   help="shipped: retrain the shipped checkpoints of --objective, every stage "
                        "of their lineage one after the other in OUT/<stage> (resumable; "
                        "learned/recipe.py); takes no other training flag")


#: the flags a --recipe run takes (every other flag is fixed by the recipe's stages)
RECIPE_FLAGS = ("objective", "out", "ship", "recipe", "device", "no_progress", "teacher_workers")


def _run_recipe(args) -> int:
    import sys
    from pathlib import Path

    from matap.cli import build_parser
    from matap.errors import MatapInputError
    from matap.learned import recipe
    from matap.mdp import check_objective

    check_objective(args.objective)
    if args.recipe not in recipe.RECIPES:
        raise MatapInputError(f"--recipe: must be one of {', '.join(recipe.RECIPES)}, "
                              f"got {args.recipe!r}")
    parser = build_parser()
    defaults = vars(parser.parse_args(["train", "--objective", args.objective, "--out", "x"]))
    for key, value in vars(args).items():
        if key in RECIPE_FLAGS or key.startswith("_") or key not in defaults:
            continue
        if value != defaults[key]:
            raise MatapInputError(f"--{key.replace('_', '-')}: not taken with --recipe (the "
                                  f"recipe fixes every training flag; learned/recipe.py)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise MatapInputError(f"--out: {args.out} is a file (train writes a run folder)")
    _check_ranges(args)
    extra = (["--device", args.device] if args.device else []) \
        + (["--no-progress"] if args.no_progress else []) \
        + (["--teacher-workers", str(args.teacher_workers)] if args.teacher_workers > 1 else [])

    def run_stage(argv: list[str]):
        stage = parser.parse_args(argv)
        stage.stage_command = ["matap", *argv]
        return run(stage)

    best = recipe.run(args.objective, out, run_stage=run_stage, extra=extra, ship=args.ship)
    for b in best:
        print(b, file=sys.stdout)
    return 0


MAX_TEACHER_WORKERS = 256
"""The most teacher processes (`--teacher-workers`; never more than the entries to compute)."""


def _check_ranges(args) -> None:
    """The ranges of the numeric and path flags that ``train`` and ``train --recipe`` both take
    (one line naming the flag, before anything is written)."""
    from matap.errors import MatapInputError

    if not 1 <= args.teacher_workers <= MAX_TEACHER_WORKERS:
        raise MatapInputError(f"--teacher-workers: must be in 1 .. {MAX_TEACHER_WORKERS}, "
                              f"got {args.teacher_workers}")
    for flag, v, lo in (("--layers", args.layers, 1), ("--dim", args.dim, 1),
                        ("--heads", args.heads, 1), ("--reencode", args.reencode, 1),
                        ("--threads", args.threads, 1), ("--val", args.val, 0),
                        ("--val-every", args.val_every, 1)):
        if v is not None and v < lo:
            raise MatapInputError(f"{flag}: must be >= {lo}, got {v}")
    for flag, v in (("--imitation-time", args.imitation_time),
                    ("--polish-time", args.polish_time)):
        if v is not None and not 0 <= v < float("inf"):
            raise MatapInputError(f"{flag}: must be a finite number of seconds >= 0, got {v}")
    if args.out == "" or (args.ship is not None and args.ship == ""):
        raise MatapInputError(f"{'--out' if args.out == '' else '--ship'}: empty path")


def run(args) -> int:
    import sys

    if getattr(args, "recipe", None) is not None:
        return _run_recipe(args)
    from pathlib import Path

    from matap.commands._common import nonneg_int, positive_float, seed_arg, tickets_arg
    from matap.commands._dcflags import parse_agents
    from matap.errors import MatapInputError
    from matap.mdp import check_objective

    check_objective(args.objective)
    if args.teacher not in TEACHERS:
        raise MatapInputError(f"--teacher: must be one of {', '.join(TEACHERS)}, "
                              f"got {args.teacher!r}")
    positive_float("--teacher-time", args.teacher_time)
    positive_float("--lr", args.lr)
    positive_float("--temperature", args.temperature)
    positive_float("--epochs", args.epochs)
    nonneg_int("--pg-windows", args.pg_windows)
    for name in ("batch", "samples", "self_instances", "pg_instances"):
        if getattr(args, name) < 1:
            flag = "--" + name.replace("_", "-")
            raise MatapInputError(f"{flag}: must be >= 1, got {getattr(args, name)}")
    if args.pg_samples < 2:
        raise MatapInputError(f"--pg-samples: must be >= 2 (the baseline is their mean), "
                              f"got {args.pg_samples}")
    nonneg_int("--pg-steps", args.pg_steps)
    nonneg_int("--instances", args.instances)
    nonneg_int("--instance-offset", args.instance_offset)
    if args.instance_offset + args.instances > MAX_TRAIN_SEEDS:
        raise MatapInputError(f"--instance-offset: {args.instance_offset} + --instances "
                              f"{args.instances} must be at most {MAX_TRAIN_SEEDS:,} (the seeds "
                              f"above are self-improvement's)")
    if args.instances == 0 and args.pg_steps == 0 and args.self_rounds == 0:
        raise MatapInputError("--instances: 0 (no imitation) needs --pg-steps or --self-rounds "
                              "(else nothing trains)")
    if args.instances == 0 and not args.init:
        raise MatapInputError("--instances: 0 (no imitation) needs --init CKPT (the policy to "
                              "fine-tune)")
    nonneg_int("--self-rounds", args.self_rounds)
    nonneg_int("--lookahead-width", args.lookahead_width)
    nonneg_int("--lookahead-passes", args.lookahead_passes)
    nonneg_int("--improve-passes", args.improve_passes)
    _check_ranges(args)
    if args.improve_passes and not (args.nondelay and args.follow):
        raise MatapInputError("--improve-passes: needs --nondelay and --follow (it improves the "
                              "teacher's non-delay order)")
    if args.keep_sets and not (args.nondelay and args.follow):
        raise MatapInputError("--keep-sets: needs --nondelay and --follow (the sets are "
                              "computed along the teacher's non-delay order)")
    positive_float("--regret-temp", args.regret_temp)
    if args.regret_loss not in REGRET_LOSSES:
        raise MatapInputError(f"--regret-loss: must be one of {', '.join(REGRET_LOSSES)}, "
                              f"got {args.regret_loss!r}")
    regret_flags = args.regret_temp != 0.5 or args.regret_loss != "soft"
    if regret_flags and args.teacher not in REGRET_TEACHERS:
        raise MatapInputError("--regret-temp/--regret-loss: need --teacher "
                              + ", ".join(REGRET_TEACHERS))
    positive_float("--regret-list-temp", args.regret_list_temp)
    if not 1 <= args.regret_lists <= 64:
        raise MatapInputError(f"--regret-lists: must be in 1 .. 64, got {args.regret_lists}")
    if (args.regret_lists != 1 or args.regret_list_temp != 0.3) and args.teacher != "regret-nd":
        raise MatapInputError("--regret-lists/--regret-list-temp: need --teacher regret-nd")
    if args.teacher in REGRET_TEACHERS and (args.improve_passes or args.keep_sets):
        raise MatapInputError(f"--teacher {args.teacher}: takes neither --improve-passes nor "
                              "--keep-sets (its regrets are those of the teacher's own order)")
    for m in args.mix_teacher:
        if not (Path(m) / "config.json").is_file() or not (Path(m) / "teacher.jsonl").is_file():
            raise MatapInputError(f"--mix-teacher: {m!r} is not a run folder with teacher data "
                                  f"(config.json and teacher.jsonl)")
    if args.mix_teacher and (args.improve_passes or args.keep_sets):
        raise MatapInputError("--mix-teacher: takes neither --improve-passes nor --keep-sets")
    if not 0.0 <= args.focus <= 1.0:
        raise MatapInputError(f"--focus: must be in [0, 1], got {args.focus}")
    seed_arg("--seed", args.seed)
    items = str(args.agents).split(";")
    if any(not a.strip() for a in items):
        raise MatapInputError(f"--agents: an empty set of agents between ';', got {args.agents!r}")
    agent_list = [parse_agents(a) for a in items]
    try:
        ticket_list = [int(t) for t in str(args.tickets).split(",") if t.strip()]
    except ValueError:
        raise MatapInputError(f"--tickets: must be integers separated by ',', "
                              f"got {args.tickets!r}") from None
    if not ticket_list:
        raise MatapInputError(f"--tickets: empty, got {args.tickets!r}")
    for t in ticket_list:
        tickets_arg("--tickets", t)
    tickets = ticket_list[0] if len(ticket_list) == 1 else ticket_list
    from matap.datacenter import profile as profile_params

    profile_params(args.profile)  # unknown profile: one line, exit 2
    agents = agent_list[0] if len(agent_list) == 1 else agent_list
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise MatapInputError(f"--out: {args.out} is a file (train writes a run folder)")
    if args.init and not Path(args.init).is_file():
        raise MatapInputError(f"--init: no such file {args.init!r}")
    if args.resume and not (out / "last.pt").exists():
        raise MatapInputError(f"--resume: nothing to resume in {args.out} (no last.pt)")

    import torch

    from matap.learned.features import FEATURE_VERSIONS
    from matap.learned.model import make_config
    from matap.learned.train import TrainConfig, train

    if args.features is not None and args.features not in FEATURE_VERSIONS:
        raise MatapInputError(f"--features: must be one of "
                              f"{', '.join(map(str, FEATURE_VERSIONS))}, got {args.features}")
    overrides = {k: getattr(args, k) for k in ("layers", "dim", "heads", "reencode", "features")
                 if getattr(args, k) is not None}
    if args.agent_choice is not None:
        from matap.learned.model import AGENT_CHOICES

        if args.agent_choice not in AGENT_CHOICES:
            raise MatapInputError(f"--agent-choice: must be one of {', '.join(AGENT_CHOICES)}, "
                                  f"got {args.agent_choice!r}")
        overrides["agents"] = args.agent_choice
    mc = make_config(args.model, **overrides)  # unknown configuration: exit 2
    if mc.dim % mc.heads:
        raise MatapInputError(f"--dim: must be a multiple of --heads ({mc.heads}), got {mc.dim}")
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    if device not in ("cpu", "cuda") or (device == "cuda" and not torch.cuda.is_available()):
        raise MatapInputError(f"--device: must be cpu or cuda (when present), got {device!r}")
    from matap.jsonio import OutputError, check_output_path

    nd_teachers = ("best-nd", "sample-nd", "opt-nd", "lookahead-nd", *REGRET_TEACHERS)
    if args.follow and not (args.nondelay and args.teacher in nd_teachers):
        raise MatapInputError("--follow: needs --nondelay and --teacher best-nd, sample-nd, "
                              "opt-nd, lookahead-nd, regret-nd, regret-pilot or regret-rule")
    if args.teacher == "regret-pilot" and not (args.nondelay and args.follow):
        raise MatapInputError("--teacher regret-pilot: needs --nondelay --follow (its values "
                              "are those of pilot's own non-delay order)")
    if args.teacher in POLICY_TEACHERS and not (
            args.nondelay and args.follow and args.init):
        raise MatapInputError(f"--teacher {args.teacher}: needs --nondelay --follow --init CKPT")
    if args.focus > 0 and args.teacher != "lookahead-nd":
        raise MatapInputError("--focus: needs --teacher lookahead-nd (the teacher that marks "
                              "the steps)")
    positive_float("--focus-weight", args.focus_weight)
    if args.focus_weight != 1.0 and args.teacher != "lookahead-nd":
        raise MatapInputError("--focus-weight: needs --teacher lookahead-nd (the teacher that "
                              "marks the steps)")
    from matap.jsonio import check_distinct

    check_distinct({"--ship": args.ship}, {"--init": args.init or None})  # keep the start
    if args.ship:
        try:  # a folder, under a file, not writable: one line, before training
            check_output_path(args.ship)
        except OutputError as e:
            raise MatapInputError(f"--ship: {e}") from None
    created = not out.exists()
    check_output_path(out / "last.pt")  # under a file, not writable: one line, before training
    cfg = TrainConfig(
        objective=args.objective, model=args.model, model_overrides=overrides,
        tickets=tickets, agents=agents, profile=args.profile, teacher=args.teacher,
        teacher_time=args.teacher_time, instances=args.instances,
        instance_offset=args.instance_offset, epochs=args.epochs,
        imitation_time=args.imitation_time, batch=args.batch, lr=args.lr,
        self_rounds=args.self_rounds, self_instances=args.self_instances, samples=args.samples,
        polish_time=args.polish_time, temperature=args.temperature,
        round_steps=args.round_steps, val=args.val,
        val_every=args.val_every, seed=args.seed, threads=args.threads, device=device,
        init=args.init, nondelay=args.nondelay, follow=args.follow,
        lookahead_width=args.lookahead_width, lookahead_passes=args.lookahead_passes,
        focus=args.focus, focus_weight=args.focus_weight, pg_steps=args.pg_steps,
        pg_instances=args.pg_instances, pg_samples=args.pg_samples, pg_windows=args.pg_windows,
        keep_sets=args.keep_sets, improve_passes=args.improve_passes,
        teacher_workers=args.teacher_workers, regret_temp=args.regret_temp,
        regret_loss=args.regret_loss, regret_lists=args.regret_lists,
        regret_list_temp=args.regret_list_temp, mix_teacher=[str(m) for m in args.mix_teacher],
    )
    command = getattr(args, "stage_command", None) or (
        ["matap", *sys.argv[1:]] if sys.argv[0].endswith(("matap", "__main__.py"))
        else list(sys.argv))
    try:
        path = train(cfg, args.out, resume=args.resume, progress=not args.no_progress,
                     log=lambda m: print(m, file=sys.stderr), command=command)
    except MatapInputError:
        if created and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # refused before anything was written (a bad --init): leave no folder
        raise
    if args.ship:
        from matap.learned.train import export_checkpoint

        best = Path(args.out) / "best.pt"
        path = export_checkpoint(best if best.exists() else path, args.ship)
    print(path)
    return 0
