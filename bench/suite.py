"""``matap bench``: run a preset (or a folder of instances, or a JSON config) and write the report.

A JSON config has the shape::

    {"name": "mine", "parts": [
        {"label": "my set", "instances": "path/to/dir",            # or:
         "generate": {"tickets": 10, "agents": "DR=2,HW=2,WR=1,WS=1", "count": 5, "seed": 0},
         "methods": ["fcfs", "cpsat"], "objectives": ["cmax"], "time_limit": 10}]}
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

from matap.errors import MatapInputError
from matap.instance import Instance

from . import presets as P
from .report import Block, write_report
from .runner import Job, Runner, instance_key


def _load_dir(d: Path) -> dict[str, Path]:
    if not d.is_dir():
        raise MatapInputError(f"--instances: {str(d)!r} is not a folder")
    files = sorted([*d.glob("*.json"), *d.glob("*.json.gz")])
    if not files:
        raise MatapInputError(f"--instances: no .json instance files in {str(d)!r}")
    return {instance_key(p): p for p in files}


def _methods(text: str | None) -> list[str] | None:
    if text is None:
        return None
    from matap import methods as registry

    ms = [m.strip() for m in text.split(",") if m.strip()]
    if not ms:
        raise MatapInputError("--methods: empty list")
    for m in ms:
        registry.get(m)  # unknown or unavailable: one-line error now, not after hours
    return ms


def _config(path: Path) -> P.Preset:
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise MatapInputError(f"config: cannot read {str(path)!r} as JSON ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("parts"), list):
        raise MatapInputError("config: expected an object with a list 'parts'")
    parts = []
    for k, p in enumerate(doc["parts"]):
        if not isinstance(p, dict) or "methods" not in p:
            raise MatapInputError(f"config: parts[{k}] needs 'methods'")
        if "generate" in p:
            g = p["generate"]
            from matap import datacenter as dc

            agents = dc.parse_agents(g.get("agents"))
            s = P.InstanceSet(f"cfg-{k}", int(g.get("tickets", 40)), tuple(agents.items()),
                              int(g.get("count", 1)), int(g.get("seed", 0)))
        elif "instances" in p:
            s = Path(p["instances"])
        else:
            raise MatapInputError(f"config: parts[{k}] needs 'instances' or 'generate'")
        parts.append((p.get("label", f"part {k}"), s, tuple(p["methods"]),
                      tuple(p.get("objectives", ("cmax", "csum"))), p.get("time_limit")))
    return P.Preset(doc.get("name", path.stem), doc.get("description", ""),
                    tuple(P.Part(*x) for x in parts))


def run(args) -> int:
    """Entry point of ``matap bench`` (see matap/commands/bench.py for the flags)."""
    methods = _methods(args.methods)
    objectives = None
    if args.objective is not None:
        from matap.mdp import check_objective

        objectives = (check_objective(args.objective),)
    if args.time_limit is not None and not args.time_limit > 0:
        raise MatapInputError(f"--time-limit: must be > 0, got {args.time_limit}")
    if args.workers is not None and args.workers < 1:
        raise MatapInputError(f"--workers: must be >= 1, got {args.workers}")
    cache = Path(args.instance_cache)
    command = "matap bench " + " ".join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 1 and sys.argv[1] == "bench" else "matap bench " + (args.preset or "")
    if args.preset == "table2":  # simulation under uncertainty (bench/table2.py)
        from .table2 import run as run_table2

        return run_table2(args)
    if args.instances:
        files = _load_dir(Path(args.instances))
        preset = P.Preset("custom", f"instances of {args.instances}", ())
        blocks_spec = [(f"instances of {args.instances}", files,
                        tuple(methods or ["fcfs", "spt", "lpt"]),
                        objectives or ("cmax", "csum"), args.time_limit, ())]
        out = Path(args.out or "out/bench")
    else:
        name = args.preset or "default"
        if name.endswith(".json") or Path(name).is_file():
            preset = _config(Path(name))
        else:
            preset = P.get(name)
        out = Path(args.out or f"reports/{preset.name}")
        blocks_spec = []
        for part in preset.parts:
            src = part.instances
            if isinstance(src, Path):
                files = _load_dir(src)
            else:
                files = {instance_key(p): p for p in src.generate(cache, args.limit_instances)}
            blocks_spec.append((part.label, files, tuple(methods or part.methods),
                                objectives or part.objectives,
                                args.time_limit if args.time_limit is not None else part.time_limit,
                                getattr(part, "method_limits", ())))
    import os

    workers = args.workers or (1 if args.instances else min(2, os.cpu_count() or 1))
    redo = frozenset(_methods(args.redo) or []) if getattr(args, "redo", None) else frozenset()
    runner = Runner(out, workers=workers, scheduler=args.scheduler,
                    progress=not args.no_progress, redo=redo)
    blocks = []
    for label, files, ms, objs, tl, mlims in blocks_spec:
        instances = {k: Instance.load(p) for k, p in files.items()}
        lim = dict(mlims)
        jobs = [Job(k, m, o, lim.get(m, tl), args.seed) for k in instances for m in ms for o in objs]
        rows = runner.run(jobs, instances, desc=label[:30])
        paper = None
        if preset.paper == "table1":
            first = next(iter(instances.values()))
            paper = P.PAPER_TABLE1.get((_tickets_of(first), _agent_mix(first)))
        blocks.append(Block(label, list(instances), rows, paper))
    notes = [f"Preset `{preset.name}`: {preset.description}." if preset.description else "",
             "Machine: 2-core CPU (this project's development machine); times are each "
             "method's own solve time per instance, summed."]
    if args.limit_instances:
        notes.append(f"Instances per set capped at {args.limit_instances} (the paper uses 128).")
    path = write_report(out, blocks, title=f"matap bench: {preset.name}", command=command,
                        gap_table=bool(preset.extra.get("gap_table")),
                        notes=[n for n in notes if n], instances_dir=cache if not args.instances
                        else Path(args.instances), gantt=not args.no_gantt)
    print(f"wrote {path} ({sum(len(b.rows) for b in blocks)} results)")
    return 0


def _tickets_of(inst: Instance) -> int:
    return len({t for t in inst.tickets if t is not None})


def _agent_mix(inst: Instance) -> tuple[int, ...]:
    return tuple(len(inst.agents_of_skill[inst.skills.index(s)]) if s in inst.skills else 0
                 for s in ("DR", "HW", "WR", "WS"))
