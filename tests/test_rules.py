"""The dispatching rules (heuristics/rules.py): feasibility everywhere, known optimal cases, the
ticket order, the E5 counterexamples and the CLI round trip."""

from __future__ import annotations

import copy
import json
from collections import deque

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from matap import methods as registry
from matap.cli import main
from matap.formulations.enum import solve as enum_solve
from matap.heuristics._tickets import tickets
from matap.heuristics.rules import READINGS, RULES, decode, decode_insert, priority_order, solve_rule
from matap.instance import Instance
from matap.mdp import DeadEnd, InfeasibleInstance, State
from matap.plan import evaluate
from matap.randgen import random_instance, random_instance_dict

OBJECTIVES = ("cmax", "csum")
VARIANTS = [r if rd == "insert" else f"{r}-{rd}" for rd in READINGS for r in RULES]
CHOICES = ("join", "arrival")


# ---------------------------------------------------------------- instance builders
def _doc(skills, agents, tasks, precedence=(), transfer=None, initial=None, ready=None):
    """A matap-instance/1 document: agents = list of (id, skill), tasks = list of
    (id, duration, skills, ticket or None); zero transfer times unless given."""
    T = len(tasks)
    return {
        "format": "matap-instance/1",
        "name": "test",
        "skills": list(skills),
        "agents": [
            {"id": a, "skill": s, "ready": float((ready or {}).get(a, 0.0)), "next": None}
            for a, s in agents
        ],
        "tasks": [
            {"id": t, "duration": float(d), "skills": list(sk),
             **({"ticket": k} if k is not None else {})}
            for t, d, sk, k in tasks
        ],
        "transfer": transfer or {s: [[0.0] * T for _ in range(T)] for s in skills},
        "initial_transfer": initial or {a: [0.0] * T for a, _ in agents},
        "precedence": [{"skill": s, "before": u, "after": v} for s, u, v in precedence],
    }


def counterexample(n_y: int = 2) -> Instance:
    """Claim E5's counterexample: skills X, Y; one X agent, ``n_y`` Y agents; tasks A, B, C all
    need X and Y; chains X: A -> B and Y: C -> B. Taking A first dead-ends (C then needs the X
    agent, which is bound to B). With one Y agent no plan exists at all."""
    agents = [("x0", "X")] + [(f"y{i}", "Y") for i in range(n_y)]
    tasks = [(t, d, ["X", "Y"], None) for t, d in (("A", 2), ("B", 3), ("C", 1))]
    return Instance.from_dict(_doc("XY", agents, tasks, [("X", "A", "B"), ("Y", "C", "B")]))


def parallel_machines(durations, m: int) -> Instance:
    """One skill, ``m`` identical agents (ready 0), no transfer times, independent tasks."""
    agents = [(f"M{i}", "M") for i in range(m)]
    tasks = [(f"j{i}", d, ["M"], None) for i, d in enumerate(durations)]
    return Instance.from_dict(_doc("M", agents, tasks))


def _check_result(inst: Instance, res, objective: str) -> None:
    """The evaluator judges the plan; the reported value is its objective."""
    if res.status == "infeasible":
        assert res.plan is None and res.value is None
        with pytest.raises(InfeasibleInstance):
            State(inst, safe=True)
        return
    assert res.status == "feasible"
    sch = evaluate(inst, res.plan)
    assert sch.feasible, sch.reason
    assert res.value == pytest.approx(sch.objective(objective), rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------- feasibility everywhere
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several", "any"]),
       rule=st.sampled_from(RULES), objective=st.sampled_from(OBJECTIVES))
def test_every_rule_returns_a_feasible_plan(seed, chains, rule, objective):
    inst = random_instance(seed, n_tasks=(1, 9), chain_skills=chains, p_link=0.6)
    _check_result(inst, solve_rule(inst, objective, rule), objective)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several", "any"]),
       objective=st.sampled_from(OBJECTIVES), grouped=st.booleans())
