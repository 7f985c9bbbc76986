"""The data-center instance generator (docs/datacenter.md, paper section 5.1).

A parametrised, documented stand-in for the paper's private simulator of NAVER's GAK Sejong data
center. Every default is a field of :class:`DatacenterParams`, marked [S] sourced, [D] derived
from sourced figures or [A] our assumption (the marks live in the field metadata and in
``docs/datacenter.md``, which a test keeps in step with this file). Times are in minutes.

The model
---------
*Facility.* Floor 0 holds the warehouse (two workstations side by side, shelves, the delivery
robots' parking bays) at one end of a corridor; the server rooms fill the rest of the corridor on
every floor, with the same layout on each floor; two elevator banks serve all floors; the human
workers' staging point opens onto the corridor. Inside a room, racks stand along parallel aisles
that join a front and a back cross-aisle (a ladder). :class:`Facility` turns this into a small
graph (corridor junctions, room doors, elevator lobbies) whose edge times are length / speed plus
a fixed cost (an automatic door, an elevator ride); all-pairs shortest times come from one
Floyd-Warshall pass per speed, and the time between two racks adds the in-room walk. Transfer
times are therefore consistent: they obey the triangle inequality (up to rounding) and near racks
are near each other.

*Tasks.* A ticket chains its tasks on one delivery robot (precedence on DR only, as in the paper):

========  ===============================  ======================================
ticket    tasks                            items
========  ===============================  ======================================
install   load -> process                  1-4 new servers
replace   load -> process -> unload        1-4 new servers in, as many faulty out
repair    load -> process -> unload        one small part in, the faulty part out
decomm.   process -> unload                1-4 servers out
========  ===============================  ======================================

Load and unload (DR + WR + WS) happen at the workstation area; they last one warehouse-robot trip
(workstation -> shelf -> workstation: travel, lift, pick and drop, with a shelf distance and
height drawn per item) plus one hand-over per item. Process (HW + DR) happens at the ticket's rack
and lasts a lognormal draw around the median per item of the ticket kind, plus a fixed check.

*Transfer semantics.* ``transfer[s][u][v]`` is the time an agent of skill s needs after finishing
u before it can start v. DR: the drive from u's place to v's (docking included); the two
workstations are side by side, so the workstation area is one place for the DR whichever
workstation agent serves the task. HW: the walk between racks. WR: every trip starts and ends at
the workstation area (the return to the shelves is part of the task's duration), so its transfer
is a changeover constant (0 by default); WS: a changeover constant (0 by default). Entries for
pairs that a skill never links are filled with the same geometric values. Initial transfers: DR
from its parking bay, HW from the staging point, WR a constant from its home on the shelves, WS 0.

*Elevators.* ``meta.nodes`` lists the named places (workstation area, DR parking, staging point,
rooms) and ``meta.rides`` the number of elevator rides on the shortest path between each pair
(per skill that travels the facility, ``meta.elevator_skills``); ``meta.task_node`` and
``meta.agent_node`` give each task's and agent's place, so the rides of any leg are
``rides[s][task_node[u]][task_node[v]]``. :func:`matap.uncertainty.realize` adds its elevator waits
that way.

Determinism: one ``numpy.random.default_rng(seed)`` stream drawn in a fixed order, values rounded
to ``decimals``; the same arguments give the same document, byte for byte once written.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from .errors import MatapInputError
from .instance import INSTANCE_FORMAT, Instance

SKILLS: tuple[str, ...] = ("DR", "HW", "WR", "WS")
TICKET_TYPES: tuple[str, ...] = ("install", "replace", "repair", "decommission")
DEFAULT_AGENTS: dict[str, int] = {"DR": 8, "HW": 8, "WR": 3, "WS": 2}
GENERATOR = "matap.datacenter"
GENERATOR_VERSION = 2  # 2: travel_scale, the calibrated ``paper`` profile as the default
TRAVEL_SKILLS: tuple[str, ...] = ("DR", "HW")  # skills that move through the facility graph

# task kinds of each ticket type, in precedence order
_TICKET_TASKS: dict[str, tuple[str, ...]] = {
    "install": ("load", "process"),
    "replace": ("load", "process", "unload"),
    "repair": ("load", "process", "unload"),
    "decommission": ("process", "unload"),
}
_KIND_SUFFIX = {"load": "L", "process": "P", "unload": "U"}
_KIND_SKILLS = {"load": ["DR", "WR", "WS"], "process": ["DR", "HW"], "unload": ["DR", "WR", "WS"]}


def _p(default: Any, mark: str, unit: str, doc: str) -> Any:
    """A parameter field: default, mark (S, D, A, D/A, C), unit and a one-line description."""
    return field(default=default, metadata={"mark": mark, "unit": unit, "doc": doc})


@dataclass(frozen=True)
class DatacenterParams:
    """Every number of the generator, with its mark (field metadata ``mark``, ``unit``, ``doc``).

    The instance's ``meta.params`` records all of them (``dataclasses.asdict``), so that
    :meth:`from_meta` rebuilds the same facility (for drawing, or for re-deriving elevator rides).
    """

    # facility --------------------------------------------------------------------------------
    floors: int = _p(3, "A", "", "floors with server rooms; the warehouse is on floor 0")
    rooms: int = _p(12, "S", "", "server rooms (paper 5.1), spread evenly over the floors")
    floor_length_m: float = _p(250.0, "D", "m", "corridor length of a floor (legs of 50-300 m)")
    warehouse_length_m: float = _p(
        50.0, "A", "m", "corridor length taken by the warehouse (floor 0; offices above)")
    warehouse_door_x_m: float = _p(25.0, "A", "m", "warehouse door position along the corridor")
    workstation_depth_m: float = _p(
        15.0, "A", "m", "warehouse door to the workstation area (both WS side by side)")
    dr_home_m: float = _p(10.0, "A", "m", "workstation area to the DR parking and charging bays")
    staging_floor: int = _p(0, "A", "", "floor of the human workers' staging point")
    staging_x_m: float = _p(40.0, "A", "m", "staging point position along the corridor")
    staging_depth_m: float = _p(5.0, "A", "m", "corridor to the staging point")
    elevator_x_m: tuple[float, ...] = _p(
        (50.0, 200.0), "A", "m", "positions of the elevator banks (each serves all floors)")
    room_door_depth_m: float = _p(3.0, "A", "m", "room door to the front cross-aisle")
    aisles_per_room: int = _p(8, "A", "", "rack aisles per room")
    aisle_pitch_m: float = _p(6.0, "A", "m", "distance between neighbouring aisles")
    racks_per_aisle: int = _p(30, "A", "", "rack positions along an aisle (racks on both sides)")
    rack_width_m: float = _p(0.6, "S", "m", "rack width (standard 600 mm rack)")
    door_s: float = _p(7.5, "A", "s", "crossing an automatic door (5-10 s)")
    elevator_first_floor_min: float = _p(
        1.2, "D/A", "min", "elevator ride of one floor (hall wait 30 s, doors, boarding, exit)")
    elevator_extra_floor_min: float = _p(
        0.2, "D/A", "min", "each further floor of an elevator ride (~10 s per 8 m storey)")
    # delivery robot (GaRo) -------------------------------------------------------------------
    dr_speed_mps: float = _p(1.0, "A", "m/s", "DR cruise speed (within the sourced 0.9-1.5 m/s)")
    dr_slow_speed_mps: float = _p(0.3, "D", "m/s", "DR speed in the last metres (docking)")
    dr_slow_m: float = _p(10.0, "D", "m", "DR slow approach at the end of every leg")
    dr_capacity_servers: int = _p(4, "D/A", "", "servers per DR trip (GaRo, up to 400 kg)")
    travel_scale: float = _p(
        2.0, "C", "", "factor on every DR and HW travel time (traffic, waits at doors and "
        "elevators, detours the facility graph leaves out); spec profile 1.0")
    # human worker ----------------------------------------------------------------------------
    hw_speed_mps: tuple[float, float, float] = _p(
        (0.38, 0.76, 0.88), "S", "m/s",
        "walking speed, triangular (low, mode, high); estimates use its mean")
    # warehouse robot (SeRo) and workstation --------------------------------------------------
    wr_speed_mps: float = _p(1.0, "D", "m/s", "WR horizontal speed")
    wr_lift_mps: float = _p(0.3, "D", "m/s", "WR lift speed")
    wr_pick_min: float = _p(0.3, "D", "min", "one pick or one drop")
    shelf_distance_m: tuple[float, float] = _p(
        (10.0, 60.0), "A", "m", "workstation to the item's shelf, uniform (mean trip ~2.0 min)")
    shelf_height_m: tuple[float, float] = _p(
        (0.0, 3.0), "S", "m", "height of the item's shelf level, uniform (~3 m shelves)")
    handover_server_min: float = _p(1.0, "D/A", "min", "hand-over of one server, WR <-> DR")
    handover_part_min: float = _p(0.5, "A", "min", "hand-over of one small part, WR <-> DR")
    wr_home_min: float = _p(0.5, "A", "min", "WR from its home on the shelves to the workstations")
    wr_changeover_min: float = _p(0.0, "A", "min", "WR transfer between two tasks")
    ws_changeover_min: float = _p(0.0, "A", "min", "WS transfer between two tasks")
    # tickets ---------------------------------------------------------------------------------
    mix: tuple[float, float, float, float] = _p(
        (45.0, 30.0, 20.0, 5.0), "A", "%", "shares of install, replace, repair, decommission")
    servers_p: tuple[float, ...] = _p(
        (0.9, 0.1), "C", "",
        "P(1, 2, ... servers) per install/replace/decomm.; spec profile 0.5/0.25/0.15/0.10")
    install_min: float = _p(20.0, "D/A", "min", "median HW time per installed server")
    replace_min: float = _p(30.0, "D/A", "min", "median HW time per replaced server")
    hotswap_min: float = _p(10.0, "D/A", "min", "median part swap, hot-swap part")
    internal_part_min: float = _p(30.0, "D/A", "min", "median part swap, internal part")
    p_hotswap: float = _p(0.7, "A", "", "share of repairs that are hot-swaps")
    decommission_min: float = _p(15.0, "D/A", "min", "median HW time per removed server")
    check_min: float = _p(5.0, "D/A", "min", "check after every process task")
    process_sigma: float = _p(
        0.35, "C", "", "lognormal sigma of the processing estimate across tickets; spec profile 0.3")
    decimals: int = _p(2, "A", "", "decimals of every time in the file (0.01 min)")

    # ---------------------------------------------------------------------------------------
    def __post_init__(self) -> None:
        def bad(name: str, why: str) -> MatapInputError:
            return MatapInputError(f"params.{name}: {why}, got {getattr(self, name)!r}")

        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if not vals or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0
                                   for x in vals):
                raise bad(f.name, "must be finite numbers >= 0")
        for name in ("floors", "rooms", "aisles_per_room", "racks_per_aisle", "dr_capacity_servers"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise bad(name, "must be an integer >= 1")
        for name in ("dr_speed_mps", "dr_slow_speed_mps", "wr_speed_mps", "wr_lift_mps",
                     "rack_width_m", "aisle_pitch_m"):
            if not getattr(self, name) > 0:
                raise bad(name, "must be > 0")
        lo, mode, hi = self.hw_speed_mps if len(self.hw_speed_mps) == 3 else (0, 0, 0)
        if not (0 < lo <= mode <= hi):
            raise bad("hw_speed_mps", "must be (low, mode, high) with 0 < low <= mode <= high")
        if self.rooms < self.floors:
            raise bad("rooms", "must be at least one per floor")
        if not self.warehouse_length_m < self.floor_length_m:
            raise bad("warehouse_length_m", "must be shorter than floor_length_m")
        if self.aisles_per_room * self.aisle_pitch_m > self.room_width_m + 1e-9:
            raise bad("aisles_per_room", f"aisles do not fit in a {self.room_width_m:g} m room")
        for name in ("warehouse_door_x_m", "staging_x_m"):
            if getattr(self, name) > self.floor_length_m:
                raise bad(name, "must lie on the corridor")
        if max(self.elevator_x_m) > self.floor_length_m:  # (non-empty: checked above)
            raise bad("elevator_x_m", "must list positions on the corridor")
        if self.staging_floor >= self.floors or int(self.staging_floor) != self.staging_floor:
            raise bad("staging_floor", "must be a floor index")
        for name in ("shelf_distance_m", "shelf_height_m"):
            v = getattr(self, name)
            if len(v) != 2 or v[0] > v[1]:
                raise bad(name, "must be (low, high) with low <= high")
        if len(self.mix) != len(TICKET_TYPES) or not sum(self.mix) > 0:
            raise bad("mix", f"must give {len(TICKET_TYPES)} shares with a positive sum")
        if not self.servers_p or abs(sum(self.servers_p) - 1.0) > 1e-6:
            raise bad("servers_p", "must be probabilities summing to 1")
        if len(self.servers_p) > self.dr_capacity_servers:
            raise bad("servers_p", "allows more servers than a DR carries")
        if self.p_hotswap > 1:
            raise bad("p_hotswap", "must be a probability")
        if int(self.decimals) != self.decimals or not 0 <= self.decimals <= 6:
            raise bad("decimals", "must be an integer in 0..6")

    @property
    def rooms_per_floor(self) -> tuple[int, ...]:
        """Rooms on each floor (as even as possible, the extra ones on the lower floors)."""
        q, r = divmod(self.rooms, self.floors)
        return tuple(q + (1 if f < r else 0) for f in range(self.floors))

    @property
    def room_width_m(self) -> float:
        """Corridor length of one room on the fullest floor."""
        return (self.floor_length_m - self.warehouse_length_m) / max(self.rooms_per_floor)

    @property
    def aisle_length_m(self) -> float:
        return self.racks_per_aisle * self.rack_width_m

    @property
    def hw_mean_speed_mps(self) -> float:
        """Mean of the triangular walking speed [D], used for the estimates."""
        return sum(self.hw_speed_mps) / 3.0

    @property
    def dock_min(self) -> float:
        """Extra time of the DR's slow approach at the end of a leg, over cruising it [D]."""
        return self.dr_slow_m * (1 / self.dr_slow_speed_mps - 1 / self.dr_speed_mps) / 60.0

    def replace(self, **changes: Any) -> DatacenterParams:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def to_meta(self) -> dict[str, Any]:
        """All fields as plain JSON values (tuples become lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_meta(cls, d: dict[str, Any]) -> DatacenterParams:
        """Inverse of :meth:`to_meta` (unknown keys are an error, missing ones take defaults)."""
        if not isinstance(d, dict):
            raise MatapInputError("meta.params: must be an object")
        names = {f.name: f for f in dataclasses.fields(cls)}
        extra = sorted(set(d) - set(names))
        if extra:
            raise MatapInputError(f"meta.params.{extra[0]}: unknown generator parameter")
        kw = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        kw.setdefault("travel_scale", 1.0)  # generator version 1 had no travel scale
        return cls(**kw)


#: Named parameter sets. ``paper`` (the default of :func:`generate_dict`, ``matap generate`` and
#: every preset) moves the fields marked [C]: calibrated so that on 128 instances of 40 tickets
#: (8/8/3/2 agents) the insertion rules land within 1.5 points of the paper's Table 1 (LPT
#: -4.98% on C_max, SPT -7.87% on C_sum against FCFS; docs/datacenter.md, the study
#: ``python -m matap.bench.studies.calibrate_generator``). ``spec`` keeps the figures of the
#: specification (generator version 1, the instances of the first reports).
PROFILES: dict[str, DatacenterParams] = {
    "paper": DatacenterParams(),
    "spec": DatacenterParams(servers_p=(0.5, 0.25, 0.15, 0.10), process_sigma=0.3,
                             travel_scale=1.0),
}
DEFAULT_PROFILE = "paper"


def profile(name: str) -> DatacenterParams:
    """The parameters of profile ``name`` (:data:`PROFILES`).

    Raises
    ------
    MatapInputError
        Unknown name; the message names the value and the known profiles.
    """
    if name not in PROFILES:
        raise MatapInputError(
            f"profile: unknown profile {name!r} (known: {', '.join(PROFILES)})")
    return PROFILES[name]


def profile_name(params: DatacenterParams) -> str:
    """The name of the profile ``params`` equals, or ``"custom"``."""
    return next((k for k, v in PROFILES.items() if v == params), "custom")


# ------------------------------------------------------------------------------ the facility
@dataclass(frozen=True, eq=False)
class Facility:
    """The facility graph and its all-pairs shortest times (build with :func:`facility`).

    Attributes
    ----------
    names : tuple of str
        All nodes; the named places come first: ``WS`` (workstation area), ``DR_HOME``,
        ``STAGING``, ``R0`` .. ``R{rooms-1}``, then the corridor junctions ``J{floor}@{x}``.
    floor, x, y : arrays (N,)
        Position of each node (y: 0 on the corridor, < 0 towards rooms and warehouse, > 0 towards
        the staging point).
    room_floor, room_x : arrays (rooms,)
        Floor and door position of each room.
    time : dict skill -> (N, N) float
        Shortest travel time in minutes (DR at cruise speed, HW at mean walking speed; doors and
        elevator rides included, DR docking not included).
    rides : dict skill -> (N, N) int
        Elevator rides on the shortest path that ``time`` measures.
    dist : dict skill -> (N, N) float
        Metres walked or driven on that path.
    edges : list of (i, j, metres, fixed minutes, rides)
    """

    params: DatacenterParams
    names: tuple[str, ...]
    floor: np.ndarray
    x: np.ndarray
    y: np.ndarray
    room_floor: np.ndarray
    room_x: np.ndarray
    edges: tuple[tuple[int, int, float, float, int], ...]
    time: dict[str, np.ndarray]
    rides: dict[str, np.ndarray]
    dist: dict[str, np.ndarray]

    @property
    def n_named(self) -> int:
        """Named places (WS, DR_HOME, STAGING and the rooms) at the start of ``names``."""
        return 3 + self.params.rooms


WS_NODE, DR_HOME_NODE, STAGING_NODE, ROOM0_NODE = 0, 1, 2, 3


def _floyd_warshall(w: np.ndarray, dist: np.ndarray, rides: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All-pairs shortest paths on edge times ``w`` (inf: no edge), carrying metres and rides.

    Ties keep the path found first, so the result is deterministic.
    """
    d, m, r = w.copy(), dist.copy(), rides.copy()
    n = len(d)
    np.fill_diagonal(d, 0.0)
    np.fill_diagonal(m, 0.0)
    np.fill_diagonal(r, 0)
    for k in range(n):
        cand = d[:, k:k + 1] + d[k:k + 1, :]
        better = cand < d - 1e-12
        if better.any():
            d = np.where(better, cand, d)
            m = np.where(better, m[:, k:k + 1] + m[k:k + 1, :], m)
            r = np.where(better, r[:, k:k + 1] + r[k:k + 1, :], r)
    return d, m, r


