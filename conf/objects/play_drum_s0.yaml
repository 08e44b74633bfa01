# @package _global_
# What the user says about play_drum_s0's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.7097
        - 0.0673
        - 0.0156
        drum:
        - 0.4878
        - -0.0859
        - 0.0469
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.7097
        - 0.0673
        - 0.0156
        drum:
        - 0.4878
        - -0.0859
        - 0.0469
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
