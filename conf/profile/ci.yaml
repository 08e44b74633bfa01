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
mesh:
  # measured on cucumber_basket_s0 (ci chain, with table_clamp_m): 12 mm instead of 16 mm keeps the
  # basket's thin walls from inflating: vertices within 5 mm of the truth in the object's box
  # basket 0.41 -> 0.45, cucumber 0.47 -> 0.55; twin F@5mm basket 0.51 -> 0.54, cucumber
  # 0.50 -> 0.58 (basket centroid 18.6 -> 20.5 mm); scene chamfer 3.23 -> 3.13 mm.
  sdf_trunc_m: 0.012
