# @package scene
# Synthetic scene: task 'pair_shoes', layout seed 0.
name: pair_shoes_s0
kind: synthetic
task: pair_shoes
seed: 0
distractors: 0
