"""How far a *linear* non-delay rule over the policy's own task features gets on C_max (a study;
prints only, or ``--json``).

The rule scores every task u by ``w . x_u``, with ``x_u`` the task features the network reads
(:func:`matap.learned.features.observe`, layout ``--features``, default 4), takes the best-scored
task of the non-delay set (:func:`matap.learned.rollout.nondelay_set`) and its agents by the
``join`` rule, exactly as the shipped ``policy`` decodes. With ``w`` = minus the unit vector of
the LPT (SPT, FCFS) priority position it is ``lpt-nd`` (``spt-nd``, ``fcfs-nd``) plan for plan
(``tests/test_linear_rule.py``). Starting there, ``w`` is tuned by an evolution strategy on the
makespan itself (antithetic Gaussian perturbations of scale ``--sigma``, rank-weighted update,
``--pop`` rules per generation, all on the same ``--train`` instances of 40 tickets on 8/8/3/2,
seeds ``TRAIN0`` + i = 7,000,000 + i: no training command uses them; they are also
``eval_policy``'s set at ``--offset 2000000``, so compare the tuned rule on other offsets),
keeping the best mean seen. The tuned rule, ``lpt-nd`` and the shipped policy are then
compared paired on a fresh set (``--n`` instances,
seeds 5,000,000 + ``--offset`` + i: ``eval_policy``'s sets).

Why: on C_max the policy's margin over ``lpt-nd`` stays near +0.5 points however it is trained
(model card, sessions 11-17). If a rule with a score linear in the same features, tuned for a
few minutes, gets as far, then the network's extra capacity buys little on this objective and
the level is what these features support at a non-delay step.

Usage: ``python -m matap.bench.studies.linear_rule [--train 64] [--gens 60] [--pop 16]
[--sigma 0.2] [--seed 0] [--n 128] [--offset 2300000] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

AGENTS = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
TRAIN0 = 7_000_000  # the tuning instances' seeds (no training command uses them)
EVAL0 = 5_000_000  # eval_policy's sets
#: the task features of layout 2 and later, by index, for 4 skills (learned/features.py)
POS = {"fcfs": 11, "spt": 12, "lpt": 13}


def feature_names(n_skills: int, version: int) -> list[str]:
    """Names of the task features of layout ``version`` in their order."""
    names = ["duration"] + [f"requires_s{s}" for s in range(n_skills)] + [
        "earliest_start", "earliest_completion", "valid", "waits_for_pred", "has_succ"]
    if version >= 2:
        names += ["ticket_time", "pos_fcfs", "pos_spt", "pos_lpt"]
    if version >= 3:
        names += ["ticket_left", "skill_load"]
    if version >= 4:
        names += ["lb_over_makespan", "lb_to_critical"]
    if version >= 5:
        names += ["log_tasks_left", "log_fewest_agents"]
    return names


def rule_weights(rule: str, n_features: int) -> np.ndarray:
    """The weights that make the linear rule the ``<rule>-nd`` rule: minus the unit vector of
    the rule's priority position (the smallest position wins)."""
    w = np.zeros(n_features)
    w[POS[rule]] = -1.0
    return w


def rule_values(insts, W: np.ndarray, objective: str = "cmax", version: int = 4,
                plans: bool = False):
    """Objective values (P, n) of the linear non-delay rules ``W`` (P, F) on ``insts``; with
    ``plans`` also the plans (row-major: instance i, rule p at ``i * P + p``)."""
    import torch

    from matap.learned.env import BatchedEnv
    from matap.learned.features import observe
    from matap.learned.rollout import nondelay_set

    W = np.atleast_2d(np.asarray(W, dtype=np.float64))
    P = W.shape[0]
    env = BatchedEnv(insts, repeat=P, safe=True)
    wt = torch.as_tensor(W, dtype=torch.float64).repeat(len(insts), 1)
    with torch.inference_mode():
        while not env.all_done:
            obs = observe(env, at=False, version=version)
            ok = nondelay_set(env, obs.valid, obs.est)
            score = (obs.task_x.double() * wt[:, None, :]).sum(-1)
            t = score.masked_fill(~ok, -torch.inf).argmax(dim=1)
            env.step(t, env.join_agents(t))
    vals = env.objective(objective).cpu().numpy().reshape(len(insts), P).T
    return (vals, env.plans()) if plans else vals


