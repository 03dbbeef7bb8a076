"""Evaluate checkpoints into the paper's tables:  python evaluate.py checkpoint=RUN_DIR episodes=1000 [record=4]

Several runs: checkpoint=MULTIRUN_DIR or checkpoint=[a,b,c] (mean ± std across seeds);
random actions: python evaluate.py policy=random controller=torque
"""

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from spikingsoft.cli import guard_argv
from spikingsoft.errors import ConfigError


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from spikingsoft.evaluate_cmd import main as run

    try:
        run(cfg, Path(HydraConfig.get().runtime.output_dir))
    except ConfigError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    guard_argv()
    main()
