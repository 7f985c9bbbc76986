"""Classic instance files as MATAP instances (``shared/benchmarks/external/MAPPING.md``).

* :func:`from_vallada_ruiz`: unrelated parallel machines with machine- and sequence-dependent
  setups (R | S_ijk | C_max, Vallada and Ruiz 2011): one skill ``M``, one agent per machine,
  one zero-duration task per job, ``agent_transfer[Mk][i][j] = S_k[i][j] + p_jk`` and
  ``initial_transfer[Mk][j] = p_jk``; C_max of a plan is the makespan of the same schedule.
* :func:`from_tsplib`: a TSPLIB 95 file (TSP or ATSP): one skill ``V``, one agent ``V0`` at
  the depot (node 1), one zero-duration task per other node, transfer = TSPLIB distance. Then
  C_sum is the latency of the open path (traveling repairman) and C_max its length. With
  ``closing=True`` a task ``RET`` at the depot closes the tour: transfer into RET = distance to
  the depot, out of RET (and from the start to RET) a constant larger than any useful plan's
  objective, so every optimal plan ends with RET, C_max is the tour length (TSP) and C_sum the
  minimum latency with the return counted, as in the literature.

Distances follow TSPLIB 95 exactly (tsp95.pdf and the TSPLIB FAQ): EUC_2D and CEIL_2D round the
Euclidean distance to the nearest integer (resp. up), ATT is the pseudo-Euclidean distance, GEO
converts DDD.MM coordinates with PI = 3.141592 (degrees truncated) and RRR = 6378.388 and
truncates the distance plus one, EXPLICIT reads the matrix in its stated EDGE_WEIGHT_FORMAT.
Every problem with a file is a :class:`~matap.errors.FormatError` naming the file and what is
wrong.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from matap.errors import FormatError
from matap.instance import INSTANCE_FORMAT, MAX_TIME

MAX_TASKS = 5000
"""The most tasks an import may have (TSPLIB nodes, Vallada-Ruiz jobs): a header is checked
against it before anything is allocated, so a tiny file cannot ask for a huge matrix. 5000
nodes are a 200 MB distance matrix (25 million numbers in the instance file); the largest
generated instances (``--tickets 1000``) have about 3000 tasks."""
MAX_AGENTS = 1000
"""The most agents (Vallada-Ruiz machines) an import may have."""
MAX_ENTRIES = MAX_TASKS * MAX_TASKS
"""The most transfer-matrix entries an import may have (Vallada-Ruiz: machines x jobs^2)."""

# ---------------------------------------------------------------------------- TSPLIB 95

_COORD_TYPES = {"EUC_2D", "CEIL_2D", "ATT", "GEO", "MAN_2D", "MAX_2D"}
_FORMATS = {"FULL_MATRIX", "UPPER_ROW", "LOWER_ROW", "UPPER_DIAG_ROW", "LOWER_DIAG_ROW",
            "UPPER_COL", "LOWER_COL", "UPPER_DIAG_COL", "LOWER_DIAG_COL"}


def nint(x: float) -> int:
    """TSPLIB's nint: nearest integer, halves away from zero (as ``(int)(x + 0.5)`` for x >= 0)."""
    return int(math.floor(x + 0.5)) if x >= 0 else -int(math.floor(-x + 0.5))


def _geo_radians(x: float) -> float:
    deg = int(x)  # truncation, as in the TSPLIB FAQ's reference code
    minutes = x - deg
    return 3.141592 * (deg + 5.0 * minutes / 3.0) / 180.0


def tsplib_distance(kind: str, a: tuple[float, float], b: tuple[float, float]) -> int:
    """The TSPLIB 95 distance of type ``kind`` between two coordinate pairs."""
    dx, dy = a[0] - b[0], a[1] - b[1]
    if kind == "EUC_2D":
        return nint(math.sqrt(dx * dx + dy * dy))
    if kind == "CEIL_2D":
        return int(math.ceil(math.sqrt(dx * dx + dy * dy)))
    if kind == "MAN_2D":
        return nint(abs(dx) + abs(dy))
    if kind == "MAX_2D":
        return max(nint(abs(dx)), nint(abs(dy)))
    if kind == "ATT":
        r = math.sqrt((dx * dx + dy * dy) / 10.0)
        t = nint(r)
        return t + 1 if t < r else t
    if kind == "GEO":
        lat_i, lon_i = _geo_radians(a[0]), _geo_radians(a[1])
        lat_j, lon_j = _geo_radians(b[0]), _geo_radians(b[1])
        rrr = 6378.388
        q1 = math.cos(lon_i - lon_j)
        q2 = math.cos(lat_i - lat_j)
        q3 = math.cos(lat_i + lat_j)
        arg = 0.5 * ((1.0 + q1) * q2 - (1.0 - q1) * q3)
        return int(rrr * math.acos(max(-1.0, min(1.0, arg))) + 1.0)
    raise ValueError(f"unsupported EDGE_WEIGHT_TYPE {kind}")


