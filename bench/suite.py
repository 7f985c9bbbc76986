"""``matap bench``: run a preset (or a folder of instances, or a JSON config) and write the report.

A JSON config has the shape::

    {"name": "mine", "parts": [
        {"label": "my set", "instances": "path/to/dir",            # or:
         "generate": {"tickets": 10, "agents": "DR=2,HW=2,WR=1,WS=1", "count": 5, "seed": 0},
         "methods": ["fcfs", "ls"], "objectives": ["cmax"], "time_limit": 10,
         "options": {"ls": {"iterations": 2000}}}]}

Every key, method, objective and option is checked before anything runs (one line naming it,
exit 2, nothing written): each value has its type (``name``, ``description`` and ``label``
strings, labels distinct), an option value has the type its method declares, and the values of
options other than ``iterations`` are tried on the part's smallest instance first (a short
probe run; a method that rejects a value names it). A method or objective named twice in one
part counts once (the order kept), like a repeated name in ``--methods``.
"""

from __future__ import annotations

import inspect
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from matap.commands._common import int_range, seed_arg, tickets_arg, time_limit_arg
from matap.errors import MatapInputError
from matap.instance import Instance

from . import presets as P
from .report import Block, write_report
from .runner import Job, Runner, instance_key, scheduler_client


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
    """The names of a comma-separated flag value (``--methods``, ``--redo``), each once, in the
    order of their first mention (``fcfs,fcfs`` is ``fcfs``: one row per instance, method and
    objective); one line naming ``flag`` when there is none."""
    ms = list(dict.fromkeys(m.strip() for m in text.split(",") if m.strip()))
    if not ms:
        raise MatapInputError(f"{flag}: empty list")
    return ms


def _methods(text: str | None, flag: str = "--methods") -> list[str] | None:
    if text is None:
        return None
    from matap import methods as registry

    ms = name_list(text, flag)
    for m in ms:
        try:
            registry.get(m)  # unknown or unavailable: one-line error now, not after hours
        except MatapInputError as e:
            raise MatapInputError(f"{flag}: {e}") from None
    return ms


_CONFIG_KEYS = {"name", "description", "parts"}
_PART_KEYS = {"label", "instances", "generate", "methods", "objectives", "time_limit", "options"}
_GENERATE_KEYS = {"tickets", "agents", "count", "seed"}


