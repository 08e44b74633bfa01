# @package _global_
# Reconstruction upper bound: the full method planned in the twin exported from ground truth
# (data/twin_gt/<scene>: true geometry and joints, estimated physics).
plan:
  method: gt_twin
  twin: ground_truth
  critic:
    backend: oracle
