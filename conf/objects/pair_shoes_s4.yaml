# @package _global_
# What the user says about pair_shoes_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - shoe_0_left
  - shoe_0_right
  - shoe_1_left
  - shoe_1_right
  targets: []
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        shoe_0_left:
        - 0.7961
        - 0.1126
        - 0.0235
        shoe_0_right:
        - 0.7527
        - -0.1365
        - 0.0235
        shoe_1_left:
        - 0.4642
        - 0.2128
        - 0.0235
        shoe_1_right:
        - 0.568
        - 0.0014
        - 0.0235
    board0.04_scan0.0:
      points:
        shoe_0_left:
        - 0.7961
        - 0.1126
        - 0.0235
        shoe_0_right:
        - 0.7527
        - -0.1365
        - 0.0235
        shoe_1_left:
        - 0.4642
        - 0.2128
        - 0.0235
        shoe_1_right:
        - 0.568
        - 0.0014
        - 0.0235
  points: ${segment.layouts[${segment.layout}].points}