def explicit_matrix(fmt: str, n: int, numbers: list[float], where: str = "file") -> np.ndarray:
    """The n x n matrix of an EXPLICIT section in format ``fmt`` (symmetric formats mirrored).

    A FULL_MATRIX needs n*n numbers; the triangular formats n(n-1)/2 or n(n+1)/2 (with the
    diagonal). Extra numbers are an error, except that a FULL_MATRIX may not end early.
    """
    if fmt not in _FORMATS:
        raise FormatError(where, f"EDGE_WEIGHT_FORMAT {fmt!r} is not supported")
    if fmt == "FULL_MATRIX":
        if len(numbers) != n * n:
            raise FormatError(where, f"FULL_MATRIX needs {n * n} numbers, found {len(numbers)}")
        return np.asarray(numbers, dtype=float).reshape(n, n)
    diag = "DIAG" in fmt
    need = n * (n + 1) // 2 if diag else n * (n - 1) // 2
    if len(numbers) != need:  # before anything of size n^2 is built
        raise FormatError(where, f"{fmt} with dimension {n} needs {need} numbers, "
                                 f"found {len(numbers)}")
    m = np.zeros((n, n))
    # positions in row-major order of the upper (or lower) triangle
    if fmt.startswith("UPPER") and fmt.endswith("ROW") or fmt.startswith("LOWER") and \
            fmt.endswith("COL"):
        # upper triangle by rows == lower triangle by columns
        pairs = [(i, j) for i in range(n) for j in range(i if diag else i + 1, n)]
    else:
        # lower triangle by rows == upper triangle by columns
        pairs = [(i, j) for i in range(n) for j in range(0, i + 1 if diag else i)]
    for (i, j), w in zip(pairs, numbers, strict=True):
        m[i, j] = m[j, i] = w
    if not diag:
        np.fill_diagonal(m, 0.0)
    return m


def read_tsplib(path: str | Path) -> dict[str, Any]:
    """Parse a TSPLIB 95 file: ``{"name", "type", "dimension", "distance"}`` with the full
    distance matrix (diagonal set to 0)."""
    p = Path(path)
    try:
        text = p.read_text(errors="replace")
    except FileNotFoundError:
        raise FormatError(str(p), "no such file") from None
    except OSError as e:
        raise FormatError(str(p), f"cannot read ({e.strerror})") from None
    head: dict[str, str] = {}
    coords: dict[int, tuple[float, float]] = {}
    weights: list[float] = []
    section = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line:
            continue
        if line == "EOF":
            break
        key = line.split(":", 1)[0].strip().upper() if ":" in line else line.upper()
        if ":" in line and key.replace("_", "").isalpha() and not key.endswith("SECTION"):
            head[key] = line.split(":", 1)[1].strip()
            section = None
            continue
        if key.endswith("SECTION"):
            section = key
            continue
        try:
            vals = [float(x) for x in line.split()]
        except ValueError:
            raise FormatError(str(p), f"cannot read line {line[:40]!r}") from None
        if not all(math.isfinite(v) and abs(v) <= MAX_TIME for v in vals):
            raise FormatError(str(p), f"line {line[:40]!r}: numbers must be finite and at most "
                                      f"{MAX_TIME:g} in size")
        if section == "NODE_COORD_SECTION":
            if len(vals) < 3:
                raise FormatError(str(p), f"NODE_COORD_SECTION line {line[:40]!r}")
            coords[int(vals[0])] = (vals[1], vals[2])
        elif section == "EDGE_WEIGHT_SECTION":
            weights.extend(vals)
        # DISPLAY_DATA_SECTION and others are ignored
    if "DIMENSION" not in head:
        raise FormatError(str(p), "DIMENSION missing (not a TSPLIB file?)")
    try:
        n = int(head["DIMENSION"])
    except ValueError:
        raise FormatError(str(p), f"DIMENSION {head['DIMENSION']!r} is not an integer") from None
    if n < 2:
        raise FormatError(str(p), f"DIMENSION must be at least 2, got {n}")
    if n > MAX_TASKS:
        raise FormatError(str(p), f"DIMENSION must be at most {MAX_TASKS} (the most tasks an "
                                  f"import may have), got {n}")
    typ = head.get("TYPE", "TSP").split()[0].upper()
    if typ not in ("TSP", "ATSP"):
        raise FormatError(str(p), f"TYPE {typ!r} is not TSP or ATSP")
    ewt = head.get("EDGE_WEIGHT_TYPE", "").upper()
    if ewt == "EXPLICIT":
        fmt = head.get("EDGE_WEIGHT_FORMAT", "FULL_MATRIX").upper()
        dist = explicit_matrix(fmt, n, weights, str(p))
    elif ewt in _COORD_TYPES:
        if len(coords) != n or sorted(coords) != list(range(1, n + 1)):
            raise FormatError(str(p), f"NODE_COORD_SECTION must list nodes 1..{n}")
        pts = [coords[i] for i in range(1, n + 1)]
        dist = np.array([[0.0 if i == j else tsplib_distance(ewt, pts[i], pts[j])
                          for j in range(n)] for i in range(n)])
    else:
        raise FormatError(str(p), f"EDGE_WEIGHT_TYPE {ewt or 'missing'!r} is not supported")
    dist = np.asarray(dist, dtype=float)
    np.fill_diagonal(dist, 0.0)  # "infinite" placeholders on the diagonal are ignored
    if not np.all(np.isfinite(dist)) or (dist < 0).any() or (dist > MAX_TIME).any():
        raise FormatError(str(p), f"distances must be finite, >= 0 and at most {MAX_TIME:g}")
    return {"name": head.get("NAME", p.stem).split()[0] if head.get("NAME") else p.stem,
            "type": typ, "dimension": n, "distance": dist}


