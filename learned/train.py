"""Training: imitation of teacher solutions (BQ samples), then self-improvement.

Phase 1, imitation. Training instances are drawn from :mod:`matap.datacenter` with seeds
``TRAIN_SEED0 + K + i`` (``K``: ``--instance-offset``, 0 by default; another ``K`` gives
instances no run with the default has seen) and solved by a *teacher*:

* ``rule``: the paper's rule (SPT for C_sum, LPT for C_max);
* ``rules``: the best of FCFS/SPT/LPT;
* ``rules+ls``: the best rule polished by :func:`matap.heuristics.local_search.polish`;
* ``ls``: :func:`matap.heuristics.local_search.solve` (starts from the best of the rules and
  ``greedy``, then local search) with ``--teacher-time`` seconds per instance;
* ``best+ls``: the best of every constructive method (:data:`CONSTRUCTIVE`: all readings of
  FCFS/SPT/LPT and ``greedy``) polished by ``ls`` for ``--teacher-time`` seconds;
* ``best-nd``: the best of the non-delay readings ``fcfs-nd``/``spt-nd``/``lpt-nd``;
* ``sample-nd``: the best of ``opt-nd``, the greedy plan and non-delay samples of the
  ``--init`` policy;
* ``lookahead-nd``: the best of ``opt-nd`` and the one-step lookahead improvement of the
  ``--init`` policy's greedy plan (:mod:`matap.learned.lookahead`: ``--lookahead-width``
  tasks tried per step, up to ``--lookahead-passes`` improving passes), which differs from the
  greedy plan at a few steps; those steps are stored (``focus``) and ``--focus P`` puts a
  row's depth on one of them with probability P;
* ``regret-nd``: the ``--init`` policy's own greedy plan with, for every step of its order
  and every other candidate of the step, the value of the completion after that candidate
  (the order as its own completion rule, :func:`matap.learned.keep.one_task_deviations`); the
  task loss of a step is then cost-sensitive (:func:`imitation_loss` ``regret``: the
  cross-entropy against softmax(-regret / ``--regret-temp``) or, ``--regret-loss expected``,
  the expected regret), one round of approximate policy iteration on the policy's own states;
* ``regret-pilot``: the same regret data from the ``pilot`` search instead of a policy (no
  ``--init`` needed): the states along ``pilot``'s own plan (LPT for C_max, SPT for C_sum, every
  candidate completed) and, at every step with two or more candidates, the value of each
  candidate's completion by the rule, the numbers ``pilot`` computes to choose
  (:func:`pilot_regret_teacher`); the same losses as ``regret-nd``;
* ``regret-rule``: ``regret-nd``'s states (the ``--init`` policy's own greedy plan) with
  ``pilot``'s values: every candidate of every step with two or more, the policy's own task
  included, valued by its completion by the rule's list (LPT for C_max, SPT for C_sum), so the
  step's best is ``pilot``'s one-step choice there (DAgger with ``pilot``'s decision as the
  expert); the same losses;
* ``opt-nd``: ``best-nd``, replaced on small instances (:data:`OPT_ND_MAX_TASKS`) by the best
  non-delay plan (:func:`matap.heuristics.nd_search.best_nondelay`, the proven optimum on
  every instance of the ``gaps`` preset), replayed in its own order.

Curriculum: ``tickets`` and ``agents`` may be lists; instance ``i`` of a set gets the shape
``i mod len`` of their product (:func:`shape_of`), so one batch mixes sizes and agent counts
(padded). Validation uses the first shape (the paper size when listed first).

One gradient step takes a batch of instances, replays each teacher plan through the batched env
to a random depth (each row its own), runs the backbone once and then decodes ``reencode``
consecutive steps with the current features (teacher forcing), which is exactly how inference
uses the network. Targets are set-valued: every task that is next in the plan for all of its
agents is a correct choice (the plan is the same whichever of them comes first), so the task
loss is -log of the probability of that set; the agent loss is the cross-entropy of the plan's
agent for every required skill. ``--keep-sets`` widens each step's task target to its keeping
set (:mod:`matap.learned.keep`: every task after which the teacher's order still reaches the
teacher's value).

Phase 2, self-improvement (paper section 4.3): each round draws fresh instances (seeds
``SELF_SEED0 + ...``), samples ``--samples`` solutions per instance with the current policy,
keeps the best, optionally polishes it with ``ls`` (``--polish-time``), adds the result to a
buffer of recent solutions and takes ``--round-steps`` imitation steps on the buffer.

Phase 3, policy gradient (``--pg-steps``; POMO-style REINFORCE with a shared baseline): step k
draws ``--pg-instances`` fresh instances (seeds ``PG_SEED0 + ...``, the curriculum's shape
``k mod len``, one shape per step), samples ``--pg-samples`` plans of each at
``--temperature`` (non-delay with ``--nondelay``), and weighs each sample's log-likelihood by
its advantage, (mean - value) / std over the samples of its instance (:func:`pg_advantage`):
better than the instance's mean pushes up, worse pushes down. The log-likelihood of a sample is
estimated as in imitation, on ``--pg-windows`` windows of ``reencode`` steps at random depths
of its own construction order (:func:`imitation_loss` with ``row_weight``); ``--pg-windows 0``
takes every step instead (windows at depths 0, k, 2k, ..., summed: the whole sample's
log-likelihood with the backbone re-run every k steps; ``learned/README.md``). The learning
rate is held (no decay) in this phase. ``--instances 0`` skips imitation (a pure fine-tune of
``--init``).

Validation: greedy decoding on ``--val`` instances (seeds ``VAL_SEED0 + i``), mean change of
the objective against FCFS (%). Checkpoints hold the configuration, the weights, the optimiser
and scheduler states, the step counters, the RNG states and the exact command; ``--resume``
continues from the last one. Progress: tqdm; log: ``log.csv`` (step, phase, loss, val).
"""

from __future__ import annotations

import csv
import json
import math
import random
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import torch

from matap.datacenter import generate
from matap.instance import Instance
from matap.plan import Plan, evaluate

from .env import BatchedEnv
from .features import FEATURE_VERSIONS, feature_layout, n_features, observe, tt_features
from .model import MASKED, ModelConfig, PolicyNet, agent_log_probs, make_config
from .rollout import construct, nondelay_set

TRAIN_SEED0 = 1_000_000
SELF_SEED0 = 2_000_000
VAL_SEED0 = 900_000
#: phase 3 (policy gradient): step k draws the instances PG_SEED0 + k * pg_instances + i
PG_SEED0 = 3_100_000
#: phase 3: its replay generator starts at PG_GEN_SEED + 7919 * seed + the step it starts at
PG_GEN_SEED = 13
TEACHERS = ("rule", "rules", "rules+ls", "ls", "best+ls", "best-nd", "sample-nd", "opt-nd",
            "lookahead-nd", "regret-nd", "regret-pilot", "regret-rule")
#: the teachers whose entries carry per-candidate completion values (``pairs``, ``vals``),
#: trained on with :func:`imitation_loss` ``regret``
REGRET_TEACHERS = ("regret-nd", "regret-pilot", "regret-rule")
#: the teachers that need the ``--init`` policy
POLICY_TEACHERS = ("sample-nd", "lookahead-nd", "regret-nd", "regret-rule")
#: ``regret-nd``'s task losses (:func:`imitation_loss` ``regret_loss``)
REGRET_LOSSES = ("soft", "expected")
#: the ``opt-nd`` teacher searches every non-delay plan of the instances with at most this many
#: tasks (about 12 tickets), within :data:`OPT_ND_NODES` search nodes; larger ones get ``best-nd``
OPT_ND_MAX_TASKS = 30
OPT_ND_NODES = 50_000
#: the non-delay readings: the ``best-nd`` teacher (plans a non-delay construction can replay)
ND_READINGS = ("fcfs-nd", "spt-nd", "lpt-nd")
#: the constructive methods the ``best+ls`` teacher starts from (every reading of the rules)
CONSTRUCTIVE = ("fcfs", "spt", "lpt", "fcfs-nd", "spt-nd", "lpt-nd", "fcfs-append",
                "spt-append", "lpt-append", "greedy")


@dataclass
class TrainConfig:
    """Everything a run needs (stored in its checkpoints)."""

    objective: str = "csum"
    model: str = "cpu"
    model_overrides: dict = field(default_factory=dict)
    tickets: int | list = 40  # a list: curriculum over sizes (shape_of)
    profile: str = "paper"  # data-center generator profile (matap.datacenter.PROFILES)
    agents: dict | list = field(default_factory=lambda: {"DR": 8, "HW": 8, "WR": 3, "WS": 2})
    teacher: str = "ls"
    teacher_time: float = 0.25
    instances: int = 400
    epochs: float = 4.0
    imitation_time: float = 0.0  # seconds; > 0: the imitation phase also stops after this
    batch: int = 32
    lr: float = 1e-3
    lr_decay: float = 0.99
    decay_every: int = 10
    self_rounds: int = 0
    self_instances: int = 4
    samples: int = 16
    temperature: float = 1.0  # sampling temperature of self-improvement
    polish_time: float = 0.0
    round_steps: int = 2
    buffer: int = 256
    val: int = 16
    val_every: int = 50
    val_every_rounds: int = 3
    ckpt_every: int = 25
    seed: int = 0
    threads: int = 2
    device: str = "cpu"
    init: str = ""  # start from the weights of this checkpoint (fine-tuning); "" from scratch
    follow: bool = False  # replay best-nd plans in their rule's order (imitation_loss)
    nondelay: bool = False  # non-delay decoding in training, validation and self-improvement
    lookahead_width: int = 4  # lookahead-nd: tasks tried per step (0: the whole non-delay set)
    lookahead_passes: int = 6  # lookahead-nd: improving passes at most
    focus: float = 0.0  # probability that a row's depth is one of its plan's focus steps
    focus_weight: float = 1.0  # weight of a focus step in the imitation loss (the others: 1)
    pg_steps: int = 0  # phase 3, policy gradient: steps (0: none)
    pg_instances: int = 16  # fresh instances per policy-gradient step
    pg_samples: int = 8  # samples per instance (their mean is the instance's baseline)
    pg_windows: int = 3  # decoding windows per sample and step (0: every step of it)
    keep_sets: bool = False  # imitation targets: the keeping set of each step (learned/keep.py)
    improve_passes: int = 0  # > 0: improve each teacher entry's order (keep.improve_order)
    teacher_workers: int = 1  # processes computing teacher data (same entries for any number)
    regret_temp: float = 0.5  # regret-nd: temperature of the soft targets (points of percent)
    regret_loss: str = "soft"  # regret-nd: soft (cross-entropy) or expected (expected regret)
    regret_lists: int = 1  # regret-nd: completion lists per candidate (1: the greedy order)
    regret_list_temp: float = 0.3  # regret-nd: temperature of the sampled completion lists
    mix_teacher: list = field(default_factory=list)  # run folders whose teacher data joins
    instance_offset: int = 0  # imitation instances: seeds TRAIN_SEED0 + offset + i


