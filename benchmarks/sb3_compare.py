"""A second opinion on our PPO: Stable-Baselines3's PPO trains the same batched snake through `spikingsoft.sb3`.

Trains SB3 PPO (`MlpPolicy`: 2x64 tanh actor and critic, SB3's documented defaults: lr 3e-4, n_steps 2048 per env,
batch 64, 10 epochs, gamma 0.99, GAE 0.95, clip 0.2, no entropy bonus) on `--num-envs` snakes in one process, under
VecMonitor + VecNormalize (observations and rewards), for `--frames` env steps; writes into `--out`:
`sb3_model.zip` + `vecnormalize.pkl` (SB3's own files, resumed from when present), `checkpoint.pt` (the policy
exported for `evaluate.py checkpoint=...`, see `spikingsoft.sb3_policy`) and `progress.csv` (frames, wall seconds,
frames/s, mean training episode reward and success over the last rollout), all rewritten atomically every
`--save-every` frames. With `--ours RUN` it then evaluates both checkpoints on the same `--episodes` targets with
evaluate.py and prints both success rates with each run's training frames/s.

    python benchmarks/sb3_compare.py --out outputs/sb3/dts_3x3_s0 --frames 10000000 --threads 1
    python benchmarks/sb3_compare.py --out outputs/sb3/dts_3x3_s0 --frames 10000000 --ours results/table1/runs/dts_3x3_seed0
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def train(args) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from spikingsoft.gym_env import task_config
    from spikingsoft.sb3 import SnakeVecEnv
    from spikingsoft.sb3_policy import export_checkpoint

    torch.set_num_threads(args.threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_params = {} if args.time_limit is None else {"time_limit": args.time_limit}
    cfg = task_config(args.num_envs, args.controller, args.snake, args.seed, env_params=env_params)
    env = VecMonitor(SnakeVecEnv(args.num_envs, args.controller, args.snake, seed=args.seed, env_params=env_params))
    model_zip, norm_pkl, progress = out / "sb3_model.zip", out / "vecnormalize.pkl", out / "progress.csv"
    if model_zip.exists() and norm_pkl.exists():
        env = VecNormalize.load(str(norm_pkl), env)
        model = PPO.load(str(model_zip), env=env, device="cpu")
        print(f"resuming from {model_zip} at {model.num_timesteps} frames")
    else:
        env = VecNormalize(env, norm_obs=True, norm_reward=True, gamma=0.99)
        model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
        progress.write_text("frames,wall_s,fps,episode_reward,success_rate\n")
    cfg["ppo"] = {"algorithm": "stable-baselines3 PPO", **{k: getattr(model, k) for k in (
        "learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "ent_coef", "vf_coef",
        "max_grad_norm")}, "clip_range": 0.2, "vecnormalize": True}

    def save() -> None:
        for path, write in ((model_zip, model.save), (norm_pkl, env.save)):
            tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
            write(str(tmp))
            os.replace(tmp, path)
        export_checkpoint(model, env, cfg, out / "checkpoint.pt", model.num_timesteps)

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0, self.f0, self.last_save = time.perf_counter(), None, 0
            self.rewards: list[float] = []
            self.reached: list[bool] = []

        def _on_rollout_start(self) -> None:
            if self.f0 is None:
                self.f0, self.t0 = self.num_timesteps, time.perf_counter()

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done and "episode" in info:
                    self.rewards.append(info["episode"]["r"])
                    self.reached.append(bool(info["reached"]))
            return True

        def _on_rollout_end(self) -> None:
            wall = time.perf_counter() - self.t0
            fps = (self.num_timesteps - self.f0) / max(wall, 1e-9)
            r = float(np.mean(self.rewards)) if self.rewards else float("nan")
            s = float(np.mean(self.reached)) if self.reached else float("nan")
            with progress.open("a") as f:
                f.write(f"{self.num_timesteps},{wall:.1f},{fps:.0f},{r:.2f},{s:.4f}\n")
            print(f"{self.num_timesteps} frames  {fps:.0f} frames/s  reward {r:.0f}  success {s:.1%}", flush=True)
            self.rewards, self.reached = [], []
            if self.num_timesteps - self.last_save >= args.save_every:
                save()
                self.last_save = self.num_timesteps

    remaining = args.frames - model.num_timesteps
    t0 = time.perf_counter()
    if remaining > 0:
        model.learn(remaining, callback=Progress(), reset_num_timesteps=False)
    save()
    wall = time.perf_counter() - t0
    fps = max(remaining, 0) / wall if remaining > 0 else float("nan")
    print(f"sb3: {model.num_timesteps} frames, {fps:.0f} frames/s this run; checkpoint {out / 'checkpoint.pt'}")
    return {"frames": model.num_timesteps, "fps": fps}


def ours_fps(run: Path) -> float:
    """Median training frames/s of one of our runs, from its CSV log."""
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
    sb3_rows = list(csv.DictReader((Path(args.out) / "progress.csv").open()))
    fps = {"ours": ours_fps(runs["ours"]), "sb3": float(np.median([float(r["fps"]) for r in sb3_rows]))}
    print(f"\n{args.episodes} targets (eval_seed {args.eval_seed}), 50 s; success (game time) deterministic | sampled:")
    for name, title in (("ours", "ours (train.py)"), ("sb3", "SB3 PPO")):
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
    p.add_argument("--time-limit", type=float, default=None, help="training episode length, s (default: env's 50)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--save-every", type=int, default=500_000)
    p.add_argument("--ours", default=None, help="one of our run folders to evaluate beside the SB3 policy")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--eval-seed", type=int, default=2024)
    args = p.parse_args()
    train(args)
    if args.ours:
        evaluate(args)


if __name__ == "__main__":
    main()
