# @package scene
# Synthetic scene: task 'play_drum', layout seed 0.
name: play_drum_s0
kind: synthetic
task: play_drum
seed: 0
distractors: 0
