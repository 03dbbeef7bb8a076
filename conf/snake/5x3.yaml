# 5-segment snake with 3 elements per segment (the paper's "3 node 5 segment").
defaults:
  - physics
  - _self_
segments: 5
nodes: 3