def _config(path: Path) -> P.Preset:
    """A JSON config (module docstring); every key, method, objective, value type and option
    name (and type) is checked, so that a typo stops the run at once with one line naming it.
    Methods and objectives named twice in a part count once (order kept); two parts with one
    label are refused. Option values are tried later, on the instances (:func:`_probe_options`)."""
    from matap import methods as registry
    from matap.mdp import check_objective

    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, ValueError) as e:
        raise MatapInputError(f"config: cannot read {str(path)!r} as JSON ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("parts"), list) or not doc["parts"]:
        raise MatapInputError("config: expected an object with a non-empty list 'parts'")
    _no_extra(doc, _CONFIG_KEYS, "config")
    name = _text(doc, "name", "config: ", path.stem)
    description = _text(doc, "description", "config: ", "", empty=True)
    parts = []
    labels: dict[str, int] = {}
    for k, p in enumerate(doc["parts"]):
        where = f"config: parts[{k}]"
        if not isinstance(p, dict) or "methods" not in p:
            raise MatapInputError(f"{where} needs 'methods'")
        _no_extra(p, _PART_KEYS, where)
        label = _text(p, "label", f"{where}.", f"part {k}")
        if label in labels:
            raise MatapInputError(f"{where}.label: {label!r} is the label of parts[{labels[label]}] "
                                  f"too; give each part its own label")
        labels[label] = k
        ms = p["methods"]
        if not isinstance(ms, list) or not ms or not all(isinstance(m, str) for m in ms):
            raise MatapInputError(f"{where}.methods: expected a non-empty list of method names")
        ms = list(dict.fromkeys(ms))  # a method named twice runs once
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
        objs = [str(o) for o in dict.fromkeys(objs)]  # an objective named twice runs once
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
        parts.append((label, s, tuple(ms), tuple(objs), tl,
                      tuple((m, tuple(sorted(o.items()))) for m, o in options.items())))
    preset = P.Preset(name, description, tuple(P.Part(*x[:5]) for x in parts))
    preset.extra["options"] = {x[0]: dict(x[5]) for x in parts}
    preset.extra["config"] = True  # option values are probed before the run (_probe_options)
    return preset


def _text(d: dict, key: str, where: str, default: str, *, empty: bool = False) -> str:
    """``d[key]`` (``default`` when absent), which must be a string (a non-empty one unless
    ``empty``); else one line naming ``where + key`` (``config: parts[0].label``) and the
    value."""
    v = d.get(key, default)
    if not isinstance(v, str) or (not empty and not v.strip()):
        raise MatapInputError(f"{where}{key}: expected a{'' if empty else ' non-empty'} string, "
                              f"got {v!r}")
    return v


def _no_extra(d: dict, allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise MatapInputError(f"{where}: unknown key {extra[0]!r} (known: {', '.join(sorted(allowed))})")


def _check_method_options(method: str, options: dict, where: str) -> None:
    """Options the method declares (``matap.methods.check_options``), each value of the type
    the method's signature gives it (:func:`_check_option_type`), ``iterations`` an integer
    >= 1; else one line naming ``where.OPTION`` and the value. (The values a method accepts
    beyond their type are tried by :func:`_probe_options` once the instances are read.)"""
    from matap import methods as registry

    try:
        m = registry.check_options(method, options)
    except MatapInputError as e:
        raise MatapInputError(f"{where}: {e}") from None
    if "iterations" in options:
        v = options["iterations"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise MatapInputError(f"{where}.iterations: expected an integer >= 1, got {v!r}")
    try:
        params = inspect.signature(m.function).parameters
    except (TypeError, ValueError):
        return
    for key, v in options.items():
        if key in params:
            _check_option_type(params[key].annotation, v, f"{where}.{key}")


#: JSON values for the type names of method signatures (``Path``: a file name; ``Plan``:
#: nothing a JSON config can give)
_JSON_TYPES: dict[str, tuple[str, tuple[type, ...]]] = {
    "bool": ("true or false", (bool,)), "int": ("an integer", (int,)),
    "float": ("a number", (int, float)), "str": ("a string", (str,)),
    "Path": ("a file name", (str,)), "None": ("null", (type(None),)),
    "dict": ("an object", (dict,)), "list": ("a list", (list,)),
    "tuple": ("a list", (list,)), "Plan": ("", ()),
}


def _check_option_type(annotation: object, v: object, where: str) -> None:
    """Raise one line naming ``where`` unless ``v`` (a JSON value) is of the ``annotation`` of
    the option (``int | None``, ``str | Path | None``, ...; as a string or a type). Numbers must
    be finite, ``true``/``false`` are not numbers. An annotation with a type outside
    :data:`_JSON_TYPES` (or none) is not checked."""
    import math

    if annotation is None or annotation is inspect.Parameter.empty:
        return
    text = annotation.__name__ if isinstance(annotation, type) else str(annotation)
    names = [t.strip().removeprefix("typing.").split("[", 1)[0] for t in text.split("|")]
    if not names or any(n not in _JSON_TYPES for n in names):
        return
    ok = any(isinstance(v, _JSON_TYPES[n][1]) and not (isinstance(v, bool) and n in ("int", "float"))
             for n in names)
    if ok and isinstance(v, float) and not math.isfinite(v):
        ok = False
    if not ok:
        wanted = " or ".join(dict.fromkeys(_JSON_TYPES[n][0] for n in names if _JSON_TYPES[n][0]))
        wanted = wanted or "a value of another kind"
        raise MatapInputError(f"{where}: expected {wanted}, got {v!r}")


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
        specs = [_Spec(f"instances of {args.instances}", files,
                       tuple(methods or ["fcfs", "spt", "lpt"]), objectives or ("cmax", "csum"),
                       args.time_limit, where="--instances", shown=("cmax", "csum"))]
        out = Path(args.out or "out/bench")
    else:
        name = args.preset or "default"
        if name.endswith(".json") or Path(name).is_file():
            preset = _config(Path(name))
        else:
            preset = P.get(name)
        out = Path(args.out or f"reports/{preset.name}")
        specs = []
        part_options = preset.extra.get("options", {})
        for k, part in enumerate(preset.parts):
            src = part.instances
            if isinstance(src, Path):
                files = _load_dir(src, "config: instances")
            else:
                files = {instance_key(p): p for p in src.generate(cache, args.limit_instances)}
            specs.append(_Spec(part.label, files, tuple(methods or part.methods),
                               objectives or part.objectives,
                               args.time_limit if args.time_limit is not None else part.time_limit,
                               getattr(part, "method_limits", ()),
                               part_options.get(part.label, {}),
                               f"config: parts[{k}]" if preset.extra.get("config")
                               else f"preset {preset.name}: {part.label}",
                               tuple(part.objectives)))
    if iterations is not None:
        ms_all = sorted({m for spec in specs for m in spec.methods})
        takes = [m for m in ms_all if _has_option(m, "iterations")]
        if not takes:
            raise MatapInputError(f"--iterations: none of the methods ({', '.join(ms_all)}) has an "
                                  f"iteration mode")
    import os

    workers = args.workers or (1 if args.instances else min(2, os.cpu_count() or 1))
    redo = frozenset(_methods(args.redo, "--redo") or []) if getattr(args, "redo", None) \
        else frozenset()
    # every instance read before the output folder is touched: a bad file leaves nothing behind
    loaded = [{k: _load_instance(p) for k, p in spec.files.items()} for spec in specs]
    planned = [_jobs(spec, instances, iterations, args.seed)
               for spec, instances in zip(specs, loaded, strict=True)]
    _check_one_setting_per_job(specs, planned)
    _probe_options(specs, loaded, args.seed, workers if args.scheduler is None else 1)
    with scheduler_client(args.scheduler) as client, \
            Runner(out, workers=workers, scheduler=client,
                   progress=not args.no_progress, redo=redo,
                   redo_objectives=(("cmax", "csum") if getattr(args, "objective", None) is None
                                    else (args.objective,))) as runner:
        blocks = []
        for spec, instances, jobs in zip(specs, loaded, planned, strict=True):
            runner.verify(jobs, instances)  # stored rows re-scored: those not backed run again
            runner.check_settings(jobs)  # before any job runs: no half-run with other settings
            blocks.append((spec, instances, jobs))
        done_blocks = []
        for spec, instances, jobs in blocks:
            label = spec.label
            rows = runner.run(jobs, instances, desc=label[:30])
            # --objective O: the block's other objectives keep their stored rows in the report
            rows += [runner.done[(k, m, o)] for k in instances for m in spec.methods
                     for o in spec.shown if o not in spec.objectives
                     and (k, m, o) in runner.done]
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
        # one row per (instance, method, objective), however many parts show it
        unique = {(r["instance"], r["method"], r["objective"]): r for r in all_rows}
        n_rows = len(unique)
        failures, hopeless = failure_notes(list(unique.values()))
        notes += failures
        path = write_report(out, done_blocks, title=f"matap bench: {preset.name}", command=command,
                            gap_table=bool(preset.extra.get("gap_table")),
                            notes=[n for n in notes if n], instances_dir=cache if not args.instances
                            else Path(args.instances), gantt=not args.no_gantt)
    print(f"wrote {path} ({n_rows} results)")
    if hopeless:
        sys.stderr.write(f"matap bench: error: {hopeless[0]}\n")
        return 1
    return 0


@dataclass
class _Spec:
    """One block of a bench run before its instances are read: a preset part, a config part or
    the ``--instances`` folder. ``where`` names it in error messages (``config: parts[1]``)."""

    label: str
    files: dict[str, Path]
    methods: tuple[str, ...]
    objectives: tuple[str, ...]
    time_limit: float | None
    method_limits: tuple[tuple[str, float], ...] = ()
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    where: str = ""
    shown: tuple[str, ...] = ()  # objectives the report shows (stored rows where not run)


def _jobs(spec: _Spec, instances: dict[str, Instance], iterations: int | None,
          seed: int) -> list[Job]:
    """The jobs of one block: every instance x method x objective (the names are unique: made so
    where they are read, :func:`name_list` and :func:`_config`), each with the block's time
    limit (or its method's own), ``seed`` and the method's options (``iterations`` added for
    the methods that have an iteration mode when ``--iterations`` is given)."""
    lim = dict(spec.method_limits)
    jobs = []
    for k in instances:
        for m in spec.methods:
            o_m = dict(spec.options.get(m, {}))
            if iterations is not None and _has_option(m, "iterations"):
                o_m["iterations"] = iterations
            for o in spec.objectives:
                jobs.append(Job(k, m, o, lim.get(m, spec.time_limit), seed,
                                tuple(sorted(o_m.items()))))
    return jobs


def _check_one_setting_per_job(specs: list[_Spec], planned: list[list[Job]]) -> None:
    """One line naming both blocks when two of them ask for the same (instance, method,
    objective) with other settings (time limit, options): results.csv holds one row per job,
    which could not be both. The same job with the same settings in two blocks runs once."""
    from .runner import settings_of

    first: dict[tuple[str, str, str], tuple[dict[str, str], str]] = {}
    for spec, jobs in zip(specs, planned, strict=True):
        for j in jobs:
            a, seen_in = first.setdefault(j.key, (settings_of(j), spec.where))
            b = settings_of(j)
            if a != b:
                diff = next(k for k in a if a[k] != b[k])
                raise MatapInputError(
                    f"{spec.where}: {j.instance!r} {j.method} {j.objective} is also a job of "
                    f"{seen_in}, with "
                    f"{diff}={a[diff] or 'none'} there and {b[diff] or 'none'} here; "
                    f"results.csv holds one row per instance, method and objective")


PROBE_TIME_LIMIT = 0.1
"""Seconds a probe run (:func:`_probe_options`) gives its method."""


def _probe_options(specs: list[_Spec], loaded: list[dict[str, Instance]], seed: int,
                   workers: int) -> None:
    """Try the option values of each block's methods before anything is written: each method
    with options other than ``iterations`` runs once per objective on the block's smallest
    instance (time limit :data:`PROBE_TIME_LIMIT`, ``iterations`` set to 1). A method that
    rejects a value with an error naming the option (``agent_choice: must be one of ...``) is
    one line naming ``where.options.METHOD.OPTION`` (the first such block, method and
    objective), exit 2; any other failure is left to the run, which records it as the method's
    failure. Probes run in ``workers`` processes when ``workers`` > 1 (the run's own pool then
    starts from a process that has run no method)."""
    probes: dict[tuple, tuple] = {}
    for spec, instances in zip(specs, loaded, strict=True):
        if not instances:
            continue
        inst = min(instances.values(), key=lambda i: (i.n_tasks, i.n_agents))
        for m in dict.fromkeys(spec.methods):
            opts = dict(spec.options.get(m, {}))
            if not set(opts) - {"iterations"}:
                continue  # iterations is checked by the bench itself
            if "iterations" in opts:
                opts["iterations"] = 1
            for o in dict.fromkeys(spec.objectives):
                key = (id(inst), m, o, json.dumps(opts, sort_keys=True, default=str))
                probes.setdefault(key, (len(probes), f"{spec.where}.options.{m}", m, inst, o,
                                        seed, opts))
    if not probes:
        return
    args = list(probes.values())
    if workers > 1:
        from matap.pool import pool_map

        found = list(pool_map(_probe, args, min(workers, len(args))))
    else:
        found = [_probe(*a) for a in args]
    found = sorted(r for r in found if r is not None)
    if found:
        _, where, option, detail = found[0]
        raise MatapInputError(f"{where}.{option}: {detail}")


def _probe(index: int, where: str, method: str, inst: Instance, objective: str, seed: int,
           options: dict[str, Any]) -> tuple[int, str, str, str] | None:
    """Run ``method`` once with ``options`` (:func:`_probe_options`); returns ``(index, where,
    option, what is wrong)`` when the options make it raise a ``ValueError``
    (``MatapInputError`` included) or ``TypeError``, else None (any other outcome is the run's
    to record).

    The option at fault is the one the error's message starts with; when the message names
    none (``ls`` given ``start`` = ``"nope"`` says ``method: unknown method 'nope'``), it is
    the first option that fails alone while the method runs with its defaults; when the
    defaults fail too, the failure is the method's, not the config's (None).
    """
    import re

    msg = _probe_error(method, inst, objective, seed, options)
    if msg is None:
        return None
    for opt in sorted(set(options) - {"iterations"}, key=len, reverse=True):  # iterations: 1 here
        m = re.match(rf"(?:option )?{re.escape(opt)}(?![A-Za-z0-9_])[\s:]*", msg)
        if m:
            return index, where, opt, msg[m.end():] or msg
    base = {k: v for k, v in options.items() if k == "iterations"}
    if _probe_error(method, inst, objective, seed, base) is not None:
        return None
    for opt, v in options.items():
        if opt in base:
            continue
        alone = _probe_error(method, inst, objective, seed, {**base, opt: v})
        if alone is not None:
            return index, where, opt, alone
    return None


def _probe_error(method: str, inst: Instance, objective: str, seed: int,
                 options: dict[str, Any]) -> str | None:
    """The message (on one line) of the ``ValueError`` or ``TypeError`` that ``method`` with
    ``options`` raises on ``inst`` within :data:`PROBE_TIME_LIMIT`; None when it raises none."""
    from matap import methods as registry

    try:
        registry.solve(method, inst, objective, time_limit=PROBE_TIME_LIMIT, seed=seed, **options)
    except Exception as e:  # noqa: BLE001 - only a ValueError or TypeError can be the config's
        if isinstance(e, (ValueError, TypeError)):
            return " ".join(str(e).split())[:300]
    return None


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
