# 1-segment snake with 3 elements per segment (the paper's "3 node 1 segment").
defaults:
  - physics
  - _self_
segments: 1
nodes: 3
length: 2.0             # m: segments of 2 m (results/length/README.md; until 2026-12-17 elements of 1/3 m, 3x3 at L = 3)