def tour_length(dist: np.ndarray, order: list[int]) -> float:
    """Length of the closed tour visiting ``order`` (0-based nodes) and returning."""
    return float(sum(dist[order[k], order[(k + 1) % len(order)]] for k in range(len(order))))


def latency(dist: np.ndarray, order: list[int], *, closing: bool = True) -> float:
    """Sum of arrival times along ``order`` from ``order[0]`` (plus the return when closing)."""
    t, total = 0.0, 0.0
    for a, b in zip(order, order[1:], strict=False):
        t += dist[a, b]
        total += t
    if closing:
        total += t + dist[order[-1], order[0]]
    return float(total)


def tsplib_to_instance_dict(data: dict[str, Any], *, closing: bool = False) -> dict[str, Any]:
    """The ``matap-instance/1`` document of a parsed TSPLIB problem (see the module docstring)."""
    dist = data["distance"]
    n = data["dimension"]
    nodes = list(range(1, n))  # node 1 (index 0) is the depot
    ids = [f"n{k + 1}" for k in nodes]
    T = len(nodes) + (1 if closing else 0)
    tr = np.zeros((T, T))
    tr[: n - 1, : n - 1] = dist[1:, 1:]
    init = np.zeros(T)
    init[: n - 1] = dist[0, 1:]
    meta: dict[str, Any] = {"source": "tsplib", "tsplib_name": data["name"],
                            "tsplib_type": data["type"], "depot": "node 1", "closing": closing}
    if closing:
        order = list(range(n))
        big = latency(dist, order, closing=True) + tour_length(dist, order) + 1.0
        tr[: n - 1, n - 1] = dist[1:, 0]
        tr[n - 1, :] = big
        tr[n - 1, n - 1] = 0.0
        init[n - 1] = big
        ids.append("RET")
        meta["return_penalty"] = big
    tasks = [{"id": t, "duration": 0.0, "skills": ["V"]} for t in ids]
    return {
        "format": INSTANCE_FORMAT,
        "name": data["name"] + ("-ret" if closing else ""),
        "time_unit": "1",
        "skills": ["V"],
        "agents": [{"id": "V0", "skill": "V", "ready": 0.0, "next": None}],
        "tasks": tasks,
        "transfer": {"V": tr.tolist()},
        "initial_transfer": {"V0": init.tolist()},
        "precedence": [],
        "meta": meta,
    }


def from_tsplib(path: str | Path, *, closing: bool = False) -> dict[str, Any]:
    """Read a TSPLIB file and return its ``matap-instance/1`` document."""
    return tsplib_to_instance_dict(read_tsplib(path), closing=closing)


# ---------------------------------------------------------------------------- Vallada-Ruiz


