# @package scene
# Synthetic scene: task 'water_plant', layout seed 1.
name: water_plant_s1
kind: synthetic
task: water_plant
seed: 1
distractors: 1
