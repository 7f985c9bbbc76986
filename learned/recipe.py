"""The shipped checkpoints' training lineage as one command: ``matap train --recipe shipped``.

The shipped weights were not trained in one run (``learned/checkpoints/MODEL_CARD.md``): per
objective, five (C_sum) or seven (C_max) ``matap train`` runs, each starting from one before.

1. ``layout1``: the paper's action space from scratch (issue 7; profile ``spec``, teacher
   ``ls``): ``<objective>.pt``, the weights of ``policy-paper``.
2. ``layout2``: widened to feature layout 2, non-delay decoding, agents by the ``join`` rule,
   teacher ``best-nd`` (session 4; C_sum on a curriculum with small instances).
3. ``opt``: teacher ``sample-nd`` (the best of the best non-delay plans and 8 samples of the
   stage-2 policy), 80 % of the curriculum on 3-6 tickets (session 6, first run).
4. ``settle``: the same teacher data (copied from stage 3, so it is not sampled again from its
   own start) at a lower learning rate, from stage 3's last weights (session 6, second run).
5. C_sum, ``layout3``: widened to feature layout 3 (remaining work of the ticket and per
   skill), teacher ``sample-nd`` with 16 samples of the stage-4 policy, 60 % of the
   curriculum on 40 tickets (session 10): ``csum-nd.pt``, the weights of ``policy``.
   C_max, ``lookahead``: widened to feature layout 3, teacher ``lookahead-nd`` (the stage-4
   policy's greedy plan improved by one-step lookahead, width 4, 6 passes), half the
   curriculum on 40 tickets (sessions 10-12, the run ``cmax_la3``): ``cmax-nd.pt`` until
   session 21.
6. C_max, ``regret40``: teacher ``regret-nd`` (the stage-5 policy's greedy plans on 576
   instances of 40 tickets, every one-task deviation of them valued), expected-regret loss
   (session 20, the run ``cmax_regret``; its weights do not ship: small instances get worse).
7. C_max, ``small``: the same teacher from stage 6's last weights on 512 small instances (4
   and 6 tickets, 2/2/1/1 agents), 3 epochs (96 steps) at a low learning rate: it gives the
   small instances back most of what stage 6 cost them and keeps most of its gain at paper
   size (session 21; longer, or with stage 6's data mixed in, the gain goes): its last
   weights are ``cmax-nd.pt``.

Each stage runs in its own folder ``OUT/<n>-<name>`` and is the ``matap train`` command that
:func:`stage_argv` builds (printed before it runs, recorded in its checkpoints). A finished
stage leaves ``stage.json`` and is skipped by a rerun; an interrupted one resumes from its
``last.pt``. Stages 2-6 stop on a time budget (``--imitation-time``), as the shipped runs did,
so where they stop depends on the CPU: the recipe reproduces the runs, not their bits (stage 7
stops after its 3 epochs).

This module does not import torch.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

#: the curriculum's agent shapes (paper size and the ``gaps`` preset's)
CURRICULUM_AGENTS = "DR=8,HW=8,WR=3,WS=2;DR=2,HW=2,WR=1,WS=1"
_ND = ["--features", "2", "--agent-choice", "join", "--nondelay", "--follow"]
_TAIL = ["--batch", "16", "--val", "32", "--val-every", "10", "--threads", "1"]
#: C_max stage 6's agent counts: half paper size, a sixth each of three other fleets
REGRET_AGENTS = ("DR=8,HW=8,WR=3,WS=2;DR=4,HW=4,WR=2,WS=1;DR=8,HW=8,WR=3,WS=2;"
                 "DR=6,HW=6,WR=2,WS=2;DR=8,HW=8,WR=3,WS=2;DR=10,HW=10,WR=3,WS=2")

RECIPES = ("shipped",)


@dataclass(frozen=True)
class Stage:
    """One ``matap train`` run of a recipe: its flags (without ``--objective``, ``--out`` and
    ``--init``), where its ``--init`` comes from (``(stage index, "best" | "last")`` or None),
    whose teacher data it reuses (a stage index or None), the stages whose teacher data it mixes
    in (``--mix-teacher``), the shipped file it becomes (``{objective}`` filled in), if any, and
    which of its checkpoints ships (``best`` or ``last``)."""

    name: str
    flags: tuple[str, ...]
    init: tuple[int, str] | None = None
    teacher_from: int | None = None
    ships: str | None = None
    mix_from: tuple[int, ...] = ()  # stages whose teacher data joins (``--mix-teacher``)
    ship_from: str = "best"  # the checkpoint that ships: "best" or "last"


def stages(objective: str) -> list[Stage]:
    """The stages of the shipped recipe for ``objective``, five for C_sum and seven for C_max
    (the flags of the model card's commands)."""
    s1 = Stage("layout1", ("--profile", "spec", "--teacher", "ls", "--teacher-time", "0.2",
                           "--instances", "300", "--epochs", "23.466", "--batch", "16",
                           "--val", "16", "--val-every", "40", "--threads", "1"),
               ships="{objective}.pt")
    if objective == "csum":
        shape = ["--tickets", "40,40,40,2,4,6", "--agents", CURRICULUM_AGENTS,
                 "--instances", "768"]
    else:
        shape = ["--instances", "512"]
    s2 = Stage("layout2", (*_ND, "--teacher", "best-nd", *shape, "--epochs", "40",
                           "--imitation-time", "300", "--lr", "1e-4", *_TAIL), init=(0, "best"))
    opt = [*_ND, "--teacher", "sample-nd", "--samples", "8", "--temperature", "0.3",
           "--tickets", "40,3,4,5,6", "--agents", CURRICULUM_AGENTS, "--instances", "768",
           "--epochs", "40"]
    s3 = Stage("opt", (*opt, "--imitation-time", "600", "--lr", "3e-4", *_TAIL),
               init=(1, "best"))
    nd = "{objective}-nd.pt"
    s4 = Stage("settle", (*opt, "--imitation-time", "300", "--lr", "1e-4", *_TAIL),
               init=(2, "last"), teacher_from=2)
    v3 = ["--features", "3", *_ND[2:]]
    if objective != "csum":
        s5 = Stage("lookahead", (*v3, "--teacher", "lookahead-nd", "--lookahead-width", "4",
                                 "--lookahead-passes", "6", "--focus", "0.3", "--tickets",
                                 "40,40,4,6", "--agents", CURRICULUM_AGENTS, "--instances",
                                 "256", "--epochs", "40", "--imitation-time", "900", "--lr",
                                 "2e-4", *_TAIL),
                   init=(3, "best"))
        regret = [*v3, "--teacher", "regret-nd", "--regret-loss", "expected"]
        tail = ["--batch", "16", "--val", "32", "--val-every", "50", "--threads", "1"]
        s6 = Stage("regret40", (*regret, "--tickets", "40", "--agents", REGRET_AGENTS,
                                "--instances", "576", "--epochs", "100", "--imitation-time",
                                "1500", "--lr", "3e-4", *tail),
                   init=(4, "best"))
        s7 = Stage("small", (*regret, "--tickets", "4,6", "--agents", CURRICULUM_AGENTS.split(
            ";")[1], "--instances", "512", "--epochs", "3", "--lr", "1e-4", *tail),
                   init=(5, "last"), ships=nd, ship_from="last")
        return [s1, s2, s3, s4, s5, s6, s7]
    s5 = Stage("layout3", (*v3, "--teacher", "sample-nd", "--samples", "16", "--temperature",
                           "0.3", "--tickets", "40,40,40,4,6", "--agents", CURRICULUM_AGENTS,
                           "--instances", "512", "--epochs", "40", "--imitation-time", "900",
                           "--lr", "3e-4", *_TAIL),
               init=(3, "best"), ships=nd)
    return [s1, s2, s3, s4, s5]


def stage_dir(out: Path, i: int, stage: Stage) -> Path:
    return Path(out) / f"{i + 1}-{stage.name}"


def stage_argv(objective: str, out: Path, i: int, plan: list[Stage],
               extra: list[str]) -> list[str]:
    """The ``matap train`` arguments of stage ``i`` of ``plan`` (``extra``: ``--device``,
    ``--no-progress``, ``--teacher-workers`` passed through; ``--resume`` where the stage has
    a ``last.pt``)."""
    st = plan[i]
    d = stage_dir(out, i, st)
    argv = ["train", "--objective", objective, "--out", str(d), *st.flags]
    if st.init is not None:
        j, which = st.init
        argv += ["--init", str(stage_dir(out, j, plan[j]) / f"{which}.pt")]
    for j in st.mix_from:
        argv += ["--mix-teacher", str(stage_dir(out, j, plan[j]))]
    if (d / "last.pt").exists():
        argv.append("--resume")
    return argv + list(extra)


def run(objective: str, out: str | Path, *, run_stage, extra: list[str] | None = None,
        ship: str | Path | None = None, plan: list[Stage] | None = None,
        log=lambda m: print(m, file=sys.stderr)) -> list[Path]:
    """Run (or resume) every stage of the recipe; returns the best checkpoint of each stage
    (its ``last.pt`` where it has no ``best.pt``); a shipping stage ships its ``ship_from``.

    ``run_stage(argv)`` runs one ``matap train`` command (``argv`` without the program name)
    and returns the path it printed. ``ship``: a folder that receives each shipping stage's
    best checkpoint in slim form (``<objective>.pt`` and ``<objective>-nd.pt``).
    """
    out = Path(out)
    plan = stages(objective) if plan is None else plan
    best: list[Path] = []
    for i, st in enumerate(plan):
        d = stage_dir(out, i, st)
        marker = d / "stage.json"
        if marker.exists():
            log(f"stage {i + 1} ({st.name}): done, skipped ({marker})")
        else:
            if st.teacher_from is not None and not (d / "teacher.jsonl").exists():
                src = stage_dir(out, st.teacher_from, plan[st.teacher_from]) / "teacher.jsonl"
                d.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, d / "teacher.jsonl")
            argv = stage_argv(objective, out, i, plan, extra or [])
            log(f"stage {i + 1} ({st.name}): matap " + " ".join(argv))
            run_stage(argv)
            marker.write_text(json.dumps({"stage": st.name, "command": ["matap", *argv]},
                                         indent=1) + "\n")
        b = d / "best.pt"
        best.append(b if b.exists() else d / "last.pt")
    if ship is not None:
        from .train import export_checkpoint

        for st, b in zip(plan, best, strict=True):
            if st.ships:
                if st.ship_from == "last":
                    b = b.parent / "last.pt"
                dst = Path(ship) / st.ships.format(objective=objective)
                export_checkpoint(b, dst)
                log(f"shipped {b} -> {dst}")
    return best
