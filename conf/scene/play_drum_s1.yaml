# @package scene
# Synthetic scene: task 'play_drum', layout seed 1.
name: play_drum_s1
kind: synthetic
task: play_drum
seed: 1
distractors: 1