# ---------------------------------------------------------------------------------- teachers
def rule_name(objective: str) -> str:
    return "spt" if objective == "csum" else "lpt"


def teacher_plan(inst: Instance, objective: str, teacher: str, time_limit: float,
                 seed: int = 0) -> tuple[Plan, float]:
    """The teacher's plan and its objective value (the evaluator's); every teacher but those of
    :data:`POLICY_TEACHERS` (which need a policy: :func:`sample_teacher`,
    :func:`lookahead_teacher`)."""
    from matap.heuristics import rules

    if teacher == "rule":
        res = rules.solve_rule(inst, objective, rule_name(objective))
    elif teacher in ("rules", "rules+ls"):
        res = min((rules.solve_rule(inst, objective, r) for r in rules.RULES),
                  key=lambda r: r.value)
        if teacher == "rules+ls":
            from matap.heuristics.local_search import polish

            plan = polish(inst, res.plan, objective, time_limit=time_limit, seed=seed)
            return plan, evaluate(inst, plan).objective(objective)
    elif teacher == "ls":
        from matap.heuristics.local_search import solve

        res = solve(inst, objective, time_limit=time_limit, seed=seed)
    elif teacher == "best+ls":
        from matap import methods
        from matap.heuristics.local_search import polish

        best = min((methods.solve(m, inst, objective) for m in CONSTRUCTIVE
                    if m in methods.METHODS), key=lambda r: r.value)
        plan = polish(inst, best.plan, objective, time_limit=time_limit, seed=seed)
        return plan, evaluate(inst, plan).objective(objective)
    elif teacher == "best-nd":
        return teacher_plan_nd(inst, objective)[:2]
    elif teacher == "opt-nd":
        return teacher_plan_opt_nd(inst, objective)[:2]
    elif teacher == "regret-pilot":  # its plan (the entries also carry the search's values)
        from matap.heuristics import pilot

        res = pilot.solve(inst, objective)
    else:
        raise ValueError(f"unknown teacher {teacher!r} (known: {', '.join(TEACHERS)})")
    return res.plan, evaluate(inst, res.plan).objective(objective)


def teacher_plan_nd(inst: Instance, objective: str) -> tuple[Plan, float, str]:
    """The ``best-nd`` teacher: the best plan of the ``-nd`` readings, its value and the
    rule that built it (``fcfs``, ``spt`` or ``lpt``; the first of them on ties), so that a
    replay can take the tasks in the rule's own order (:func:`imitation_loss` ``follow``)."""
    from matap import methods

    res = [(methods.solve(m, inst, objective), m) for m in ND_READINGS]
    best, m = min(res, key=lambda r: r[0].value)
    return best.plan, evaluate(inst, best.plan).objective(objective), m.split("-")[0]


#: the column of each rule's priority position in :meth:`BatchedEnv.rank_features`
FOLLOW_COLUMN = {"fcfs": 1, "spt": 2, "lpt": 3}


def sample_teacher(model: PolicyNet, seeds: list[int], cfg: TrainConfig,
                   progress: bool = False, chunk: int = 16):
    """The ``sample-nd`` teacher's data: per instance the best of the ``opt-nd`` plan
    (:func:`teacher_plan_opt_nd`: ``best-nd``, or on small instances the best non-delay plan), the
    greedy non-delay plan of ``model`` and ``cfg.samples`` non-delay samples at
    ``cfg.temperature`` (seeded by the instance seed); a rule plan carries ``follow`` (its
    rule), a policy plan ``order`` (the tasks in the order its construction took them), so
    ``--follow`` replays either in its own order. Expert iteration offline, one round. Yields
    the entries chunk by chunk (the caller appends them to the run's cache as they come)."""
    from tqdm import tqdm

    model.eval()
    K = max(1, cfg.samples)
    for i in tqdm(range(0, len(seeds), chunk), desc="teacher", disable=not progress):
        ss = seeds[i : i + chunk]
        insts = [make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0] for s in ss]
        greedy = construct(model, insts, nondelay=True)
        samp = construct(model, insts, repeat=K, greedy=False, nondelay=True,
                         temperature=cfg.temperature, seed=cfg.seed * 1_000_003 + ss[0])
        gv = greedy.objective(cfg.objective).cpu().numpy()
        sv = samp.objective(cfg.objective).view(len(insts), K).cpu().numpy()
        gp, sp = greedy.plans(), samp.plans()
        for j, (s, inst) in enumerate(zip(ss, insts, strict=True)):
            plan, val, first = teacher_plan_opt_nd(inst, cfg.objective)
            d = {"seed": s, "fcfs": fcfs_value(inst, cfg.objective)}
            k = int(sv[j].argmin())
            cands = [(val, plan, first),
                     (float(gv[j]), gp[j], {"order": [t for t, _ in greedy.actions(j)]}),
                     (float(sv[j, k]), sp[j * K + k],
                      {"order": [t for t, _ in samp.actions(j * K + k)]})]
            _, plan, extra = min(cands, key=lambda c: c[0])
            d.update({"value": evaluate(inst, plan).objective(cfg.objective),
                      "sequences": [list(map(int, q)) for q in plan.sequences], **extra})
            yield d


def lookahead_teacher(model: PolicyNet, seeds: list[int], cfg: TrainConfig,
                      progress: bool = False):
    """The ``lookahead-nd`` teacher's data: per instance the better of the ``opt-nd`` plan and
    the lookahead improvement of ``model``'s greedy plan (:func:`matap.learned.lookahead.improve`
    with ``cfg.lookahead_width`` / ``cfg.lookahead_passes``). A lookahead plan carries its
    ``order`` and ``focus``: the steps where ``model``'s greedy choice in the plan's own state
    is not the plan's task (the decisions the lookahead changed). Yields one entry per
    instance."""
    from tqdm import tqdm

    from .lookahead import improve

    model.eval()
    for s in tqdm(seeds, desc="teacher", disable=not progress):
        inst = make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0]
        plan, val, extra = teacher_plan_opt_nd(inst, cfg.objective)
        d = {"seed": s, "fcfs": fcfs_value(inst, cfg.objective)}
        r = improve(model, inst, cfg.objective, passes=cfg.lookahead_passes,
                    width=cfg.lookahead_width)
        d["greedy"] = r.greedy_value
        if r.value < val - 1e-9:
            plan = r.env.plans()[0]
            extra = {"order": r.order, "focus": r.focus}
        d.update({"value": evaluate(inst, plan).objective(cfg.objective),
                  "sequences": [list(map(int, q)) for q in plan.sequences], **extra})
        yield d


def regret_teacher(model: PolicyNet, seeds: list[int], cfg: TrainConfig,
                   progress: bool = False):
    """The ``regret-nd`` teacher's data: per instance ``model``'s own greedy non-delay plan,
    its ``order`` and every one-task deviation from that order with the value of its
    completion (``pairs`` [step, task] and ``vals``: :func:`matap.learned.keep.one_task_deviations`,
    the order as its own completion rule), from which :func:`regret_matrix` gives the regret
    of every candidate at every step of the policy's own construction. The run then trains on
    those regrets (``imitation_loss`` ``regret``): approximate policy iteration, one round, on
    the states the policy itself visits. ``regret-rule`` (same entry format): the completions
    are by the rule's priority list (``by``, :func:`matap.learned.keep.one_task_deviations`) and
    the policy's own task at every step with two or more candidates is among the pairs too.
    ``regret-nd`` with ``cfg.regret_lists`` K > 1: each pair's value is the mean of K
    completions, by the greedy order and by the orders of K - 1 non-delay samples of the
    policy at ``cfg.regret_list_temp`` (keys 1 .. K - 1 of :func:`~.rollout.construct`, so
    an entry is a function of its seed), the pairs holding the own task at every branching
    step as with ``by``: an estimate of the candidate's value under the policy's completions
    with less of the noise of one list (model card, "Session 27"). Yields one entry per
    instance."""
    from tqdm import tqdm

    from .keep import one_task_deviations

    model.eval()
    for s in tqdm(seeds, desc="teacher", disable=not progress):
        inst = make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0]
        env = construct(model, [inst], nondelay=True)
        order = [t for t, _ in env.actions(0)]
        lists: list = [None]  # the completing lists (None: the order itself)
        if cfg.teacher == "regret-rule":  # the rule completes (pilot's values)
            from matap.heuristics.pilot import DEFAULT_RULE
            from matap.heuristics.rules import priority_order

            lists = [[int(t) for t in priority_order(inst, DEFAULT_RULE[cfg.objective])[0]]]
        elif cfg.regret_lists > 1:
            lists = completion_lists(model, inst, order, cfg.regret_lists, cfg.regret_list_temp)
        runs = [one_task_deviations(inst, order, cfg.objective, by=q) for q in lists]
        value, pairs, vals, _ = runs[0]  # the same value and pairs for every list
        if len(runs) > 1:
            vals = torch.stack([r[2] for r in runs]).mean(0)
        plan = env.plans()[0]
        yield {"seed": s, "fcfs": fcfs_value(inst, cfg.objective),
               "value": evaluate(inst, plan).objective(cfg.objective),
               "sequences": [list(map(int, q)) for q in plan.sequences], "order": order,
               "pairs": [[int(i), int(c)] for i, c in pairs],
               "vals": [float(x) for x in vals.tolist()], "order_value": value}


