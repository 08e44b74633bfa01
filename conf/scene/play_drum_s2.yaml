# @package scene
# Synthetic scene: task 'play_drum', layout seed 2.
name: play_drum_s2
kind: synthetic
task: play_drum
seed: 2
distractors: 2
