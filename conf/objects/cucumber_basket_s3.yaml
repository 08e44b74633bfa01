# @package _global_
# What the user says about cucumber_basket_s3's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.736
        - 0.1672
        - 0.0204
        basket:
        - 0.5867
        - -0.0188
        - 0.0284
    board0.04_scan0.0:
      points:
        cucumber:
        - 0.736
        - 0.1672
        - 0.0204
        basket:
        - 0.5867
        - -0.0188
        - 0.0284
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
