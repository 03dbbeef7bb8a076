# One SLURM job per batch: python train.py -m hydra/launcher=batched_slurm snake=1x3,3x3,5x3,3x6 seed=0,1,2,3,4
# (four jobs, five seeds each). Needs the cluster extra (pip install -e '.[cluster]': submitit). Edit partition/time
# for your site, or override: hydra.launcher.partition=gpu hydra.launcher.gpus_per_node=1 device=cuda
defaults:
  - spikingsoft_batched

backend: slurm
partition: null          # your cluster's partition
timeout_min: 720         # wall time per job (one batch), minutes
cpus_per_task: 4
gpus_per_node: 0         # 1 with device=cuda
mem_gb: 16
