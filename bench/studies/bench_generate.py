"""Time ``matap generate --tickets 40 --count 128`` (issue 3: under 10 s) and print derived figures.

Usage: ``python bench/studies/bench_generate.py [--tickets 40] [--count 128] [--repeat 1] [--keep DIR]``

The timed run goes through the command's own code path in this process (argument parsing,
generation, writing every file); the start-up of a fresh ``matap`` process is timed apart. The
figures quoted in docs/datacenter.md (task counts, DR legs, one-server install tickets) are
printed from the instances just written.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tickets", type=int, default=40)
    ap.add_argument("--count", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=1, help="timed runs (the best is reported)")
    ap.add_argument("--keep", default=None, help="write into this folder instead of a temp one")
    args = ap.parse_args(argv)

    from matap.cli import main as matap_main
    from matap.instance import Instance

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp) / "instances"
        cmd = ["generate", "--tickets", str(args.tickets), "--count", str(args.count),
               "--out", str(out)]
        walls, cpus = [], []
        for _ in range(max(1, args.repeat)):
            w0, c0 = time.perf_counter(), time.process_time()
            rc = matap_main(cmd)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
            if rc != 0:
                return rc
        files = sorted(out.glob("*.json"))
        size = sum(f.stat().st_size for f in files)
        w0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "matap", "--version"], check=True,
                       capture_output=True)
        startup = time.perf_counter() - w0

        insts = [Instance.load(f) for f in files]
        n_tasks = np.array([i.n_tasks for i in insts])
        legs, e2e = [], []
        for inst in insts:
            dr = inst.transfer[inst.skills.index("DR")]
            for t in inst.meta["tickets"]:
                if t["type"] != "install":
                    continue
                u, v = inst.task_index[t["tasks"][0]], inst.task_index[t["tasks"][1]]
                legs.append(dr[u, v])
                if t["items"] == 1:
                    e2e.append(inst.duration[u] + dr[u, v] + inst.duration[v])
        legs_a, e2e_a = np.asarray(legs), np.asarray(e2e)

    print(f"generate {args.count} x {args.tickets} tickets: {min(walls):.2f} s wall "
          f"({min(cpus):.2f} s CPU), {1000 * min(walls) / args.count:.1f} ms per instance, "
          f"{size / 1e6:.1f} MB written; fresh `python -m matap` start-up {startup:.2f} s")
    print(f"tasks per instance: min {n_tasks.min()}, mean {n_tasks.mean():.1f}, "
          f"max {n_tasks.max()}; in 90-110: {np.mean((n_tasks >= 90) & (n_tasks <= 110)):.1%}")
    if legs:
        print(f"DR leg workstation -> rack: {legs_a.min():.2f} to {legs_a.max():.2f} min "
              f"(median {np.median(legs_a):.2f})")
    if e2e:
        lo, hi = np.percentile(e2e_a, [10, 90])
        print(f"one-server install, load + leg + process: median {np.median(e2e_a):.1f} min "
              f"(10-90%: {lo:.1f}-{hi:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