def test_every_variant_and_agent_choice_is_feasible(seed, chains, objective, grouped):
    """All nine registry variants, both agent choices, on random instances of every shape
    (several linked skills, initial ``next``, agent transfer matrices, zero times, tickets as
    blocks or as arbitrary components): the registry's evaluator accepts every plan."""
    inst = random_instance(seed, n_tasks=(1, 9), chain_skills=chains, p_link=0.6,
                           group_size=3 if grouped else None)
    for name in VARIANTS:
        for choice in CHOICES:
            try:
                res = registry.solve(name, inst, objective, agent_choice=choice)
            except InfeasibleInstance:  # pragma: no cover - the rules report it as a status
                raise
            _check_result(inst, res, objective)


@pytest.mark.parametrize("seed", [3, 11])
@pytest.mark.parametrize("agents", [None, {"DR": 4, "HW": 4, "WR": 2, "WS": 1}])
def test_every_variant_is_feasible_on_datacenter_instances(seed, agents):
    from matap.datacenter import generate

    inst = generate(12, seed=seed, agents=agents, stagger=5.0)
    for name in VARIANTS:
        for choice in CHOICES:
            _check_result(inst, registry.solve(name, inst, "cmax", agent_choice=choice), "cmax")


def test_unknown_reading_or_agent_choice_names_the_value():
    inst = parallel_machines([1, 2], 1)
    with pytest.raises(ValueError, match="reading"):
        solve_rule(inst, "cmax", "fcfs", reading="sideways")
    with pytest.raises(ValueError, match="agent_choice"):
        solve_rule(inst, "cmax", "fcfs", agent_choice="random")


# ---------------------------------------------------------------- insertion: the timetable
def _bindings(inst: Instance, placed: dict[int, tuple[int, ...]], t: int):
    """Independent oracle of the allowed agents of t per required skill, from the placements
    so far: the agent of t's s-predecessor or the agent whose initial ``next`` is t (forced);
    else every agent of s not bound (no placed task of it with an unplaced s-successor, no
    unplaced initial ``next``). Returns (skill, agents, after_last_only) per required skill."""
    out = []
    for s in np.flatnonzero(inst.required[t]).tolist():
        u = int(inst.pred[s, t])
        forced = None
        if u >= 0:
            forced = next(a for a in placed[u] if inst.agent_skill[a] == s)
        for a in np.flatnonzero(inst.next_task == t).tolist():
            if inst.agent_skill[a] == s:
                forced = a
        if forced is not None:
            out.append((s, [forced], True))
            continue
        free = []
        for a in np.flatnonzero(inst.agent_skill == s).tolist():
            nt = int(inst.next_task[a])
            if nt >= 0 and nt not in placed:
                continue
            if any(a in ag and inst.succ[s, u] >= 0 and int(inst.succ[s, u]) not in placed
                   for u, ag in placed.items()):
                continue
            free.append(a)
        out.append((s, free, bool(inst.succ[s, t] >= 0)))
    return out


def _fits(inst: Instance, snap, a: int, pos: int, t: int, y: float) -> bool:
    """Brute-force timetable check: does t, started at y at position ``pos`` of agent a's
    timetable ``snap[a]`` (a list of (task, start, end)), leave every task where it was? The
    agent must reach t in time, reach its next task in time, not split one of its chains or
    come before its initial ``next``, and not go in front of a task starting at y."""
    seq = snap[a]
    m = inst.agent_transfer(a)
    d = float(inst.duration[t])
    s = int(inst.agent_skill[a])
    if pos == 0:
        if inst.next_task[a] >= 0 and seq:
            return False
        arrive = float(inst.ready[a] + inst.initial_transfer[a, t])
    else:
        u, _, zu = seq[pos - 1]
        if inst.succ[s, u] >= 0 and inst.succ[s, u] != t:
            return False
        arrive = zu + float(m[u, t])
    if y < arrive - 1e-9:
        return False
    if pos < len(seq):
        v, yv, _ = seq[pos]
        if y + d + float(m[t, v]) > yv + 1e-9 or y >= yv - 1e-12:
            return False
    return True


