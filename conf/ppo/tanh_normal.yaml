# @package _global_
# `ppo=tanh_normal`: the TorchRL recipe before 2026-12-17 (a TanhNormal policy, 256 snakes x 16 steps, fixed lr 1e-3,
# an entropy bonus, rewards x 0.01); it made results/table1/torchrl and results/table2/torchrl (dts 3x3 56.7-59.9%
# at 1e7 frames, L = 3). Kept to reproduce those runs statistically (its minibatches are now drawn by randperm, not
# the replay buffer, and its update runs on ppo.update_threads); `ppo=torchrl` (the default) learns more.
num_envs: 256
threads: auto
ppo:
  total_frames: 10000000   # env steps over all snakes
  steps_per_env: 16        # rollout length per iteration: frames_per_batch = num_envs * steps_per_env
  time_limit: 25.0         # training episode length, s (evaluation uses env.time_limit = 50 s)
  end_at_touch: true       # training episodes end at the touch; false: they go on (and earn r2) to time_limit
  stagger_start: false     # first episodes start at a random step of the time budget (time-limit resets spread out)
  epochs: 10
  minibatch_size: 512      # at num_envs=256: 8 minibatches x 10 epochs = 80 gradient steps per iteration
  lr: 1.0e-3
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 1.0e-2    # 1e-3 collapsed the policy's entropy and success fell to 2% (see README)
  critic_coeff: 0.5
  loss_critic_type: smooth_l1
  normalize_advantage: true
  max_grad_norm: 0.5
  reward_scale: 0.01       # rewards seen by PPO are scaled by this; logs show the paper's unscaled rewards
  hidden: [64, 64]
  checkpoint_every: 10     # iterations
  snapshots: [1000000, 3000000]   # frames at which a copy is kept in snapshots/ (for success-against-frames curves)
  lr_schedule: fixed       # fixed; kl: adapt lr to keep the approximate KL near desired_kl (rsl_rl's rule); linear: anneal to 0
  desired_kl: 0.01
  lr_min: 1.0e-5
  lr_max: 1.0e-2
  obs_norm: whiten         # observation normaliser: whiten (running-covariance ZCA; turns are learnt) or diag (per feature)
  trainer: torchrl
  distribution: tanh_normal
  init: default
  adam_eps: 1.0e-8
  reward_norm: scale
  log_std_init: 0.0
  compile: false
  mirror: false
