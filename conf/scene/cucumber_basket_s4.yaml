# @package scene
# Synthetic scene: task 'cucumber_basket', layout seed 4.
name: cucumber_basket_s4
kind: synthetic
task: cucumber_basket
seed: 4
distractors: 1
