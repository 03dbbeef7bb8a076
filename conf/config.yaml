# SpikingSoft: top-level config. Pick the pieces with `controller=dts|torque|cpg snake=1x3|3x3|5x3|3x6`.
defaults:
  - _self_          # first, so presets such as ppo=smoke may change the values below
  - controller: dts
  - snake: 3x3
  - env: default
  - ppo: sb3       # the training recipe: sb3 (Stable-Baselines3's PPO), torchrl (ours), smoke (a minute)

num_envs: 256      # snakes simulated together with ppo=torchrl (the default recipe, ppo=sb3, sets 16)
device: cpu        # cpu or cuda
dtype: float32     # float32 for speed, float64 for parity with PyElastica
seed: 0
threads: auto      # torch.set_num_threads; auto = the machine's cores shared among parallel (joblib) jobs
resume: null       # a run folder or checkpoint.pt to continue (train.py resume=outputs/...)

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${controller.name}_${snake.segments}x${snake.nodes}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${controller.name}_${snake.segments}x${snake.nodes}_seed${seed}
  job:
    chdir: false
