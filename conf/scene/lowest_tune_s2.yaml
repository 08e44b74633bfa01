# @package scene
# Synthetic scene: task 'lowest_tune', layout seed 2.
name: lowest_tune_s2
kind: synthetic
task: lowest_tune
seed: 2
distractors: 2
