# @package _global_
# About a minute on a 2-core laptop: for the README and the tests. Eager physics (no compile wait).
defaults:
  - torchrl
num_envs: 8
threads: auto
ppo:
  total_frames: 192
  steps_per_env: 8
  time_limit: 10.0
  epochs: 4
  minibatch_size: 32
  checkpoint_every: 1
  compile: false
  snapshots: []
env:
  compile: false
