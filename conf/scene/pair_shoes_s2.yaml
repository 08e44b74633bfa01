# @package scene
# Synthetic scene: task 'pair_shoes', layout seed 2.
name: pair_shoes_s2
kind: synthetic
task: pair_shoes
seed: 2
distractors: 2
