"""The data-center generator: validity, determinism, counts, mix, geometry, durations, CLI, docs."""

from __future__ import annotations

import dataclasses
import heapq
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from matap import datacenter as dc
from matap.cli import main
from matap.commands._dcflags import parse_agents, parse_mix
from matap.errors import MatapInputError
from matap.instance import Instance
from matap.jsonio import write_json
from matap.mdp import State, rollout

ROOT = Path(__file__).resolve().parent.parent
P = dc.DatacenterParams()
CHAINS = {"install": ["load", "process"], "replace": ["load", "process", "unload"],
          "repair": ["load", "process", "unload"], "decommission": ["process", "unload"]}


@pytest.fixture(scope="module")
def many() -> list[Instance]:
    """200 default instances of 40 tickets (seeds 0..199)."""
    return [dc.generate(40, seed=s) for s in range(200)]


# ----------------------------------------------------------------------------- structure
@pytest.mark.parametrize("n, agents, seed", [
    (1, None, 0), (6, {"DR": 2, "HW": 2, "WR": 1, "WS": 1}, 1), (40, None, 7),
    (13, {"DR": 1, "HW": 1, "WR": 1, "WS": 1}, 5), (25, {"DR": 10, "HW": 10}, 3),
])
def test_structure_of_generated_instances(n, agents, seed):
    doc = dc.generate_dict(n, agents=agents, seed=seed)
    inst = Instance.from_dict(doc)  # validates every rule of formats.md
    counts = {**dc.DEFAULT_AGENTS, **(agents or {})}
    assert inst.skills == ("DR", "HW", "WR", "WS")
    assert list(inst.agent_ids) == [f"{s}{i}" for s in dc.SKILLS for i in range(counts[s])]
    assert np.all(inst.ready == 0) and np.all(inst.next_task == -1)
    tickets = doc["meta"]["tickets"]
    assert [t["id"] for t in tickets] == [f"k{i}" for i in range(n)]
    # tasks listed ticket by ticket, in chain order, with ids, labels and skills as specified
    expect_ids, expect_kinds, expect_tickets = [], [], []
    for t in tickets:
        for kind in CHAINS[t["type"]]:
            expect_ids.append(f"{t['id']}.{kind[0].upper()}")
            expect_kinds.append(kind)
            expect_tickets.append(t["id"])
        assert t["tasks"] == expect_ids[-len(CHAINS[t["type"]]):]
    assert list(inst.task_ids) == expect_ids
    assert list(inst.kinds) == expect_kinds and list(inst.tickets) == expect_tickets
    for j, kind in enumerate(inst.kinds):
        want = {"DR", "HW"} if kind == "process" else {"DR", "WR", "WS"}
        assert {inst.skills[s] for s in inst.task_skills[j]} == want
    # precedence: on DR only, exactly along each ticket's chain
    links = {(p["skill"], p["before"], p["after"]) for p in doc["precedence"]}
    want_links = {("DR", a, b) for t in tickets
                  for a, b in zip(t["tasks"], t["tasks"][1:], strict=False)}
    assert links == want_links
    assert len(doc["precedence"]) == len(want_links)
    # durations positive, transfer matrices square, zero diagonal
    assert np.all(inst.duration > 0)
    for s in range(4):
        assert np.all(np.diag(inst.transfer[s]) == 0)


def test_document_round_trips_exactly():
    """What generate_dict writes is the canonical form: from_dict(doc).to_dict() == doc."""
    for seed in range(3):
        doc = dc.generate_dict(12, seed=seed, stagger=20.0)
        assert Instance.from_dict(doc).to_dict() == doc