def read_vallada_ruiz(path: str | Path) -> dict[str, Any]:
    """Parse a Vallada-Ruiz RSDST file: ``{"n", "m", "p" (n, m), "setup" (m, n, n)}``."""
    p = Path(path)
    try:
        tokens = p.read_text(errors="replace").split()
    except FileNotFoundError:
        raise FormatError(str(p), "no such file") from None
    except OSError as e:
        raise FormatError(str(p), f"cannot read ({e.strerror})") from None
    pos = 0

    def take() -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise FormatError(str(p), "file ends early")
        pos += 1
        return tokens[pos - 1]

    def num() -> int:
        t = take()
        if len(t) > 30:
            raise FormatError(str(p), f"a number with {len(t)} characters ({t[:20]}...): "
                                      f"times are at most {MAX_TIME:g}")
        try:
            v = int(t)
        except ValueError:
            raise FormatError(str(p), f"expected an integer, got {t!r}") from None
        if v > MAX_TIME:
            raise FormatError(str(p), f"time {v} is larger than {MAX_TIME:g} (the largest time)")
        return v

    n, m = num(), num()
    num()  # unused third number of line 1
    m2 = num()
    if n < 1 or m < 1 or m2 != m:
        raise FormatError(str(p), f"header n={n} m={m} (second line {m2}) is not valid")
    # the header's sizes, before anything is allocated (a tiny file may claim any size)
    if n > MAX_TASKS:
        raise FormatError(str(p), f"header n (jobs) must be at most {MAX_TASKS} (the most tasks "
                                  f"an import may have), got {n}")
    if m > MAX_AGENTS:
        raise FormatError(str(p), f"header m (machines) must be at most {MAX_AGENTS} (the most "
                                  f"agents an import may have), got {m}")
    if m * n * n > MAX_ENTRIES:
        raise FormatError(str(p), f"header n={n} m={m}: {m} setup matrices of {n} x {n} are "
                                  f"more than {MAX_ENTRIES} entries")
    need = 4 + 2 * n * m + 1 + m * (1 + n * n)
    if len(tokens) < need:
        raise FormatError(str(p), f"file ends early: header n={n} m={m} needs {need} numbers "
                                  f"and words, the file has {len(tokens)}")
    proc = np.zeros((n, m))
    for j in range(n):
        for _ in range(m):
            k = num()
            if not 0 <= k < m:
                raise FormatError(str(p), f"job {j}: machine index {k} out of range")
            proc[j, k] = num()
    if take().upper() != "SSD":
        raise FormatError(str(p), "expected the word SSD before the setup matrices")
    setup = np.zeros((m, n, n))
    for k in range(m):
        tag = take()
        if tag.upper() != f"M{k}":
            raise FormatError(str(p), f"expected M{k}, got {tag!r}")
        for i in range(n):
            for j in range(n):
                setup[k, i, j] = num()
    if (proc < 0).any() or (setup < 0).any():
        raise FormatError(str(p), "times must be >= 0")
    return {"name": p.stem, "n": n, "m": m, "p": proc, "setup": setup}


def vallada_ruiz_to_instance_dict(data: dict[str, Any]) -> dict[str, Any]:
    """The ``matap-instance/1`` document of a parsed R | S_ijk | C_max problem."""
    n, m, proc, setup = data["n"], data["m"], data["p"], data["setup"]
    agents = [{"id": f"M{k}", "skill": "M", "ready": 0.0, "next": None} for k in range(m)]
    tasks = [{"id": f"J{j}", "duration": 0.0, "skills": ["M"]} for j in range(n)]
    atr = {}
    for k in range(m):
        mat = setup[k] + proc[None, :, k]  # row i, column j: S_k[i][j] + p_jk
        np.fill_diagonal(mat, 0.0)
        atr[f"M{k}"] = mat.tolist()
    return {
        "format": INSTANCE_FORMAT,
        "name": data["name"],
        "time_unit": "1",
        "skills": ["M"],
        "agents": agents,
        "tasks": tasks,
        "agent_transfer": atr,
        "initial_transfer": {f"M{k}": proc[:, k].tolist() for k in range(m)},
        "precedence": [],
        "meta": {"source": "vallada-ruiz-2011", "jobs": n, "machines": m,
                 "objective": "cmax"},
    }


def from_vallada_ruiz(path: str | Path) -> dict[str, Any]:
    """Read a Vallada-Ruiz file and return its ``matap-instance/1`` document."""
    return vallada_ruiz_to_instance_dict(read_vallada_ruiz(path))


def makespan_of_sequences(data: dict[str, Any], seqs: list[list[int]]) -> float:
    """R | S_ijk | C_max makespan of machine sequences (independent of MATAP, for tests)."""
    best = 0.0
    for k, seq in enumerate(seqs):
        t, prev = 0.0, None
        for j in seq:
            t += (0.0 if prev is None else data["setup"][k][prev][j]) + data["p"][j][k]
            prev = j
        best = max(best, t)
    return best


FORMATS = {"vallada-ruiz": from_vallada_ruiz, "tsplib": from_tsplib}
