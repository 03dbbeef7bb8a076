# 5-segment snake with 3 elements per segment (the paper's "3 node 5 segment").
defaults:
  - physics
  - _self_
segments: 5
nodes: 3
length: 5.0             # m: elements of 1/3 m as in 3x3 (L = 3); see README "Snake sizes"
