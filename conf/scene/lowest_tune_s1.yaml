# @package scene
# Synthetic scene: task 'lowest_tune', layout seed 1.
name: lowest_tune_s1
kind: synthetic
task: lowest_tune
seed: 1
distractors: 1
