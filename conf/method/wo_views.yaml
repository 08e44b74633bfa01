# @package _global_
# Ablation "w/o views": every step renders the futures from one fixed view ('top') instead of the
# critic's choice. Ground-truth twin (compare with gt_twin). Not applicable under the oracle critic,
# which scores simulated states and never looks at the images: the suite records it as such.
plan:
  method: wo_views
  twin: ground_truth
  critic:
    backend: oracle
  mpc:
    fixed_view: top
