# @package scene
# Synthetic scene: task 'water_plant', layout seed 2.
name: water_plant_s2
kind: synthetic
task: water_plant
seed: 2
distractors: 2
