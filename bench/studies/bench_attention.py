"""Faithful vs efficient mixed attention: equivalence, speed and memory of one backbone pass.

For each variant: one forward pass of the backbone (inference mode) over ``--batch`` data-center
instances of 40 tickets (about 100 tasks + 21 agents, full graph), median wall time of
``--repeat`` passes and the peak resident memory added by the pass (measured in a fresh
subprocess per variant, so that the figures do not mix). Variants:

* ``paper-naive``: 9 layers, 8 heads, D = 128, FF = 512, edges embedded in D = 128 dimensions,
  (B, H, N, M, d) tensors materialised (the faithful computation);
* ``paper-e8-naive`` / ``paper-e8-regrouped``: the same with edges kept at 8 dimensions, naive
  and regrouped (these two compute the same function: checked here on shared weights);
* ``cpu-naive`` / ``cpu-regrouped``: the ``cpu`` configuration (3 layers, 4 heads, D = 64).

Writes the table to ``--out`` (default ``reports/attention.md``, with the command and the
machine at its top) and prints it; it never writes into the source tree.
Usage: ``python bench/studies/bench_attention.py [--batch 16] [--repeat 3] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_OUT = "reports/attention.md"
VARIANTS = {
    "paper-naive": ("paper", {}),
    "paper-e8-naive": ("paper", {"edge_dim": 8}),
    "paper-e8-regrouped": ("paper-lowedge", {}),
    "cpu-naive": ("cpu", {"attention": "naive"}),
    "cpu-regrouped": ("cpu", {}),
}


def _inputs(batch: int):
    from matap.datacenter import generate
    from matap.learned.env import BatchedEnv
    from matap.learned.features import observe, tt_features

    insts = [generate(40, seed=700_000 + i) for i in range(batch)]
    env = BatchedEnv(insts)
    return env, observe(env), tt_features(env)


def _measure(variant: str, batch: int, repeat: int, threads: int) -> dict:
    import torch

    from matap.learned.model import PolicyNet, make_config, n_parameters

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    name, over = VARIANTS[variant]
    model = PolicyNet(make_config(name, random_ids=False, **over)).eval()
    env, obs, tt = _inputs(batch)
    ttx = tt[env.inst_of]
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = []
    with torch.inference_mode():
        for _ in range(repeat):
            t0 = time.perf_counter()
            model.backbone(obs.task_x, obs.agent_x, obs.at_x, ttx, obs.task_mask, obs.agent_mask)
            times.append(time.perf_counter() - t0)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times.sort()
    return {"variant": variant, "params": n_parameters(model), "time_s": times[len(times) // 2],
            "peak_extra_mb": (rss1 - rss0) / 1024, "nodes": int(env.T + env.A), "batch": batch}


def _equivalence(batch: int) -> float:
    """Max abs difference of the backbone outputs, naive vs regrouped, shared weights (float64)."""
    import torch

    from matap.learned.model import PolicyNet, make_config

    torch.manual_seed(0)
    a = PolicyNet(make_config("paper", edge_dim=8, random_ids=False)).double().eval()
    b = PolicyNet(make_config("paper-lowedge", random_ids=False)).double().eval()
    b.load_state_dict(a.state_dict())
    for p in list(a.parameters()):
        if p.dim() == 0:  # ReZero scalars: make the layers non-trivial
            with torch.no_grad():
                p.fill_(0.5)
    b.load_state_dict(a.state_dict())
    env, obs, tt = _inputs(batch)
    ttx = tt[env.inst_of].double()
    args = (obs.task_x.double(), obs.agent_x.double(), obs.at_x.double(), ttx, obs.task_mask,
            obs.agent_mask)
    with torch.inference_mode():
        ha, ga = a.backbone(*args)
        hb, gb = b.backbone(*args)
    return float(max((ha - hb).abs().max(), (ga - gb).abs().max()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--out", default=DEFAULT_OUT, help=f"the report (default {DEFAULT_OUT})")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(_measure(args.one, args.batch, args.repeat, args.threads)))
        return 0
    rows = []
    for v in args.variants.split(","):
        r = subprocess.run([sys.executable, __file__, "--one", v, "--batch", str(args.batch),
                            "--repeat", str(args.repeat), "--threads", str(args.threads)],
                           capture_output=True, text=True, check=True)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    diff = _equivalence(2)
    lines = [
        f"One backbone pass (inference mode) over {args.batch} data-center instances of 40 "
        f"tickets ({rows[0]['nodes']} nodes padded), median of {args.repeat}, "
        f"{args.threads} threads, {platform.processor() or platform.machine()}, CPU shared "
        "with other jobs (figures are indicative). Peak memory: growth of the process's peak RSS "
        "during the passes.",
        "",
        "| variant | parameters | time per pass (s) | per instance (ms) | peak extra memory (MB) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['params']:,} | {r['time_s']:.2f} | "
                     f"{1000 * r['time_s'] / r['batch']:.0f} | {r['peak_extra_mb']:.0f} |")
    lines += ["", f"Equivalence (float64, shared weights, ReZero scalars set to 0.5): naive vs "
              f"regrouped backbone outputs differ by at most {diff:.2e} "
              "(also `tests/test_learned_model.py::test_regrouped_attention_equals_naive`)."]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        from matap.bench.header import report_header, study_command

        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        head = report_header("Attention variants: speed and memory",
                             study_command("matap.bench.studies.bench_attention", argv))
        out.write_text("\n".join(head) + "\n" + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
