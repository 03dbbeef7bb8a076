"""Env steps per second of the target-reaching task for each controller, beside the bare simulator.

One env step = 500 substeps (2 Hz control) of controller + physics. The bare simulator's figure (the compiled
torch substep alone) is converted to env steps/s (rod-substeps/s / 500) so the columns compare directly. Each
controller runs on each inner loop asked for (`--kernels`): `fused` (one C++ call per env step) and `torch` (the
compiled `control_substep` once per substep).

    python benchmarks/env_throughput.py [--num-envs 1024] [--dtype float32] [--steps 3] [--threads 2]
                                        [--kernels fused torch] [--controllers dts torque cpg]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--num-envs", type=int, default=1024)
    ap.add_argument("--dtype", default="float32")
    ap.add_argument("--steps", type=int, default=3, help="timed env steps per repetition (median of 3)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--controllers", nargs="+", default=["dts", "torque", "cpg"])
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--kernels", nargs="+", default=["fused", "torch"], choices=["fused", "torch"])
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from sim_throughput import time_torch

    from spikingsoft.config import build_task

    B, dtype = args.num_envs, getattr(torch, args.dtype)
    bare = time_torch(B, dtype, not args.no_compile, seconds=2.0) / 500
    print(f"bare simulator, B={B} {args.dtype}: {bare:.1f} env-step equivalents/s")
    for name, kernel in ((n, k) for n in args.controllers for k in args.kernels):
        torch._dynamo.reset()  # one controller per process in a real run; shared compiled code would mix their guards
        cfg = {"controller": {"name": name}, "snake": {}, "env": {"compile": not args.no_compile, "kernel": kernel},
               "num_envs": B, "dtype": args.dtype}
        task = build_task(cfg)
        lo, hi = task.controller.action_bounds
        act = lambda: lo + (hi - lo) * torch.rand(B, task.action_dim, dtype=dtype)
        task.step(act())  # compile / warm-up
        rates = []
        for _ in range(3):
            t0 = time.perf_counter()
            for _ in range(args.steps):
                r = task.step(act())
                task.reset(r.terminated | r.truncated)
            rates.append(args.steps * B / (time.perf_counter() - t0))
        rate = statistics.median(rates)
        print(f"env {name:<7} {kernel:<6} B={B} {args.dtype}: {rate:8.1f} env steps/s  "
              f"({rate / bare:.2f}x the bare compiled simulator)", flush=True)


if __name__ == "__main__":
    main()
