# @package scene
# Synthetic scene: task 'lowest_tune', layout seed 3.
name: lowest_tune_s3
kind: synthetic
task: lowest_tune
seed: 3
distractors: 0
