"""Rod-substeps per second: PyElastica 1.0.0 (one rod, one process) against our batched torch snake.

The same 3x3 snake (friction plane, gravity, damping, segment torques) in both, side by side in one run.
Prints a table and, last, `speedup_vs_pyelastica: X` for the best configuration of ours.

    python benchmarks/sim_throughput.py [--threads 2] [--batch 1 64 1024 4096] [--no-compile] [--seconds 2]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch


def time_pyelastica(seconds: float, reps: int = 3) -> float:
    from spikingsoft.physics.pyelastica_reference import ReferenceSnake

    ref = ReferenceSnake()
    ref.gamma[:] = [0.1, -0.1, 0.1]
    ref.step(200)  # numba warm-up
    rates = []
    for _ in range(reps):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ref.step(500)
            n += 500
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def time_torch(batch: int, dtype: torch.dtype, compile: bool, seconds: float, reps: int = 3) -> float:
    from spikingsoft.physics import Snake, SnakeConfig
    from spikingsoft.physics.compiled import maybe_compiled

    snake = Snake(SnakeConfig(), dtype=dtype)
    torch._dynamo.reset()  # each configuration compiles for its own batch size, as a training run would
    step = maybe_compiled(enable=compile)
    state = snake.initial_state(batch)
    gamma = torch.tensor([0.1, -0.1, 0.1], dtype=dtype)[:, None].expand(3, batch).contiguous()
    destroyed = torch.zeros(batch, dtype=torch.bool)
    t0 = time.perf_counter()
    for _ in range(3):  # compile / warm-up
        state, destroyed = step(state, snake.params, gamma, destroyed)
    time_torch.warmup_s = time.perf_counter() - t0
    rates = []
    for _ in range(reps):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(50):
                state, destroyed = step(state, snake.params, gamma, destroyed)
            n += 50
        rates.append(n * batch / (time.perf_counter() - t0))
    assert not bool(destroyed.any()), "a benchmark snake was destroyed"
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 64, 1024, 4096])
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"])
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--seconds", type=float, default=2.0, help="per timing repetition (median of 3)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {args.threads} threads, compile={not args.no_compile}")
    ref = time_pyelastica(args.seconds)
    print(f"{'PyElastica 1.0.0 (1 rod, 1 process)':<40} {ref:>12.3g} rod-substeps/s   1.0x")
    best, best_name = 0.0, ""
    for dt in args.dtype:
        for b in args.batch:
            rate = time_torch(b, getattr(torch, dt), not args.no_compile, args.seconds)
            name = f"spikingsoft B={b} {dt}"
            print(f"{name:<40} {rate:>12.3g} rod-substeps/s {rate / ref:6.1f}x   (warm-up {time_torch.warmup_s:.0f} s)",
                  flush=True)
            if rate > best:
                best, best_name = rate, name
    print(f"best: {best_name}")
    print(f"speedup_vs_pyelastica: {best / ref:.1f}")


if __name__ == "__main__":
    main()
