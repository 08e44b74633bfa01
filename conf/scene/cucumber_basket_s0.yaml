# @package scene
# Synthetic scene: task 'cucumber_basket', layout seed 0.
name: cucumber_basket_s0
kind: synthetic
task: cucumber_basket
seed: 0
distractors: 0
