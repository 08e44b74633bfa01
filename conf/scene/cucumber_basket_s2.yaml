# @package scene
# Synthetic scene: task 'cucumber_basket', layout seed 2.
name: cucumber_basket_s2
kind: synthetic
task: cucumber_basket
seed: 2
distractors: 2
