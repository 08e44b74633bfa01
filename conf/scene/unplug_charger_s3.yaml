# @package scene
# Synthetic scene: task 'unplug_charger', layout seed 3.
name: unplug_charger_s3
kind: synthetic
task: unplug_charger
seed: 3
distractors: 0
