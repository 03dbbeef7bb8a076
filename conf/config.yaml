# SpikingSoft: top-level config. Pick the pieces with `controller=dts|torque|cpg snake=1x3|3x3|5x3|3x6`.
defaults:
  - controller: dts
  - snake: 3x3
  - env: default
  - _self_

num_envs: 16       # snakes simulated together (the TorchRL batch)
device: cpu        # cpu or cuda
dtype: float32     # float32 for speed, float64 for parity with PyElastica
seed: 0
threads: 2         # torch.set_num_threads; keep at or below the cores a job owns