def _earliest_by_brute_force(inst, snap, t, allowed):
    """Earliest start of t over every agent per skill and every position, and per skill the
    agents that can be there then (candidate starts: every arrival time)."""
    cands = set()
    for _, agents, last in allowed:
        for a in agents:
            seq = snap[a]
            for pos in ([len(seq)] if last else range(len(seq) + 1)):
                if pos == 0:
                    cands.add(float(inst.ready[a] + inst.initial_transfer[a, t]))
                else:
                    u, _, zu = seq[pos - 1]
                    cands.add(zu + float(inst.agent_transfer(a)[u, t]))
    for y in sorted(cands):
        ok = []
        for _, agents, last in allowed:
            fit = [a for a in agents
                   if any(_fits(inst, snap, a, pos, t, y)
                          for pos in ([len(snap[a])] if last else range(len(snap[a]) + 1)))]
            ok.append(fit)
        if all(ok):
            return y, ok
    raise AssertionError("no start found")  # the last positions are unbounded


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6), chains=st.sampled_from(["one", "several"]),
       rule=st.sampled_from(RULES), grouped=st.booleans())
def test_insertion_never_delays_and_takes_the_earliest_fit(seed, chains, rule, grouped):
    """Property against a brute-force timetable check, after every placement: the tasks
    already placed keep their times; the new task starts at the earliest time that every
    required skill can meet without delaying anything (all agents, all positions tried); each
    skill got the lowest-index agent able to be there then; every agent's timetable is a valid
    timetable of its sequence; and the evaluator's times are never later than the internal
    ones."""
    doc = random_instance_dict(seed, n_tasks=(2, 10), chain_skills=chains, p_link=0.5,
                               integer=bool(seed % 2), group_size=3 if grouped else None)
    inst = Instance.from_dict(doc)
    try:
        state = State(inst, safe=True)
    except InfeasibleInstance:
        return
    snap = [[] for _ in range(inst.n_agents)]
    placed: dict[int, tuple[int, ...]] = {}
    times: dict[int, tuple[float, float]] = {}

    def check(t, tt):
        allowed = _bindings(inst, placed, t)
        y_star, ok = _earliest_by_brute_force(inst, snap, t, allowed)
        y = tt.start[t]
        assert y == pytest.approx(y_star, abs=1e-7)
        agents = [a for a in range(inst.n_agents) if t in tt.seq[a]]
        for (_, _, _), fit, a in zip(allowed, ok, agents, strict=True):
            assert a == min(fit)
        for u, (yu, zu) in times.items():  # nothing placed before moved
            assert (tt.start[u], tt.end[u]) == (yu, zu)
        times[t] = (tt.start[t], tt.end[t])
        placed[t] = tuple(agents)
        for a in range(inst.n_agents):  # a valid timetable of each agent's sequence
            seq = tt.seq[a]
            m = inst.agent_transfer(a)
            prev_end = float(inst.ready[a])
            for i, v in enumerate(seq):
                arrive = prev_end + (float(inst.initial_transfer[a, v]) if i == 0
                                     else float(m[seq[i - 1], v]))
                assert tt.start[v] >= arrive - 1e-7
                prev_end = tt.end[v]
            snap[a] = [(v, tt.start[v], tt.end[v]) for v in seq]

    tt, _ = decode_insert(state, priority_order(inst, rule)[0], "join", trace=check)
    assert len(times) == inst.n_tasks
    sch = evaluate(inst, tt.plan())
    assert sch.feasible, sch.reason
    start, end = tt.times()
    assert np.all(sch.end <= end + 1e-7)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_infeasible_status_agrees_with_exhaustive_search(seed):
    """Status ``infeasible`` exactly when the exhaustive oracle finds no plan at all."""
    inst = random_instance(seed, n_tasks=(2, 5), chain_skills="several", p_link=0.8,
                           agents_per_skill=(1, 2))
    oracle = enum_solve(inst, "cmax")
    assert oracle.status in ("optimal", "infeasible")
    for rule in RULES:
        res = solve_rule(inst, "cmax", rule)
        assert (res.status == "infeasible") == (oracle.status == "infeasible")
        if oracle.status == "optimal":
            assert res.value >= oracle.value - 1e-9


