# @package _global_
# What the user says about pair_shoes_s0's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.4462
        - -0.1918
        - 0.0235
        shoe_0_right:
        - 0.7399
        - 0.1374
        - 0.0235
        shoe_1_left:
        - 0.7781
        - -0.1025
        - 0.0235
        shoe_1_right:
        - 0.6079
        - -0.1461
        - 0.0235
    board0.04_scan0.0:
      points:
        shoe_0_left:
        - 0.4459
        - -0.1923
        - 0.0235
        shoe_0_right:
        - 0.4532
        - 0.0601
        - 0.0235
        shoe_1_left:
        - 0.7399
        - 0.1371
        - 0.0235
        shoe_1_right:
        - 0.7777
        - -0.1025
        - 0.0235
  points: ${segment.layouts[${segment.layout}].points}
