# 3-segment snake with 6 elements per segment (the paper's "6 node 3 segment").
defaults:
  - physics
  - _self_
segments: 3
nodes: 6
length: 6.0             # m: elements of 1/3 m as in 3x3 (L = 3); see README "Snake sizes"