def test_rules_on_random_plain_dead_ends():
    """Random instances where the plain mask dead-ends along the rule's own list: the
    safe mode still completes them (and the fallback is what does it)."""
    found = 0
    for seed in range(400):
        inst = random_instance(seed, chain_skills="several")
        try:
            State(inst)
        except InfeasibleInstance:
            continue
        for rule in RULES:
            try:
                decode(State(inst, safe=False), priority_order(inst, rule)[0])
            except DeadEnd:
                found += 1
                res = solve_rule(inst, "csum", rule)
                _check_result(inst, res, "csum")
                assert res.meta["fallbacks"] >= 1
    assert found >= 3  # the scan does hit E5 counterexamples


# ---------------------------------------------------------------- the E5 counterexample
def test_counterexample_plain_list_dead_ends():
    inst = counterexample()
    order, _ = priority_order(inst, "fcfs")
    assert [inst.task_ids[t] for t in order] == ["A", "C", "B"]  # one ticket, topological
    with pytest.raises(DeadEnd):
        decode(State(inst, safe=False), order)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("objective", OBJECTIVES)
def test_counterexample_rules_feasible(rule, objective):
    inst = counterexample()
    res = solve_rule(inst, objective, rule)
    _check_result(inst, res, objective)
    assert res.meta["fallbacks"] >= 1
    # A cannot come first: C must open the Y chain before A binds the only X agent
    assert res.plan.sequences[0].tolist() == [inst.task_index[t] for t in ("C", "A", "B")]
    assert res.value == enum_solve(inst, objective).value  # only one plan shape exists


@pytest.mark.parametrize("rule", RULES)
def test_counterexample_with_labels_every_ticket_order(rule):
    """A, B, C as three labelled tickets: whatever order the rule picks, the plan is feasible."""
    doc = _doc("XY", [("x0", "X"), ("y0", "Y"), ("y1", "Y")],
               [("A", 2, ["X", "Y"], "kA"), ("B", 3, ["X", "Y"], "kB"),
                ("C", 1, ["X", "Y"], "kC")],
               [("X", "A", "B"), ("Y", "C", "B")])
    inst = Instance.from_dict(doc)
    for objective in OBJECTIVES:
        _check_result(inst, solve_rule(inst, objective, rule), objective)


@pytest.mark.parametrize("rule", RULES)
def test_no_plan_at_all_is_infeasible(rule):
    inst = counterexample(n_y=1)
    assert enum_solve(inst, "csum").status == "infeasible"
    res = solve_rule(inst, "csum", rule)
    assert res.status == "infeasible" and res.plan is None and res.value is None


# ---------------------------------------------------------------- known optimal cases
@settings(max_examples=30, deadline=None)
@given(durations=st.lists(st.integers(0, 9), min_size=1, max_size=6), m=st.integers(1, 3))
def test_spt_is_optimal_for_csum_on_identical_machines(durations, m):
    """P || sum C_j: SPT list scheduling is optimal (checked against the exhaustive oracle)."""
    inst = parallel_machines(durations, m)
    res = solve_rule(inst, "csum", "spt")
    _check_result(inst, res, "csum")
    assert res.value == pytest.approx(enum_solve(inst, "csum").value)


@settings(max_examples=30, deadline=None)
@given(durations=st.lists(st.integers(1, 9), min_size=1, max_size=6), m=st.integers(1, 3))
def test_lpt_and_fcfs_within_grahams_bounds_for_cmax(durations, m):
    """P || C_max: LPT <= (4/3 - 1/(3m)) OPT and any list schedule <= (2 - 1/m) OPT."""
    inst = parallel_machines(durations, m)
    opt = enum_solve(inst, "cmax").value
    lpt = solve_rule(inst, "cmax", "lpt").value
    fcfs = solve_rule(inst, "cmax", "fcfs").value
    assert opt - 1e-9 <= lpt <= (4 / 3 - 1 / (3 * m)) * opt + 1e-9
    assert opt - 1e-9 <= fcfs <= (2 - 1 / m) * opt + 1e-9
    if m == 1:
        assert lpt == pytest.approx(sum(durations))


