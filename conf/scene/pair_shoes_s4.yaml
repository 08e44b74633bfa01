# @package scene
# Synthetic scene: task 'pair_shoes', layout seed 4.
name: pair_shoes_s4
kind: synthetic
task: pair_shoes
seed: 4
distractors: 1