@lru_cache(maxsize=16)
def facility(params: DatacenterParams | None = None) -> Facility:
    """The facility of ``params`` (default parameters when None); cached per parameter set."""
    p = params or DatacenterParams()
    names: list[str] = ["WS", "DR_HOME", "STAGING"]
    floor: list[int] = [0, 0, p.staging_floor]
    xs: list[float] = [p.warehouse_door_x_m, p.warehouse_door_x_m + p.dr_home_m,
                       p.staging_x_m]
    ys: list[float] = [-p.workstation_depth_m, -p.workstation_depth_m, p.staging_depth_m]
    room_floor, room_x = [], []
    width = p.room_width_m
    for f, n in enumerate(p.rooms_per_floor):
        for j in range(n):
            room_floor.append(f)
            room_x.append(p.warehouse_length_m + width * (j + 0.5))
    for r in range(p.rooms):
        names.append(f"R{r}")
        floor.append(room_floor[r])
        xs.append(room_x[r])
        ys.append(-p.room_door_depth_m)
    junction: dict[tuple[int, float], int] = {}
    for f in range(p.floors):
        at = {room_x[r] for r in range(p.rooms) if room_floor[r] == f} | set(p.elevator_x_m)
        if f == 0:
            at.add(p.warehouse_door_x_m)
        if f == p.staging_floor:
            at.add(p.staging_x_m)
        for x in sorted(at):
            junction[(f, x)] = len(names)
            names.append(f"J{f}@{x:g}")
            floor.append(f)
            xs.append(x)
            ys.append(0.0)
    door = p.door_s / 60.0
    edges: list[tuple[int, int, float, float, int]] = []
    for f in range(p.floors):  # corridors
        row = sorted((x, i) for (ff, x), i in junction.items() if ff == f)
        for (x0, i0), (x1, i1) in zip(row, row[1:], strict=False):
            edges.append((i0, i1, x1 - x0, 0.0, 0))
    edges.append((WS_NODE, junction[(0, p.warehouse_door_x_m)], p.workstation_depth_m, door, 0))
    edges.append((WS_NODE, DR_HOME_NODE, p.dr_home_m, 0.0, 0))
    edges.append((STAGING_NODE, junction[(p.staging_floor, p.staging_x_m)], p.staging_depth_m,
                  0.0, 0))
    for r in range(p.rooms):
        edges.append((ROOM0_NODE + r, junction[(room_floor[r], room_x[r])], p.room_door_depth_m,
                      door, 0))
    for x in p.elevator_x_m:  # every pair of floors of a bank is one ride
        for f0 in range(p.floors):
            for f1 in range(f0 + 1, p.floors):
                ride = p.elevator_first_floor_min + p.elevator_extra_floor_min * (f1 - f0 - 1)
                edges.append((junction[(f0, x)], junction[(f1, x)], 0.0, ride, 1))
    n = len(names)
    length = np.zeros((n, n))
    fixed = np.full((n, n), np.inf)
    ride_e = np.zeros((n, n), dtype=np.int64)
    for i, j, m, c, k in edges:
        for a, b in ((i, j), (j, i)):
            length[a, b], fixed[a, b], ride_e[a, b] = m, c, k
    speeds = {"DR": p.dr_speed_mps, "HW": p.hw_mean_speed_mps}
    time, rides, dist = {}, {}, {}
    for s, v in speeds.items():
        w = length / (60.0 * v) + fixed  # inf where there is no edge
        time[s], dist[s], rides[s] = _floyd_warshall(w, length, ride_e)
        for a in (time[s], dist[s], rides[s]):
            a.setflags(write=False)
    return Facility(
        params=p, names=tuple(names), floor=np.asarray(floor), x=np.asarray(xs),
        y=np.asarray(ys), room_floor=np.asarray(room_floor), room_x=np.asarray(room_x),
        edges=tuple(edges), time=time, rides=rides, dist=dist,
    )


