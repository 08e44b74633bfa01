# @package scene
# Synthetic scene: task 'water_plant', layout seed 3.
name: water_plant_s3
kind: synthetic
task: water_plant
seed: 3
distractors: 0
