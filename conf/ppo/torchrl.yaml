# @package _global_
# The default recipe: TorchRL's PPO (Collector, GAE, ClipPPOLoss) on SnakeEnv, with the settings that make
# Stable-Baselines3's PPO keep learning on this task (its MlpPolicy and VecNormalize, re-built from TorchRL pieces;
# spikingsoft/training/ppo.py). 64 snakes x 128 steps = 8192 frames per update, as SB3's 16 x 512, in a quarter of
# the env calls. Keys shared with conf/ppo/sb3.yaml mean the same.
num_envs: 64
threads: auto              # the collection's; two trainings side by side on 2 cores: threads=1 each
ppo:
  trainer: torchrl
  total_frames: 10000000
  steps_per_env: 128       # rollout: num_envs x steps_per_env = 8192 frames per update
  time_limit: 50.0         # training episode length, s (as evaluation's)
  end_at_touch: true       # a touch ends the training episode (terminated, no bootstrap), as in evaluation
  stagger_start: false
  behind_share: 0.0        # share of training targets drawn behind the start (x < 0); 0: the paper's uniform disk
  epochs: 10
  minibatch_size: 64       # 128 minibatches x 10 epochs = 1280 gradient steps per update
  lr: 3.0e-4
  lr_schedule: linear      # lr x (1 - frames / total_frames), counted after each rollout (SB3's schedule)
  lr_min: 0.0
  desired_kl: 0.01         # only with lr_schedule=kl
  lr_max: 1.0e-2           # only with lr_schedule=kl
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0       # no entropy bonus
  critic_coeff: 0.5
  loss_critic_type: l2     # MSE value loss
  normalize_advantage: true  # per minibatch
  max_grad_norm: 0.5
  reward_norm: return      # rewards / running std of the discounted return, clipped to +-clip_reward
  clip_reward: 10.0
  reward_norm_update: rollout  # the return statistics learn from each whole rollout; step: at every step, as SB3
  reward_scale: 0.01       # only with reward_norm=scale
  adam_eps: 1.0e-5
  hidden: [64, 64]
  distribution: gaussian   # state-independent log std, unsquashed; the controller clips to its action box
  init: orthogonal         # gains sqrt(2) hidden, 0.01 policy head, 1 value head
  log_std_init: 0.0
  mirror: true             # actor and critic mirror-symmetric (y -> -y) by construction (dts, torque; cpg: plain MLPs); ppo=unmirrored: off
  obs_norm: diag           # running mean/std per feature, clipped to +-10
  obs_norm_update: rollout # its statistics learn after each update; step: at every env step, as SB3's VecNormalize
  update_threads: 1        # the PPO update's torch threads (64-sample minibatches gain nothing from more)
  compile: true            # compile the gradient steps (two minibatches per call: loss, gradient, clip, Adam; inductor) and the policy (~30 s at the start)
  checkpoint_every: 20     # iterations
  snapshots: [1000000, 3000000, 5000000, 7000000]
