# Parallel local jobs: python train.py -m hydra/launcher=local seed=0,1 (joblib, 2 at a time; threads=auto gives
# each job its share of the cores)
defaults:
  - joblib

n_jobs: 2
