num_envs: 16
device: cpu
dtype: float32
seed: 301
threads: 1
resume: null
stop_at: null
controller:
  name: dts
  c_q: 5.0
  c_t: 0.1
  tau: 0.1
  bound: 3.25
snake:
  length: 6.0
  radius: 0.25
  density: 1.0
  youngs_modulus: 50.0
  poisson_ratio: 0.5
  damping: 0.002
  dt: 0.001
  gravity: 9.80665
  friction: true
  froude: 0.1
  period: 1.0
  kinetic_mu_ratios:
  - 1.0
  - 0.0001
  - 1.0
  static_mu:
  - 0.0
  - 0.0
  - 0.0
  plane_k: 1.0
  plane_nu: 1.0e-06
  slip_velocity_tol: 1.0e-08
  dilatation_bounds:
  - 0.5
  - 1.5
  segments: 3
  nodes: 6
env:
  time_limit: 50.0
  control_hz: 2.0
  target_center:
  - 4.0
  - 0.0
  target_radius: 8.0
  success_radius: 0.25
  reward_tiers:
  - - 0.25
    - 10.0
  - - 0.5
    - 5.0
  - - 1.0
    - 1.0
  goal_distance: 0.1
  goal_bonus: 250.0
  destruction_penalty: -5000.0
  end_at_touch: true
  compile: true
  kernel: auto
ppo:
  trainer: sb3
  total_frames: 10000000
  steps_per_env: 512
  epochs: 10
  minibatch_size: 64
  lr: 0.0003
  lr_schedule: linear
  lr_min: 0.0
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 0.5
  max_grad_norm: 0.5
  target_kl: null
  normalize_advantage: true
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
  time_limit: 50.0
  end_at_touch: true
  bootstrap_touch: false
  stagger_start: false
  hidden:
  - 64
  - 64
  log_std_init: 0.0
  use_sde: false
  sde_sample_freq: -1
  checkpoint_every: 20
  snapshots:
  - 1000000
  - 3000000
