# @package _global_
# The default recipe on a GPU: 4096 snakes stepped by the CUDA-graph env step (env.kernel=auto picks it on CUDA),
# 32 steps each per update (131,072 frames), minibatches of 4096 (320 gradient steps per update), the compiled
# gradient step (loss, gradient, clip, Adam). It learns far less per frame than ppo=torchrl's 8192-frame updates
# (64x fewer gradient steps per frame): measured on the CPU (3x3, 2 seeds, validation targets), 55.9% at 1e7 frames
# against the default's 89.8% (results/turn_3x6/gpu_on_cpu/); ppo.minibatch_size=1024 reached 82.8% on one seed;
# its update is being retuned there.
defaults:
  - torchrl
device: cuda
num_envs: 4096
threads: auto
ppo:
  steps_per_env: 32
  minibatch_size: 4096
  update_threads: 1