def _point_times(fac: Facility, node: np.ndarray, room: np.ndarray, aisle: np.ndarray,
                 slot: np.ndarray, skill: str) -> np.ndarray:
    """(P, P) travel times of ``skill`` between points (a named node, or a rack in a room).

    A point is a named node (``room`` = -1) or rack ``slot`` of ``aisle`` in ``room`` (its node is
    the room's). Different places: the facility's shortest time between the nodes plus the walk
    from each node to its rack; two racks of one room: the ladder walk inside the room. The DR
    adds its docking time to every leg between different places.
    """
    p = fac.params
    v = 60.0 * (p.dr_speed_mps if skill == "DR" else p.hw_mean_speed_mps)  # metres per minute
    in_room = room >= 0
    ax = np.where(in_room, (aisle + 0.5) * p.aisle_pitch_m - p.aisles_per_room * p.aisle_pitch_m / 2,
                  0.0)
    ay = np.where(in_room, (slot + 0.5) * p.rack_width_m, 0.0)
    off = np.abs(ax) + ay  # front cross-aisle behind the door -> rack
    t = fac.time[skill][node[:, None], node[None, :]] + (off[:, None] + off[None, :]) / v
    length = p.aisle_length_m
    same_aisle = aisle[:, None] == aisle[None, :]
    around = np.minimum(ay[:, None] + ay[None, :], 2 * length - ay[:, None] - ay[None, :])
    inner = np.where(same_aisle, np.abs(ay[:, None] - ay[None, :]),
                     np.abs(ax[:, None] - ax[None, :]) + around) / v
    same_room = in_room[:, None] & (room[:, None] == room[None, :])
    t = np.where(same_room, inner, t)
    if skill == "DR":
        t = np.where(t > 0, t + p.dock_min, 0.0)
    return t * p.travel_scale


