# @package scene
# Synthetic scene: task 'water_plant', layout seed 0.
name: water_plant_s0
kind: synthetic
task: water_plant
seed: 0
distractors: 0
