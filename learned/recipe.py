"""The shipped checkpoints' training lineage as one command: ``matap train --recipe shipped``.

The shipped weights were not trained in one run (``learned/checkpoints/MODEL_CARD.md``): per
objective, five (C_sum) or twenty (C_max) stages, each a ``matap train`` run starting from
one before, except one C_max stage that averages the weights of earlier ones.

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
   weights were ``cmax-nd.pt`` from session 21 to session 24.
8-16. C_max, the six fine-tunes of stage 7 that the soup averages (session 22, each from stage
   7's last weights): ``regret60`` (a regret round on fresh instances with 60 tickets in the
   curriculum, ``cmax_regret_big``) and three small rounds after it (``regret60-small``: stage
   7's flags; ``-small8``: 8 epochs on the same small data; ``-smallmix``: 6 epochs with
   ``regret60``'s entries mixed in); ``regret40b`` (stage 6's round on fresh instances,
   ``cmax_regret3``) with a small round after its best and after its last weights; and
   ``regret40b-lowlr`` (400 steps of ``regret40b``'s data at lr 1e-4) with a small round.
17. C_max, ``soup``: the uniform weight average of stage 7 and the six small rounds of stages
   9, 10, 11, 13, 14 and 16 (session 23's ``soup7``; no training run:
   :func:`matap.learned.train.average_checkpoints`).
18. C_max, ``small23``: stage 7's small round on 2 and 3 tickets from the soup (session 24: the
   40-60-ticket rounds break the smallest instances, which stage 7's 4 and 6 tickets miss).
19. C_max, ``label200``: stage 7's policy labels 24 instances of 200 tickets (teacher
   ``sample-nd``, 8 samples); it trains for one second only, its data is what the next
   stage takes.
20. C_max, ``tail200``: from stage 18's last weights on stage 19's data, 10 epochs (the
   40-60-ticket rounds break the 200-ticket row too; session 24): its last weights are
   ``cmax-nd.pt`` (session 25 on).

Each stage runs in its own folder ``OUT/<n>-<name>`` and is the ``matap train`` command that
:func:`stage_argv` builds (printed before it runs, recorded in its checkpoints). A finished
stage leaves ``stage.json`` and is skipped by a rerun; an interrupted one resumes from its
``last.pt``. A soup stage (``Stage.soup``) runs no command: it writes the average of its
inputs' weights as its ``last.pt``. Most stages stop on a time budget (``--imitation-time``),
as the shipped runs did, so where they stop depends on the CPU: the recipe reproduces the
runs, not their bits (the small rounds and stage 15 stop after their epochs). C_max stages
8-20 add about 1.7 hours on 2 cores (``--teacher-workers 2``) to the first seven.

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
    #: a soup stage: the stages whose last weights are averaged with ``init``'s (no training)
    soup: tuple[int, ...] = ()


def stages(objective: str) -> list[Stage]:
    """The stages of the shipped recipe for ``objective``, five for C_sum and twenty for C_max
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
        small = (*regret, "--tickets", "4,6", "--agents", CURRICULUM_AGENTS.split(";")[1],
                 "--instances", "512", "--epochs", "3", "--lr", "1e-4", *tail)
        s7 = Stage("small", small, init=(5, "last"))
        return [s1, s2, s3, s4, s5, s6, s7, *_cmax_soup_stages(regret, small, tail, nd)]
    s5 = Stage("layout3", (*v3, "--teacher", "sample-nd", "--samples", "16", "--temperature",
                           "0.3", "--tickets", "40,40,40,4,6", "--agents", CURRICULUM_AGENTS,
                           "--instances", "512", "--epochs", "40", "--imitation-time", "900",
                           "--lr", "3e-4", *_TAIL),
               init=(3, "best"), ships=nd)
    return [s1, s2, s3, s4, s5]


def _set(flags: tuple[str, ...], **values: str) -> tuple[str, ...]:
    """``flags`` with the value of each ``--name`` in ``values`` replaced (``_`` for ``-``)."""
    out = list(flags)
    for key, v in values.items():
        out[out.index("--" + key.replace("_", "-")) + 1] = v
    return tuple(out)


