# SLURM preset: python train.py -m hydra/launcher=slurm controller=dts,torque,cpg seed=0,1,2,3,4
# Needs the cluster extra (pip install -e '.[cluster]': hydra-submitit-launcher). Edit partition/time for your site,
# or override: hydra.launcher.partition=gpu hydra.launcher.gpus_per_node=1 device=cuda
defaults:
  - submitit_slurm

partition: null          # your cluster's partition
timeout_min: 720         # wall time per job, minutes
cpus_per_task: 4
gpus_per_node: 0         # 1 with device=cuda
tasks_per_node: 1
mem_gb: 16
nodes: 1
name: spikingsoft
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
