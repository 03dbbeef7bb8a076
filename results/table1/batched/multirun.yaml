hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${controller.name}_${snake.segments}x${snake.nodes}_seed${seed}
  sweep:
    dir: results/table1/batched/in_progress
    subdir: dts_3x3_seed${seed}
  launcher:
    _target_: hydra_plugins.spikingsoft_batched.batched_launcher.BatchedLauncher
    backend: local
    batch_keys:
    - seed
    - ppo.lr
    - resume
    submitit_folder: ${hydra.sweep.dir}/.submitit/%j
    timeout_min: 720
    cpus_per_task: 2
    gpus_per_node: 0
    mem_gb: 16
    partition: null
    name: spikingsoft
    additional_parameters: {}
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra/launcher=batched
    - hydra.sweep.dir=results/table1/batched/in_progress
    - hydra.sweep.subdir=dts_3x3_seed${seed}
    - hydra.mode=MULTIRUN
    task:
    - seed=0,1,2,3,4
    - threads=2
  job:
    name: cli
    chdir: false
    override_dirname: seed=0,1,2,3,4,threads=2
    id: ???
    num: ???
    config_name: config
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      ppo: torchrl
      env: default
      snake: 3x3
      controller: dts
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: batched
      hydra/output: default
  verbose: false
num_envs: 64
device: cpu
dtype: float32
seed: 0
threads: 2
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
