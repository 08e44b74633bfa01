# @package scene
# Synthetic scene: task 'unplug_charger', layout seed 4.
name: unplug_charger_s4
kind: synthetic
task: unplug_charger
seed: 4
distractors: 1
