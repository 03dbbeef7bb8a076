# 3-segment snake with 6 elements per segment (the paper's "6 node 3 segment").
defaults:
  - physics
  - _self_
segments: 3
nodes: 6
length: 6.0             # m: segments of 2 m (results/length/README.md; the same L as before 2026-12-17)
