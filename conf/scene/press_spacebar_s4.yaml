# @package scene
# Synthetic scene: task 'press_spacebar', layout seed 4.
name: press_spacebar_s4
kind: synthetic
task: press_spacebar
seed: 4
distractors: 1