def completion_lists(model: PolicyNet, inst: Instance, order: list[int], k: int,
                     temperature: float) -> list[list[int]]:
    """``order`` (the policy's greedy order) and the construction orders of ``model``'s first
    ``k`` - 1 non-delay samples of ``inst`` at ``temperature`` (keys 1 .. k - 1 of
    :func:`~.rollout.construct`: a function of the instance and ``k``): the priority lists of
    ``regret-nd --regret-lists k`` and of ``bench/studies/regret_noise.py``."""
    if k <= 1:
        return [order]
    env = construct(model, [inst], nondelay=True, greedy=False, repeat=k - 1, key_offset=1,
                    temperature=temperature)
    return [order] + [[t for t, _ in env.actions(b)] for b in range(env.B)]


def pilot_regret_teacher(seeds: list[int], cfg: TrainConfig, progress: bool = False):
    """The ``regret-pilot`` teacher's data, in ``regret-nd``'s entry format: per instance the
    plan of the ``pilot`` search (:func:`matap.heuristics.pilot.rollout` from the rule's
    priority list, LPT for C_max and SPT for C_sum, every candidate completed), the ``order``
    it took the tasks in (its non-delay replay with ``join`` agents is that plan), and for
    every step with two or more candidates each candidate's completion value (``pairs``
    [step, task] and ``vals``, the taken task included with the value of the completion it
    kept), so that :func:`regret_matrix` gives the regret of every candidate at every state
    ``pilot`` visits. Deterministic: an entry depends on its seed alone. Yields one entry per
    instance."""
    from tqdm import tqdm

    from matap.heuristics.pilot import DEFAULT_RULE, rollout
    from matap.heuristics.rules import priority_order
    from matap.mdp import State

    for s in tqdm(seeds, desc="teacher", disable=not progress):
        inst = make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0]
        rec: dict = {}
        final, _ = rollout(State(inst, safe=True),
                           priority_order(inst, DEFAULT_RULE[cfg.objective])[0],
                           cfg.objective, record=rec)
        plan = final.plan()
        value = evaluate(inst, plan).objective(cfg.objective)
        yield {"seed": s, "fcfs": fcfs_value(inst, cfg.objective), "value": value,
               "sequences": [list(map(int, q)) for q in plan.sequences],
               "order": rec["order"], "pairs": rec["pairs"], "vals": rec["vals"],
               "order_value": value}


def teacher_plan_opt_nd(inst: Instance, objective: str) -> tuple[Plan, float, dict]:
    """The ``opt-nd`` teacher: the ``best-nd`` plan (with its rule to follow) or, on an
    instance of at most :data:`OPT_ND_MAX_TASKS` tasks, the best non-delay plan found by the
    search when it is better (with its construction order); the value is the evaluator's."""
    from matap.heuristics.nd_search import best_nondelay

    plan, val, follow = teacher_plan_nd(inst, objective)
    extra: dict = {"follow": follow}
    if inst.n_tasks <= OPT_ND_MAX_TASKS:
        r = best_nondelay(inst, objective, node_limit=OPT_ND_NODES)
        if r.value < val - 1e-9:
            plan, val, extra = r.plan, r.value, {"order": r.order, "complete": r.complete}
    return plan, val, extra


def fcfs_value(inst: Instance, objective: str) -> float:
    from matap.heuristics import rules

    return float(rules.solve_rule(inst, objective, "fcfs").value)


