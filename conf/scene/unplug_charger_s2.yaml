# @package scene
# Synthetic scene: task 'unplug_charger', layout seed 2.
name: unplug_charger_s2
kind: synthetic
task: unplug_charger
seed: 2
distractors: 2
