# @package scene
# Synthetic scene: task 'cucumber_basket', layout seed 1.
name: cucumber_basket_s1
kind: synthetic
task: cucumber_basket
seed: 1
distractors: 1
