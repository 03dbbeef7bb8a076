# @package _global_
# The baseline (the default recipe from 2026-12-16 to 2026-12-17): Stable-Baselines3's PPO (the paper's library) at its documented defaults except
# n_steps = 512 (SB3's is 2048) and a linear learning-rate schedule (3e-4 to 0 at total_frames). MlpPolicy (2x64
# tanh actor and critic, Gaussian with a state-independent log std), VecNormalize on observations and rewards, 50 s
# training episodes. dts 3x3 (L = 6) on the 1000 fixed targets at 1e7 frames: seeds 0/1/2 87.2%, 85.4%, 87.5%
# (results/table1/ppo_sb3/); side by side with the TorchRL default in results/torchrl_vs_sb3/. Keys shared with
# conf/ppo/torchrl.yaml mean the same; SB3's own names in brackets.
num_envs: 16               # snakes stepped together (SB3's n_envs)
threads: 1                 # SB3's minibatch-64 updates ran 2x slower on 2 threads (1,060 vs 2,100 frames/s here)
ppo:
  trainer: sb3
  total_frames: 10000000
  steps_per_env: 512       # [n_steps] rollout: num_envs x steps_per_env = 8192 frames (2048: 4x fewer updates, slower per frame)
  epochs: 10               # [n_epochs]
  minibatch_size: 64       # [batch_size]
  lr: 3.0e-4               # [learning_rate]
  lr_schedule: linear      # fixed or linear (to lr_min at total_frames); fixed: 5 points lower on seeds 0 and 1
  lr_min: 0.0
  gamma: 0.99
  lmbda: 0.95              # [gae_lambda]
  clip_epsilon: 0.2        # [clip_range]
  entropy_coeff: 0.0       # [ent_coef]
  critic_coeff: 0.5        # [vf_coef]
  max_grad_norm: 0.5
  target_kl: null          # [target_kl] a number: stop an update's epochs once the approximate KL passes 1.5x it
  normalize_advantage: true
  norm_obs: true           # VecNormalize: observations by running mean/std, clipped to +-clip_obs
  norm_reward: true        # VecNormalize: rewards / running std of the discounted return
  clip_obs: 10.0
  time_limit: 50.0         # training episode length, s
  end_at_touch: true
  bootstrap_touch: false   # true: a touch ends the episode but its return is bootstrapped from V (as a time-out)
  stagger_start: false
  hidden: [64, 64]
  log_std_init: 0.0        # [policy_kwargs.log_std_init] initial log std of the Gaussian, in action units
  use_sde: false           # [use_sde] gSDE: state-dependent noise (std ~ |64 tanh features| x exp(log_std_init))
  sde_sample_freq: -1      # [sde_sample_freq] steps between gSDE noise draws; -1: once per rollout
  checkpoint_every: 20     # iterations (rollouts of 8192 frames at the defaults)
  snapshots: [1000000, 3000000]
