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
        - 0.7223
        - 0.195
        - 0.0235
        shoe_0_right:
        - 0.4804
        - 0.1824
        - 0.0235
        shoe_1_left:
        - 0.6021
        - -0.1533
        - 0.0235
        shoe_1_right:
        - 0.7259
        - -0.0149
        - 0.0235
    board0.04_scan0.0:
      points:
        shoe_0_left:
        - 0.7218
        - 0.1947
        - 0.0235
        shoe_0_right:
        - 0.4802
        - 0.1818
        - 0.0235
        shoe_1_left:
        - 0.6019
        - -0.1534
        - 0.0235
        shoe_1_right:
        - 0.4392
        - -0.1489
        - 0.0235
  points: ${segment.layouts[${segment.layout}].points}
