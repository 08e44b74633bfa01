# @package _global_
# What the user says about cucumber_basket_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - cucumber
  targets:
  - basket
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        cucumber:
        - 0.4627
        - 0.1496
        - 0.0165
        basket:
        - 0.6404
        - -0.0193
        - 0.0334
    board0.04_scan0.0:
      points:
        cucumber:
        - 0.4374
        - -0.1239
        - 0.0165
        basket:
        - 0.6216
        - 0.0439
        - 0.0334
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    materials:
      cucumber: vegetable
      basket: plastic
  gt:
    materials:
      cucumber: vegetable
      basket: plastic
