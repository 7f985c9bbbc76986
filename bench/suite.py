"""``matap bench``: run a preset (or a folder of instances, or a JSON config) and write the report.

A JSON config has the shape::

    {"name": "mine", "parts": [
        {"label": "my set", "instances": "path/to/dir",            # or:
         "generate": {"tickets": 10, "agents": "DR=2,HW=2,WR=1,WS=1", "count": 5, "seed": 0},
         "methods": ["fcfs", "ls"], "objectives": ["cmax"], "time_limit": 10,
         "options": {"ls": {"iterations": 2000}}}]}

Every key, method, objective and option is checked before anything runs (one line naming it).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from matap.commands._common import int_range, seed_arg, tickets_arg, time_limit_arg
from matap.errors import MatapInputError
from matap.instance import Instance

from . import presets as P
from .report import Block, write_report
from .runner import Job, Runner, instance_key


def _load_dir(d: Path, flag: str = "--instances") -> dict[str, Path]:
    """The instance files of folder ``d`` by INSTANCE name. Plan files are skipped with a
    warning; ``a.json`` beside ``a.json.gz`` (two files, one name) is refused."""
    if not d.is_dir():
        raise MatapInputError(f"{flag}: {str(d)!r} is not a folder")
    files = sorted([*d.glob("*.json"), *d.glob("*.json.gz")])
    out: dict[str, Path] = {}
    for p in files:
        k = instance_key(p)
        if k in out:
            raise MatapInputError(f"{flag}: {str(out[k])!r} and {str(p)!r} are two files for one "
                                  f"instance name {k!r}; keep one of them")
        out[k] = p
    for k, p in list(out.items()):
        fmt = _format_of(p)
        if fmt is not None and fmt.startswith("matap-plan/"):
            sys.stderr.write(f"matap bench: warning: {flag}: skipping {str(p)!r} (a plan file, "
                             f"not an instance)\n")
            del out[k]
    if not out:
        raise MatapInputError(f"{flag}: no .json instance files in {str(d)!r}")
    return out


def _format_of(p: Path) -> str | None:
    """The ``format`` field of a JSON file (None when it has none); errors are left to the
    instance reader, which names them."""
    from matap.jsonio import read_json

    try:
        doc = read_json(p)
    except MatapInputError:
        return None
    fmt = doc.get("format")
    return fmt if isinstance(fmt, str) else None


def name_list(text: str, flag: str) -> list[str]:
    """The names of a comma-separated flag value (``--methods``, ``--redo``); one line naming
    ``flag`` when there is none."""
    ms = [m.strip() for m in text.split(",") if m.strip()]
    if not ms:
        raise MatapInputError(f"{flag}: empty list")
    return ms


def _methods(text: str | None, flag: str = "--methods") -> list[str] | None:
    if text is None:
        return None
    from matap import methods as registry

    ms = name_list(text, flag)
    for m in ms:
        registry.get(m)  # unknown or unavailable: one-line error now, not after hours
    return ms


_CONFIG_KEYS = {"name", "description", "parts"}
_PART_KEYS = {"label", "instances", "generate", "methods", "objectives", "time_limit", "options"}
_GENERATE_KEYS = {"tickets", "agents", "count", "seed"}


def _config(path: Path) -> P.Preset:
    """A JSON config (module docstring); every key, method and objective is checked, so that
    a typo stops the run at once with one line naming it."""
    from matap import methods as registry
    from matap.mdp import check_objective

    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as e:
        raise MatapInputError(f"config: cannot read {str(path)!r} as JSON ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("parts"), list) or not doc["parts"]:
        raise MatapInputError("config: expected an object with a non-empty list 'parts'")
    _no_extra(doc, _CONFIG_KEYS, "config")
    parts = []
    for k, p in enumerate(doc["parts"]):
        where = f"config: parts[{k}]"
        if not isinstance(p, dict) or "methods" not in p:
            raise MatapInputError(f"{where} needs 'methods'")
        _no_extra(p, _PART_KEYS, where)
        ms = p["methods"]
        if not isinstance(ms, list) or not ms or not all(isinstance(m, str) for m in ms):
            raise MatapInputError(f"{where}.methods: expected a non-empty list of method names")
        for m in ms:
            try:
                registry.get(m)
            except MatapInputError as e:
                raise MatapInputError(f"{where}.methods: {str(e).removeprefix('method: ')}") from None
        objs = p.get("objectives", ["cmax", "csum"])
        if not isinstance(objs, list) or not objs:
            raise MatapInputError(f"{where}.objectives: expected a non-empty list")
        for o in objs:
            try:
                check_objective(o)
            except MatapInputError as e:
                raise MatapInputError(f"{where}.objectives: {e}") from None
        tl = p.get("time_limit")
        if tl is not None:
            tl = time_limit_arg(f"{where}.time_limit", tl)
        options = p.get("options", {})
        if not isinstance(options, dict):
            raise MatapInputError(f"{where}.options: expected an object method -> options")
        for m, o in options.items():
            if m not in ms:
                raise MatapInputError(f"{where}.options.{m}: not one of the part's methods")
            if not isinstance(o, dict):
                raise MatapInputError(f"{where}.options.{m}: expected an object")
            _check_method_options(m, o, f"{where}.options.{m}")
        if "generate" in p:
            g = p["generate"]
            if not isinstance(g, dict):
                raise MatapInputError(f"{where}.generate: expected an object")
            _no_extra(g, _GENERATE_KEYS, f"{where}.generate")
            from matap.commands._dcflags import parse_agents

            agents = parse_agents(g.get("agents"), f"{where}.generate.agents")
            nums = {}
            for key, default, lo in (("tickets", 40, 1), ("count", 1, 1), ("seed", 0, 0)):
                v = g.get(key, default)
                if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                    raise MatapInputError(f"{where}.generate.{key}: expected an integer >= {lo}, "
                                          f"got {v!r}")
                nums[key] = v
            seed_arg(f"{where}.generate.seed", nums["seed"] + nums["count"] - 1)
            tickets_arg(f"{where}.generate.tickets", nums["tickets"])
            int_range(f"{where}.generate.count", nums["count"], 1, 100000)
            s = P.InstanceSet(f"cfg-{k}", nums["tickets"], tuple(agents.items()), nums["count"],
                              nums["seed"])
        elif "instances" in p:
            if not isinstance(p["instances"], str):
                raise MatapInputError(f"{where}.instances: expected a folder name")
            s = Path(p["instances"])
        else:
            raise MatapInputError(f"{where} needs 'instances' or 'generate'")
        parts.append((p.get("label", f"part {k}"), s, tuple(ms), tuple(objs), tl,
                      tuple((m, tuple(sorted(o.items()))) for m, o in options.items())))
    preset = P.Preset(doc.get("name", path.stem), doc.get("description", ""),
                      tuple(P.Part(*x[:5]) for x in parts))
    preset.extra["options"] = {x[0]: dict(x[5]) for x in parts}
    return preset


def _no_extra(d: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise MatapInputError(f"{where}: unknown key {extra[0]!r} (known: {', '.join(sorted(allowed))})")


def _check_method_options(method: str, options: dict, where: str) -> None:
    """Options the method declares (``matap.methods.check_options`` where the registry has it)."""
    from matap import methods as registry

    check = getattr(registry, "check_options", None)
    if check is not None:
        try:
            check(method, options)
        except MatapInputError as e:
            raise MatapInputError(f"{where}: {e}") from None
    if "iterations" in options:
        v = options["iterations"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise MatapInputError(f"{where}.iterations: expected an integer >= 1, got {v!r}")


def run(args) -> int:
    """Entry point of ``matap bench`` (see matap/commands/bench.py for the flags).

    Exit status 0; 1 when some method failed on every instance it ran on (the failures are
    listed in report.md and named on stderr); 2 for bad input; 130 when interrupted (rows of
    the jobs in flight are not stored).
    """
    methods = _methods(args.methods)
    objectives = None
    if args.objective is not None:
        from matap.mdp import check_objective

        objectives = (check_objective(args.objective),)
    time_limit_arg("--time-limit", args.time_limit)
    int_range("--workers", args.workers, 1, 1024)
    seed_arg("--seed", args.seed)
    int_range("--limit-instances", args.limit_instances, 1)
    iterations = int_range("--iterations", getattr(args, "iterations", None), 1)
    if isinstance(args.scheduler, str) and "://" not in args.scheduler:
        raise MatapInputError(f"--scheduler: expected an address like tcp://host:8786, got "
                              f"{args.scheduler!r}")
    cache = Path(args.instance_cache)
    from .header import command_line

    command = getattr(args, "command_line", None) or command_line()  # exactly what ran
    if args.preset == "table2":  # simulation under uncertainty (bench/table2.py)
        from .store import lock_folder, unlock_folder
        from .table2 import run as run_table2

        t2_out = Path(args.out or "reports/table2")
        if t2_out.exists() and not t2_out.is_dir():
            raise MatapInputError(f"--out: {str(t2_out)!r} is a file, not a folder")
        t2_out.mkdir(parents=True, exist_ok=True)
        key = lock_folder(t2_out)  # one run per output folder, as for every bench
        try:
            return run_table2(args)
        finally:
            unlock_folder(key)
    if args.instances:
        files = _load_dir(Path(args.instances))
        preset = P.Preset("custom", f"instances of {args.instances}", ())
        blocks_spec = [(f"instances of {args.instances}", files,
                        tuple(methods or ["fcfs", "spt", "lpt"]),
                        objectives or ("cmax", "csum"), args.time_limit, (), {})]
        out = Path(args.out or "out/bench")
    else:
        name = args.preset or "default"
        if name.endswith(".json") or Path(name).is_file():
            preset = _config(Path(name))
        else:
            preset = P.get(name)
        out = Path(args.out or f"reports/{preset.name}")
        blocks_spec = []
        part_options = preset.extra.get("options", {})
        for part in preset.parts:
            src = part.instances
            if isinstance(src, Path):
                files = _load_dir(src, "config: instances")
            else:
                files = {instance_key(p): p for p in src.generate(cache, args.limit_instances)}
            blocks_spec.append((part.label, files, tuple(methods or part.methods),
                                objectives or part.objectives,
                                args.time_limit if args.time_limit is not None else part.time_limit,
                                getattr(part, "method_limits", ()),
                                part_options.get(part.label, {})))
    if iterations is not None:
        ms_all = sorted({m for spec in blocks_spec for m in spec[2]})
        takes = [m for m in ms_all if _has_option(m, "iterations")]
        if not takes:
            raise MatapInputError(f"--iterations: none of the methods ({', '.join(ms_all)}) has an "
                                  f"iteration mode")
    import os

    workers = args.workers or (1 if args.instances else min(2, os.cpu_count() or 1))
    redo = frozenset(_methods(args.redo, "--redo") or []) if getattr(args, "redo", None) \
        else frozenset()
    # every instance read before the output folder is touched: a bad file leaves nothing behind
    loaded = [{k: _load_instance(p) for k, p in spec[1].items()} for spec in blocks_spec]
    with Runner(out, workers=workers, scheduler=args.scheduler,
                progress=not args.no_progress, redo=redo) as runner:
        blocks = []
        for (label, _files, ms, objs, tl, mlims, opts), instances in zip(blocks_spec, loaded,
                                                                        strict=True):
            lim = dict(mlims)
            jobs = []
            for k in instances:
                for m in ms:
                    o_m = dict(opts.get(m, {}))
                    if iterations is not None and _has_option(m, "iterations"):
                        o_m["iterations"] = iterations
                    for o in objs:
                        jobs.append(Job(k, m, o, lim.get(m, tl), args.seed,
                                        tuple(sorted(o_m.items()))))
            runner.check_settings(jobs)  # before any job runs: no half-run with other settings
            blocks.append((label, instances, jobs))
        done_blocks = []
        for label, instances, jobs in blocks:
            rows = runner.run(jobs, instances, desc=label[:30])
            paper = None
            if preset.paper == "table1":
                first = next(iter(instances.values()))
                paper = P.PAPER_TABLE1.get((_tickets_of(first), _agent_mix(first)))
            done_blocks.append(Block(label, list(instances), rows, paper))
        notes = [f"Preset `{preset.name}`: {preset.description}." if preset.description else "",
                 "Times are each method's own solve time per instance, summed (the machine: "
                 "see the line above)."]
        if args.limit_instances:
            notes.append(f"Instances per set capped at {args.limit_instances} (the paper uses 128).")
        all_rows = [r for b in done_blocks for r in b.rows]
        failures, hopeless = failure_notes(all_rows)
        notes += failures
        path = write_report(out, done_blocks, title=f"matap bench: {preset.name}", command=command,
                            gap_table=bool(preset.extra.get("gap_table")),
                            notes=[n for n in notes if n], instances_dir=cache if not args.instances
                            else Path(args.instances), gantt=not args.no_gantt)
    print(f"wrote {path} ({len(all_rows)} results)")
    if hopeless:
        sys.stderr.write(f"matap bench: error: {hopeless[0]}\n")
        return 1
    return 0


def _load_instance(path: Path) -> Instance:
    """``Instance.load``, with the file named in the error (bench reads many files)."""
    try:
        return Instance.load(path)
    except MatapInputError as e:
        msg = str(e)
        raise MatapInputError(msg if str(path) in msg else f"{path}: {msg}") from None


def failure_notes(rows: list[dict[str, str]]) -> tuple[list[str], list[str]]:
    """Report lines on the rows whose method raised an error, and one line per method that
    failed on every row it has (those make ``matap bench`` exit 1)."""
    by_method: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        by_method.setdefault(r["method"], []).append(r)
    lines, hopeless = [], []
    for m, rs in by_method.items():
        bad = [r for r in rs if r.get("error")]
        if not bad:
            continue
        first = bad[0]
        msg = (f"method {m} failed on {len(bad)} of {len(rs)} runs (first: {first['instance']} "
               f"{first['objective']}: {first['error']})")
        lines.append(f"**Failures**: {msg}.")
        if len(bad) == len(rs):
            hopeless.append(msg)
    return lines, hopeless


def _has_option(method: str, option: str) -> bool:
    """Whether ``method``'s solve function declares the keyword ``option``."""
    import inspect

    from matap import methods as registry

    fn = registry.get(method)
    try:
        return option in inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False


def _tickets_of(inst: Instance) -> int:
    return len({t for t in inst.tickets if t is not None})


def _agent_mix(inst: Instance) -> tuple[int, ...]:
    return tuple(len(inst.agents_of_skill[inst.skills.index(s)]) if s in inst.skills else 0
                 for s in ("DR", "HW", "WR", "WS"))