# ---------------------------------------------------------------------------------- targets
class PlanTargets:
    """The plans of a batch as tensors: ``agent_of`` (B, T, S) the plan's agent of t on s,
    ``seq`` (B, A, L+1) each agent's tasks (-1 padded) and a pointer per agent."""

    def __init__(self, env: BatchedEnv, plans: list[Plan]):
        B, T, A, S = env.B, env.T, env.A, env.S
        L = max((len(s) for p in plans for s in p.sequences), default=0)
        agent_of = np.full((B, T, S), -1, np.int64)
        seq = np.full((B, A, L + 1), -1, np.int64)
        for b, p in enumerate(plans):
            inst = env.instances[b // env.repeat]
            for a, s in enumerate(p.sequences):
                seq[b, a, : len(s)] = s
                agent_of[b, s, inst.agent_skill[a]] = a
        dev = env.device
        self.agent_of = torch.as_tensor(agent_of, device=dev)
        self.seq = torch.as_tensor(seq, device=dev)
        self.ptr = torch.zeros(B, A, dtype=torch.long, device=dev)
        self.env = env

    def consistent(self, valid: torch.Tensor) -> torch.Tensor:
        """(B, T) bool: valid tasks that are next in the plan for every agent they need."""
        env = self.env
        nxt = torch.gather(self.seq, 2, self.ptr[:, :, None]).squeeze(2)  # (B, A)
        ar = torch.arange(env.T, device=env.device)[None, :]
        ok = valid.clone()
        for s in range(env.S):
            pa = self.agent_of[:, :, s]
            n_of = torch.gather(nxt, 1, pa.clamp(min=0))
            ok &= ~env.req[:, :, s] | ((pa >= 0) & (n_of == ar))
        return ok

    def agents(self, t: torch.Tensor) -> torch.Tensor:
        """(B, S) the plan's agents for tasks t (-1 where not required)."""
        return self.agent_of[self.env.rows, t]

    def advance(self, t: torch.Tensor, live: torch.Tensor) -> None:
        ag = self.agents(t)
        for s in range(self.env.S):
            a = ag[:, s]
            m = live & (a >= 0)
            self.ptr[self.env.rows[m], a[m]] += 1


def teacher_order(inst: Instance, d: dict) -> list[int]:
    """The construction order in which ``--follow`` replays the teacher entry ``d`` (its
    ``order``, or the non-delay replay of its plan in its rule's order)."""
    if d.get("order") is not None:
        return [int(t) for t in d["order"]]
    env = BatchedEnv([inst], safe=True)
    tgt = PlanTargets(env, [Plan.from_lists(d["sequences"])])
    order = follow_order(env, [d.get("follow")])
    one = torch.ones(1, dtype=torch.bool)
    while not env.all_done:
        valid = env.valid_tasks()
        cons = first_in_order(env, tgt.consistent(valid) & nondelay_set(env, valid), order)
        if not bool(cons.any()):
            raise ValueError(f"seed {d['seed']}: the plan leaves the non-delay set")
        t = cons.to(torch.int8).argmax(1)
        env.step(t, tgt.agents(t))
        tgt.advance(t, one)
    return [t for t, _ in env.actions(0)]


def regret_matrix(n_tasks: int, order: list[int], value: float, pairs: list, vals) -> np.ndarray:
    """(len(order), n_tasks) regrets for :func:`imitation_loss` ``regret``: the completion
    value of every (step, task) pair of ``pairs`` (``vals``; the order's own task at a step has
    ``value``), minus the step's best, in points of percent of ``value``; inf elsewhere."""
    q = np.full((len(order), n_tasks), np.inf)
    q[np.arange(len(order)), np.asarray(order)] = value
    for (i, c), x in zip(pairs, vals, strict=True):
        q[int(i), int(c)] = float(x)
    return 100.0 * (q - q.min(1, keepdims=True)) / value


def keep_entry(inst: Instance, d: dict, objective: str) -> dict:
    """The cached keeping sets of teacher entry ``d`` (``keep.jsonl``): ``{"seed", "keep"}``,
    ``keep`` None where the entry has no order to follow (neither ``order`` nor ``follow``)
    or its order does not rebuild its value (then the row keeps the one-task targets)."""
    from .keep import keep_sets

    if d.get("order") is None and d.get("follow") is None:  # not replayed in an order
        return {"seed": d["seed"], "keep": None}
    try:
        ks, v = keep_sets(inst, teacher_order(inst, d), objective)
    except ValueError:
        return {"seed": d["seed"], "keep": None}
    if abs(v - float(d["value"])) > 1e-6 * max(1.0, abs(v)):
        return {"seed": d["seed"], "keep": None}
    return {"seed": d["seed"], "keep": ks}


def _pick(mask: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
    """A uniformly random True index per row (0 for rows without any)."""
    w = mask.float()
    w[w.sum(1) == 0, 0] = 1.0
    return torch.multinomial(w, 1, generator=gen).squeeze(1)


def follow_order(env: BatchedEnv, follow: list | None
                 ) -> tuple[torch.Tensor, torch.Tensor] | None:
    """(B, T) priority positions of each row (inf where the row follows nothing) and the (B,)
    rows that follow something; None when no row does (see :func:`imitation_loss`). An entry
    of ``follow`` is a rule name (its priority list) or the tasks in the order a construction
    took them (a policy sample of self-improvement), or None."""
    if follow is None or all(f is None for f in follow):
        return None
    tf = env.rank_features()[0] if any(isinstance(f, str) for f in follow) else None
    pos = torch.full((env.B, env.T), torch.inf, device=env.device)
    for b, f in enumerate(follow):
        if isinstance(f, str):
            pos[b] = tf[b, :, FOLLOW_COLUMN[f]]
        elif f is not None:
            order = torch.as_tensor(list(f), dtype=torch.long, device=env.device)
            pos[b, order] = torch.arange(len(order), dtype=pos.dtype, device=env.device)
    return pos, torch.tensor([f is not None for f in follow], device=env.device)


def first_in_order(env: BatchedEnv, cons: torch.Tensor,
                   order: tuple[torch.Tensor, torch.Tensor] | None) -> torch.Tensor:
    """``cons`` (B, T) with, on the rows of ``order`` (:func:`follow_order`), only the task of
    ``cons`` their rule ranks first."""
    if order is None:
        return cons
    pos, fixed = order
    k = pos.masked_fill(~cons, torch.inf).argmin(dim=1)
    one = torch.zeros_like(cons)
    one[env.rows, k] = True
    return torch.where(fixed[:, None], cons & one, cons)


def _check_follows(what: str, per_row: list, follow: list | None, order) -> None:
    """ValueError unless every row with an entry in ``per_row`` follows its order."""
    if order is None or any(x is not None and f is None
                            for x, f in zip(per_row, follow, strict=True)):
        raise ValueError(f"{what} must follow its order")


def imitation_loss(model: PolicyNet, instances: list[Instance], plans: list[Plan],
                   gen: torch.Generator, reencode: int, device: str = "cpu",
                   nondelay: bool = False, follow: list | None = None,
                   focus: list | None = None, focus_p: float = 0.0,
                   focus_weight: float = 1.0, row_weight: torch.Tensor | None = None,
                   temperature: float = 1.0, depth: torch.Tensor | None = None,
                   reduction: str = "mean", keep: list | None = None,
                   regret: list | None = None, regret_temp: float = 0.5,
                   regret_loss: str = "soft"
                   ) -> tuple[torch.Tensor, dict]:
    """Loss of one batch (module docstring); returns (loss, stats). ``nondelay``: the replay
    and the targets keep to the non-delay set and the task distribution is the one non-delay
    decoding samples from (:func:`matap.learned.rollout.nondelay_set`); rows whose plan leaves
    that set stop there. ``follow``: per plan, the rule (``fcfs``/``spt``/``lpt``) whose
    non-delay reading built it, or the tasks in the order its construction took them, or
    None. A row with an order is replayed in it (at each step, the consistent task that comes
    first), so that its state is the teacher's and the plan's agents are the ones chosen
    there. With several consistent tasks taken in another order, the ``join`` agent of a task
    can differ from the plan's (18 % of the agent targets on 40 tickets,
    ``bench/studies/policy_diagnostics.py``). None rows keep the set-valued targets.
    ``focus``: per plan, steps to train on (or None); with probability ``focus_p`` a row
    with focus steps is replayed to one of them (minus a random 0..``reencode``-1, so that the
    step falls among the decoded ones) instead of its random depth. ``focus_weight``: the
    weight of a decoded step that is one of its row's focus steps (the others weigh 1; the loss
    is the weighted mean), so that the few decisions a lookahead changed are not drowned by the
    many it kept. Stats: ``samples`` (decoded steps), ``task_acc`` (the network's argmax is a
    target) and ``focus_steps`` (decoded steps that are focus steps).

    ``row_weight`` (B,) (any sign; policy gradient): each row's decoded steps are multiplied by
    it, the mean still divides by the number of decoded steps (the unweighted count); None: 1.
    ``temperature``: the task and agent distributions are softmax(logits / temperature) (the
    ones :func:`matap.learned.rollout.construct` samples from at that temperature).

    ``depth`` (B,) long: replay each row to exactly that many steps (no random draw, no
    focus jump; a row with fewer tasks decodes nothing), so that windows at depths 0, k, 2k, ...
    cover a whole construction. ``reduction``: ``mean`` (the weighted mean over the decoded
    steps) or ``sum`` (their weighted sum: windows then add up to the whole sample's
    negative log-likelihood).

    ``keep``: per plan, the keeping set of every step of its construction order
    (:func:`matap.learned.keep.keep_sets`: the tasks after which that order still reaches the
    plan's value), or None. On a row with sets (which must follow its order, ``follow``), the
    task loss of a decoded step is -log of the probability of that step's set instead of the
    teacher's one task; the replay still takes the teacher's task.

    ``regret``: per plan, an (L, T) array of the regret (points of percent of the plan's
    value, >= 0; inf where a task is not a candidate) of taking each task at each step of
    its construction order (:func:`regret_matrix`), or None. On a row with regrets (which
    must follow its order), the task loss of a decoded step is the cross-entropy against
    softmax(-regret / ``regret_temp``) over the step's candidates (cost-sensitive: a
    candidate as good as the best is as much a target as the best, a much worse one is not);
    a step whose candidates all have the same regret weighs 0. ``regret_loss`` ``expected``:
    the task loss is instead the expected regret under the step's task distribution."""
    if regret_loss not in REGRET_LOSSES:
        raise ValueError(f"regret_loss must be one of {', '.join(REGRET_LOSSES)}, "
                         f"got {regret_loss!r}")
    if reduction not in ("mean", "sum"):
        raise ValueError(f"reduction must be mean or sum, got {reduction!r}")
    env = BatchedEnv(instances, safe=True, device=device)
    tgt = PlanTargets(env, plans)
    order = follow_order(env, follow)

    nt = env.n_tasks_i[env.inst_of]
    dv = env.device
    given_depth = depth is not None
    if given_depth:
        depth = torch.as_tensor(depth, dtype=torch.long, device=dv).clone()
        if depth.shape != (env.B,):
            raise ValueError(f"depth must have shape ({env.B},), got {tuple(depth.shape)}")
    else:
        # one depth fraction per batch (so that the compacted graphs have similar sizes),
        # jittered
        frac = (torch.rand((), generator=gen, device=dv)
                + 0.1 * torch.randn(env.B, generator=gen, device=dv)).clamp(0, 1)
        depth = (frac * nt.float()).long().clamp(max=nt - 1)
    fmat = None
    if focus is not None and any(focus):
        F = max(len(fs or []) for fs in focus)
        fmat = torch.full((env.B, F), -1, dtype=torch.long, device=dv)
        for b, fs in enumerate(focus):
            if fs:
                fmat[b, : len(fs)] = torch.as_tensor(fs, dtype=torch.long, device=dv)
    if focus is not None and focus_p > 0 and not given_depth:
        for b, fs in enumerate(focus):
            if fs and float(torch.rand((), generator=gen, device=dv)) < focus_p:
                k = int(torch.randint(len(fs), (), generator=gen, device=dv))
                back = int(torch.randint(max(reencode, 1), (), generator=gen, device=dv))
                depth[b] = max(0, int(fs[k]) - back)
    kmat = None
    if keep is not None and any(k is not None for k in keep):
        _check_follows("keep: a row with keeping sets", keep, follow, order)
        L = max(len(k) for k in keep if k is not None)
        km = np.zeros((env.B, L, env.T), bool)
        for b, k in enumerate(keep):
            for i, ts in enumerate(k or []):
                km[b, i, ts] = True
        kmat = torch.as_tensor(km, device=dv)
        has_keep = torch.tensor([k is not None for k in keep], device=dv)
    rmat = None
    if regret is not None and any(r is not None for r in regret):
        _check_follows("regret: a row with regrets", regret, follow, order)
        L = max(len(r) for r in regret if r is not None)
        rm = np.full((env.B, L, env.T), np.inf)
        for b, r in enumerate(regret):
            if r is not None:
                rm[b, : len(r), : np.shape(r)[1]] = r
        rmat = torch.as_tensor(rm, dtype=torch.float32, device=dv)
        has_r = torch.tensor([r is not None for r in regret], device=dv)
    with torch.no_grad():
        while True:
            act = ((nt - env.n_remaining) < depth) & ~env.done
            if not bool(act.any()):
                break
            valid = env.valid_tasks()
            cons = tgt.consistent(valid)
            if nondelay:
                cons &= nondelay_set(env, valid)
            cons = first_in_order(env, cons, order)
            t = _pick(cons, gen)
            live = act & cons.any(1)
            if not bool(live.any()):
                break
            env.step(t, tgt.agents(t), active=live)
            tgt.advance(t, live)
    tt = tt_features(env)
    obs = observe(env, version=model.cfg.features)
    ht, ha = model.encode(obs, tt, env.inst_of, gen)
    total = torch.zeros((), device=env.device)
    n = 0
    hits = 0
    wsum = 0.0
    f_n = 0
    for j in range(reencode):
        if j:
            obs = observe(env, version=model.cfg.features)
        live = ~env.done
        if not bool(live.any()):
            break
        cons = tgt.consistent(obs.valid) & live[:, None]
        tl = model.task_logits(ht, obs)
        if nondelay:
            nd = nondelay_set(env, obs.valid, obs.est)
            cons &= nd
            tl = tl.masked_fill(~nd, MASKED)
        cons = first_in_order(env, cons, order)
        live = live & cons.any(1)
        tset = cons
        if kmat is not None:
            at = (nt - env.n_remaining).clamp(max=kmat.shape[1] - 1)
            tset = torch.where(has_keep[:, None], (kmat[env.rows, at] & obs.valid) | cons,
                               cons)
        logp = torch.log_softmax(tl / temperature if temperature != 1.0 else tl, dim=1)
        lt = -torch.logsumexp(logp.masked_fill(~tset, -1e9), dim=1)
        w = live.float()
        if rmat is not None:
            at = (nt - env.n_remaining).clamp(max=rmat.shape[1] - 1)
            r = rmat[env.rows, at]
            ok = torch.isfinite(r) & obs.valid & has_r[:, None]
            rz = r.masked_fill(~ok, 0.0)
            spread = (rz.masked_fill(~ok, -torch.inf).amax(1)
                      - rz.masked_fill(~ok, torch.inf).amin(1))
            okr = ok.clone()
            okr[~ok.any(1), 0] = True  # rows without candidates: a dummy, weighed 0 below
            soft = torch.softmax((-rz / regret_temp).masked_fill(~okr, -torch.inf), dim=1)
            if regret_loss == "expected":  # the policy's expected regret at the step
                lsoft = (logp.exp() * rz.masked_fill(~okr, 0.0)).sum(1)
            else:
                lsoft = -(soft * logp.masked_fill(~okr, 0.0)).sum(1)
            lt = torch.where(has_r, lsoft, lt)
            w = w * torch.where(has_r, (ok.any(1) & (spread > 1e-9)).float(),
                                torch.ones_like(w))
            tset = torch.where(has_r[:, None], ok & (rz <= 1e-9), tset)
        hits += int((tset[env.rows, tl.argmax(1)] & live).sum())
        if fmat is not None:
            at_focus = (fmat == (nt - env.n_remaining)[:, None]).any(1) & live
            f_n += int(at_focus.sum())
            w = w + (focus_weight - 1.0) * at_focus.float()
        t = _pick(cons, gen)
        cm = env.agent_choice_mask(t)
        ta = tgt.agents(t)
        use = (ta >= 0) & cm.any(2)
        if model.cfg.agents == "join":  # the agents come from the rule: no agent loss
            la = torch.zeros((), device=env.device)
        else:
            al = model.agent_logits(ha, ht, obs, t)
            lp = agent_log_probs(al / temperature if temperature != 1.0 else al, cm)  # (B,S,A)
            la = -(torch.gather(lp, 2, ta.clamp(min=0)[:, :, None]).squeeze(2) * use).sum(1)
        rw = w if row_weight is None else w * row_weight
        total = total + ((lt + la) * rw).sum()
        wsum += float(w.sum())
        n += int(live.sum())
        with torch.no_grad():
            env.step(t, torch.where(use, ta, -1), active=live)
            tgt.advance(t, live)
    loss = total / wsum if wsum > 0 and reduction == "mean" else total
    return loss, {"samples": n, "task_acc": hits / max(n, 1), "focus_steps": f_n}


def pg_advantage(values: torch.Tensor) -> torch.Tensor:
    """(N, K) objective values (lower is better) of K samples of N instances -> (N, K)
    advantages (mean - value) / (std + 0.001 mean) per instance: positive for a sample better
    than its instance's mean; a scale-free weight (an instance whose samples all tie gets 0)."""
    m = values.mean(1, keepdim=True)
    return (m - values) / (values.std(1, keepdim=True) + 1e-3 * m)


# ---------------------------------------------------------------------------------- helpers
def make_instances(seeds, tickets, agents, profile: str = "paper") -> list[Instance]:
    """Data-center instances of the given seeds and generator ``profile``; ``tickets`` /
    ``agents`` a value or a list (curriculum: seed ``s`` gets shape ``s mod len`` of their
    product, :func:`shape_of`)."""
    from matap.datacenter import profile as profile_params

    params = profile_params(profile)
    return [generate(t, agents=dict(a), seed=int(s), params=params)
            for s in seeds for t, a in [shape_of(tickets, agents, int(s))]]


#: the largest ``--instance-offset`` + ``--instances``: imitation seeds stay below 2,000,000
#: (self-improvement's)
MAX_TRAIN_SEEDS = 1_000_000


def train_seeds(instances: int, offset: int = 0) -> list[int]:
    """The seeds of a run's imitation instances: ``TRAIN_SEED0 + offset + i``."""
    return [TRAIN_SEED0 + offset + i for i in range(instances)]


#: what a run whose teacher data another run mixes in must share with it
MIX_KEYS = ("objective", "teacher", "nondelay", "follow")


def mixed_entries(cfg: TrainConfig, log=lambda m: None) -> list[dict]:
    """The teacher entries of the run folders ``cfg.mix_teacher`` (``--mix-teacher``), each
    carrying its instance (``inst``, from that run's own curriculum and profile) and the
    folder's index (``mix``); a folder's entries are those of its own ``--instances`` seeds.
    Raises :class:`MatapInputError` for a folder without a finished teacher cache or one whose
    run differs from this one in :data:`MIX_KEYS`."""
    from matap.errors import MatapInputError

    if cfg.mix_teacher and (cfg.keep_sets or cfg.improve_passes):
        raise MatapInputError("--mix-teacher: takes neither --keep-sets nor --improve-passes")
    out: list[dict] = []
    for k, run in enumerate(cfg.mix_teacher):
        d = Path(run)
        try:
            other = json.loads((d / "config.json").read_text())
        except (OSError, ValueError) as e:
            raise MatapInputError(f"--mix-teacher: {run!r} has no readable config.json "
                                  f"({e.__class__.__name__})") from None
        for key in MIX_KEYS:
            if other.get(key) != getattr(cfg, key):
                raise MatapInputError(f"--mix-teacher: {run!r} was a run with {key} "
                                      f"{other.get(key)!r}, this one has {getattr(cfg, key)!r}")
        done = _by_seed(d / "teacher.jsonl")
        seeds = train_seeds(int(other["instances"]), int(other.get("instance_offset", 0)))
        missing = [s for s in seeds if s not in done]
        if missing:
            raise MatapInputError(f"--mix-teacher: {run!r} lacks the teacher entries of "
                                  f"{len(missing)} of its {len(seeds)} seeds (finish that run "
                                  f"first)")
        insts = make_instances(seeds, other["tickets"], other["agents"],
                               other.get("profile", "paper"))
        out += [dict(done[s], inst=inst, mix=k) for s, inst in zip(seeds, insts, strict=True)]
        log(f"mixed in {len(seeds)} teacher entries of {run}")
    return out


def shapes(tickets, agents) -> list[tuple[int, dict]]:
    """Every (tickets, agents) of a curriculum, the first one first."""
    ts = list(tickets) if isinstance(tickets, (list, tuple)) else [tickets]
    ags = list(agents) if isinstance(agents, (list, tuple)) else [agents]
    return [(int(t), dict(a)) for t in ts for a in ags]


def shape_of(tickets, agents, seed: int) -> tuple[int, dict]:
    """The (tickets, agents) of the instance with ``seed`` in a curriculum."""
    sh = shapes(tickets, agents)
    return sh[seed % len(sh)]


def evaluate_policy(model: PolicyNet, instances: list[Instance], objective: str,
                    fcfs: np.ndarray, batch: int = 32, nondelay: bool = False) -> float:
    """Mean change (%) of the greedy policy's objective against FCFS."""
    model.eval()
    vals = []
    for i in range(0, len(instances), batch):
        env = construct(model, instances[i : i + batch], greedy=True, nondelay=nondelay)
        vals.append(env.objective(objective).cpu().numpy())
    model.train()
    v = np.concatenate(vals)
    return float(100 * np.mean(v / fcfs - 1))


def _set_seeds(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def save_checkpoint(path: Path, model: PolicyNet, cfg: TrainConfig, state: dict,
                    opt=None, sched=None, command: list[str] | None = None) -> None:
    """Write a checkpoint atomically (config, weights, optimiser, counters, command)."""
    ck = {
        "format": "matap-policy/1",
        "model_config": model.cfg.to_dict(),
        "train_config": asdict(cfg),
        "objective": cfg.objective,
        "feature_layout": feature_layout(model.cfg.n_skills, model.cfg.features),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "state": state,
        "command": command if command is not None else list(sys.argv),
    }
    if opt is not None:
        ck["optimizer"] = opt.state_dict()
    if sched is not None:
        ck["scheduler"] = sched.state_dict()
    ck["rng"] = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
                 "python": random.getstate()}
    tmp = path.with_suffix(".tmp")
    torch.save(ck, tmp)
    tmp.replace(path)


def checkpoint_layout(ck: dict) -> str:
    """The feature layout a checkpoint was trained on: its ``feature_layout`` entry, or for a
    checkpoint written before that entry existed, the layout its input layers' widths imply
    (version 1, the only layout of that time, when they match it)."""
    if ck.get("feature_layout"):
        return str(ck["feature_layout"])
    S = int(ck["model_config"].get("n_skills", 4))
    sd = ck["state_dict"]
    widths = {"agent": sd["agent_in.weight"].shape[1], "task": sd["task_in.weight"].shape[1],
              "at": sd["at_in.0.weight"].shape[1], "tt": sd["tt_in.0.weight"].shape[1]}
    if widths == n_features(S):
        return feature_layout(S)
    return "unknown (legacy) " + " ".join(f"{k}={v}" for k, v in widths.items())


def load_model(path: str | Path, device: str = "cpu",
               name: str = "checkpoint") -> tuple[PolicyNet, dict]:
    """The network of a checkpoint (eval mode) and the checkpoint dict.

    Raises
    ------
    matap.errors.MatapInputError
        The file cannot be read as a policy checkpoint, or the checkpoint was trained on
        another feature layout than this version's; the one-line message starts with
        ``name`` (the flag or role of the file, e.g. ``--init``).
    """
    from matap.errors import MatapInputError

    def unreadable(e: Exception) -> MatapInputError:
        msg = " ".join(str(e).split())[:200]
        return MatapInputError(f"{name}: not a policy checkpoint {str(path)!r} "
                               f"({type(e).__name__}: {msg})")

    try:
        ck = torch.load(path, map_location=device, weights_only=False)
        S = int(ck["model_config"].get("n_skills", 4))
        version = ck["model_config"].get("features", 1)
        layout = checkpoint_layout(ck)
    except Exception as e:  # noqa: BLE001 - any unreadable file is the caller's input
        raise unreadable(e) from None
    if version not in FEATURE_VERSIONS or layout != feature_layout(S, version):
        known = ", ".join(repr(feature_layout(S, v)) for v in FEATURE_VERSIONS)
        raise MatapInputError(f"{name}: {str(path)!r} was trained on feature layout "
                              f"{layout!r}, this version uses {known}")
    try:
        model = PolicyNet(ModelConfig(**ck["model_config"])).to(device)
        model.load_state_dict(ck["state_dict"])
    except Exception as e:  # noqa: BLE001
        raise unreadable(e) from None
    model.eval()
    return model, ck


def widen_features(model: PolicyNet, version: int) -> PolicyNet:
    """A copy of ``model`` for feature layout ``version`` (>= its own; ``model`` itself when
    it already has that layout) that computes exactly the same outputs: the input weights of
    the new features are 0, so they start unused and fine-tuning (``matap train --init ...
    --features 2``) learns how to use them."""
    old = model.cfg
    if version == old.features:
        return model
    if version < old.features:
        raise ValueError(f"cannot narrow features {old.features} -> {version}")
    cfg = ModelConfig(**{**old.to_dict(), "features": version})
    new = PolicyNet(cfg).to(next(model.parameters()).device)
    sd = {k: v.clone() for k, v in model.state_dict().items()}
    n0, n1 = n_features(old.n_skills, old.features), n_features(old.n_skills, version)
    dt, da = n1["task"] - n0["task"], n1["agent"] - n0["agent"]
    D = old.dim

    def insert_cols(w: torch.Tensor, at: int, k: int) -> torch.Tensor:
        z = w.new_zeros(w.shape[0], k)
        return torch.cat([w[:, :at], z, w[:, at:]], dim=1)

    sd["task_in.weight"] = insert_cols(sd["task_in.weight"], n0["task"], dt)
    sd["agent_in.weight"] = insert_cols(sd["agent_in.weight"], n0["agent"], da)
    # task head input: [task embedding (D), task features]; agent head input: [agent
    # embedding (D), chosen task embedding (D), agent features, agent-task features]
    sd["task_head.0.weight"] = insert_cols(sd["task_head.0.weight"], D + n0["task"], dt)
    dat = n1["at"] - n0["at"]
    sd["at_in.0.weight"] = insert_cols(sd["at_in.0.weight"], n0["at"], dat)
    w = insert_cols(sd["agent_head.0.weight"], 2 * D + n0["agent"], da)
    sd["agent_head.0.weight"] = insert_cols(w, 2 * D + n1["agent"] + n0["at"], dat)
    new.load_state_dict(sd)
    new.train(model.training)
    return new


def deepen(model: PolicyNet, layers: int, seed: int = 0) -> PolicyNet:
    """A copy of ``model`` with ``layers`` (>= its own) backbone layers that computes exactly
    the same outputs: the new layers come after the old ones, their weights drawn with
    ``seed`` and both ReZero gates 0, so each starts as the identity and fine-tuning
    (``matap train --init FILE --layers N``) opens it. ``model`` itself when it already has
    that many layers."""
    old = model.cfg
    if layers == old.layers:
        return model
    if layers < old.layers:
        raise ValueError(f"cannot remove layers {old.layers} -> {layers}")
    cfg = ModelConfig(**{**old.to_dict(), "layers": layers})
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        new = PolicyNet(cfg).to(next(model.parameters()).device)
    sd = new.state_dict()
    sd.update({k: v.clone() for k, v in model.state_dict().items()})
    for i in range(old.layers, layers):
        sd[f"layers.{i}.alpha1"].zero_()
        sd[f"layers.{i}.alpha2"].zero_()
    new.load_state_dict(sd)
    new.train(model.training)
    return new


def teacher_entries(model: PolicyNet | None, seeds: list[int], cfg: TrainConfig,
                    progress: bool = False):
    """The entries of ``cfg.teacher`` for ``seeds``, one per seed (``model``: the ``--init``
    policy of :data:`POLICY_TEACHERS`, unused by the others). A sample-nd entry depends on the
    first seed of its chunk of 16 (its sampling seed), every other entry on its seed alone."""
    from tqdm import tqdm

    if cfg.teacher == "sample-nd":
        yield from sample_teacher(model, seeds, cfg, progress)
        return
    if cfg.teacher == "lookahead-nd":
        yield from lookahead_teacher(model, seeds, cfg, progress)
        return
    if cfg.teacher in ("regret-nd", "regret-rule"):
        yield from regret_teacher(model, seeds, cfg, progress)
        return
    if cfg.teacher == "regret-pilot":
        yield from pilot_regret_teacher(seeds, cfg, progress)
        return
    for s in tqdm(seeds, desc="teacher", disable=not progress):
        inst = make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0]
        extra: dict = {}
        if cfg.teacher == "best-nd":
            plan, val, follow = teacher_plan_nd(inst, cfg.objective)
            extra = {"follow": follow}
        elif cfg.teacher == "opt-nd":
            plan, val, extra = teacher_plan_opt_nd(inst, cfg.objective)
        else:
            plan, val = teacher_plan(inst, cfg.objective, cfg.teacher, cfg.teacher_time, s)
        yield {"seed": s, "value": val, "fcfs": fcfs_value(inst, cfg.objective),
               "sequences": [list(map(int, q)) for q in plan.sequences], **extra}


def improve_entry(inst: Instance, d: dict, objective: str, passes: int,
                  model: PolicyNet | None = None) -> dict:
    """Teacher entry ``d`` with its non-delay order (:func:`teacher_order`) improved by
    :func:`matap.learned.keep.improve_order` (at most ``passes`` steepest-descent passes over
    one-task deviations): where that beats ``d["value"]``, the entry gets the new plan, its
    ``value`` (the evaluator's), its ``order``, ``teacher_value`` (the old value) and, with
    ``model``, ``focus`` (:func:`matap.learned.lookahead.deviations`: where ``model``'s greedy
    choice leaves the new order; without one the old ``focus`` is dropped), and loses
    ``follow``/``complete``. Every entry returned carries ``improved`` (the passes that
    improved, 0 where it is unchanged: no order to follow, an order that leaves the non-delay
    set, or no better deviation) and ``improve_passes`` (``passes``). Deterministic."""
    from .keep import improve_order, order_plan

    same = {**d, "improved": 0, "improve_passes": passes}
    if passes <= 0 or (d.get("order") is None and d.get("follow") is None):
        return same
    try:
        order = teacher_order(inst, d)
    except ValueError:
        return same
    new, value, k = improve_order(inst, order, objective, passes=passes)
    if k == 0 or value >= float(d["value"]) - 1e-9:
        return same
    plan = order_plan(inst, new)
    e = {key: v for key, v in d.items() if key not in ("follow", "complete", "focus")}
    e.update({"value": evaluate(inst, plan).objective(objective), "teacher_value": d["value"],
              "sequences": [list(map(int, q)) for q in plan.sequences], "order": new,
              "improved": k, "improve_passes": passes})
    if model is not None:
        from .lookahead import deviations

        e["focus"] = deviations(model, inst, new)
    return e


_TEACHER_MODELS: dict[tuple, PolicyNet] = {}


def _teacher_model(cfg: TrainConfig) -> PolicyNet:
    """The ``--init`` checkpoint as it ships (loaded once per process and file version)."""
    st = Path(cfg.init).stat()
    key = (str(Path(cfg.init).resolve()), st.st_mtime_ns, st.st_size, cfg.device)
    if key not in _TEACHER_MODELS:
        _TEACHER_MODELS[key] = load_model(cfg.init, cfg.device)[0]
    return _TEACHER_MODELS[key]


def _teacher_job(cfg: TrainConfig, seeds: list[int]) -> list[dict]:
    model = _teacher_model(cfg) if cfg.teacher in POLICY_TEACHERS else None
    return list(teacher_entries(model, seeds, cfg))


def _improve_job(cfg: TrainConfig, d: dict) -> list[dict]:
    inst = make_instances([d["seed"]], cfg.tickets, cfg.agents, cfg.profile)[0]
    model = _teacher_model(cfg) if cfg.init else None
    return [improve_entry(inst, d, cfg.objective, cfg.improve_passes, model)]


def _pool_job(job, cfg: dict, item) -> list[dict]:
    """One job in a pool worker: one thread, on the CPU."""
    torch.set_num_threads(1)
    return job(TrainConfig(**{**cfg, "device": "cpu"}), item)


def _entry_jobs(job, cfg: TrainConfig, items: list, desc: str, progress: bool):
    """The entries of ``job(cfg, item)`` (:func:`_teacher_job`, :func:`_improve_job`) for every
    item, in this process (``cfg.teacher_workers`` 1) or in that many worker processes
    (:func:`matap.pool.pool_map`, entries in completion order; one thread each, on the CPU).
    Each entry depends on its item alone, so any number of workers gives the same entries."""
    from tqdm import tqdm

    if not items:
        return
    bar = tqdm(total=len(items), desc=desc, disable=not progress)
    if cfg.teacher_workers <= 1:
        results = (job(cfg, x) for x in items)
    else:
        from matap.pool import pool_map

        c = asdict(cfg)
        results = pool_map(_pool_job, [(job, c, x) for x in items], cfg.teacher_workers)
    for res in results:
        bar.update(1)
        yield from res
    bar.close()


# ---------------------------------------------------------------------------------- driver
def _by_seed(path: Path) -> dict[int, dict]:
    """The entries of a run folder's JSON-lines cache (``teacher.jsonl``, ``improved.jsonl``,
    ``keep.jsonl``) by seed (the last one of a seed wins); {} when there is none. A torn last
    line (a run killed while writing it) is dropped and cut off the file, so that entry is
    computed again; a bad line before it is an error (one line, the file and line named)."""
    out: dict[int, dict] = {}
    if not path.exists():
        return out
    text = path.read_text()
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines) - 1 and not text.endswith("\n"):  # torn by a kill
                path.write_text(text[: len(text) - len(line)])
                break
            from matap.errors import MatapInputError

            raise MatapInputError(f"{path}: line {i + 1} is not JSON (a damaged cache: "
                                  f"delete the file to recompute it)") from None
        out[d["seed"]] = d
    return out


