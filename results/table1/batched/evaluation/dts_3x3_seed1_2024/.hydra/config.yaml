num_envs: 64
device: cpu
dtype: float32
seed: 0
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
  nodes: 3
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
  trainer: torchrl
  total_frames: 10000000
  steps_per_env: 128
  time_limit: 50.0
  end_at_touch: true
  stagger_start: false
  behind_share: 0.0
  epochs: 10
  minibatch_size: 64
  lr: 0.0003
  lr_schedule: linear
  lr_min: 0.0
  desired_kl: 0.01
  lr_max: 0.01
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 0.5
  loss_critic_type: l2
  normalize_advantage: true
  max_grad_norm: 0.5
  reward_norm: return
  clip_reward: 10.0
  reward_norm_update: rollout
  reward_scale: 0.01
  adam_eps: 1.0e-05
  hidden:
  - 64
  - 64
  distribution: gaussian
  init: orthogonal
  log_std_init: 0.0
  mirror: true
  obs_norm: diag
  obs_norm_update: rollout
  update_threads: 1
  compile: true
  checkpoint_every: 20
  snapshots:
  - 1000000
  - 3000000
  - 5000000
  - 7000000
checkpoint:
- results/table1/batched/runs/dts_3x3_seed1
policy: trained
episodes: 1000
targets: null
batch: 250
eval_seed: 2024
record: 0
record_every: 10
record_signals_every: 10
video: 0
video_fps: 25
video_size: 480
