# @package scene
# Synthetic scene: task 'clean_up', layout seed 3.
name: clean_up_s3
kind: synthetic
task: clean_up
seed: 3
distractors: 0
