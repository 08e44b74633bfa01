# @package scene
# Synthetic scene: task 'press_spacebar', layout seed 1.
name: press_spacebar_s1
kind: synthetic
task: press_spacebar
seed: 1
distractors: 1
