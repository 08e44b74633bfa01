# @package _global_
# A laptop CPU: the paper's settings where they fit, 640x480 scans.
profile: default
resolution:
  width: 640
  height: 480
scan:
  frames: 90
splat:
  # measured on cucumber_basket_s0: held-out 20.8 dB, depth error 2.8 mm (the 3000-step / 320 px
  # fit would take ~35 min on 2 cores)
  train_width: 240
  eval_width: 344
  train:
    iterations: 1000
    densify_until_iter: 600
    max_gaussians: 20000
    reg_from_iter: 500
