"""True times around an instance's estimates (docs/datacenter.md, "Uncertainty").

:func:`realize` draws one realization: every duration and transfer time of the instance is an
estimate, and the true value is the estimate times a mean-1 lognormal multiplier,
``exp(sigma Z - sigma^2 / 2)`` with ``sigma^2 = ln(1 + CV^2)`` [D], drawn independently per task
and per matrix entry, with the CV of the value's class:

================  ===========  ==================  ==================  =====================
variance          travel CV    WR/WS handling CV   HW processing CV    elevator wait (add.)
================  ===========  ==================  ==================  =====================
low               0.15         0.10                0.30                U(0, 60 s) per ride
high              0.30         0.20                0.60                U(0, 180 s) per ride
================  ===========  ==================  ==================  =====================

Classes: a task of kind ``process`` is HW processing, every other task (load, unload) handling;
transfer matrices of the skills DR and HW (and of any skill not named WR or WS) are travel, WR
and WS handling. Initial transfers follow the agent's skill. Ready times are left unchanged.

Elevator waits: a generated data-center instance records in ``meta`` the named places
(``nodes``), the elevator rides between them per travelling skill (``rides``), the place of every
task (``task_node``) and agent (``agent_node``). For each skill in ``meta.elevator_skills`` a
leg u -> v gets, after the multiplier, one independent U(0, max) wait per ride, that is
``rides[s][task_node[u]][task_node[v]]`` of them (initial legs: from ``agent_node[a]``). An
instance without those keys gets no waits.

Nothing here runs at import; the module only needs numpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .errors import MatapInputError
from .instance import Instance

HANDLING_SKILLS = ("WR", "WS")


@dataclass(frozen=True)
class Spread:
    """Coefficients of variation of one variance level and the elevator wait bound (minutes)."""

    travel_cv: float
    handling_cv: float
    processing_cv: float
    elevator_wait_max_min: float


VARIANCE: dict[str, Spread] = {
    "low": Spread(travel_cv=0.15, handling_cv=0.10, processing_cv=0.30, elevator_wait_max_min=1.0),
    "high": Spread(travel_cv=0.30, handling_cv=0.20, processing_cv=0.60, elevator_wait_max_min=3.0),
}

# realize(seed) draws from default_rng([_STREAM, seed]): a stream of its own, so that it does not
# repeat the generator's default_rng(seed) draws for the same seed
_STREAM = 0x7EA1


def spread(variance: str | Spread) -> Spread:
    """The :class:`Spread` of ``"low"`` or ``"high"`` (a Spread passes through).

    Raises
    ------
    MatapInputError
        Unknown variance level.
    """
    if isinstance(variance, Spread):
        return variance
    if variance not in VARIANCE:
        raise MatapInputError(f'variance: must be "low" or "high", got "{variance}"')
    return VARIANCE[variance]


def lognormal_multiplier(rng: np.random.Generator, cv: np.ndarray | float,
                         size: tuple[int, ...] | int | None = None) -> np.ndarray:
    """Mean-1 lognormal multipliers with coefficient of variation ``cv`` (broadcast to ``size``).

    ``exp(sigma Z - sigma^2 / 2)`` with ``sigma^2 = ln(1 + cv^2)``: mean 1, standard deviation
    ``cv``; ``cv = 0`` gives exactly 1.
    """
    sigma2 = np.log1p(np.square(np.asarray(cv, dtype=float)))
    z = rng.standard_normal(size if size is not None else np.shape(sigma2))
    return np.exp(np.sqrt(sigma2) * z - sigma2 / 2)


def _rides(inst: Instance) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Elevator rides per skill index: (T, T) between tasks and (A, T) from the agents' homes."""
    meta = inst.meta
    need = ("rides", "task_node", "agent_node", "elevator_skills")
    if not all(k in meta for k in need):
        return {}, {}
    task_node = np.asarray(meta["task_node"], dtype=np.int64)
    agent_node = np.asarray(meta["agent_node"], dtype=np.int64)
    if task_node.shape != (inst.n_tasks,) or agent_node.shape != (inst.n_agents,):
        raise MatapInputError("meta.task_node: does not match the instance's tasks and agents")
    between, initial = {}, {}
    for name in meta["elevator_skills"]:
        if name not in inst.skills:
            continue
        s = inst.skills.index(name)
        r = np.asarray(meta["rides"][name], dtype=np.int64)
        between[s] = r[task_node[:, None], task_node[None, :]]
        initial[s] = r[agent_node[:, None], task_node[None, :]]
    return between, initial


