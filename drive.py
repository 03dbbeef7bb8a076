"""Drive a controller for a few env steps with uniformly random actions; print head distance, silence rate and
env steps/s.    python drive.py controller=cpg snake=5x3 steps=6 num_envs=64
"""

from spikingsoft.cli import hydra_entry


def run(cfg, output_dir):
    from spikingsoft.drive import drive

    drive(cfg)


if __name__ == "__main__":
    hydra_entry("drive", run)
