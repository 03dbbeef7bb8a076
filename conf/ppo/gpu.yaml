# @package _global_
# The default recipe on a GPU: 4096 snakes stepped by the CUDA-graph env step (env.kernel=auto picks it on CUDA),
# 32 steps each per update (131,072 frames), minibatches of 4096 (320 gradient steps per update), the compiled
# gradient step (loss, gradient, clip, Adam). Its sample efficiency against ppo=torchrl's 8192-frame updates is
# not measured yet.
defaults:
  - torchrl
device: cuda
num_envs: 4096
threads: auto
ppo:
  steps_per_env: 32
  minibatch_size: 4096
  update_threads: 1
