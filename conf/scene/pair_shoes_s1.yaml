# @package scene
# Synthetic scene: task 'pair_shoes', layout seed 1.
name: pair_shoes_s1
kind: synthetic
task: pair_shoes
seed: 1
distractors: 1
