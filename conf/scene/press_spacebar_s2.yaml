# @package scene
# Synthetic scene: task 'press_spacebar', layout seed 2.
name: press_spacebar_s2
kind: synthetic
task: press_spacebar
seed: 2
distractors: 2
