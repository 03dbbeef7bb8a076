"""Train PPO on the soft snake:  python train.py controller=dts snake=3x3 [ppo=smoke] [resume=RUN_DIR]

Sweeps: python train.py -m controller=dts,torque,cpg seed=0,1,2,3,4 [hydra/launcher=local|joblib|slurm]
"""

from spikingsoft.cli import hydra_entry


def run(cfg, output_dir):
    from spikingsoft.training.run import main

    main(cfg, output_dir)


if __name__ == "__main__":
    hydra_entry("config", run)
