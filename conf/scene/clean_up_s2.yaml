# @package scene
# Synthetic scene: task 'clean_up', layout seed 2.
name: clean_up_s2
kind: synthetic
task: clean_up
seed: 2
distractors: 2
