# @package scene
# Synthetic scene: task 'clean_up', layout seed 4.
name: clean_up_s4
kind: synthetic
task: clean_up
seed: 4
distractors: 1
