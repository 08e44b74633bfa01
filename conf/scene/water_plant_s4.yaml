# @package scene
# Synthetic scene: task 'water_plant', layout seed 4.
name: water_plant_s4
kind: synthetic
task: water_plant
seed: 4
distractors: 1
