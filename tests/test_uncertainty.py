"""matap.uncertainty.realize: structure kept, determinism, means and spreads of the draws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matap import datacenter as dc
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.randgen import random_instance
from matap.uncertainty import VARIANCE, lognormal_multiplier, realize

DRAWS = 30


@pytest.fixture(scope="module")
def est() -> Instance:
    return dc.generate(40, seed=3)


@pytest.fixture(scope="module", params=["low", "high"])
def draws(request, est) -> tuple[str, list[Instance]]:
    return request.param, [realize(est, request.param, seed) for seed in range(DRAWS)]


def _rides(inst: Instance, skill: str) -> tuple[np.ndarray, np.ndarray]:
    """Elevator rides between tasks and from the agents' homes, from the task floors by hand."""
    floor = {n: f for n, f in zip(inst.meta["nodes"]["names"], inst.meta["nodes"]["floor"],
                                  strict=True)}
    names = inst.meta["nodes"]["names"]
    tf = np.array([floor[names[k]] for k in inst.meta["task_node"]])
    af = np.array([floor[names[k]] for k in inst.meta["agent_node"]])
    return (tf[:, None] != tf[None, :]).astype(int), (af[:, None] != tf[None, :]).astype(int)


def test_structure_is_kept(est):
    true = realize(est, "high", 0)
    for f in ("skills", "agent_ids", "task_ids", "tickets", "kinds", "name", "time_unit"):
        assert getattr(true, f) == getattr(est, f)
    for f in ("agent_skill", "ready", "next_task", "required", "succ", "pred", "transfer_index"):
        assert np.array_equal(getattr(true, f), getattr(est, f))
    assert true.meta["realized"] == {"variance": "high", "seed": 0, "estimate": est.name,
                                     "spread": dataclasses.asdict(VARIANCE["high"])}
    assert "realized" not in est.meta
    again = Instance.from_dict(true.to_dict())  # a valid matap-instance/1 document
    assert np.array_equal(again.transfer, true.transfer)
    assert np.array_equal(again.duration, true.duration)
    # rounded like the estimate, zeros stay zero, nothing negative, diagonals zero
    for a in (true.duration, true.transfer, true.initial_transfer):
        assert np.all(a >= 0) and np.array_equal(np.round(a, 2), a)
    assert np.all(true.transfer[est.transfer == 0] == 0)  # same place: no ride, no wait
    assert np.all(true.transfer[2:] == 0)  # WR and WS changeovers are 0 and have no waits
    for k in range(4):
        assert np.all(np.diag(true.transfer[k]) == 0)
    assert not np.array_equal(true.duration, est.duration)


def test_deterministic_per_seed(est):
    a, b, c = realize(est, "low", 5), realize(est, "low", 5), realize(est, "low", 6)
    assert a.to_dict() == b.to_dict()
    assert not np.array_equal(a.transfer, c.transfer)
    g = realize(est, "low", np.random.default_rng(1))
    assert g.meta["realized"]["seed"] is None


def test_unknown_variance(est):
    with pytest.raises(MatapInputError, match='variance: must be "low" or "high"'):
        realize(est, "medium", 0)


def test_lognormal_multiplier_has_mean_one_and_the_cv():
    rng = np.random.default_rng(0)
    for cv in (0.1, 0.3, 0.6):
        m = lognormal_multiplier(rng, cv, 400_000)
        assert m.mean() == pytest.approx(1.0, abs=0.004)
        assert m.std() == pytest.approx(cv, rel=0.02)
        # lognormal: the log has sd sqrt(ln(1 + cv^2))
        assert np.log(m).std() == pytest.approx(np.sqrt(np.log1p(cv * cv)), rel=0.01)
    assert np.all(lognormal_multiplier(rng, 0.0, 10) == 1.0)


def _ratio_stats(est_vals: np.ndarray, true_vals: np.ndarray) -> tuple[float, float]:
    r = true_vals / est_vals
    return float(r.mean()), float(r.std())