#: what a new run replaces in its folder (the teacher caches are reused, not replaced)
RUN_FILES = ("last.pt", "best.pt", "log.csv")


def keep_previous_run(out: Path) -> Path | None:
    """Move the checkpoints and log of an earlier run in ``out`` (:data:`RUN_FILES`) into
    ``out/replaced/N`` (the first free N) before a new run, which is not resumed, would write
    over them; returns that folder, or None when there was nothing to keep. Nothing a run wrote
    is lost by running again without ``--resume``."""
    present = [out / f for f in RUN_FILES if (out / f).exists()]
    if not present:
        return None
    k = 1
    while (out / "replaced" / str(k)).exists():
        k += 1
    dest = out / "replaced" / str(k)
    dest.mkdir(parents=True)
    for f in present:
        f.replace(dest / f.name)
    return dest


def train(cfg: TrainConfig, out: str | Path, *, resume: bool = False, progress: bool = True,
          log=print, command: list[str] | None = None) -> Path:
    """Run (or resume) a training; returns the path of the final checkpoint ``last.pt``."""
    from tqdm import tqdm

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    _set_seeds(cfg.seed)
    dev = cfg.device
    ckpt = out / "last.pt"
    if not resume:
        kept = keep_previous_run(out)
        if kept is not None:
            log(f"starting over: the previous run's checkpoints and log are kept in {kept} "
                "(--resume continues a run instead)")
    mcfg = make_config(cfg.model, n_skills=4, **cfg.model_overrides)
    model = PolicyNet(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.decay_every, gamma=cfg.lr_decay)
    state = {"step": 0, "round": 0, "best_val": None, "time_s": 0.0, "teacher_s": 0.0}
    if resume and ckpt.exists():
        ck = torch.load(ckpt, map_location=dev, weights_only=False)
        model.load_state_dict(ck["state_dict"])
        if "optimizer" in ck:
            opt.load_state_dict(ck["optimizer"])
        if "scheduler" in ck:
            sched.load_state_dict(ck["scheduler"])
        state = ck["state"]
        torch.set_rng_state(ck["rng"]["torch"])
        np.random.set_state(ck["rng"]["numpy"])
        random.setstate(ck["rng"]["python"])
        log(f"resumed from {ckpt} at step {state['step']}, round {state['round']}")
    elif cfg.init:
        init_model, init_ck = load_model(cfg.init, dev, name="--init")
        if init_ck.get("objective") not in (None, cfg.objective):
            from matap.errors import MatapInputError

            raise MatapInputError(f"--init: {cfg.init!r} was trained for objective "
                                  f"{init_ck['objective']}, this run is {cfg.objective}")
        a, b = init_model.cfg.to_dict(), mcfg.to_dict()
        if {**a, "features": b["features"], "agents": b["agents"], "layers": b["layers"]} != b \
                or a["features"] > b["features"] or a["layers"] > b["layers"]:
            from matap.errors import MatapInputError

            raise MatapInputError(f"init: {cfg.init!r} has model configuration "
                                  f"{init_model.cfg.to_dict()}, this run {mcfg.to_dict()}")
        grown = deepen(widen_features(init_model, mcfg.features), mcfg.layers, cfg.seed)
        model.load_state_dict(grown.state_dict())
        log(f"initialised from {cfg.init}"
            + (f" (features {a['features']} -> {b['features']}, the new inputs' weights 0)"
               if a["features"] != b["features"] else "")
            + (f" (layers {a['layers']} -> {b['layers']}, the new layers' gates 0)"
               if a["layers"] != b["layers"] else ""))
    if cfg.teacher in POLICY_TEACHERS and not cfg.init:
        from matap.errors import MatapInputError

        raise MatapInputError(f"--teacher {cfg.teacher}: needs --init (the policy it starts "
                              f"from)")
    gen = torch.Generator(device=dev).manual_seed(cfg.seed * 7919 + state["step"])
    (out / "config.json").write_text(json.dumps(asdict(cfg), indent=1))

    # ---- teacher data (cached in the run folder, so a resumed run does not recompute it)
    data_path = out / "teacher.jsonl"
    done = _by_seed(data_path)
    seeds = train_seeds(cfg.instances, cfg.instance_offset)
    todo = [s for s in seeds if s not in done]
    if todo:
        t0 = time.perf_counter()
        chunk = 16 if cfg.teacher == "sample-nd" else 1  # sample-nd draws per chunk of 16
        with data_path.open("a") as f:
            for d in _entry_jobs(_teacher_job, cfg, [todo[i : i + chunk] for i in
                                                       range(0, len(todo), chunk)],
                                 "teacher", progress):
                done[d["seed"]] = d
                f.write(json.dumps(d) + "\n")
                f.flush()
        state["teacher_s"] = state.get("teacher_s", 0.0) + time.perf_counter() - t0
    data = [done[s] for s in seeds]
    if data:
        tchg = 100 * np.mean([d["value"] / d["fcfs"] - 1 for d in data])
        log(f"teacher {cfg.teacher}: mean change vs FCFS {tchg:.2f}% on {len(data)} instances")
    if cfg.improve_passes > 0 and data:  # cached like the teacher data, in improved.jsonl
        imp_path = out / "improved.jsonl"  # an entry of another --improve-passes is redone
        imp = {s: e for s, e in _by_seed(imp_path).items()
               if e.get("improve_passes") == cfg.improve_passes}
        t0 = time.perf_counter()
        with imp_path.open("a") as f:
            for d in _entry_jobs(_improve_job, cfg, [d for d in data if d["seed"] not in imp],
                                 "improve", progress):
                imp[d["seed"]] = d
                f.write(json.dumps(d) + "\n")
                f.flush()
        state["teacher_s"] = state.get("teacher_s", 0.0) + time.perf_counter() - t0
        data = [imp[d["seed"]] for d in data]
        ichg = 100 * np.mean([d["value"] / d["fcfs"] - 1 for d in data])
        log(f"improved: {sum(d['improved'] > 0 for d in data)} of {len(data)} entries; mean "
            f"change vs FCFS {ichg:.2f}%")
    data = data + mixed_entries(cfg, log)
    inst_cache: dict[int, Instance] = {}

    def inst_of(seed: int) -> Instance:
        if seed not in inst_cache:
            inst_cache[seed] = make_instances([seed], cfg.tickets, cfg.agents, cfg.profile)[0]
        return inst_cache[seed]

    keep_of: dict[int, list | None] = {}
    if cfg.keep_sets:  # cached like the teacher data
        keep_path = out / "keep.jsonl"
        keep_of = {s: e["keep"] for s, e in _by_seed(keep_path).items()}
        with keep_path.open("a") as f:
            for d in tqdm([d for d in data if d["seed"] not in keep_of], desc="keep sets",
                          disable=not progress):
                e = keep_entry(inst_of(d["seed"]), d, cfg.objective)
                keep_of[e["seed"]] = e["keep"]
                f.write(json.dumps(e) + "\n")
                f.flush()
        if data:
            ks = [k for k in (keep_of[d["seed"]] for d in data) if k is not None]
            steps = sum(len(k) for k in ks)
            log(f"keep sets: {len(ks)} of {len(data)} entries; {steps} steps, mean set size "
                f"{sum(len(x) for k in ks for x in k) / max(steps, 1):.2f}")

    t0_, a0_ = shapes(cfg.tickets, cfg.agents)[0]
    val_insts = make_instances([VAL_SEED0 + i for i in range(cfg.val)], t0_, a0_, cfg.profile)
    val_fcfs = np.array([fcfs_value(i, cfg.objective) for i in val_insts])
    log_path = out / "log.csv"
    if resume and log_path.exists():  # drop the rows of work lost after the last checkpoint
        with log_path.open() as f:
            rows = list(csv.reader(f))
        kept = rows[:1] + [r for r in rows[1:] if r and int(r[0]) <= state["step"]]
        with log_path.open("w", newline="") as f:
            csv.writer(f).writerows(kept)
    new_log = not log_path.exists()
    logf = log_path.open("a", newline="")
    wr = csv.writer(logf)
    if new_log:
        wr.writerow(["step", "phase", "loss", "task_acc", "lr", "val_change_pct", "time_s"])
    t_start = time.perf_counter() - state["time_s"]
    n_steps = int(math.ceil(cfg.epochs * len(data) / cfg.batch))

    def validate_and_save(phase: str, loss: float, acc: float, force_val: bool = False) -> None:
        state["time_s"] = time.perf_counter() - t_start
        val = None
        due = (state["step"] % cfg.val_every == 0 if phase == "imitation"
               else state.get("pg_step", 0) % cfg.val_every == 0 if phase == "pg"
               else state["round"] % cfg.val_every_rounds == 0)
        if cfg.val and (force_val or due):
            val = evaluate_policy(model, val_insts, cfg.objective, val_fcfs,
                                  nondelay=cfg.nondelay)
            if state["best_val"] is None or val < state["best_val"]:
                state["best_val"] = val
                save_checkpoint(out / "best.pt", model, cfg, dict(state, val=val), None, None,
                                command)
        wr.writerow([state["step"], phase, f"{loss:.5f}", f"{acc:.4f}",
                     f"{sched.get_last_lr()[0]:.3g}", "" if val is None else f"{val:.3f}",
                     f"{state['time_s']:.1f}"])
        logf.flush()
        if val is not None or phase == "self" or state["step"] % cfg.ckpt_every == 0:
            save_checkpoint(ckpt, model, cfg, state, opt, sched, command)

    regret_of: dict[tuple[int, int], np.ndarray] = {}

    def step_on(batch_d: list[dict], phase: str) -> tuple[float, float]:
        insts = [inst_of(d["seed"]) if "inst" not in d else d["inst"] for d in batch_d]
        plans = [Plan.from_lists(d["sequences"]) for d in batch_d]
        follow = [d.get("follow", d.get("order")) if cfg.follow else None for d in batch_d]
        focus = ([d.get("focus") for d in batch_d]
                 if cfg.focus > 0 or cfg.focus_weight != 1 else None)
        keep = [keep_of.get(d["seed"]) for d in batch_d] if cfg.keep_sets else None
        regret = None
        if cfg.teacher in REGRET_TEACHERS:  # each entry's matrix built once per run
            for inst, d in zip(insts, batch_d, strict=True):
                key = (d.get("mix", -1), d["seed"])
                if key not in regret_of:
                    regret_of[key] = regret_matrix(inst.n_tasks, d["order"], d["order_value"],
                                                   d["pairs"], d["vals"])
            regret = [regret_of[(d.get("mix", -1), d["seed"])] for d in batch_d]
        loss, st = imitation_loss(model, insts, plans, gen, mcfg.reencode, dev,
                                  nondelay=cfg.nondelay, follow=follow, focus=focus,
                                  focus_p=cfg.focus, focus_weight=cfg.focus_weight, keep=keep,
                                  regret=regret, regret_temp=cfg.regret_temp,
                                  regret_loss=cfg.regret_loss)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        sched.step()
        state["step"] += 1
        return float(loss.detach()), st["task_acc"]

    # ---- phase 1: imitation
    rng = np.random.default_rng(cfg.seed + 17 * state["step"])
    model.train()
    bar = tqdm(total=n_steps, initial=min(state["step"], n_steps), desc="imitation",
               disable=not progress)
    def out_of_time() -> bool:
        return cfg.imitation_time > 0 and time.perf_counter() - t_start > cfg.imitation_time

    while state["step"] < n_steps and not state.get("imitation_done") and not out_of_time():
        idx = rng.choice(len(data), size=min(cfg.batch, len(data)), replace=False)
        loss, acc = step_on([data[i] for i in idx], "imitation")
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.3f}", acc=f"{acc:.2f}")
        last = state["step"] == n_steps or out_of_time()
        if last:
            state["imitation_done"] = True
        validate_and_save("imitation", loss, acc, force_val=last)
    state["imitation_done"] = True
    bar.close()

    # ---- phase 2: self-improvement
    buffer: list[dict] = state.get("buffer", [])
    bar = tqdm(total=cfg.self_rounds, initial=state["round"], desc="self-improvement",
               disable=not progress)
    while state["round"] < cfg.self_rounds:
        r = state["round"]
        seeds_r = [SELF_SEED0 + r * cfg.self_instances + i for i in range(cfg.self_instances)]
        insts = make_instances(seeds_r, cfg.tickets, cfg.agents, cfg.profile)
        model.eval()
        env = construct(model, insts, repeat=cfg.samples, greedy=False,
                        seed=cfg.seed * 1_000_003 + r, temperature=cfg.temperature,
                        nondelay=cfg.nondelay)
        model.train()
        vals = env.objective(cfg.objective).view(len(insts), cfg.samples)
        best = vals.argmin(1)
        plans = env.plans()
        gains = []
        for i, inst in enumerate(insts):
            plan = plans[i * cfg.samples + int(best[i])]
            v0 = float(vals[i, best[i]])
            if cfg.polish_time > 0:
                from matap.heuristics.local_search import polish

                plan = polish(inst, plan, cfg.objective, time_limit=cfg.polish_time, seed=r)
            v1 = evaluate(inst, plan).objective(cfg.objective)
            gains.append(100 * (v1 / v0 - 1))
            entry = {"seed": seeds_r[i], "sequences": [list(map(int, q))
                                                       for q in plan.sequences]}
            if cfg.follow and cfg.polish_time <= 0:  # the sample's own order (replayed as is)
                entry["order"] = [t for t, _ in env.actions(i * cfg.samples + int(best[i]))]
            buffer.append(entry)
        buffer = buffer[-cfg.buffer:]
        for s in {d["seed"] for d in buffer} - set(inst_cache):
            inst_cache[s] = make_instances([s], cfg.tickets, cfg.agents, cfg.profile)[0]
        for _ in range(cfg.round_steps):
            idx = rng.choice(len(buffer), size=min(cfg.batch, len(buffer)), replace=False)
            loss, acc = step_on([buffer[i] for i in idx], "self")
        state["round"] += 1
        state["buffer"] = buffer
        state.setdefault("polish_gain_pct", []).append(float(np.mean(gains)))
        bar.update(1)
        bar.set_postfix(loss=f"{loss:.3f}", polish=f"{np.mean(gains):.2f}%")
        validate_and_save("self", loss, acc, force_val=state["round"] == cfg.self_rounds)
    bar.close()

    # ---- phase 3: policy gradient
    pg_shapes = shapes(cfg.tickets, cfg.agents)
    gen_pg = torch.Generator(device=dev).manual_seed(
        PG_GEN_SEED + 7919 * cfg.seed + state.get("pg_step", 0))
    bar = tqdm(total=cfg.pg_steps, initial=min(state.get("pg_step", 0), cfg.pg_steps),
               desc="policy gradient", disable=not progress)
    N, K, W = cfg.pg_instances, cfg.pg_samples, cfg.pg_windows
    while state.get("pg_step", 0) < cfg.pg_steps:
        k = state.get("pg_step", 0)
        tk, ag = pg_shapes[k % len(pg_shapes)]
        insts = make_instances([PG_SEED0 + k * N + i for i in range(N)], tk, ag, cfg.profile)
        model.eval()
        env = construct(model, insts, repeat=K, greedy=False, nondelay=cfg.nondelay,
                        temperature=cfg.temperature, seed=cfg.seed * 1_000_003 + k)
        adv = pg_advantage(env.objective(cfg.objective).view(N, K).double())
        plans = env.plans()
        orders = [[t for t, _ in env.actions(b)] for b in range(env.B)]
        rows = [x for x in insts for _ in range(K)]
        model.train()
        opt.zero_grad()
        tot, acc = 0.0, 0.0
        # the samples' advantage-weighted imitation loss on one window
        nll = partial(imitation_loss, model, rows, plans, gen_pg, mcfg.reencode, dev,
                      nondelay=cfg.nondelay, follow=orders, row_weight=adv.view(-1).float(),
                      temperature=cfg.temperature)
        if W:  # W windows at random depths, each the mean over its decoded steps
            for _ in range(W):
                loss, st = nll()
                (loss / W).backward()
                tot += float(loss.detach()) / W
                acc += st["task_acc"] / W
        else:  # every step of every sample: windows at depths 0, k, 2k, ... summed
            lens = [len(o) for o in orders]
            n_all, hit = max(sum(lens), 1), 0.0
            for d0 in range(0, max(lens), max(mcfg.reencode, 1)):
                loss, st = nll(depth=torch.full((len(rows),), d0), reduction="sum")
                (loss / n_all).backward()
                tot += float(loss.detach()) / n_all
                hit += st["task_acc"] * st["samples"]
            acc = hit / n_all
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        state["step"] += 1
        state["pg_step"] = k + 1
        bar.update(1)
        bar.set_postfix(loss=f"{tot:.3f}")
        validate_and_save("pg", tot, acc, force_val=state["pg_step"] == cfg.pg_steps)
    bar.close()
    state["time_s"] = time.perf_counter() - t_start
    save_checkpoint(ckpt, model, cfg, state, opt, sched, command)
    logf.close()
    return ckpt


