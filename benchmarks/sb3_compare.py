"""A second opinion on our PPO: Stable-Baselines3's PPO (`train.py ppo=sb3`) beside one of our runs, on the same
evaluation targets.

Trains (or continues) `train.py ppo=sb3` (conf/ppo/sb3.yaml: SB3's documented defaults, MlpPolicy 2x64 tanh,
lr 3e-4, batch 64, 10 epochs, no entropy bonus, VecNormalize on observations and rewards, 50 s episodes, but
n_steps 512 x 16 snakes; `--n-steps 2048` for SB3's own) into `--out` for `--frames` env steps; with `--ours RUN` it then evaluates both runs on the same
`--episodes` targets with evaluate.py, deterministic and sampled actions, and prints both success rates with each
run's median training frames/s.

    python benchmarks/sb3_compare.py --out outputs/sb3/dts_3x3_s0 --frames 10000000 --threads 1
    python benchmarks/sb3_compare.py --out outputs/sb3/dts_3x3_s0 --frames 10000000 --ours results/table1/torchrl/runs/dts_3x3_seed0
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def train(args) -> None:
    """train.py ppo=sb3 into --out, or its resume when --out already holds the run's checkpoint."""
    out = Path(args.out)
    if (out / "checkpoint.pt").is_file():
        cmd = [f"resume={out}", f"ppo.total_frames={args.frames}", f"threads={args.threads}"]
    else:
        cmd = ["ppo=sb3", f"controller={args.controller}", f"snake={args.snake}", f"seed={args.seed}",
               f"num_envs={args.num_envs}", f"ppo.total_frames={args.frames}", f"threads={args.threads}",
               f"hydra.run.dir={out}"]
        if args.time_limit is not None:
            cmd.append(f"ppo.time_limit={args.time_limit}")
        if args.n_steps is not None:
            cmd.append(f"ppo.steps_per_env={args.n_steps}")
    subprocess.run([sys.executable, str(ROOT / "train.py"), *cmd], check=True, cwd=ROOT)


def median_fps(run: Path) -> float:
    """Median training frames/s of a train.py run, from its CSV log."""
    rows = list(csv.reader((run / "logs" / "csv" / "scalars" / "fps.csv").open()))
    vals = [float(r[-1]) for r in rows if r and r[0].replace(".", "").isdigit()]
    return float(np.median(vals))


def evaluate(args) -> None:
    """Both checkpoints on the same targets, deterministic (the paper's protocol) and sampled actions."""
    runs = {"ours": Path(args.ours), "sb3": Path(args.out)}
    res = {}
    for name, run in runs.items():
        for policy in ("trained", "sampled"):
            d = Path(args.out) / f"eval_{name}_{policy}"
            subprocess.run([sys.executable, str(ROOT / "evaluate.py"), f"checkpoint={run}", f"policy={policy}",
                            f"episodes={args.episodes}", f"eval_seed={args.eval_seed}", f"threads={args.threads}",
                            f"hydra.run.dir={d}"], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
            res[name, policy] = json.loads((d / "metrics.json").read_text())["runs"][0]["metrics"]
    fps = {name: median_fps(run) for name, run in runs.items()}
    print(f"\n{args.episodes} targets (eval_seed {args.eval_seed}), 50 s; success (game time) deterministic | sampled:")
    for name, title in (("ours", "--ours run"), ("sb3", "ppo=sb3")):
        d, s = res[name, "trained"], res[name, "sampled"]
        print(f"  {title:16s} {d['success_rate']:.1%} ({d['game_time_mean']:.1f} s) | {s['success_rate']:.1%} "
              f"({s['game_time_mean']:.1f} s); training {fps[name]:.0f} frames/s (median)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True)
    p.add_argument("--frames", type=int, default=10_000_000, help="env steps, as train.py's ppo.total_frames")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--controller", default="dts")
    p.add_argument("--snake", default="3x3")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--time-limit", type=float, default=None, help="training episode length, s (default: 50)")
    p.add_argument("--n-steps", type=int, default=None, help="SB3's n_steps (default: conf/ppo/sb3.yaml's 512)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--ours", default=None, help="another run folder (e.g. a ppo=torchrl run) to evaluate beside the SB3 policy")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--eval-seed", type=int, default=2024)
    args = p.parse_args()
    train(args)
    if args.ours:
        evaluate(args)


if __name__ == "__main__":
    main()