def realize(instance: Instance, variance: str | Spread, seed: int | np.random.Generator, *,
            decimals: int | None = None) -> Instance:
    """One draw of the true durations and transfer times of ``instance`` (module docstring).

    Parameters
    ----------
    instance
        The estimates.
    variance
        ``"low"``, ``"high"`` or a :class:`Spread`.
    seed
        An int (drawn from its own stream, ``default_rng([0x7EA1, seed])``) or a Generator.
    decimals
        Round every time to this many decimals (default: ``meta.params.decimals`` of a generated
        instance, else 2).

    Returns
    -------
    Instance
        Same ids, skills, agents, ready times, precedence and meta, with the true times; its
        ``meta.realized`` records the variance, the seed and the estimate's name.
    """
    sp = spread(variance)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng([_STREAM, seed])
    if decimals is None:
        params = instance.meta.get("params")
        decimals = int(params.get("decimals", 2)) if isinstance(params, dict) else 2
    T, S = instance.n_tasks, instance.n_skills

    # durations
    kinds = instance.kinds or (None,) * T
    cv_task = np.where(np.asarray([k == "process" for k in kinds], dtype=bool),
                       sp.processing_cv, sp.handling_cv)
    duration = instance.duration * lognormal_multiplier(rng, cv_task, (T,))

    # transfer matrices: skill matrices first, then agent-specific ones (transfer_index >= S)
    def cv_of_skill(s: int) -> float:
        return sp.handling_cv if instance.skills[s] in HANDLING_SKILLS else sp.travel_cv

    K = instance.transfer.shape[0]
    skill_of_matrix = list(range(S))
    for k in range(S, K):
        skill_of_matrix.append(int(instance.agent_skill[int(np.argmax(instance.transfer_index == k))]))
    cv_mat = np.asarray([cv_of_skill(s) for s in skill_of_matrix])
    transfer = instance.transfer * lognormal_multiplier(rng, cv_mat[:, None, None], (K, T, T))
    cv_agent = np.asarray([cv_of_skill(int(s)) for s in instance.agent_skill])
    initial = instance.initial_transfer * lognormal_multiplier(
        rng, cv_agent[:, None], instance.initial_transfer.shape)

    # elevator waits, one U(0, max) per ride
    between, from_home = _rides(instance)
    w = sp.elevator_wait_max_min
    if w > 0:
        for s in sorted(between):
            r = between[s]
            wait = _waits(rng, r, w)
            for k in range(K):
                if skill_of_matrix[k] == s:
                    transfer[k] += wait
        for s in sorted(from_home):
            rows = instance.agent_skill == s
            initial[rows] += _waits(rng, from_home[s][rows], w)
    for k in range(K):
        np.fill_diagonal(transfer[k], 0.0)
    transfer[:S][~np.asarray(instance.skill_has_transfer or (True,) * S, dtype=bool)] = 0.0

    def fix(a: np.ndarray) -> np.ndarray:
        out = np.round(a, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
        out.setflags(write=False)
        return out

    meta = dict(instance.meta)
    meta["realized"] = {
        "variance": variance if isinstance(variance, str) else "custom",
        "seed": int(seed) if isinstance(seed, (int, np.integer)) else None,
        "estimate": instance.name,
        "spread": dataclasses.asdict(sp),
    }
    return dataclasses.replace(
        instance, duration=fix(duration), transfer=fix(transfer), initial_transfer=fix(initial),
        meta=meta,
    )


def _waits(rng: np.random.Generator, rides: np.ndarray, w: float) -> np.ndarray:
    """Sum of ``rides`` independent U(0, w) waits per entry (shape of ``rides``)."""
    most = int(rides.max()) if rides.size else 0
    if most == 0:
        return np.zeros(rides.shape)
    u = rng.uniform(0.0, w, size=(most, *rides.shape))
    k = np.arange(most).reshape(-1, *([1] * rides.ndim))
    return (u * (k < rides[None])).sum(axis=0)
