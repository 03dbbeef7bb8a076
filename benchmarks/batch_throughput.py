"""Training frames/s of batches of K runs (one process, `hydra/launcher=batched`'s path) at several K, on one device.

    python benchmarks/batch_throughput.py --runs 1 8 64 [--iterations 2] [--warmup 1] [OVERRIDE ...]
    python benchmarks/batch_throughput.py --runs 1 2 device=cpu num_envs=16      # a CPU check, a minute

Each K trains seeds 0 .. K-1 of the composed config together (K x num_envs snakes, the stacked update) for
`--warmup` + `--iterations` PPO iterations and prints the median frames/s of all its runs after the warm-up (kernel
builds and compiles excluded), the seconds collecting and updating per iteration, and `batch_K_vs_1: X` (frames/s at
K over frames/s at K = 1). `benchmarks/gpu.sh` runs it on a GPU.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main() -> None:
    from train_throughput import configured, time_training, training_args

    ap = training_args(__doc__, iterations=2)
    ap.add_argument("--runs", type=int, nargs="+", default=[1, 8, 64], help="batch sizes K to time")
    args = ap.parse_args()
    cfg, threads = configured(args.overrides)
    device = cfg.get("device", "cpu")
    name = torch.cuda.get_device_name() if device == "cuda" and torch.cuda.is_available() else "cpu"
    print(f"torch {torch.__version__}; device {device} ({name}); threads={threads}; num_envs={cfg['num_envs']} per "
          f"run, steps_per_env={cfg['ppo']['steps_per_env']}, controller={cfg['controller']['name']}, "
          f"snake={cfg['snake']['segments']}x{cfg['snake']['nodes']}", flush=True)
    rates = {}
    for k in args.runs:
        tr = time_training(cfg, args.warmup, args.iterations, runs=k)
        rates[k] = tr["fps"]
        print(f"K={k:<4} {k * cfg['num_envs']:>6} snakes  {tr['fps']:>10.0f} frames/s  collecting {tr['collect_s']:.2f} s"
              f", updating {tr['update_s']:.2f} s per iteration of {tr['frames_per_iteration']} frames "
              f"({tr['kernel']} kernel)", flush=True)
    if 1 in rates:
        for k in args.runs:
            if k != 1:
                print(f"batch_{k}_vs_1: {rates[k] / rates[1]:.2f}")


if __name__ == "__main__":
    main()
