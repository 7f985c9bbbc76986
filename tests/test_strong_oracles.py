"""Oracles for what other tests only bounded (issue 14): the local search's lower-bound cut-off
and incremental decode against a full decode, and ``report.summarize`` against rows computed by
hand."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matap.heuristics import local_search as ls
from matap.mdp import InfeasibleInstance
from matap.randgen import random_instance


def _decoder(seed: int, objective: str):
    inst = random_instance(seed, n_tasks=(4, 9), n_skills=(1, 3), chain_skills="one", p_link=0.4)
    try:
        return inst, ls.Decoder(inst, objective)
    except InfeasibleInstance:
        return inst, None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), perm=st.randoms(use_true_random=False),
       objective=st.sampled_from(["cmax", "csum"]), frac=st.floats(0.5, 1.5))
def test_cutoff_is_none_exactly_when_the_full_decode_is_worse(seed, perm, objective, frac):
    """The decode with a cut-off gives up only on lists whose full decode is worse than the
    cut-off (its bound is a true lower bound), and otherwise gives the full decode's result."""
    inst, dec = _decoder(seed, objective)
    if dec is None:
        return
    order = np.array(perm.sample(range(inst.n_tasks), inst.n_tasks), dtype=np.int64)
    pref = np.full((inst.n_tasks, inst.n_skills), -1, dtype=np.int64)
    full = dec.full(order, pref)
    assert full is not None
    cutoff = full.value * frac
    cut = dec.full(order, pref, cutoff)
    if cut is None:
        assert full.value > cutoff
    else:
        assert cut.value == full.value and cut.second == full.second
        np.testing.assert_array_equal(cut.agent, full.agent)
    if full.value <= cutoff:
        assert cut is not None


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), perm=st.randoms(use_true_random=False),
       objective=st.sampled_from(["cmax", "csum"]))
def test_incremental_decode_equals_a_full_decode(seed, perm, objective):
    """``resume`` from a solution of another list that agrees on a prefix gives exactly the full
    decode of the new list."""
    inst, dec = _decoder(seed, objective)
    if dec is None:
        return
    T = inst.n_tasks
    order = np.array(perm.sample(range(T), T), dtype=np.int64)
    pref = np.full((T, inst.n_skills), -1, dtype=np.int64)
    old = dec.full(order, pref)
    p = perm.randrange(T)
    new = order.copy()
    tail = new[p:].tolist()
    perm.shuffle(tail)
    new[p:] = tail
    inc = dec.resume(old, new, pref, p, T)
    ref = dec.full(new, pref)
    assert inc is not None and ref is not None
    assert inc.value == ref.value and inc.second == ref.second
    np.testing.assert_array_equal(inc.agent, ref.agent)
    assert inc.picks == ref.picks


def test_summarize_numbers_against_rows_by_hand():
    """Two instances, three methods; every number of the summary computed by hand."""
    from matap.bench.report import summarize

    def row(inst, m, value, bound="", status="feasible", t="1.0"):
        return {"instance": inst, "method": m, "objective": "cmax", "value": str(value),
                "bound": str(bound), "status": status, "time_s": t}

    rows = [
        row("a", "fcfs", 100.0, t="0.5"), row("a", "lpt", 90.0, t="0.25"),
        row("a", "cpsat", 80.0, bound=80.0, status="optimal", t="2"),
        row("b", "fcfs", 200.0), row("b", "lpt", 220.0),
        row("b", "cpsat", 190.0, bound=150.0, t="3"),
        {**row("x", "fcfs", 1.0), "objective": "csum"},  # another objective: left out
    ]
    s = summarize(rows, "cmax")
    assert list(s) == ["fcfs", "lpt", "cpsat"]
    # fcfs: mean (100+200)/2; change 0; gaps (100-80)/80=25%, (200-150)/150=33.33%
    assert s["fcfs"]["n"] == 2 and s["fcfs"]["solved"] == 2
    assert s["fcfs"]["mean"] == pytest.approx(150.0)
    assert s["fcfs"]["change"] == pytest.approx(0.0)
    assert s["fcfs"]["gap"] == pytest.approx((25.0 + 100.0 / 3) / 2)
    assert s["fcfs"]["worst_gap"] == pytest.approx(100.0 / 3)
    assert s["fcfs"]["time"] == pytest.approx(1.5) and s["fcfs"]["optimal"] == 0
    # lpt: change (-10%, +10%) -> 0; gaps 12.5%, 46.67%
    assert s["lpt"]["mean"] == pytest.approx(155.0)
    assert s["lpt"]["change"] == pytest.approx(0.0)
    assert s["lpt"]["gap"] == pytest.approx((12.5 + 70.0 / 1.5) / 2)
    assert s["lpt"]["worst_gap"] == pytest.approx(70.0 / 1.5)
    assert s["lpt"]["time"] == pytest.approx(1.25)
    # cpsat: change (-20%, -5%); gaps 0, 26.67%; one proven optimum
    assert s["cpsat"]["change"] == pytest.approx(-12.5)
    assert s["cpsat"]["gap"] == pytest.approx((0.0 + 40.0 / 1.5) / 2)
    assert s["cpsat"]["optimal"] == 1 and s["cpsat"]["time"] == pytest.approx(5.0)
