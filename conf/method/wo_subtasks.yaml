# @package _global_
# Ablation "w/o subtasks": the whole instruction is the only subtask. Ground-truth twin (compare
# with gt_twin).
plan:
  method: wo_subtasks
  twin: ground_truth
  critic:
    backend: oracle
  mpc:
    use_subtasks: false
