"""Drive a controller for a few env steps with uniformly random actions; print head distance, silence rate and
env steps/s.    python drive.py controller=cpg snake=5x3 steps=6 num_envs=64
"""

import sys

import hydra
from omegaconf import DictConfig

from spikingsoft.cli import guard_argv
from spikingsoft.errors import ConfigError


@hydra.main(config_path="conf", config_name="drive", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from spikingsoft.drive import drive

    try:
        drive(cfg)
    except ConfigError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    guard_argv()
    main()
