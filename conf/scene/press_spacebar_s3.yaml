# @package scene
# Synthetic scene: task 'press_spacebar', layout seed 3.
name: press_spacebar_s3
kind: synthetic
task: press_spacebar
seed: 3
distractors: 0
