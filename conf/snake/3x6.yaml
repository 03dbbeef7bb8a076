# 3-segment snake with 6 elements per segment (the paper's "6 node 3 segment").
defaults:
  - physics
  - _self_
segments: 3
nodes: 6