def average_checkpoints(base: str | Path, members: list, dst: str | Path,
                        lam: float = 1.0) -> Path:
    """Write to ``dst`` the weight average ("model soup") of shippable checkpoints: ``base``
    plus ``lam`` times (the uniform mean of ``base`` and ``members``, minus ``base``); ``lam``
    1 is the uniform mean, 0 is ``base`` itself. Every file must have ``base``'s model
    configuration (same architecture, so the average is a network of it); the result keeps
    ``base``'s other entries, with ``command`` naming the inputs.

    Raises
    ------
    matap.errors.MatapInputError
        A file cannot be read as a policy checkpoint (:func:`load_model`'s check), or a member
        has another model configuration or objective than ``base``.
    """
    from matap.errors import MatapInputError

    b = load_model(base, name="--base")[1]
    cks = [b] + [load_model(m, name="member")[1] for m in members]
    for m, ck in zip(members, cks[1:], strict=True):
        for key in ("model_config", "objective"):
            if ck.get(key) != b.get(key):
                raise MatapInputError(f"member {str(m)!r} has {key} {ck.get(key)!r}, the base "
                                      f"{str(base)!r} has {b.get(key)!r}")
    out = {k: v for k, v in b.items() if k != "state_dict"}
    sd = {}
    for k, v in b["state_dict"].items():
        mean = sum(ck["state_dict"][k].double() for ck in cks) / len(cks)
        sd[k] = (v.double() + lam * (mean - v.double())).to(v.dtype)
    out["state_dict"] = sd
    out["command"] = ["soup", "--base", str(base), "--lam", str(lam), *map(str, members)]
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    torch.save(out, dst)
    return dst


def export_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Write the shippable form of checkpoint ``src`` to ``dst``: configuration, weights,
    counters, validation and the command, without optimiser, RNG states or buffers."""
    ck = torch.load(src, map_location="cpu", weights_only=False)
    state = {k: v for k, v in ck.get("state", {}).items() if k != "buffer"}
    slim = {k: ck[k] for k in ("format", "model_config", "train_config", "objective", "command")}
    slim["feature_layout"] = checkpoint_layout(ck)
    slim["state_dict"] = {k: v.clone() for k, v in ck["state_dict"].items()}
    slim["state"] = state
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    torch.save(slim, dst)
    return dst
