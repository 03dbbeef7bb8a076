"""A short run of the default PPO recipe on the 3x3 dts env improves the policy it trains (fixed seeds, one
thread, the compiled update as train.py runs it; about a minute idle on a 2-core CPU, most of it the simulator)."""

import torch

from spikingsoft.config import build_task
from spikingsoft.evaluation import actor_policy, evaluation_targets, run_episodes
from spikingsoft.training.logs import read_scalars
from spikingsoft.training.ppo import Trainer

CFG = {
    "controller": {"name": "dts"}, "snake": {"segments": 3, "nodes": 3},
    # targets ahead of the snake (it glides head first towards +x): a task a few minutes of PPO can improve on
    "env": {"target_center": [3.0, 0.0], "target_radius": 2.0},
    # the default recipe (PPOConfig's defaults are conf/ppo/torchrl.yaml's) with shorter episodes, 12 updates and
    # a fixed learning rate (annealed to 0 over so short a run, it would learn half as much)
    "ppo": {"total_frames": 64 * 128 * 12, "time_limit": 15.0, "checkpoint_every": 100, "lr_schedule": "fixed",
            "compile": True},  # 15,360 gradient steps: eager, vmapped (sgd_step.StackedStep), they would take 2 min
    "num_envs": 64, "dtype": "float32", "device": "cpu", "seed": 0,
}


EPISODES = 256  # the success rate of 64 moves by 5-10 points when the kernel's round-off changes (results/round_off/)


def score(trainer: Trainer, targets) -> dict:
    """The policy as it trains (sampled actions, a fixed draw) on EPISODES fixed targets, 15 s each."""
    task = build_task({**CFG, "env": {**CFG["env"], "time_limit": 15.0}}, num_envs=EPISODES, seed=5)
    torch.manual_seed(0)
    return run_episodes(task, actor_policy(trainer.actor, sample=True), targets).metrics()


def test_short_training_improves_the_policy(tmp_path):
    torch.set_num_threads(1)
    trainer = Trainer(CFG, tmp_path)
    targets = evaluation_targets(EPISODES, seed=11, center=(3.0, 0.0), radius=2.0)
    before = score(trainer, targets)
    trainer.train(progress=False)
    after = score(trainer, targets)
    print("before", before, "\nafter", after)
    # measured (2026-12-18, AMD EPYC, arithmetic 2): success 10.9% -> 32.0% of 256, reward -180 -> -153; on 64
    # targets (2026-12-17, arithmetic 1) 9.4% -> 28.1%, and under arithmetic 2 15.6% -> 23.4%
    assert after["success_rate"] >= before["success_rate"] + 0.1, (before, after)
    assert after["total_reward_mean"] > before["total_reward_mean"] + 10, (before, after)
    train = [v for _, v in read_scalars(tmp_path)["success_rate"]]
    # the training curve rises too: measured +0.038 (17.3% -> 21.1%, the mean of the first and last 3 updates) on an
    # AVX-512 Intel Xeon (2026-12-21), whose round-off makes other episodes of the same policies
    assert sum(train[-3:]) / 3 >= sum(train[:3]) / 3 + 0.02, train
