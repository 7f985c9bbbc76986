"""Helpers shared by the command modules: the one checks of flag values every command uses.

Documented ranges (docs/reliability.md): seeds are integers in ``0 .. MAX_SEED`` (2**31 - 1, what
every method and generator accepts); time limits are finite numbers of seconds in
``(0, MAX_TIME_LIMIT]``.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from matap.errors import MatapInputError

MAX_SEED = 2**31 - 1
"""The largest seed any command accepts (CP-SAT's seed is a 32-bit signed integer)."""

MAX_TIME_LIMIT = 1e6
"""The largest time limit in seconds (about 11.6 days); ``inf`` is not a time limit."""


MAX_TICKETS = 1000
"""The most tickets ``generate`` and ``train`` draw per instance (about 3000 tasks: the transfer
matrices already take hundreds of MB)."""


def tickets_arg(name: str, value: int) -> int:
    """A ticket count in 1 .. MAX_TICKETS."""
    return int_range(name, value, 1, MAX_TICKETS)


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout (the only thing ``--json`` prints there); a NaN or an
    infinity, which JSON cannot hold, becomes null rather than the non-JSON ``Infinity``."""
    from matap.jsonio import dumps

    try:
        text = dumps(obj)
    except ValueError:
        text = dumps(_finite(obj))
    sys.stdout.write(text + "\n")


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _finite(obj.tolist())
    return obj


def positive_float(name: str, value: float | None) -> float | None:
    """``value`` unless it is not a finite number > 0 (None stays None)."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise MatapInputError(f"{name}: must be a finite number > 0, got {value}")
    return value


def time_limit_arg(name: str, value: Any) -> float | None:
    """A time limit in seconds: a number in (0, MAX_TIME_LIMIT] (None: no limit)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MatapInputError(f"{name}: must be a number of seconds, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise MatapInputError(f"{name}: must be a finite number of seconds > 0, got {value}")
    if v > MAX_TIME_LIMIT:
        raise MatapInputError(f"{name}: at most {MAX_TIME_LIMIT:g} seconds, got {value}")
    return v


def seed_arg(name: str, value: Any) -> int:
    """A seed: an integer in 0 .. MAX_SEED (one range for every command and method)."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
            not 0 <= int(value) <= MAX_SEED:
        raise MatapInputError(f"{name}: must be an integer in 0..{MAX_SEED}, got {value!r}")
    return int(value)


def int_range(name: str, value: int | None, lo: int, hi: int | None = None) -> int | None:
    """``value`` unless it is outside ``lo .. hi`` (None stays None)."""
    if value is not None and (value < lo or (hi is not None and value > hi)):
        rng = f">= {lo}" if hi is None else f">= {lo} and <= {hi}"
        raise MatapInputError(f"{name}: must be {rng}, got {value}")
    return value


def warn_plan_instance(paths: list[str], plans: list[Any], inst: Any) -> None:
    """A warning on stderr for each plan whose ``instance`` field names another instance than
    ``inst`` (the plan may still fit it; evaluate and gantt go on)."""
    for path, plan in zip(paths, plans, strict=True):
        name = getattr(plan, "instance", None)
        if name is None:
            try:
                from matap.jsonio import read_json

                name = read_json(path).get("instance")
            except MatapInputError:
                name = None
        if isinstance(name, str) and name and name != inst.name:
            sys.stderr.write(f"matap: warning: {path} is a plan for instance {name!r}, not "
                             f"{inst.name!r}\n")


def nonneg_int(name: str, value: int) -> int:
    if value < 0:
        raise MatapInputError(f"{name}: must be >= 0, got {value}")
    return value
