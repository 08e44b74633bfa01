# @package scene
# Synthetic scene: task 'press_spacebar', layout seed 0.
name: press_spacebar_s0
kind: synthetic
task: press_spacebar
seed: 0
distractors: 0