def tune(train, fcfs: np.ndarray, *, gens: int, pop: int, sigma: float, seed: int,
         version: int = 4, log=None) -> tuple[np.ndarray, float, list[float]]:
    """The evolution strategy of the module docstring from ``lpt-nd``'s weights; returns the
    best weights, their mean change against FCFS (%) on ``train`` and the curve (best so far,
    per generation)."""
    rng = np.random.default_rng(seed)

    def change(v: np.ndarray) -> np.ndarray:
        return 100 * np.mean(v / fcfs[None] - 1, axis=1)

    F = len(feature_names(train[0].n_skills, version))
    m = rule_weights("lpt", F)
    best, best_v = m.copy(), float(change(rule_values(train, m, version=version))[0])
    curve = [best_v]
    for g in range(gens):
        t0 = time.perf_counter()
        eps = rng.standard_normal((pop // 2, F))
        eps = np.concatenate([eps, -eps])
        sc = change(rule_values(train, m[None] + sigma * eps, version=version))
        rank = np.argsort(np.argsort(sc)) / (len(sc) - 1) - 0.5  # lower change: lower rank
        m = m - 2 * sigma * (rank[:, None] * eps).sum(0) / len(sc)
        vm = float(change(rule_values(train, m, version=version))[0])
        if vm < best_v:
            best, best_v = m.copy(), vm
        curve.append(best_v)
        if log:
            log(f"generation {g + 1}/{gens}: mean {vm:.2f} %, best {best_v:.2f} % "
                f"({time.perf_counter() - t0:.1f} s)")
    return best, best_v, curve


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=int, default=64, help="tuning instances (default 64)")
    ap.add_argument("--gens", type=int, default=60, help="generations (default 60)")
    ap.add_argument("--pop", type=int, default=16, help="rules per generation, even (default 16)")
    ap.add_argument("--sigma", type=float, default=0.2, help="perturbation scale (default 0.2)")
    ap.add_argument("--seed", type=int, default=0, help="the strategy's seed (default 0)")
    ap.add_argument("--features", type=int, default=4, help="feature layout, 2-4 (default 4)")
    ap.add_argument("--n", type=int, default=128, help="fresh instances (default 128)")
    ap.add_argument("--offset", type=int, default=2_300_000,
                    help="fresh seeds 5,000,000 + OFFSET + i (default 2,300,000)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    if a.train < 1 or a.gens < 0 or a.pop < 2 or a.pop % 2 or not a.sigma > 0 or a.n < 2 \
            or a.features not in (2, 3, 4):
        ap.error("--train >= 1, --gens >= 0, --pop even >= 2, --sigma > 0, --n >= 2, "
                 "--features 2-4")
    import torch

    from matap import methods as registry
    from matap.datacenter import generate
    from matap.learned.inference import solve_many

    torch.set_num_threads(a.threads)
    say = (lambda s: print(s, file=sys.stderr, flush=True)) if a.json else print

    def values(method: str, insts) -> np.ndarray:
        return np.array([registry.solve(method, i, "cmax").value for i in insts])

    train = [generate(40, agents=dict(AGENTS), seed=TRAIN0 + i) for i in range(a.train)]
    t0 = time.perf_counter()
    w, wv, curve = tune(train, values("fcfs", train), gens=a.gens, pop=a.pop, sigma=a.sigma,
                        seed=a.seed, version=a.features, log=say)
    tune_s = time.perf_counter() - t0
    fresh = [generate(40, agents=dict(AGENTS), seed=EVAL0 + a.offset + i) for i in range(a.n)]
    f = values("fcfs", fresh)
    ch = {"lpt-nd": 100 * (values("lpt-nd", fresh) / f - 1),
          "linear": 100 * (rule_values(fresh, w, version=a.features)[0] / f - 1),
          "policy": 100 * (np.array([r.value for r in solve_many(fresh, "cmax", nondelay=True)])
                           / f - 1)}

    def paired(x: str, y: str) -> dict:
        d = ch[x] - ch[y]
        return {"diff": float(d.mean()), "se": float(d.std(ddof=1) / np.sqrt(len(d)))}

    res = {"train": a.train, "gens": a.gens, "pop": a.pop, "sigma": a.sigma, "seed": a.seed,
           "features": a.features, "n": a.n, "offset": a.offset, "tune_s": tune_s,
           "train_change_pct": {"lpt-nd": curve[0], "linear": wv},
           "fresh_change_pct": {k: float(v.mean()) for k, v in ch.items()},
           "linear_vs_lpt_nd": paired("linear", "lpt-nd"),
           "policy_vs_lpt_nd": paired("policy", "lpt-nd"),
           "policy_vs_linear": paired("policy", "linear"),
           "weights": dict(zip(feature_names(train[0].n_skills, a.features),
                               [round(float(x), 4) for x in w], strict=True))}
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"tuning: {a.train} instances, {a.gens} generations of {a.pop}, {tune_s:.0f} s; "
          f"change vs FCFS lpt-nd {curve[0]:.2f} % -> linear {wv:.2f} %")
    print(f"fresh set ({a.n} instances, seeds {EVAL0 + a.offset}+), change vs FCFS: "
          + ", ".join(f"{k} {v:.2f} %" for k, v in res["fresh_change_pct"].items()))
    for k in ("linear_vs_lpt_nd", "policy_vs_lpt_nd", "policy_vs_linear"):
        print(f"  {k}: {res[k]['diff']:+.2f} (SE {res[k]['se']:.2f})")
    print("weights: " + ", ".join(f"{k} {v:+.3f}" for k, v in res["weights"].items() if v))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
