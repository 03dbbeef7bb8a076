"""A short PPO run on the 3x3 dts env improves the deterministic policy over the untrained one (fixed seed;
2.5-5 minutes on 2 cores, most of it the simulator and one torch.compile)."""

import torch

from spikingsoft.config import build_task
from spikingsoft.evaluation import actor_policy, evaluation_targets, run_episodes
from spikingsoft.training.ppo import Trainer

CFG = {
    "controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3},
    # targets ahead of the snake (it glides head first towards +x): a task a few minutes of PPO can improve on
    "env": {"compile": True, "target_center": [3.0, 0.0], "target_radius": 2.0},
    "ppo": {"total_frames": 64 * 16 * 100, "steps_per_env": 16, "time_limit": 15.0, "epochs": 10,
            "minibatch_size": 256, "checkpoint_every": 100, "lr": 1e-3, "entropy_coeff": 1e-3},
    "num_envs": 64, "dtype": "float32", "device": "cpu", "seed": 0,
}


def score(trainer: Trainer, targets) -> dict:
    task = build_task({**CFG, "env": {**CFG["env"], "time_limit": 15.0}}, num_envs=64, seed=5)
    eps = run_episodes(task, actor_policy(trainer.actor), targets)
    return eps.metrics()


def test_short_training_improves_reward(tmp_path):
    torch.set_num_threads(2)
    trainer = Trainer(CFG, tmp_path)
    targets = evaluation_targets(64, seed=11, center=(3.0, 0.0), radius=2.0)
    before = score(trainer, targets)
    trainer.train(progress=False)
    after = score(trainer, targets)
    print("before", before, "\nafter", after)
    # measured on a 2-core CPU (100 iterations, 2.5 minutes): reward -311 -> -211, success 0% -> 30%; after 40
    # iterations success was still 0-19% depending on round-off, so the budget leaves a margin
    gain = after["total_reward_mean"] - before["total_reward_mean"]
    assert gain > 0.15 * abs(before["total_reward_mean"]), (before, after)
    assert after["success_rate"] >= before["success_rate"] + 0.1, (before, after)
