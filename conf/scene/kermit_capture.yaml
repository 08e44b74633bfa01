# @package _global_
# A user's own capture without a chessboard: the 11 handheld photos of ../shared/datasets/kermit
# (Bundler's example set). Poses come out in an arbitrary frame and scale, with a loud warning.
scene:
  name: kermit_capture
  kind: capture
  instruction: Put the green frog on the books
  capture:
    images: ../shared/datasets/kermit
poses:  # the `photos` preset: every image, exhaustive matching, no temporal check
  keyframes:
    num: 100000
    window_core: 1.0
  sfm:
    matcher: exhaustive
    temporal_check: false
  align:
    require_board: false
