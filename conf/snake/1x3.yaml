# 1-segment snake with 3 elements per segment (the paper's "3 node 1 segment").
defaults:
  - physics
  - _self_
segments: 1
nodes: 3
