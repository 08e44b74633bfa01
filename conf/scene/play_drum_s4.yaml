# @package scene
# Synthetic scene: task 'play_drum', layout seed 4.
name: play_drum_s4
kind: synthetic
task: play_drum
seed: 4
distractors: 1
