# @package _global_
# What the user says about unplug_charger_s1's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - charger
  targets:
  - power_strip
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        charger:
        - 0.4911
        - 0.021
        - 0.0411
        power_strip:
        - 0.5774
        - 0.0243
        - 0.018
    board0.04_scan0.0:
      points:
        charger:
        - 0.4504
        - 0.0299
        - 0.0411
        power_strip:
        - 0.5276
        - -0.0085
        - 0.018
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    static:
    - power_strip
    materials:
      charger: electronics
    plugs:
      charger:
        into: power_strip
  gt:
    materials:
      charger: electronics
