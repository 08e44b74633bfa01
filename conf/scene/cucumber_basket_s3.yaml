# @package scene
# Synthetic scene: task 'cucumber_basket', layout seed 3.
name: cucumber_basket_s3
kind: synthetic
task: cucumber_basket
seed: 3
distractors: 0
