# @package _global_
# What the user says about lowest_tune_s2's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - drum_stick
  targets:
  - xylophone
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        drum_stick:
        - 0.7377
        - 0.1643
        - 0.0155
        xylophone:
        - 0.6473
        - -0.122
        - 0.015
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.7706
        - -0.1431
        - 0.0155
        xylophone:
        - 0.5133
        - 0.0285
        - 0.015
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    static:
    - xylophone
    materials:
      drum_stick: wood
  gt:
    materials:
      drum_stick: wood
