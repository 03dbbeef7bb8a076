# A sweep's runs of one configuration as one batch in one process: python train.py -m hydra/launcher=batched
# seed=0,1,2,3,4 (jobs that differ only in seed, ppo.lr or resume train together; -m snake=1x3,3x3 seed=0,1,2,3,4:
# one batch per size, one after another). Each run still gets its own run folder. On SLURM: batched_slurm.
defaults:
  - spikingsoft_batched

backend: local
