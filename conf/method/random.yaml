# @package _global_
# Negative control: the critic picks uniformly at random (seeded by the planning seed), in the
# ground-truth twin so that only the critic differs from gt_twin.
plan:
  method: random
  twin: ground_truth
  critic:
    backend: random