def _cmax_soup_stages(regret: list[str], small: tuple[str, ...], tail: list[str],
                      nd: str) -> list[Stage]:
    """C_max stages 8-20 (sessions 22-24; module docstring): the soup's six members, the soup,
    and the rounds at the two size tails after it. Stage 7 (index 6) is where they start."""
    big = (*regret, "--tickets", "40,40,40,60", "--agents", REGRET_AGENTS, "--instances", "288",
           "--instance-offset", "10000", "--epochs", "100", "--imitation-time", "1500", "--lr",
           "3e-4", *tail)
    r40 = (*regret, "--tickets", "40", "--agents", REGRET_AGENTS, "--instances", "576",
           "--instance-offset", "20000")
    low = (*r40, "--epochs", "11.12", "--lr", "1e-4", *tail)
    r40 = (*r40, "--epochs", "100", "--imitation-time", "1200", "--lr", "3e-4", *tail)
    label = ("--features", "3", *_ND[2:], "--teacher", "sample-nd", "--samples", "8",
             "--temperature", "0.3", "--tickets", "200", "--agents",
             CURRICULUM_AGENTS.split(";")[0], "--instances", "24", "--instance-offset", "50000",
             "--epochs", "10", "--imitation-time", "1", "--lr", "1e-4", "--batch", "8", "--val",
             "4", "--val-every", "1000", "--threads", "1")
    return [
        Stage("regret60", big, init=(6, "last")),                                   # 8
        Stage("regret60-small", small, init=(7, "last")),                           # 9
        Stage("regret60-small8", _set(small, epochs="8"), init=(7, "last"),         # 10
              teacher_from=8),
        Stage("regret60-smallmix", _set(small, epochs="6"), init=(7, "last"),       # 11
              teacher_from=8, mix_from=(7,)),
        Stage("regret40b", r40, init=(6, "last")),                                  # 12
        Stage("regret40b-best-small", small, init=(11, "best")),                    # 13
        Stage("regret40b-last-small", small, init=(11, "last")),                    # 14
        Stage("regret40b-lowlr", low, init=(6, "last"), teacher_from=11),           # 15
        Stage("regret40b-lowlr-small", small, init=(14, "last")),                   # 16
        Stage("soup", (), init=(6, "last"), soup=(8, 9, 10, 12, 13, 15)),           # 17
        Stage("small23", _set(small, tickets="2,3"), init=(16, "last")),            # 18
        Stage("label200", label, init=(6, "last")),                                 # 19
        Stage("tail200", _set(label, imitation_time="600", threads="2"),            # 20
              init=(17, "last"), teacher_from=18, ships=nd, ship_from="last"),
    ]


def stage_dir(out: Path, i: int, stage: Stage) -> Path:
    return Path(out) / f"{i + 1}-{stage.name}"


def stage_argv(objective: str, out: Path, i: int, plan: list[Stage],
               extra: list[str]) -> list[str]:
    """The ``matap train`` arguments of stage ``i`` of ``plan`` (``extra``: ``--device``,
    ``--no-progress``, ``--teacher-workers`` passed through; ``--resume`` where the stage has
    a ``last.pt``)."""
    st = plan[i]
    if st.soup:
        raise ValueError(f"stage {i + 1} ({st.name}) is a soup, not a train command")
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


def soup_inputs(out: Path, i: int, plan: list[Stage]) -> tuple[Path, list[Path]]:
    """The base checkpoint and the member checkpoints that soup stage ``i`` averages."""
    st = plan[i]
    j, which = st.init
    return (stage_dir(out, j, plan[j]) / f"{which}.pt",
            [stage_dir(out, k, plan[k]) / "last.pt" for k in st.soup])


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
            if st.soup:
                from .train import average_checkpoints

                base, members = soup_inputs(out, i, plan)
                log(f"stage {i + 1} ({st.name}): the average of {base} and "
                    + ", ".join(map(str, members)))
                done = {"stage": st.name, "soup": [str(base), *map(str, members)]}
                average_checkpoints(base, members, d / "last.pt")
            else:
                argv = stage_argv(objective, out, i, plan, extra or [])
                log(f"stage {i + 1} ({st.name}): matap " + " ".join(argv))
                run_stage(argv)
                done = {"stage": st.name, "command": ["matap", *argv]}
            marker.write_text(json.dumps(done, indent=1) + "\n")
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
