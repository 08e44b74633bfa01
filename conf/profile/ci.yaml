# @package _global_
# The whole pipeline on one scene in a few minutes on 2 cores: small images, few frames,
# a bigger chessboard so OpenCV still finds it at this size.
profile: ci
resolution:
  width: 320
  height: 240
scan:
  frames: 36
  artefacts: false
  gt_frames: 3
  board_square_m: 0.05
poses:
  keyframes:
    num: 30
    max_size: 640
  sfm:
    overlap: 6
    max_num_features: 4096
    max_image_size: 800
plan:
  mpc:
    max_steps: 8
    cem:
      samples: 30
      iterations: 2
splat:
  train_width: 160
  eval_width: 256
  train:
    iterations: 300
    max_gaussians: 6000
    densify_until_iter: 0  # the SfM points already exceed the budget: density control has no room
    reg_from_iter: 150
    checkpoint_every: 100
    progress: false
