# 3-segment snake with 3 elements per segment (the paper's "3 node 3 segment").
defaults:
  - physics
  - _self_
segments: 3
nodes: 3
