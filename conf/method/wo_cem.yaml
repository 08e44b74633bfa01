# @package _global_
# Ablation "w/o CEM": one round of samples, the critic's best executed, no refit of the Gaussian.
# Ground-truth twin (compare with gt_twin).
plan:
  method: wo_cem
  twin: ground_truth
  critic:
    backend: oracle
  mpc:
    cem:
      refit: false
