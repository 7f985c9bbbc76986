"""Benchmark presets: which instances, which methods, which objectives, which limits.

Instances are generated deterministically (``matap.datacenter``, the ``paper`` profile unless a
set names another) into ``CACHE/SET.PROFILE-vVERSION/`` (``--instance-cache``, default
``out/instances``) the first time a preset runs, and re-read afterwards, so a rerun is
reproducible and resumable; a new generator version or profile gets its own folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from matap.errors import MatapInputError

#: the fast methods every preset but ``table1`` runs (the paper's rules, greedy, the pilot
#: method, local search); ``table1`` runs every reading instead of ``pilot`` (a cost growing
#: like n^3: its own study, ``python -m matap.bench.studies.pilot``, reports/pilot/)
FAST_METHODS = ["fcfs", "spt", "lpt", "greedy", "pilot", "ls"]
#: the three readings of the paper's rules (heuristics/rules.py, docs/heuristics.md)
READINGS = ["fcfs", "spt", "lpt", "fcfs-append", "spt-append", "lpt-append",
            "fcfs-nd", "spt-nd", "lpt-nd"]
TABLE1_LS_ITERATIONS = 100  # ls budget in table1: iterations (deterministic), ~0.1-0.3 s at 40 tickets
EXACT = ["enum", "cpsat", "mip", "mip-highs"]


@dataclass(frozen=True)
class InstanceSet:
    """``count`` data-center instances of ``tickets`` tickets, seeds ``seed0 ..``, generator
    profile ``profile`` (:data:`matap.datacenter.PROFILES`)."""

    name: str
    tickets: int
    agents: tuple[tuple[str, int], ...]
    count: int
    seed0: int
    profile: str = "paper"

    def generate(self, root: Path, limit: int | None = None) -> list[Path]:
        from matap import datacenter as dc

        params = dc.profile(self.profile)
        folder = root / f"{self.name}.{self.profile}-v{dc.GENERATOR_VERSION}"
        folder.mkdir(parents=True, exist_ok=True)
        agents = dict(self.agents)
        paths = []
        for k in range(self.count if limit is None else min(limit, self.count)):
            seed = self.seed0 + k
            name = dc.instance_name(self.tickets, agents, seed, profile=self.profile)
            p = folder / f"{name}.json"
            if not p.exists():
                dc.generate(self.tickets, agents=agents, seed=seed, name=name,
                            params=params).save(p)
            paths.append(p)
        return paths


@dataclass(frozen=True)
class Part:
    """One block of a preset: an instance set run with methods under one time limit."""

    label: str
    instances: InstanceSet
    methods: tuple[str, ...]
    objectives: tuple[str, ...] = ("cmax", "csum")
    time_limit: float | None = None
    method_limits: tuple[tuple[str, float], ...] = ()  # per-method time limit overrides


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    parts: tuple[Part, ...]
    paper: str | None = None  # "table1" where the paper's figures go beside ours
    extra: dict = field(default_factory=dict)


def _agents(dr: int, hw: int, wr: int, ws: int) -> tuple[tuple[str, int], ...]:
    return (("DR", dr), ("HW", hw), ("WR", wr), ("WS", ws))


PAPER_AGENTS = _agents(8, 8, 3, 2)
SMALL_AGENTS = _agents(2, 2, 1, 1)

# The paper's Table 1 (mean change against FCFS, %): (tickets, agents) -> (LPT cmax, policy cmax
# (best), SPT csum, policy csum (best)); see shared/spec/matap.md.
PAPER_TABLE1 = {
    (40, (8, 8, 3, 2)): (-4.98, -11.93, -7.87, -21.19),
    (20, (8, 8, 3, 2)): (-7.12, -12.48, -5.49, -18.09),
    (60, (8, 8, 3, 2)): (-4.74, -10.08, -8.09, -20.50),
    (80, (8, 8, 3, 2)): (-4.51, -8.30, -9.07, -20.85),
    (100, (8, 8, 3, 2)): (-4.03, -7.42, -8.74, -20.27),
    (200, (8, 8, 3, 2)): (-3.72, -5.26, -9.08, -19.57),
    (40, (10, 10, 3, 2)): (-5.34, -16.91, -7.34, -24.03),
    (40, (6, 6, 2, 2)): (-4.54, -7.59, -6.65, -18.94),
    (40, (4, 4, 2, 1)): (-4.65, -7.01, -6.86, -19.44),
}
# the paper's total times for 128 instances (FCFS, LPT/SPT, policy on a V100), seconds
PAPER_TIMES = {20: (7, 8, 18), 40: (15, 17, 50), 60: (24, 27, 72), 80: (35, 40, 150),
               100: (46, 51, 228), 200: (126, 138, 870)}


def _policy_available() -> bool:
    try:
        from matap import methods as registry

        registry.get("policy")
        from matap.learned import inference  # noqa: F401
    except Exception:
        return False
    return True


#: the learned methods every preset runs where torch is installed: the shipped policy, greedy
#: non-delay decoding (``learned/README.md``; ``policy-paper``, the paper's action space, runs
#: only where asked with ``--methods``)
POLICIES = ["policy"]


#: the policy in the paper's action space (every valid task; ``policy`` before session 9): run
#: beside ``policy`` on the Table 1 grid only, where the paper's own method is reproduced
PAPER_POLICY = "policy-paper"


def _policies() -> list[str]:
    return list(POLICIES) if _policy_available() else []


#: the learned method with a search on top that the default and gaps presets also run: the
#: policy's plan improved by a rollout along its own order (learned/pilot.py)
POLICY_SEARCH = ["policy-pilot"]


def _constructive() -> tuple[str, ...]:
    return tuple(FAST_METHODS + _policies() + (POLICY_SEARCH if _policies() else []))


def default() -> Preset:
    small = InstanceSet("small-3t", 3, SMALL_AGENTS, 4, 100)
    paper = InstanceSet("paper-40t", 40, PAPER_AGENTS, 8, 1000)
    return Preset(
        "default",
        "proven optima on small instances (all exact methods, gaps of every other method) and "
        "paper-sized instances (rules, greedy, pilot, ls, CP-SAT with a short limit, learned "
        "policy)",
        (
            Part("small instances, proven optima (3 tickets, 2/2/1/1 agents)", small,
                 tuple(EXACT) + _constructive(), time_limit=30.0, method_limits=(("ls", 1.0),)),
            Part("paper-sized instances (40 tickets, 8/8/3/2 agents)", paper,
                 _constructive() + ("cpsat",), time_limit=10.0, method_limits=(("ls", 2.0),)),
        ),
    )


def table1(count: int = 128) -> Preset:
    """The paper's Table 1 grid at its size: 9 sets of 128 instances; the three readings of the
    rules, greedy, ls (an iteration budget, so that a rerun gives the same plans), the
    policies (:data:`POLICIES`) and the paper's decoding (:data:`PAPER_POLICY`). CP-SAT is left
    out: at 10 s per run it alone would take
    6.4 h per objective on this 2-core machine. The 40-ticket sets run first and 200 tickets
    last (the longest)."""
    parts = []
    options = {}
    order = sorted(PAPER_TABLE1, key=lambda k: (k[0] != 40, k[0]))
    methods = tuple(READINGS + ["greedy", "ls"] + _policies()
                    + ([PAPER_POLICY] if _policies() else []))
    for tickets, ag in order:
        s = InstanceSet(f"t1-{tickets}t-{'x'.join(map(str, ag))}", tickets, _agents(*ag), count,
                        20_000 + 1000 * tickets + sum(ag))
        label = f"{tickets} tickets, {'/'.join(map(str, ag))} agents"
        parts.append(Part(label, s, methods, time_limit=None))
        options[label] = {"ls": {"iterations": TABLE1_LS_ITERATIONS}}
    return Preset("table1", "the paper's Table 1 grid (generator profile paper)", tuple(parts),
                  paper="table1", extra={"options": options})


GAPS_SIZES = (2, 3, 4, 5, 6)


def gaps_set(tickets: int, count: int = 4) -> InstanceSet:
    """The ``gaps`` preset's instances of one size (2/2/1/1 agents, seeds 5000 + 100 x tickets
    + i); other sizes follow the same rule (``bench/studies/nondelay_optimum.py``)."""
    return InstanceSet(f"gaps-{tickets}t", tickets, SMALL_AGENTS, count, 5000 + 100 * tickets)


def gaps(count: int = 4) -> Preset:
    parts = []
    for tickets in GAPS_SIZES:
        s = gaps_set(tickets, count)
        parts.append(Part(f"{tickets} tickets, 2/2/1/1 agents", s,
                          ("cpsat",) + _constructive(), time_limit=60.0,
                          method_limits=(("ls", 2.0),)))
    return Preset("gaps", "gaps of every method to the CP-SAT optimum, by size", tuple(parts),
                  extra={"gap_table": True})


PRESETS = {"default": default, "table1": table1, "gaps": gaps}


def get(name: str) -> Preset:
    if name not in PRESETS:
        known = ", ".join([*PRESETS, "table2", "bks"])  # the last two have their own runners
        raise MatapInputError(f"preset: unknown preset {name!r} (known: {known}; or a JSON config)")
    return PRESETS[name]()
