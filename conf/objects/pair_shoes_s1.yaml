# @package _global_
# What the user says about pair_shoes_s1's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.7882
        - 0.2144
        - 0.0235
        shoe_0_right:
        - 0.5476
        - 0.0499
        - 0.0235
        shoe_1_left:
        - 0.6852
        - -0.1201
        - 0.0235
        shoe_1_right:
        - 0.7999
        - -0.0151
        - 0.0235
    board0.04_scan0.0:
      points:
        shoe_0_left:
        - 0.7883
        - 0.2143
        - 0.0235
        shoe_0_right:
        - 0.5477
        - 0.0497
        - 0.0235
        shoe_1_left:
        - 0.6853
        - -0.1202
        - 0.0235
        shoe_1_right:
        - 0.4528
        - 0.2191
        - 0.0235
  points: ${segment.layouts[${segment.layout}].points}