def test_durations_means_and_spreads(est, draws):
    level, insts = draws
    sp = VARIANCE[level]
    process = np.array([k == "process" for k in est.kinds])
    dur = np.stack([t.duration for t in insts])  # (draws, T)
    for mask, cv in ((process, sp.processing_cv), (~process, sp.handling_cv)):
        n = mask.sum() * DRAWS
        mean, sd = _ratio_stats(np.broadcast_to(est.duration[mask], (DRAWS, mask.sum())),
                                dur[:, mask])
        assert mean == pytest.approx(1.0, abs=4 * cv / np.sqrt(n) + 0.005)
        assert sd == pytest.approx(cv, rel=0.12)


def test_travel_means_spreads_and_elevator_waits(est, draws):
    level, insts = draws
    sp = VARIANCE[level]
    w = sp.elevator_wait_max_min
    for s, skill in ((0, "DR"), (1, "HW")):
        rides, home_rides = _rides(est, skill)
        e = est.transfer[s]
        true = np.stack([t.transfer[s] for t in insts])
        off_diag = ~np.eye(est.n_tasks, dtype=bool) & (e > 0)
        flat = off_diag & (rides == 0)
        lifted = off_diag & (rides == 1)
        assert flat.sum() > 500 and lifted.sum() > 500
        mean, sd = _ratio_stats(np.broadcast_to(e[flat], (DRAWS, flat.sum())), true[:, flat])
        assert mean == pytest.approx(1.0, abs=0.01)
        assert sd == pytest.approx(sp.travel_cv, rel=0.05)
        # legs with one ride: true = est * m + U(0, w): mean excess w / 2,
        # variance est^2 cv^2 + w^2 / 12
        diff = true[:, lifted] - e[lifted]
        assert diff.mean() == pytest.approx(w / 2, abs=0.03 * w + 0.01)
        want_var = np.mean(e[lifted] ** 2) * sp.travel_cv ** 2 + w * w / 12
        assert diff.var() == pytest.approx(want_var, rel=0.06)
        # initial legs: waits where the home and the task are on different floors
        agents = est.agents_of_skill[s]
        init_e = est.initial_transfer[agents]
        init_t = np.stack([t.initial_transfer[agents] for t in insts])
        up = home_rides[agents] == 1
        assert up.any() and (~up).any()
        assert (init_t[:, up] - init_e[up]).mean() == pytest.approx(w / 2, abs=0.05 * w + 0.01)
        assert (init_t[:, ~up] / init_e[~up]).mean() == pytest.approx(1.0, abs=0.01)
    for t in insts:  # ready times are not uncertain
        assert np.array_equal(t.ready, est.ready)


def test_realized_instance_keeps_staggered_ready_times():
    est = dc.generate(10, seed=1, stagger=15.0)
    assert np.array_equal(realize(est, "high", 2).ready, est.ready)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), level=st.sampled_from(["low", "high"]))
def test_other_instances_get_multipliers_only(seed, level):
    """Any valid instance (agent transfers, integer times, no data-center meta) stays valid."""
    inst = random_instance(seed)
    true = realize(inst, level, seed)
    again = Instance.from_dict(true.to_dict())
    assert again.task_ids == inst.task_ids and again.agent_ids == inst.agent_ids
    assert np.array_equal(again.transfer_index, inst.transfer_index)
    for a, b in ((inst.duration, true.duration), (inst.transfer, true.transfer),
                 (inst.initial_transfer, true.initial_transfer)):
        assert np.all(b >= 0)
        assert np.all(b[a == 0] == 0)  # no waits without meta: zeros stay zero
        # a mean-1 lognormal with CV <= 0.6 stays within a factor of 20 of the estimate
        pos = a > 0
        assert np.all(b[pos] <= 20 * a[pos] + 0.01)
