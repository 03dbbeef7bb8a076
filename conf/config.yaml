# SpikingSoft: top-level config. Pick the pieces with `controller=dts|torque|cpg snake=1x3|3x3|5x3|3x6`.
defaults:
  - _self_          # first, so presets such as ppo=smoke may change the values below
  - controller: dts
  - snake: 3x3
  - env: default
  - ppo: torchrl   # the training recipe: torchrl (TorchRL's PPO, the default), smoke (a minute), sb3 (the
                   # Stable-Baselines3 baseline, needs pip install -e '.[sb3]'), tanh_normal (the recipe before 2026-12-17)

num_envs: 64       # snakes simulated together (each ppo recipe sets its own)
device: cpu        # cpu or cuda
dtype: float32     # float32 for speed, float64 for parity with PyElastica
seed: 0
threads: auto      # torch.set_num_threads; auto = the machine's cores shared among parallel (joblib) jobs
resume: null       # a run folder or checkpoint.pt to continue (train.py resume=outputs/...)
stop_at: null      # stop (with a checkpoint) at the first iteration past this many frames of ppo.total_frames; resume continues

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${controller.name}_${snake.segments}x${snake.nodes}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${controller.name}_${snake.segments}x${snake.nodes}_seed${seed}
  job:
    chdir: false