def test_meta_records_parameters_seed_and_locations():
    params = P.replace(door_s=9.0, mix=(1.0, 1.0, 1.0, 1.0))
    doc = dc.generate_dict(10, seed=42, params=params, stagger=5.0,
                           agents={"DR": 3, "HW": 2, "WR": 1, "WS": 1})
    meta = json.loads(json.dumps(doc["meta"]))  # as read back from a file
    assert meta["seed"] == 42 and meta["n_tickets"] == 10 and meta["stagger"] == 5.0
    assert meta["agents"] == {"DR": 3, "HW": 2, "WR": 1, "WS": 1}
    assert dc.DatacenterParams.from_meta(meta["params"]) == params
    assert set(meta["params"]) == {f.name for f in dataclasses.fields(dc.DatacenterParams)}
    names = meta["nodes"]["names"]
    for t in meta["tickets"]:
        assert t["room"] in names and 0 <= t["aisle"] < P.aisles_per_room
        assert 0 <= t["rack"] < P.racks_per_aisle
        assert t["floor"] == meta["nodes"]["floor"][names.index(t["room"])]
    for j, task in enumerate(doc["tasks"]):
        place = names[meta["task_node"][j]]
        ticket = meta["tickets"][int(task["ticket"][1:])]
        assert place == (ticket["room"] if task["kind"] == "process" else "WS")
    assert [names[k] for k in meta["agent_node"]] == (
        ["DR_HOME"] * 3 + ["STAGING"] * 2 + ["WS"] * 2)


# ----------------------------------------------------------------------------- determinism
def test_same_arguments_same_bytes(tmp_path):
    a = write_json(dc.generate_dict(40, seed=9, stagger=3.0), tmp_path / "a.json", indent=None)
    b = write_json(dc.generate_dict(40, seed=9, stagger=3.0), tmp_path / "b.json", indent=None)
    assert a.read_bytes() == b.read_bytes()
    c = write_json(dc.generate_dict(40, seed=10, stagger=3.0), tmp_path / "c.json", indent=None)
    assert c.read_bytes() != a.read_bytes()


def test_cli_is_deterministic_and_names_files(tmp_path):
    for out in ("i.json", "j.json"):
        assert main(["generate", "--tickets", "6", "--agents", "DR=2,HW=2,WR=1,WS=1",
                     "--seed", "1", "--out", str(tmp_path / out)]) == 0
    assert (tmp_path / "i.json").read_bytes() == (tmp_path / "j.json").read_bytes()
    assert main(["generate", "--tickets", "4", "--seed", "3", "--count", "3",
                 "--out", str(tmp_path / "many")]) == 0
    files = sorted(p.name for p in (tmp_path / "many").iterdir())
    assert files == ["dc-4t-s3.json", "dc-4t-s4.json", "dc-4t-s5.json"]
    for f in files:
        inst = Instance.load(tmp_path / "many" / f)
        assert inst.name == f[:-len(".json")]
        assert inst.meta["seed"] == int(f[len("dc-4t-s"):-len(".json")])
        # the file of seed s is the single instance of seed s
        assert inst.to_dict() == dc.generate_dict(4, seed=inst.meta["seed"])
    gz = tmp_path / "g.json.gz"
    assert main(["generate", "--tickets", "3", "--out", str(gz)]) == 0
    assert gz.read_bytes()[:2] == b"\x1f\x8b" and Instance.load(gz).n_tasks >= 6


def test_stagger_draws_ready_times_and_keeps_the_tickets():
    base = dc.generate_dict(20, seed=4)
    st_ = dc.generate_dict(20, seed=4, stagger=30.0)
    ready = np.array([a["ready"] for a in st_["agents"]])
    assert np.all((ready >= 0) & (ready <= 30)) and len(set(ready.tolist())) > 5
    assert st_["tasks"] == base["tasks"] and st_["transfer"] == base["transfer"]


# ----------------------------------------------------------------------------- counts and mix
def test_task_count_range(many):
    n = np.array([i.n_tasks for i in many])
    # every instance: 2 tasks per ticket, one more per replace or repair ticket
    for inst, k in zip(many, n, strict=True):
        types = inst.meta["ticket_types"]
        assert k == 2 * 40 + types["replace"] + types["repair"]
    assert 98 <= n.mean() <= 102
    assert np.mean((n >= 90) & (n <= 110)) >= 0.98
    big = [dc.generate_dict(200, seed=s) for s in range(5)]
    assert all(460 <= len(d["tasks"]) <= 540 for d in big)


