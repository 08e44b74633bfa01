# @package scene
# Synthetic scene: task 'lowest_tune', layout seed 0.
name: lowest_tune_s0
kind: synthetic
task: lowest_tune
seed: 0
distractors: 0
