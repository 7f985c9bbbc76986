"""``matap export``: the written LP, read and solved by HiGHS directly (no matap in between),
has matap's optimum as its objective value, with and without ``--paper-form``.

Oracle: exhaustive search (``enum``) on random instances with ready times (so that csum's
constant, the sum of the ready times, is non-zero) and zero-length arcs (so that the no-circular-
wait rows matter)."""

from __future__ import annotations

import json
import re

import highspy
import pytest

from matap.cli import main
from matap.formulations import enum
from matap.instance import Instance
from matap.randgen import random_instance_dict


def _highs_value(path) -> float:
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("mip_abs_gap", 1e-9)
    assert h.readModel(str(path)) == highspy.HighsStatus.kOk
    h.run()
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    return float(h.getInfo().objective_function_value)


def _export(tmp_path, doc, objective, *flags, capsys=None):
    inst_path = tmp_path / "i.json"
    inst_path.write_text(json.dumps(doc))
    out = tmp_path / f"m{len(flags)}.lp"
    assert main(["export", str(inst_path), "--objective", objective, "--out", str(out), "--json",
                 *flags]) == 0
    return out


@pytest.mark.parametrize("objective", ["cmax", "csum"])
@pytest.mark.parametrize("seed", range(8))
def test_lp_solved_by_highs_equals_matap_value(tmp_path, capsys, objective, seed):
    doc = random_instance_dict(seed, n_tasks=(3, 5), p_ready=0.9, zero_times=seed % 3 == 0)
    inst = Instance.from_dict(doc)
    ref = enum.solve(inst, objective)
    if ref.status == "infeasible":
        pytest.skip("no feasible plan for this draw")
    for flags in ((), ("--paper-form",), ("--upper-bound",)):
        lp = _export(tmp_path, doc, objective, *flags)
        info = json.loads(capsys.readouterr().out)
        assert _highs_value(lp) == pytest.approx(ref.value, abs=1e-4), flags  # MIP tolerances
        text = lp.read_text()
        if "--paper-form" in flags:
            assert info["paper_form"] and info["valid_rows"] == 0 and info["symmetry_rows"] == 0
            assert not re.search(r"^\s*(v|sym)_", text, re.M)
        if "--upper-bound" not in flags:
            assert info["upper_bound"] is None


def test_csum_constant_is_in_the_file(tmp_path, capsys):
    doc = random_instance_dict(1, n_tasks=3, p_ready=1.0)
    inst = Instance.from_dict(doc)
    lp = _export(tmp_path, doc, "csum", "--paper-form")
    assert json.loads(capsys.readouterr().out)["objective_constant"] == pytest.approx(
        float(inst.ready.sum()))
    assert re.search(r"^OBJ:.*ready_sum", lp.read_text(), re.M)


def test_upper_bound_conflicts_with_paper_form(tmp_path, capsys):
    doc = random_instance_dict(1, n_tasks=3)
    p = tmp_path / "i.json"
    p.write_text(json.dumps(doc))
    rc = main(["export", str(p), "--objective", "cmax", "--out", str(tmp_path / "m.lp"),
               "--paper-form", "--upper-bound"])
    err = capsys.readouterr().err
    assert rc == 2 and "--upper-bound" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.lp").exists()