# ---------------------------------------------------------------- ticket order
def hand_tickets() -> Instance:
    """Four labelled tickets on skills DR, HW (2 agents each); the aggregated processing time
    is the sum of durations plus the (here: agent-independent) DR link transfer:
    k0: L0 4 -> P0 3, link 3 => 10; k1: P1 2 => 2; k2: P2 9 => 9; k3: L3 1 -> P3 1, link 0 => 2.
    """
    ids = ["L0", "P0", "P1", "P2", "L3", "P3"]
    T = len(ids)
    dr = [[0.0] * T for _ in range(T)]
    dr[0][1] = 3.0  # L0 -> P0
    tasks = [("L0", 4, ["DR"], "k0"), ("P0", 3, ["DR", "HW"], "k0"), ("P1", 2, ["HW"], "k1"),
             ("P2", 9, ["DR", "HW"], "k2"), ("L3", 1, ["DR"], "k3"), ("P3", 1, ["DR", "HW"], "k3")]
    agents = [("DR0", "DR"), ("DR1", "DR"), ("HW0", "HW"), ("HW1", "HW")]
    doc = _doc(["DR", "HW"], agents, tasks, [("DR", "L0", "P0"), ("DR", "L3", "P3")],
               transfer={"DR": dr, "HW": [[0.0] * T for _ in range(T)]})
    return Instance.from_dict(doc)


EXPECTED_ORDER = {
    "fcfs": ["k0", "k1", "k2", "k3"],  # instance order
    "spt": ["k1", "k3", "k2", "k0"],  # 2, 2 (tie: instance order), 9, 10
    "lpt": ["k0", "k2", "k1", "k3"],  # 10, 9, 2, 2
}


def test_aggregated_processing_times():
    tk = tickets(hand_tickets())
    assert tk.names == ("k0", "k1", "k2", "k3")
    assert tk.processing.tolist() == pytest.approx([10.0, 2.0, 9.0, 2.0])


@pytest.mark.parametrize("rule", RULES)
def test_ticket_order_of_each_rule(rule):
    inst = hand_tickets()
    res = solve_rule(inst, "cmax", rule)
    _check_result(inst, res, "cmax")
    assert res.meta["ticket_order"] == EXPECTED_ORDER[rule]
    assert res.meta["fallbacks"] == 0
    # the MDP took the tasks ticket after ticket, each ticket in precedence order
    st_ = State(inst)
    decode(st_, priority_order(inst, rule)[0])
    taken = [inst.task_ids[t] for t, _ in st_.actions]
    expect = [t for k in EXPECTED_ORDER[rule] for t in ids_of(inst, k)]
    assert taken == expect


def ids_of(inst: Instance, ticket: str) -> list[str]:
    return [inst.task_ids[t] for t in range(inst.n_tasks) if inst.tickets[t] == ticket]


def test_linked_agent_is_kept_and_earliest_agent_chosen():
    """Every task gets, per skill, the agent that can start it earliest (DR1 is ready late)."""
    doc = copy.deepcopy(_doc(["DR"], [("DR0", "DR"), ("DR1", "DR")],
                             [("L", 2, ["DR"], "k"), ("P", 2, ["DR"], "k"),
                              ("Q", 1, ["DR"], "q")],
                             [("DR", "L", "P")], ready={"DR1": 1.0}))
    inst = Instance.from_dict(doc)
    res = solve_rule(inst, "csum", "fcfs")
    seqs = [s.tolist() for s in res.plan.sequences]
    assert seqs == [[0, 1], [2]]  # DR0 keeps the chain L -> P; Q goes to DR1 (free at 1 < 4)


