# @package scene
# Synthetic scene: task 'unplug_charger', layout seed 0.
name: unplug_charger_s0
kind: synthetic
task: unplug_charger
seed: 0
distractors: 0