def test_ticket_kind_mix_and_servers(many):
    types = [t["type"] for inst in many for t in inst.meta["tickets"]]
    n = len(types)
    for ty, share in zip(dc.TICKET_TYPES, (0.45, 0.30, 0.20, 0.05), strict=True):
        freq = types.count(ty) / n
        assert abs(freq - share) < 4 * np.sqrt(share * (1 - share) / n), (ty, freq)
    servers = [t["items"] for inst in many for t in inst.meta["tickets"] if t["type"] != "repair"]
    counts = np.bincount(servers, minlength=5)[1:] / len(servers)
    expect = list(P.servers_p) + [0.0] * (4 - len(P.servers_p))
    assert np.allclose(counts, expect, atol=0.02)
    assert all(t["items"] == 1 for inst in many for t in inst.meta["tickets"]
               if t["type"] == "repair")


def test_mix_flag():
    assert parse_mix("install=45,replace=30,repair=20,decommission=5") == P.mix
    only = P.replace(mix=parse_mix("decommission=1"))
    doc = dc.generate_dict(30, seed=0, params=only)
    assert {t["type"] for t in doc["meta"]["tickets"]} == {"decommission"}
    assert len(doc["tasks"]) == 60 and doc["meta"]["params"]["mix"] == [0, 0, 0, 1]
    mature = P.replace(mix=parse_mix("install=25,replace=45,repair=25,decommission=5"))
    types = [t["type"] for s in range(40)
             for t in dc.generate_dict(40, seed=s, params=mature)["meta"]["tickets"]]
    assert abs(types.count("replace") / len(types) - 0.45) < 0.04


