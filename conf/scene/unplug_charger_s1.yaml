# @package scene
# Synthetic scene: task 'unplug_charger', layout seed 1.
name: unplug_charger_s1
kind: synthetic
task: unplug_charger
seed: 1
distractors: 1
