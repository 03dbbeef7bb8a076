"""Train PPO on the soft snake:  python train.py controller=dts snake=3x3 [ppo=smoke] [resume=RUN_DIR]

Sweeps: python train.py -m controller=dts,torque,cpg seed=0,1,2,3,4 [hydra/launcher=joblib|slurm]
"""

import sys

import hydra
from omegaconf import DictConfig

from spikingsoft.cli import guard_argv
from spikingsoft.errors import ConfigError


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from spikingsoft.training.run import main as run

    try:
        run(cfg)
    except ConfigError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    guard_argv()
    main()
