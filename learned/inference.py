"""Inference with the learned policy: ``policy`` (greedy) and ``policy-sample`` (best of K),
both with non-delay decoding, and ``policy-paper`` / ``policy-paper-sample`` (every valid task,
the paper's action space).

Both go through :func:`solve_many`, which builds the plans of many instances at once in the
batched env (:mod:`matap.learned.env`) and so is the function to use for benchmarks. Torch is
imported by this module only (``matap.cli`` and the other methods never import it).

Default checkpoint: the shipped one for the objective and the decoding,
``learned/checkpoints/<objective>-nd.pt`` (non-delay) or ``<objective>.pt`` (paper).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from matap.errors import MatapInputError
from matap.instance import Instance
from matap.mdp import FeasibilityUnknown, InfeasibleInstance, State, check_objective
from matap.plan import evaluate
from matap.result import Result

from .model import PolicyNet
from .rollout import construct
from .train import load_model

CHECKPOINT_DIR = Path(__file__).resolve().parent / "checkpoints"
DEFAULT_SAMPLES = 16
DEFAULT_TEMPERATURE = 0.3  # sampling temperature of policy-sample (reports/policy.md)
MAX_ROWS = 256  # rows (instances x samples) per batched construction
MAX_SAMPLES = 10_000
"""The most sampled constructions per instance (``samples``; docs/reliability.md). Samples
beyond ``max_rows`` are built ``max_rows`` rows at a time, so memory stays that of one batch
and the cap bounds the time (1,024 samples of a 120-task instance: about a minute on one CPU
thread)."""
_MODELS: dict[tuple[str, str], PolicyNet] = {}


def default_checkpoint(objective: str, nondelay: bool = False) -> Path:
    """The shipped checkpoint of ``objective``; for non-delay decoding (``policy``) the one
    trained with it, ``<objective>-nd.pt``, where it is shipped (else the plain one, which
    ``policy-paper`` uses)."""
    if nondelay and (CHECKPOINT_DIR / f"{objective}-nd.pt").is_file():
        return CHECKPOINT_DIR / f"{objective}-nd.pt"
    return CHECKPOINT_DIR / f"{objective}.pt"


def get_model(checkpoint: str | Path | None, objective: str, device: str = "cpu",
              nondelay: bool = False) -> PolicyNet:
    """The (cached) network of ``checkpoint`` (default: the shipped one for ``objective`` and
    the decoding, :func:`default_checkpoint`).

    Raises
    ------
    MatapInputError
        The checkpoint file does not exist, is not a policy checkpoint, was trained for another
        objective than ``objective`` or on another feature layout than this version's.
    """
    path = Path(checkpoint) if checkpoint else default_checkpoint(objective, nondelay)
    key = (str(path.resolve()), str(device))
    if key not in _MODELS:
        if not path.is_file():
            raise MatapInputError(f"checkpoint: no such file {str(path)!r}")
        model, ck = load_model(path, device)  # unreadable: MatapInputError, one line
        model.objective = ck.get("objective")
        _MODELS[key] = model
    model = _MODELS[key]
    if model.objective is not None and model.objective != objective:
        raise MatapInputError(f"checkpoint: {str(path)!r} was trained for objective "
                              f"{model.objective}, not {objective}")
    return model


def solve_many(instances: Sequence[Instance], objective: str, *,
               checkpoint: str | Path | None = None, samples: int | None = None,
               seed: int = 0, device: str | None = None, max_rows: int = MAX_ROWS,
               reencode: int | None = None, temperature: float = DEFAULT_TEMPERATURE,
               threads: int | None = None, nondelay: bool = False,
               reencode_tasks: int | None = None,
               orders: dict[int, list[int]] | None = None) -> list[Result]:
    """Solve every instance with the policy, batched; one :class:`Result` per instance.

    ``samples`` None: greedy decoding; K >= 1: K sampled constructions per instance plus the
    greedy one, the best kept (methods ``policy`` / ``policy-sample`` with ``nondelay``,
    ``policy-paper`` / ``policy-paper-sample`` without). Status
    ``feasible`` (``infeasible`` without plan when an instance has no feasible plan,
    ``unknown`` when the completability search of the safe mode could not decide).
    ``time_s`` of each result is its share of the batch's wall time. A plan is a function of
    (instance, ``seed``, checkpoint) alone: the same whatever the batch, its order, its
    padding or ``max_rows`` (:func:`matap.learned.rollout.construct`). ``reencode``: run the
    backbone every k steps (default: the checkpoint's configuration). ``temperature``: of the
    sampled constructions (at 1.0 the samples are much worse than the greedy plan; 0.3 gave
    the best of 1.0 / 0.3 / 0.1 on 8 instances, see ``reports/policy.md``).
    ``threads``: torch threads during the call (default ``$MATAP_TORCH_THREADS`` or 1: on the
    shared 2-core CPU two threads under load ran 14x slower than one, ``learned/README.md``).
    ``nondelay``: non-delay decoding (methods ``policy`` / ``policy-sample``): every
    construction, greedy and sampled, chooses its task among the valid tasks that can start
    earliest (:func:`matap.learned.rollout.construct`). ``reencode_tasks``: the interval's
    growth with the tasks left (:func:`~matap.learned.rollout.construct`; None: its default,
    on for the ``-nd`` checkpoints, 0: off). ``orders``: a dict that receives, for the index
    of every instance solved, the greedy construction's tasks in the order it took them
    (``policy-pilot`` completes along it, :mod:`matap.learned.pilot`).
    """
    if not temperature > 0:
        raise MatapInputError(f"temperature: must be > 0, got {temperature}")
    n_threads = int(threads or os.environ.get("MATAP_TORCH_THREADS", "1") or 1)
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, n_threads))
    try:
        return _solve_many(instances, objective, checkpoint, samples, seed, device, max_rows,
                           reencode, temperature, nondelay, reencode_tasks, orders)
    finally:
        torch.set_num_threads(before)


def _solve_many(instances: Sequence[Instance], objective: str,
                checkpoint: str | Path | None, samples: int | None, seed: int,
                device: str | None, max_rows: int, reencode: int | None,
                temperature: float, nondelay: bool = False,
                reencode_tasks: int | None = None,
                orders: dict[int, list[int]] | None = None) -> list[Result]:
    """:func:`solve_many` without the thread setting."""
    check_objective(objective)
    if samples is not None and not 1 <= samples <= MAX_SAMPLES:
        raise MatapInputError(f"samples: must be in 1 .. {MAX_SAMPLES}, got {samples}")
    dev = device or ("cuda" if torch.cuda.is_available() else "cpu")
    model = get_model(checkpoint, objective, dev, nondelay)
    S = model.cfg.n_skills
    out: list[Result | None] = [None] * len(instances)
    method = ("policy" if samples is None else "policy-sample") if nondelay else (
        "policy-paper" if samples is None else "policy-paper-sample")
    ok = []
    for i, inst in enumerate(instances):
        if inst.n_skills != S:
            raise MatapInputError(f"instance: the policy was trained for {S} skills, "
                                  f"{inst.name or 'instance'} has {inst.n_skills}")
        try:
            State(inst, safe=True)
        except InfeasibleInstance as e:
            out[i] = Result(method, objective, None, None, None, "infeasible", 0.0,
                            {"reason": str(e)})
            continue
        except FeasibilityUnknown as e:
            out[i] = Result(method, objective, None, None, None, "unknown", 0.0,
                            {"reason": str(e)})
            continue
        ok.append(i)
    per = 1 if samples is None else samples
    chunk = max(1, max_rows // per)
    for c in range(0, len(ok), chunk):
        idx = ok[c : c + chunk]
        insts = [instances[i] for i in idx]
        t0 = time.perf_counter()
        env = construct(model, insts, greedy=True, seed=seed, device=dev, reencode=reencode,
                        nondelay=nondelay, reencode_tasks=reencode_tasks)
        plans = env.plans()
        vals = env.objective(objective).cpu().numpy()
        best = None
        if samples is not None:
            best = _best_samples(model, insts, objective, samples, seed, dev, max_rows,
                                 reencode=reencode, temperature=temperature, nondelay=nondelay,
                                 reencode_tasks=reencode_tasks)
        dt = (time.perf_counter() - t0) / len(insts)
        for j, i in enumerate(idx):
            if orders is not None:
                orders[i] = [int(t) for t, _ in env.actions(j)]
            plan, val, src = plans[j], float(vals[j]), "greedy"
            if best is not None:
                sval, splan, k = best[j]
                if sval < val - 1e-9:
                    plan, val, src = splan, sval, f"sample {k}"
            sch = evaluate(instances[i], plan)
            if not sch.feasible:  # pragma: no cover - masks make this impossible
                raise RuntimeError(f"policy built an infeasible plan: {sch.reason}")
            meta = {"checkpoint": str(checkpoint or default_checkpoint(objective, nondelay)),
                    "decoding": ("greedy" if samples is None
                                 else f"best of greedy + {samples} at temperature {temperature}")
                    + (", non-delay" if nondelay else ""),
                    "chosen": src}
            out[i] = Result(method, objective, plan, sch.objective(objective), None, "feasible",
                            dt, meta)
    return [r for r in out if r is not None]


def _best_samples(model: PolicyNet, insts: Sequence[Instance], objective: str, samples: int,
                  seed: int, device: str, max_rows: int, **kw) -> list[tuple[float, Any, int]]:
    """(value, plan, sample index) of the best of ``samples`` sampled constructions of each
    instance (the first best). One construction when the rows fit in ``max_rows``, else (one
    instance) blocks of ``max_rows`` rows: sample k is keyed by ``1 + k`` whatever its block
    (:func:`matap.learned.rollout.construct`), so the plans are the same either way."""
    n = len(insts)
    block = samples if n * samples <= max_rows else max(1, max_rows // n)
    best: list[tuple[float, Any, int] | None] = [None] * n
    for k0 in range(0, samples, block):
        rep = min(block, samples - k0)
        envs = construct(model, insts, repeat=rep, greedy=False, seed=seed, key_offset=1 + k0,
                         device=device, **kw)
        sv = envs.objective(objective).cpu().numpy().reshape(n, rep)
        splans = envs.plans()
        for j in range(n):
            k = int(np.argmin(sv[j]))
            if best[j] is None or sv[j, k] < best[j][0]:
                best[j] = (float(sv[j, k]), splans[j * rep + k], k0 + k)
        del envs, splans
    return [b for b in best if b is not None]


def _sampling(samples: int | None, temperature: float | None) -> dict:
    """The keyword arguments of :func:`solve_many` for the sampled methods (defaults filled)."""
    return {"samples": DEFAULT_SAMPLES if samples is None else int(samples),
            "temperature": DEFAULT_TEMPERATURE if temperature is None else float(temperature)}


def _timed(instances: Sequence[Instance], objective: str, **kw) -> list[Result]:
    """:func:`solve_many` with each result's ``time_s`` set to the call's wall time (model
    loading and checks included) shared out over the instances."""
    t0 = time.perf_counter()
    out = solve_many(instances, objective, **kw)
    share = (time.perf_counter() - t0) / max(1, len(out))
    for r in out:
        r.time_s = share
    return out


def solve_greedy(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
                 checkpoint: str | Path | None = None, samples: int | None = None) -> Result:
    """``policy``: greedy decoding restricted to the non-delay set (``nondelay`` of
    :func:`solve_many`; default checkpoint ``<objective>-nd.pt``; ``time_limit``/``samples``
    unused). Also registered as ``policy-nd``, its name before session 9."""
    return solve_many([inst], objective, checkpoint=checkpoint, seed=seed, nondelay=True)[0]


def solve_sample(inst: Instance, objective: str, *, time_limit: float | None = None, seed: int = 0,
                 checkpoint: str | Path | None = None, samples: int | None = None,
                 temperature: float | None = None) -> Result:
    """``policy-sample``: the best of the greedy plan and ``samples`` (default 16) sampled ones
    (option ``temperature``, default :data:`DEFAULT_TEMPERATURE`), non-delay decoding as
    :func:`solve_greedy`. Also registered as ``policy-nd-sample``."""
    return solve_many([inst], objective, checkpoint=checkpoint, seed=seed, nondelay=True,
                      **_sampling(samples, temperature))[0]


def solve_greedy_paper(inst: Instance, objective: str, *, time_limit: float | None = None,
                       seed: int = 0, checkpoint: str | Path | None = None,
                       samples: int | None = None) -> Result:
    """``policy-paper``: greedy decoding over every valid task, the paper's action space
    (default checkpoint ``<objective>.pt``, feature layout 1). It was ``policy`` until session 9;
    :func:`solve_greedy` is stronger on every set measured (``learned/README.md``)."""
    return solve_many([inst], objective, checkpoint=checkpoint, seed=seed)[0]


def solve_sample_paper(inst: Instance, objective: str, *, time_limit: float | None = None,
                       seed: int = 0, checkpoint: str | Path | None = None,
                       samples: int | None = None, temperature: float | None = None) -> Result:
    """``policy-paper-sample``: :func:`solve_sample` with the decoding of
    :func:`solve_greedy_paper`."""
    return solve_many([inst], objective, checkpoint=checkpoint, seed=seed,
                      **_sampling(samples, temperature))[0]


def solve_greedy_batch(instances: Sequence[Instance], objective: str, *,
                       time_limit: float | None = None, seed: int = 0,
                       checkpoint: str | Path | None = None,
                       samples: int | None = None, nondelay: bool = True) -> list[Result]:
    """The batch solve of ``policy`` (``bench/batched.py``; of ``policy-paper`` with
    ``nondelay=False``): :func:`solve_greedy` of every instance in one batched call, each plan
    the one it gives alone; ``time_s`` = the call's wall time (model loading and checks
    included) shared out."""
    return _timed(instances, objective, checkpoint=checkpoint, seed=seed, nondelay=nondelay)


def solve_sample_batch(instances: Sequence[Instance], objective: str, *,
                       time_limit: float | None = None, seed: int = 0,
                       checkpoint: str | Path | None = None, samples: int | None = None,
                       temperature: float | None = None, nondelay: bool = True) -> list[Result]:
    """The batch solve of ``policy-sample`` (of ``policy-paper-sample`` with
    ``nondelay=False``; see :func:`solve_greedy_batch`)."""
    return _timed(instances, objective, checkpoint=checkpoint, seed=seed, nondelay=nondelay,
                  **_sampling(samples, temperature))


def solve_greedy_paper_batch(instances: Sequence[Instance], objective: str,
                             **kw) -> list[Result]:
    """The batch solve of ``policy-paper`` (:func:`solve_greedy_batch`, every valid task)."""
    return solve_greedy_batch(instances, objective, nondelay=False, **kw)


def solve_sample_paper_batch(instances: Sequence[Instance], objective: str,
                             **kw) -> list[Result]:
    """The batch solve of ``policy-paper-sample`` (:func:`solve_sample_batch`, every valid
    task)."""
    return solve_sample_batch(instances, objective, nondelay=False, **kw)


solve_greedy.solve_batch = solve_greedy_batch  # type: ignore[attr-defined]
solve_sample.solve_batch = solve_sample_batch  # type: ignore[attr-defined]
solve_greedy_paper.solve_batch = solve_greedy_paper_batch  # type: ignore[attr-defined]
solve_sample_paper.solve_batch = solve_sample_paper_batch  # type: ignore[attr-defined]
