# @package scene
# Synthetic scene: task 'pair_shoes', layout seed 3.
name: pair_shoes_s3
kind: synthetic
task: pair_shoes
seed: 3
distractors: 0
