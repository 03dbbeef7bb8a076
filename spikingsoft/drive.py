"""Random actions through the task: a smoke run of a controller with its throughput (used by drive.py)."""

from __future__ import annotations

import time

import torch
from omegaconf import OmegaConf

from .config import build_task, set_threads
from .errors import ConfigError


def drive(cfg) -> dict:
    """Run `steps` env steps of uniformly random actions; prints and returns the figures."""
    steps = OmegaConf.select(cfg, "steps", default=4)
    if not (isinstance(steps, int) and steps >= 1):
        raise ConfigError(f"steps={steps!r} is not valid: it must be a whole number >= 1.")
    set_threads(cfg)
    task = build_task(cfg)
    lo, hi = task.controller.action_bounds
    g = torch.Generator(device=task.device).manual_seed(int(cfg.seed) + 1)
    B = task.num_envs

    def act():
        u = torch.rand(B, task.action_dim, generator=g, device=task.device, dtype=task.dtype)
        return lo + (hi - lo) * u

    task.step(act())  # warm-up (compiles the inner substep on first use)
    t0 = time.perf_counter()
    silence, done = [], 0
    for _ in range(steps):
        r = task.step(act())
        silence.append(r.info["silence"].mean().item())
        finished = r.terminated | r.truncated
        done += int(finished.sum())
        task.reset(finished)
    wall = time.perf_counter() - t0
    l = task.head_distance()
    out = {
        "controller": task.controller.name, "snake": task.snake.cfg.name, "num_envs": B,
        "head_distance_mean": l.mean().item(), "silence_rate": sum(silence) / len(silence),
        "env_steps_per_s": steps * B / wall, "episodes_finished": done,
        "destroyed": int(task.destroyed.sum()),
    }
    print(f"{out['controller']} {out['snake']}, {B} envs x {steps} steps of random actions: "
          f"head distance {out['head_distance_mean']:.2f} m, silence rate {out['silence_rate']:.1%}, "
          f"{out['env_steps_per_s']:.1f} env steps/s ({out['env_steps_per_s'] * task.substeps:.3g} rod-substeps/s)")
    return out
