# @package scene
# Synthetic scene: task 'play_drum', layout seed 3.
name: play_drum_s3
kind: synthetic
task: play_drum
seed: 3
distractors: 0
