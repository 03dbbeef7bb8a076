# @package _global_
# The default recipe on a GPU: 4096 snakes stepped by the CUDA-graph env step (env.kernel=auto picks it on CUDA),
# 32 steps each per update (131,072 frames), minibatches of 4096 (320 gradient steps per update), the compiled
# gradient step (loss, gradient, clip, Adam), and rsl_rl's KL-adaptive learning rate (from 1e-3, desired KL 0.01,
# within 1e-5 to 1e-2) in place of the default's linear schedule: with 64x fewer gradient steps per frame than
# ppo=torchrl's 8192-frame updates, the linear schedule learnt far less per frame. Measured on the CPU (3x3,
# validation targets, 1e7 frames; results/turn_3x6/gpu_on_cpu/): 88.7 / 87.0 / 83.1% on seeds 0-2 against the
# default's 89.8% ± 1.6% on five (Welch p = 0.15), where the linear schedule at this batch reached 52.5 / 59.2%.
defaults:
  - torchrl
device: cuda
num_envs: 4096
threads: auto
ppo:
  steps_per_env: 32
  minibatch_size: 4096
  update_threads: 1
  lr_schedule: kl
  lr: 1.0e-3
  lr_min: 1.0e-5
