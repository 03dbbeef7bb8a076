"""The `ppo=sb3` baseline's PPO update: Stable-Baselines3's `PPO.train` against our `LeanPPO.train`, side by side.

One real rollout of the composed config (the defaults: 16 dts 3x3 snakes x 512 steps = 8,192 frames) is collected
by the trainer; then the same update (10 epochs x 128 minibatches of 64 at the defaults) is run from the same
weights, optimiser state and numpy seed by each implementation in turn, `--reps` times, interleaved. Prints each
one's median seconds per update and per minibatch, whether the two updates' weights are identical, and last
`lean_update_speedup: X` (SB3's median over ours).

    python benchmarks/sb3_update.py [--reps 5] [OVERRIDE ...]        # e.g. threads=1 (the recipe's) or threads=2
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=5, help="timed updates per implementation (interleaved)")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides of the training config (key=value)")
    args = ap.parse_args()

    from stable_baselines3 import PPO
    from train_throughput import compose

    from spikingsoft.config import set_threads
    from spikingsoft.training.run import make_trainer
    from spikingsoft.sb3.lean_ppo import LeanPPO

    cfg = compose(["ppo=sb3", *args.overrides])
    threads = set_threads(cfg)
    with tempfile.TemporaryDirectory() as d:
        trainer = make_trainer(cfg, d)
        model = trainer.model
        model.train = lambda: None  # collect one rollout, no update
        t0 = time.perf_counter()
        model.learn(trainer.frames_per_batch)
        collect = time.perf_counter() - t0
        del model.train
    rb = model.rollout_buffer
    arrays = {k: rb.__dict__[k].copy() for k in ("observations", "actions", "values", "log_probs", "advantages",
                                                 "returns")}
    ready = rb.generator_ready
    start = copy.deepcopy(model.policy.state_dict()), copy.deepcopy(model.policy.optimizer.state_dict())
    minibatches = model.n_epochs * -(-rb.buffer_size * rb.n_envs // model.batch_size)
    print(f"torch {torch.__version__}; threads={threads}; rollout of {trainer.frames_per_batch} frames collected in "
          f"{collect:.1f} s; update: {model.n_epochs} epochs, {minibatches} minibatches of {model.batch_size}",
          flush=True)

    def update(train) -> tuple[float, dict]:
        model.policy.load_state_dict(start[0])
        model.policy.optimizer.load_state_dict(start[1])
        for k, v in arrays.items():
            rb.__dict__[k] = v.copy()
        rb.generator_ready = ready
        np.random.seed(0)
        t = time.perf_counter()
        train(model)
        return time.perf_counter() - t, copy.deepcopy(model.policy.state_dict())

    times: dict[str, list[float]] = {"SB3 PPO.train": [], "LeanPPO.train": []}
    weights = {}
    for _ in range(args.reps):
        for name, train in (("SB3 PPO.train", PPO.train), ("LeanPPO.train", LeanPPO.train)):
            dt, weights[name] = update(train)
            times[name].append(dt)
    same = all(torch.equal(a, weights["LeanPPO.train"][k]) for k, a in weights["SB3 PPO.train"].items())
    for name, ts in times.items():
        m = statistics.median(ts)
        print(f"{name:<16} {m:7.2f} s per update ({m / minibatches * 1e3:.2f} ms per minibatch; "
              f"min {min(ts):.2f}, max {max(ts):.2f})")
    print(f"weights after the update identical: {same}")
    print(f"lean_update_speedup: {statistics.median(times['SB3 PPO.train']) / statistics.median(times['LeanPPO.train']):.2f}")


if __name__ == "__main__":
    main()
