"""The exact methods agree with each other and with the exhaustive oracle ``enum``.

The default run checks a fast subset of the sweep of :mod:`matap.bench.studies.agreement` (every shape:
chains on several skills, initial ``next``, zero times, two-decimal times, agent transfers) and
the infeasible instances; the full 200-instance sweep is the slow test below, or
``python -m matap.bench.studies.agreement --instances 200``.
"""

from __future__ import annotations

import pytest

from matap.bench.studies import agreement
from matap.mdp import InfeasibleInstance, State
from matap.randgen import random_instance


@pytest.mark.parametrize("k", range(12))
def test_fast_subset_agrees(k: int) -> None:
    shape, inst = agreement.sweep_instance(k, n_tasks=(3, 5), base_seed=500)
    for obj in ("cmax", "csum"):
        res, problems = agreement.check(inst, obj)
        assert not problems, f"{shape} instance {k} {obj}: {problems}"
        assert set(res) >= {"enum", "cpsat", "mip", "mip-highs"}


def _infeasible_instances(n: int) -> list:
    out = []
    seed = 0
    while len(out) < n and seed < 2000:
        inst = random_instance(seed, n_tasks=(3, 5), chain_skills="several", p_link=0.9,
                               p_next=0.6, agents_per_skill=(1, 2))
        try:
            State(inst, safe=True)
        except InfeasibleInstance:
            out.append(inst)
        seed += 1
    return out


def test_infeasible_instances_are_infeasible_for_all() -> None:
    insts = _infeasible_instances(3)
    assert len(insts) == 3  # randgen does produce infeasible instances
    for inst in insts:
        for obj in ("cmax", "csum"):
            res, problems = agreement.check(inst, obj)
            assert not problems, problems
            assert {r.status for r in res.values()} == {"infeasible"}
            assert all(r.plan is None for r in res.values())


@pytest.mark.slow
def test_full_sweep_200_instances() -> None:
    outs = agreement.run(200)
    bad = [(o.k, o.objective, o.problems) for o in outs if o.problems]
    assert not bad, bad[:5]
    assert any(o.results["enum"][0] == "infeasible" for o in outs)
