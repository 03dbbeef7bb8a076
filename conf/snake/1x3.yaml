# 1-segment snake with 3 elements per segment (the paper's "3 node 1 segment").
defaults:
  - physics
  - _self_
segments: 1
nodes: 3
length: 1.0             # m: elements of 1/3 m as in 3x3 (L = 3); see README "Snake sizes"