# ----------------------------------------------------------------------------- geometry
def _dijkstra(fac: dc.Facility, src: int, speed: float) -> np.ndarray:
    """Independent oracle: Dijkstra over the facility's edge list."""
    n = len(fac.names)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for i, j, m, c, _ in fac.edges:
        w = m / (60 * speed) + c
        adj[i].append((j, w))
        adj[j].append((i, w))
    dist = np.full(n, np.inf)
    dist[src] = 0.0
    heap = [(0.0, src)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v, w in adj[u]:
            if d + w < dist[v]:
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return dist


def test_floyd_warshall_matches_dijkstra_and_rides_follow_floors():
    for params in (P, P.replace(floors=4, rooms=10, elevator_x_m=(120.0,), staging_floor=2)):
        fac = dc.facility(params)
        for skill, v in (("DR", params.dr_speed_mps), ("HW", params.hw_mean_speed_mps)):
            for src in range(len(fac.names)):
                assert np.allclose(fac.time[skill][src], _dijkstra(fac, src, v))
            differ = fac.floor[:, None] != fac.floor[None, :]
            assert np.array_equal(fac.rides[skill], differ.astype(int))
        assert len(fac.room_floor) == params.rooms
        assert np.bincount(fac.room_floor).tolist() == list(params.rooms_per_floor)


def _rack_xy(t: dict) -> tuple[float, float]:
    """Position of a ticket's rack relative to its room door (hand formula)."""
    x = (t["aisle"] + 0.5) * P.aisle_pitch_m - P.aisles_per_room * P.aisle_pitch_m / 2
    return x, (t["rack"] + 0.5) * P.rack_width_m


def test_transfer_times_by_hand():
    """Legs recomputed from the layout with a pen: a floor-0 room and a floor-2 room."""
    inst = dc.generate(40, seed=11)
    fac = dc.facility(P)
    v = 60 * P.dr_speed_mps
    door, dock = P.door_s / 60, P.dock_min
    checked = set()
    for t in inst.meta["tickets"]:
        if t["type"] != "install" or t["floor"] in checked:
            continue
        checked.add(t["floor"])
        u, w = inst.task_index[t["tasks"][0]], inst.task_index[t["tasks"][1]]
        x_door = fac.room_x[int(t["room"][1:])]
        ax, ay = _rack_xy(t)
        rides = int(t["floor"] != 0)
        if rides:  # walk to the nearer elevator bank on floor 0, ride, walk to the door
            bank = min(P.elevator_x_m, key=lambda e: abs(e - P.warehouse_door_x_m)
                       + abs(x_door - e))
            corridor = abs(bank - P.warehouse_door_x_m) + abs(x_door - bank)
        else:
            corridor = abs(x_door - P.warehouse_door_x_m)
        metres = P.workstation_depth_m + corridor + P.room_door_depth_m + abs(ax) + ay
        ride = P.elevator_first_floor_min + P.elevator_extra_floor_min * (t["floor"] - 1)
        want = (metres / v + 2 * door + rides * ride + dock) * P.travel_scale
        assert inst.transfer[0][u, w] == pytest.approx(want, abs=0.006)
        assert inst.transfer[0][w, u] == inst.transfer[0][u, w]
        # HW from the staging point (floor 0, same corridor)
        hw_v = 60 * P.hw_mean_speed_mps
        if not rides:
            metres = P.staging_depth_m + abs(x_door - P.staging_x_m) + P.room_door_depth_m \
                + abs(ax) + ay
            hw = inst.agents_of_skill[1][0]
            assert inst.initial_transfer[hw, w] == pytest.approx(
                (metres / hw_v + door) * P.travel_scale, abs=0.006)
    assert checked >= {0, 1, 2}


def _triangle_violation(m: np.ndarray) -> float:
    """max over u, v, w of m[u, w] - m[u, v] - m[v, w]."""
    return float((m[:, None, :] - m[:, :, None] - m[None, :, :]).max())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_transfer_times_are_consistent(seed):
    inst = dc.generate(40, seed=seed)
    tol = 1.5 * 10 ** -P.decimals  # rounding of three entries
    for s in (0, 1):
        m = inst.transfer[s]
        assert np.array_equal(m, m.T)
        assert _triangle_violation(m) <= tol
        # initial transfers: start -> w no longer than start -> v -> w
        for a in inst.agents_of_skill[s]:
            init = inst.initial_transfer[a]
            assert (init[None, :] - init[:, None] - m).max() <= tol
    proc = [j for j, k in enumerate(inst.kinds) if k == "process"]
    at_ws = [j for j, k in enumerate(inst.kinds) if k != "process"]
    dr = inst.transfer[0]
    assert np.all(dr[np.ix_(at_ws, at_ws)] == 0)  # one workstation area for the DR
    # near racks are near: within one room faster than to any rack on another floor
    tickets = {t["id"]: t for t in inst.meta["tickets"]}
    where = [(tickets[inst.tickets[j]]["room"], tickets[inst.tickets[j]]["floor"]) for j in proc]
    same_room = [dr[proc[i], proc[k]] for i in range(len(proc)) for k in range(len(proc))
                 if i != k and where[i][0] == where[k][0]]
    other_floor = [dr[proc[i], proc[k]] for i in range(len(proc)) for k in range(len(proc))
                   if where[i][1] != where[k][1]]
    assert same_room and other_floor and max(same_room) < min(other_floor)
    # WS legs stay within the spec's 2-7 minutes (derived [D]), times the calibrated travel scale
    legs = dr[np.ix_(at_ws, proc)] / P.travel_scale
    assert 1.5 <= legs.min() and legs.max() <= 7.0 + 0.01
    assert np.all(inst.transfer[2] == P.wr_changeover_min)
    assert np.all(inst.transfer[3] == P.ws_changeover_min)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), floors=st.integers(1, 5), per_floor=st.integers(1, 6),
       door=st.floats(0, 20), first=st.floats(0.5, 3), extra=st.floats(0, 1))
