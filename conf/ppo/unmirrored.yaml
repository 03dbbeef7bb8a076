# @package _global_
# `ppo=unmirrored`: the default recipe as it was from 2026-12-17 to 2026-12-21, plain (not mirror-symmetric) MLP actor
# and critic. It made results/table1/ (the rows trained then), results/table2/ and the 3x6 screen's default runs
# (results/turn_3x6/); 3x6 (L = 6) at 1e7 frames: 83.1% ± 4.3% of the fixed targets over Table II's seeds 0-4,
# against 93% with the mirror-symmetric default (results/turn_3x6/confirm/). Everything else as conf/ppo/torchrl.yaml.
defaults:
  - torchrl
ppo:
  mirror: false
