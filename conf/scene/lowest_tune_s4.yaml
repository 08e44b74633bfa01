# @package scene
# Synthetic scene: task 'lowest_tune', layout seed 4.
name: lowest_tune_s4
kind: synthetic
task: lowest_tune
seed: 4
distractors: 1