def test_consistency_holds_for_other_layouts(seed, floors, per_floor, door, first, extra):
    params = P.replace(floors=floors, rooms=floors * per_floor, door_s=door,
                       elevator_first_floor_min=first, elevator_extra_floor_min=extra,
                       staging_floor=floors - 1, aisles_per_room=4)
    inst = dc.generate(15, seed=seed, params=params)
    for s in (0, 1):
        assert _triangle_violation(inst.transfer[s]) <= 0.015


# ----------------------------------------------------------------------------- durations
def test_durations_follow_the_trips_and_the_medians(many):
    p = P
    trip_lo = 2 * p.shelf_distance_m[0] / 60 + 2 * p.shelf_height_m[0] / 18 + 2 * p.wr_pick_min
    trip_hi = 2 * p.shelf_distance_m[1] / 60 + 2 * p.shelf_height_m[1] / 18 + 2 * p.wr_pick_min
    trip_mean = (2 * np.mean(p.shelf_distance_m) / (60 * p.wr_speed_mps)
                 + 2 * np.mean(p.shelf_height_m) / (60 * p.wr_lift_mps) + 2 * p.wr_pick_min)
    per_server, proc = [], {"install": [], "replace": [], "decommission": []}
    for inst in many[:100]:
        for t in inst.meta["tickets"]:
            idx = [inst.task_index[x] for x in t["tasks"]]
            hand = p.handover_part_min if t["type"] == "repair" else p.handover_server_min
            for j in idx:
                d = inst.duration[j]
                if inst.kinds[j] == "process":
                    if t["type"] in proc:
                        proc[t["type"]].append((d - p.check_min) / t["items"])
                    else:
                        assert d > p.check_min
                    continue
                n = t["items"]
                assert n * (trip_lo + hand) - 0.01 <= d <= n * (trip_hi + hand) + 0.01
                if t["type"] != "repair":
                    per_server.append(d / n - hand)
    assert np.mean(per_server) == pytest.approx(trip_mean, abs=0.03)
    assert 1.8 <= trip_mean <= 2.1  # "about 2.0 min per server" [D]
    for ty, median in (("install", 20), ("replace", 30), ("decommission", 15)):
        x = np.asarray(proc[ty])
        assert np.median(x) == pytest.approx(median, rel=0.12 if ty == "decommission" else 0.05)
        assert np.std(np.log(x)) == pytest.approx(P.process_sigma, abs=0.05)


def test_generated_instances_are_feasible():
    """The construction MDP completes every small generated instance (a feasible plan)."""
    for seed in range(5):
        inst = dc.generate(8, seed=seed, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1})
        state = State(inst)

        def earliest(s: State) -> tuple[int, tuple[int, ...]]:
            t = int(np.flatnonzero(s.valid_tasks())[0])
            return t, s.earliest_agents(t)

        assert rollout(state, earliest).done


# ----------------------------------------------------------------------------- flags and CLI
@pytest.mark.parametrize("text, message", [
    ("DR=8,XX=2", 'unknown skill "XX"'), ("DR=0", "DR must be >= 1"), ("DR8", "SKILL=COUNT"),
    ("DR=2,DR=3", "given twice"), ("HW=two", "HW must be an integer"),
])
def test_bad_agents(text, message):
    with pytest.raises(MatapInputError, match=re.escape(message)) as e:
        parse_agents(text)
    assert str(e.value).startswith("--agents: ") and "\n" not in str(e.value)


def test_agents_defaults_and_partial():
    assert parse_agents(None) == dc.DEFAULT_AGENTS
    assert parse_agents("dr=10,HW=10") == {"DR": 10, "HW": 10, "WR": 3, "WS": 2}


