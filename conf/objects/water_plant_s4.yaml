# @package _global_
# What the user says about water_plant_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable:
  - cup
  targets:
  - plant_pot
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        cup:
        - 0.6348
        - 0.0149
        - 0.0447
        plant_pot:
        - 0.7174
        - -0.1253
        - 0.0455
    board0.04_scan0.0:
      points:
        cup:
        - 0.6348
        - 0.0149
        - 0.0447
        plant_pot:
        - 0.7174
        - -0.1253
        - 0.0455
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    materials:
      cup: hollow_container
      plant_pot: soil
  gt:
    materials:
      cup: hollow_container
      plant_pot: soil
