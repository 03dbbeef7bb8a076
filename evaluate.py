"""Evaluate checkpoints into the paper's tables:  python evaluate.py checkpoint=RUN_DIR episodes=1000 [record=4]

Several runs: checkpoint=MULTIRUN_DIR or checkpoint=[a,b,c] (mean ± std across seeds);
random actions: python evaluate.py policy=random controller=torque
"""

from spikingsoft.cli import hydra_entry


def run(cfg, output_dir):
    from spikingsoft.evaluate_cmd import main

    main(cfg, output_dir)


if __name__ == "__main__":
    hydra_entry("evaluate", run)