@pytest.mark.parametrize("text, message", [
    ("install=1,upgrade=2", 'unknown ticket type "upgrade"'), ("install=-1", ">= 0"),
    ("install=0", "must not all be 0"), ("install", "TYPE=SHARE"),
])
def test_bad_mix(text, message):
    with pytest.raises(MatapInputError, match=re.escape(message)):
        parse_mix(text)


def test_bad_params():
    with pytest.raises(MatapInputError, match="params.servers_p"):
        P.replace(servers_p=(0.2, 0.2, 0.2, 0.2, 0.2))  # 5 servers do not fit on a DR
    with pytest.raises(MatapInputError, match="params.aisles_per_room"):
        P.replace(aisles_per_room=20)
    with pytest.raises(MatapInputError, match="params.door_s"):
        P.replace(door_s=-1.0)
    with pytest.raises(MatapInputError, match="meta.params.bogus"):
        dc.DatacenterParams.from_meta({"bogus": 1})


@pytest.mark.parametrize("args, message", [
    (["--tickets", "0"], "--tickets: must be >= 1"),
    (["--agents", "XX=3"], '--agents: unknown skill "XX"'),
    (["--count", "0"], "--count: must be >= 1"),
    (["--seed", "-1"], "--seed: must be an integer in 0.."),
    (["--variance", "medium"], "--variance:"),
    (["--stagger", "-2"], "--stagger:"),
    (["--mix", "install=x"], "--mix: install must be a number"),
    (["--profile", "fancy"], "--profile: unknown profile 'fancy' (known: paper, spec)"),
])
def test_cli_rejects_bad_flags_in_one_line(tmp_path, capsys, args, message):
    out = tmp_path / "x.json"
    assert main(["generate", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_cli_out_kinds(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    assert main(["generate", "--tickets", "2", "--out", str(tmp_path / "d")]) == 2
    assert "is a folder" in capsys.readouterr().err
    (tmp_path / "f.json").write_text("{}")
    assert main(["generate", "--tickets", "2", "--count", "2",
                 "--out", str(tmp_path / "f.json")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_cli_variance_writes_the_true_times(tmp_path):
    est, true = tmp_path / "e.json", tmp_path / "t.json"
    assert main(["generate", "--tickets", "10", "--seed", "2", "--out", str(est)]) == 0
    assert main(["generate", "--tickets", "10", "--seed", "2", "--variance", "low",
                 "--out", str(true)]) == 0
    a, b = Instance.load(est), Instance.load(true)
    assert b.name == "dc-10t-s2-low" and b.meta["realized"]["variance"] == "low"
    assert b.meta["realized"]["estimate"] == a.name and b.task_ids == a.task_ids
    assert not np.array_equal(a.duration, b.duration)


def test_generate_does_not_import_matplotlib_without_draw(tmp_path):
    code = ("import sys; from matap.cli import main; "
            f"main(['generate', '--tickets', '3', '--out', {str(tmp_path / 'x.json')!r}]); "
            "sys.exit(1 if 'matplotlib' in sys.modules or 'torch' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_draw(tmp_path, capsys):
    png, png2 = tmp_path / "f.png", tmp_path / "g.png"
    inst_path = tmp_path / "i.json"
    assert main(["generate", "--tickets", "12", "--seed", "5", "--out", str(inst_path),
                 "--draw", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert main(["draw", str(inst_path), "--out", str(png2)]) == 0
    assert png2.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    other = tmp_path / "o.json"
    write_json({**Instance.load(inst_path).to_dict(), "meta": {}}, other)
    capsys.readouterr()
    assert main(["draw", str(other), "--out", str(tmp_path / "h.png")]) == 2
    assert "meta.generator" in capsys.readouterr().err


# ----------------------------------------------------------------------------- docs
def test_docs_table_lists_every_parameter_with_default_and_mark():
    text = (ROOT / "docs" / "datacenter.md").read_text()
    rows = {m.group(1): (m.group(2).strip(), m.group(3).strip())
            for m in re.finditer(r"^\| `(\w+)` \| ([^|]*) \|[^|]*\| (\[[SDAC/]+\]) \|", text,
                                 re.MULTILINE)}
    for f in dataclasses.fields(dc.DatacenterParams):
        assert f.name in rows, f.name
        value = getattr(P, f.name)
        vals = value if isinstance(value, tuple) else (value,)
        assert rows[f.name][0] == ", ".join(f"{x:g}" for x in vals), f.name
        assert rows[f.name][1] == f"[{f.metadata['mark']}]", f.name
    assert set(rows) == {f.name for f in dataclasses.fields(dc.DatacenterParams)}


# ----------------------------------------------------------------------------- profiles
def test_profiles_differ_only_in_the_calibrated_fields():
    paper, spec = dc.PROFILES["paper"], dc.PROFILES["spec"]
    assert paper == dc.DatacenterParams()  # the dataclass defaults are the default profile
    moved = {f.name for f in dataclasses.fields(dc.DatacenterParams)
             if getattr(paper, f.name) != getattr(spec, f.name)}
    marked = {f.name for f in dataclasses.fields(dc.DatacenterParams) if f.metadata["mark"] == "C"}
    assert moved == marked == {"servers_p", "process_sigma", "travel_scale"}


def test_generate_defaults_to_the_paper_profile_and_cli_profile_flag(tmp_path):
    doc = dc.generate_dict(5, seed=4)
    assert doc["meta"]["profile"] == "paper" and doc["name"] == "dc-5t-s4"
    assert dc.params_of(doc) == dc.PROFILES["paper"]
    out = tmp_path / "d"
    assert main(["generate", "--tickets", "5", "--seed", "4", "--count", "1", "--out", str(out)]) == 0
    assert json.loads((out / "dc-5t-s4.json").read_text()) == json.loads(json.dumps(doc))
    assert main(["generate", "--tickets", "5", "--seed", "4", "--profile", "spec", "--count", "1",
                 "--out", str(out)]) == 0
    spec = json.loads((out / "dc-5t-spec-s4.json").read_text())
    assert spec["meta"]["profile"] == "spec"
    want = dc.generate_dict(5, seed=4, params=dc.PROFILES["spec"])
    assert spec == json.loads(json.dumps(want))


def test_travel_scale_multiplies_every_travel_time():
    base = dc.PROFILES["spec"]
    a = Instance.from_dict(dc.generate_dict(12, seed=3, params=base))
    b = Instance.from_dict(dc.generate_dict(12, seed=3, params=base.replace(travel_scale=2.5)))
    for s in (0, 1):  # DR, HW; rounding: 2.5 x 0.005 + 0.005
        np.testing.assert_allclose(b.transfer[s], 2.5 * a.transfer[s], atol=0.018)
    np.testing.assert_allclose(b.initial_transfer[:16], 2.5 * a.initial_transfer[:16], atol=0.018)
    np.testing.assert_array_equal(b.duration, a.duration)  # durations untouched
    np.testing.assert_array_equal(b.transfer[2:], a.transfer[2:])  # WR, WS changeovers


def test_version_1_params_read_with_travel_scale_1():
    meta = dc.PROFILES["spec"].to_meta()
    del meta["travel_scale"]
    assert dc.DatacenterParams.from_meta(meta) == dc.PROFILES["spec"]


def test_library_errors_name_the_key_not_a_flag():
    with pytest.raises(MatapInputError, match=r"^n_tickets: "):
        dc.generate_dict(0)
    with pytest.raises(MatapInputError, match=r"^agents\.WS: must be >= 1"):
        dc.generate_dict(3, agents={"WS": 0})
    with pytest.raises(MatapInputError, match=r"^stagger: "):
        dc.generate_dict(3, stagger=-1.0)
    with pytest.raises(MatapInputError, match=r"^profile: unknown profile 'x' \(known: paper, spec\)"):
        dc.profile("x")
    assert not hasattr(dc, "parse_agents") and not hasattr(dc, "draw")
