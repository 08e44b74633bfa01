# @package _global_
# What the user says about play_drum_s3's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - drum_stick
  targets:
  - drum
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        drum_stick:
        - 0.527
        - -0.0699
        - 0.0162
        drum:
        - 0.7261
        - 0.1123
        - 0.0445
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.697
        - 0.0872
        - 0.0162
        drum:
        - 0.4608
        - 0.1618
        - 0.0445
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    static:
    - drum
    materials:
      drum_stick: wood
  gt:
    materials:
      drum_stick: wood
