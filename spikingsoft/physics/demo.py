"""Simulator demo: a batch of snakes under a travelling square torque wave; prints how far the heads moved.

    python -m spikingsoft.physics.demo [--snakes 16] [--seconds 10] [--snake 3x3] [--dtype float32] [--compile]

Snake b gets Γ_s(t) = C_t · sign(sin(2π f t - 2π s / m + φ_b)), the phases φ_b spread over [0, 2π).
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from ..errors import ConfigError
from .compiled import maybe_compiled
from .snake import Snake, SnakeConfig


def square_wave_torques(t: float, phases: torch.Tensor, segments: int, amplitude: float = 0.1,
                        frequency: float = 1.0) -> torch.Tensor:
    """(m, B) torques in N·m at time t (s) for snakes with phases (B,) in rad."""
    s = torch.arange(segments, dtype=phases.dtype, device=phases.device)[:, None]
    return amplitude * torch.sign(torch.sin(2 * math.pi * frequency * t - 2 * math.pi * s / segments + phases))


def parse_size(size: str) -> tuple[int, int]:
    """'3x3' -> (3, 3); refuses anything else in one sentence."""
    try:
        m, n = (int(v) for v in str(size).lower().split("x"))
    except ValueError:
        raise ConfigError(f"snake size {size!r} is malformed: write <segments>x<nodes>, e.g. 3x3 or 5x3.") from None
    return m, n


def run(snakes: int, seconds: float, size: str, dtype: torch.dtype, compile: bool, hold: float = 0.5):
    """Simulate; returns (head displacement (B,) in m, destroyed (B,), wall seconds)."""
    m, n = parse_size(size)
    snake = Snake(SnakeConfig(segments=m, nodes=n), dtype=dtype)
    step = maybe_compiled(enable=compile)
    state = snake.initial_state(snakes)
    destroyed = torch.zeros(snakes, dtype=torch.bool)
    phases = torch.linspace(0, 2 * math.pi, snakes + 1, dtype=dtype)[:-1]
    head0 = snake.head(state.x).clone()
    substeps = round(seconds / snake.cfg.dt)
    per_hold = max(1, round(hold / snake.cfg.dt))
    t0 = time.perf_counter()
    for k in range(substeps):
        if k % per_hold == 0:  # torques change at the control rate, as an agent's would
            gamma = square_wave_torques(k * snake.cfg.dt, phases, m)
        state, destroyed = step(state, snake.params, gamma, destroyed)
    wall = time.perf_counter() - t0
    return (snake.head(state.x) - head0).norm(dim=0), destroyed, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--snakes", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--snake", default="3x3")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--compile", action="store_true", help="torch.compile the substep (10-60 s the first time)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    try:
        dist, destroyed, wall = run(args.snakes, args.seconds, args.snake, getattr(torch, args.dtype), args.compile)
    except ConfigError as e:
        raise SystemExit(f"error: {e}")
    rate = args.snakes * round(args.seconds * 1000) / wall
    print(f"{args.snakes} snakes ({args.snake}, {args.dtype}), {args.seconds:g} s simulated in {wall:.1f} s "
          f"({rate:.3g} rod-substeps/s)")
    print(f"head moved: mean {dist.mean():.3f} m, min {dist.min():.3f} m, max {dist.max():.3f} m; "
          f"destroyed: {int(destroyed.sum())}")


if __name__ == "__main__":
    main()
