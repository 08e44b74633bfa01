# @package scene
# Synthetic scene: task 'clean_up', layout seed 0.
name: clean_up_s0
kind: synthetic
task: clean_up
seed: 0
distractors: 0