def _components(inst: Instance) -> list[set[int]]:
    """Independent oracle: connected components of the precedence links (BFS)."""
    adj: list[set[int]] = [set() for _ in range(inst.n_tasks)]
    for s in range(inst.n_skills):
        for u in range(inst.n_tasks):
            v = int(inst.succ[s, u])
            if v >= 0:
                adj[u].add(v)
                adj[v].add(u)
    seen, comps = set(), []
    for t in range(inst.n_tasks):
        if t in seen:
            continue
        comp, q = {t}, deque([t])
        while q:
            u = q.popleft()
            for v in adj[u] - comp:
                comp.add(v)
                q.append(v)
        seen |= comp
        comps.append(comp)
    return comps


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_unlabelled_tickets_are_precedence_components(seed):
    doc = random_instance_dict(seed, n_tasks=(1, 10), p_link=0.5)
    inst = Instance.from_dict(doc)
    tk = tickets(inst)
    groups = [set(g.tolist()) for g in tk.groups]
    assert sorted(map(sorted, groups)) == sorted(map(sorted, _components(inst)))
    # ticket order of the instance: by first task; inside a ticket: topological
    firsts = [min(g) for g in groups]
    assert firsts == sorted(firsts)
    for g in tk.groups:
        pos = {t: i for i, t in enumerate(g.tolist())}
        for s in range(inst.n_skills):
            for u in g.tolist():
                v = int(inst.succ[s, u])
                if v >= 0:
                    assert pos[u] < pos[v]
    for rule in RULES:
        order, _ = priority_order(inst, rule)
        assert sorted(order.tolist()) == list(range(inst.n_tasks))
    # the rules' ticket order against processing times computed from the document itself:
    # durations plus, per link on skill s, the mean over the s-agents of their transfer time
    comps = sorted(_components(inst), key=min)
    tid = [t["id"] for t in doc["tasks"]]
    dur = {t["id"]: t["duration"] for t in doc["tasks"]}
    skill_of = {a["id"]: a["skill"] for a in doc["agents"]}
    own = doc.get("agent_transfer", {})
    proc = []
    for comp in comps:
        ids = {tid[t] for t in comp}
        p = sum(dur[i] for i in ids)
        for link in doc["precedence"]:
            if link["before"] in ids:
                u, v = tid.index(link["before"]), tid.index(link["after"])
                mats = [own[a] if a in own else doc["transfer"][link["skill"]]
                        for a, sk in skill_of.items() if sk == link["skill"]]
                p += sum(m[u][v] for m in mats) / len(mats)
        proc.append(p)
    assert tk.processing.tolist() == pytest.approx(proc)
    for rule, sign in (("spt", 1), ("lpt", -1)):
        expect = sorted(range(len(comps)), key=lambda k: (sign * proc[k], k))
        first = [inst.task_ids[min(c)] for c in comps]
        got = priority_order(inst, rule)[1]
        assert sorted(got) == sorted(first)
        # equal processing times (within rounding) may come in either order
        assert [round(proc[first.index(n)], 9) for n in got] == [round(proc[k], 9) for k in expect]


# ---------------------------------------------------------------- command line
@pytest.mark.parametrize("rule", RULES)
def test_cli_solve_then_evaluate(rule, tmp_path, capsys):
    inst = hand_tickets()
    ipath = tmp_path / "inst.json"
    inst.save(ipath)
    ppath = tmp_path / "p.json"
    assert main(["solve", str(ipath), "--method", rule, "--objective", "csum", "--json",
                 "--out", str(ppath)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == rule and out["status"] == "feasible" and out["bound"] is None
    assert out["plan"] == str(ppath)
    assert main(["evaluate", str(ipath), str(ppath), "--json"]) == 0
    ev = json.loads(capsys.readouterr().out)
    assert ev["feasible"] and ev["csum"] == pytest.approx(out["value"])


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_rules_on_full_size_datacenter_instances(seed):
    datacenter = pytest.importorskip("matap.datacenter")
    inst = datacenter.generate(40, seed=seed)
    for rule in RULES:
        for objective in OBJECTIVES:
            _check_result(inst, solve_rule(inst, objective, rule), objective)


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 10**6), rule=st.sampled_from(RULES))
def test_rules_feasible_on_larger_multi_chain_instances(seed, rule):
    inst = random_instance(seed, n_tasks=(8, 14), chain_skills="several", p_link=0.7,
                           agents_per_skill=(1, 3))
    _check_result(inst, solve_rule(inst, "csum", rule), "csum")
