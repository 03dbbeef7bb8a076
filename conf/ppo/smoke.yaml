# @package _global_
# Seconds on a 2-core laptop (192 frames; a checkout's first run also builds the fused C++ kernel once): for the README
# and the tests. Eager physics (no compile wait).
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
