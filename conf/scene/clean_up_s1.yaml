# @package scene
# Synthetic scene: task 'clean_up', layout seed 1.
name: clean_up_s1
kind: synthetic
task: clean_up
seed: 1
distractors: 1
