# @package _global_
# What the user says about clean_up_s0's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - sponge
  targets:
  - spill
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        sponge:
        - 0.5462
        - -0.0824
        - 0.0138
        spill:
        - 0.568
        - 0.1427
        - 0.0003
    board0.04_scan0.0:
      points:
        sponge:
        - 0.5462
        - -0.0824
        - 0.0138
        spill:
        - 0.568
        - 0.1427
        - 0.0003
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    materials:
      sponge: foam
  gt:
    materials:
      sponge: foam