def instance_name(n_tickets: int, agents: dict[str, int] | None, seed: int,
                  variance: str | None = None, profile: str = DEFAULT_PROFILE) -> str:
    """``dc-40t-s7``; non-default agents add ``-a4x4x2x1`` (DR, HW, WR, WS), a profile other
    than the default ``-spec`` (its name), a realization ``-low`` or ``-high``."""
    agents = agents or DEFAULT_AGENTS
    tag = "" if agents == DEFAULT_AGENTS else "-a" + "x".join(str(agents[s]) for s in SKILLS)
    ptag = "" if profile == DEFAULT_PROFILE else f"-{profile}"
    return f"dc-{n_tickets}t{tag}{ptag}-s{seed}" + (f"-{variance}" if variance else "")


# ------------------------------------------------------------------------------ the generator
def generate_dict(
    n_tickets: int = 40,
    *,
    agents: dict[str, int] | None = None,
    seed: int = 0,
    params: DatacenterParams | None = None,
    stagger: float = 0.0,
    name: str | None = None,
    tickets: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """One data-center instance as a ``matap-instance/1`` document (valid by construction).

    Parameters
    ----------
    n_tickets
        Tickets (>= 1); tasks are listed ticket by ticket, in ticket order.
    agents
        Agents per skill (default ``DR=8,HW=8,WR=3,WS=2``; each >= 1).
    seed
        Seed of ``numpy.random.default_rng``; the same arguments give the same document.
    params
        Every other number (default: the ``paper`` profile, :data:`PROFILES`).
    stagger
        Ready times uniform in [0, stagger] (0: every agent idle at time 0).
    name
        Instance name (default :func:`instance_name`).
    tickets
        Given tickets instead of drawn ones (:mod:`matap.tickets` checks them): one dict per
        ticket with ``id``, ``type``, ``room``, ``aisle``, ``rack``, ``items``; ``n_tickets``
        must equal their number. The durations' random parts are still drawn from ``seed``.
    """
    p = params or PROFILES[DEFAULT_PROFILE]
    if isinstance(n_tickets, bool) or not isinstance(n_tickets, (int, np.integer)) or n_tickets < 1:
        raise MatapInputError(f"n_tickets: must be an integer >= 1, got {n_tickets!r}")
    if not (math.isfinite(stagger) and stagger >= 0):
        raise MatapInputError(f"stagger: must be >= 0, got {stagger}")
    counts = dict(DEFAULT_AGENTS)
    if agents:
        unknown = sorted(set(agents) - set(SKILLS))
        if unknown:
            raise MatapInputError(
                f'agents: unknown skill "{unknown[0]}" (expected {", ".join(SKILLS)})')
        counts.update(agents)
    for s in SKILLS:
        if counts[s] < 1:
            raise MatapInputError(f"agents.{s}: must be >= 1 (every ticket needs it), got {counts[s]}")
    fac = facility(p)
    rng = np.random.default_rng(seed)
    dec = p.decimals
    N = int(n_tickets)

    # ---- tickets (fixed draw order: every array is drawn in full, whatever the ticket types)
    mix = np.asarray(p.mix, dtype=float)
    ttype = rng.choice(len(TICKET_TYPES), size=N, p=mix / mix.sum())
    sp = np.asarray(p.servers_p, dtype=float)
    servers = 1 + rng.choice(len(sp), size=N, p=sp / sp.sum())
    hotswap = rng.random(N) < p.p_hotswap
    room = rng.integers(p.rooms, size=N)
    aisle = rng.integers(p.aisles_per_room, size=N)
    slot = rng.integers(p.racks_per_aisle, size=N)
    if tickets is not None:  # drawn above all the same, so that the later draws do not shift
        ttype = np.asarray([TICKET_TYPES.index(t["type"]) for t in tickets])
        room, aisle, slot = (np.asarray([int(t[k]) for t in tickets]) for k in ("room", "aisle", "rack"))
    proc_noise = rng.standard_normal(N)
    cap = p.dr_capacity_servers
    shelf_d = rng.uniform(*p.shelf_distance_m, size=(2, N, cap))  # [load/unload, ticket, item]
    shelf_h = rng.uniform(*p.shelf_height_m, size=(2, N, cap))

    is_repair = ttype == TICKET_TYPES.index("repair")
    items = np.where(is_repair, 1, servers)
    if tickets is not None:
        items = np.asarray([int(t["items"]) for t in tickets])
    per_item = np.select(
        [ttype == 0, ttype == 1, is_repair],
        [p.install_min, p.replace_min, np.where(hotswap, p.hotswap_min, p.internal_part_min)],
        p.decommission_min,
    )
    process = per_item * items * np.exp(p.process_sigma * proc_noise) + p.check_min
    trip = (2 * shelf_d / (60 * p.wr_speed_mps) + 2 * shelf_h / (60 * p.wr_lift_mps)
            + 2 * p.wr_pick_min)
    trip = trip + np.where(is_repair, p.handover_part_min, p.handover_server_min)[None, :, None]
    used = np.arange(cap)[None, :] < items[:, None]
    handling = (trip * used[None]).sum(axis=2)  # (2, N): load and unload durations

    # ---- tasks, in ticket order
    tasks: list[dict[str, Any]] = []
    precedence: list[dict[str, str]] = []
    task_ticket: list[int] = []
    task_kind: list[str] = []
    tickets_meta: list[dict[str, Any]] = []
    for k in range(N):
        tid = f"k{k}" if tickets is None else str(tickets[k]["id"])
        ty = TICKET_TYPES[int(ttype[k])]
        ids = []
        for kind in _TICKET_TASKS[ty]:
            dur = {"load": handling[0, k], "process": process[k], "unload": handling[1, k]}[kind]
            uid = f"{tid}.{_KIND_SUFFIX[kind]}"
            tasks.append({"id": uid, "duration": round(float(dur), dec),
                          "skills": list(_KIND_SKILLS[kind]), "ticket": tid, "kind": kind})
            if ids:
                precedence.append({"skill": "DR", "before": ids[-1], "after": uid})
            ids.append(uid)
            task_ticket.append(k)
            task_kind.append(kind)
        r = int(room[k])
        entry: dict[str, Any] = {
            "id": tid, "type": ty, "items": int(items[k]), "room": f"R{r}",
            "floor": int(fac.room_floor[r]), "aisle": int(aisle[k]), "rack": int(slot[k]),
            "tasks": ids,
        }
        if ty == "repair":
            entry["part"] = "hot-swap" if hotswap[k] else "internal"
        tickets_meta.append(entry)
    T = len(tasks)

    # ---- places: 0 WS area, 1 DR parking, 2 staging point, then one rack per ticket
    node = np.concatenate([[WS_NODE, DR_HOME_NODE, STAGING_NODE], ROOM0_NODE + room])
    proom = np.concatenate([[-1, -1, -1], room])
    paisle = np.concatenate([[-1, -1, -1], aisle])
    pslot = np.concatenate([[0, 0, 0], slot])
    tt = np.asarray(task_ticket)
    is_proc = np.asarray([kd == "process" for kd in task_kind])
    place = np.where(is_proc, 3 + tt, 0)  # place of each task
    times = {s: _point_times(fac, node, proom, paisle, pslot, s) for s in TRAVEL_SKILLS}
    transfer = {
        "DR": times["DR"][place[:, None], place[None, :]],
        "HW": times["HW"][place[:, None], place[None, :]],
        "WR": np.full((T, T), p.wr_changeover_min),
        "WS": np.full((T, T), p.ws_changeover_min),
    }
    for m in transfer.values():
        np.fill_diagonal(m, 0.0)
    start_place = {"DR": 1, "HW": 2}
    agent_rows: list[dict[str, Any]] = []
    initial: dict[str, list[float]] = {}
    agent_node: list[int] = []
    for s in SKILLS:
        if s in start_place:
            row = np.round(times[s][start_place[s], place], dec).tolist()
        else:
            row = [round(p.wr_home_min, dec) if s == "WR" else 0.0] * T
        for i in range(counts[s]):
            aid = f"{s}{i}"
            agent_rows.append({"id": aid, "skill": s, "ready": 0.0, "next": None})
            initial[aid] = row
            agent_node.append(int(node[start_place.get(s, 0)]))
    if stagger > 0:  # drawn last, so that staggering leaves the tickets unchanged
        ready = rng.uniform(0.0, stagger, size=len(agent_rows))
        for a, t0 in zip(agent_rows, ready, strict=True):
            a["ready"] = round(float(t0), dec)

    n_named = fac.n_named
    meta = {
        "generator": GENERATOR,
        "generator_version": GENERATOR_VERSION,
        "seed": int(seed),
        "n_tickets": N,
        "agents": {s: counts[s] for s in SKILLS},
        "stagger": float(stagger),
        "profile": profile_name(p),
        "params": p.to_meta(),
        "ticket_types": {ty: int((ttype == i).sum()) for i, ty in enumerate(TICKET_TYPES)},
        "tickets": tickets_meta,
        "nodes": {
            "names": list(fac.names[:n_named]),
            "floor": fac.floor[:n_named].tolist(),
            "x_m": fac.x[:n_named].tolist(),
        },
        "elevator_skills": list(TRAVEL_SKILLS),
        "rides": {s: fac.rides[s][:n_named, :n_named].tolist() for s in TRAVEL_SKILLS},
        "task_node": node[place].tolist(),
        "agent_node": agent_node,
    }
    return {
        "format": INSTANCE_FORMAT,
        "name": name if name is not None else instance_name(
            N, counts, seed, profile=profile_name(p) if profile_name(p) != "custom" else DEFAULT_PROFILE),
        "time_unit": "min",
        "skills": list(SKILLS),
        "agents": agent_rows,
        "tasks": tasks,
        "transfer": {s: np.round(m, dec).tolist() for s, m in transfer.items()},
        "initial_transfer": initial,
        "precedence": precedence,
        "meta": meta,
    }


def generate(n_tickets: int = 40, **kw: Any) -> Instance:
    """:func:`generate_dict` as a validated :class:`~matap.instance.Instance`."""
    return Instance.from_dict(generate_dict(n_tickets, **kw))


def params_of(inst: Instance | dict[str, Any]) -> DatacenterParams:
    """The generator parameters recorded in a generated instance's ``meta``.

    Raises
    ------
    MatapInputError
        The instance was not made by this generator.
    """
    meta = inst.meta if isinstance(inst, Instance) else inst.get("meta", {})
    if not isinstance(meta, dict) or meta.get("generator") != GENERATOR:
        raise MatapInputError(
            f'meta.generator: not a data-center instance (expected "{GENERATOR}")')
    return DatacenterParams.from_meta(meta.get("params", {}))
