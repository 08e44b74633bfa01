# @package _global_
# What the user says about press_spacebar_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
segment:
  movable: []
  targets:
  - keyboard
  layout: board${scene.board.square_m}_scan${scan.board_square_m}
  layouts:
    board0.04_scan0.05:
      points:
        keyboard:
        - 0.6191
        - 0.0592
        - 0.0155
      joints:
        spacebar_joint:
        - 0.6052
        - 0.0211
        - 0.031
    board0.04_scan0.0:
      points:
        keyboard:
        - 0.6191
        - 0.0592
        - 0.0155
      joints:
        spacebar_joint:
        - 0.6279
        - 0.0196
        - 0.031
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    static:
    - keyboard
    joints:
      spacebar_joint:
        object: keyboard
        link: spacebar
        point: ${segment.layouts[${segment.layout}].joints.spacebar_joint}
        size:
        - 0.1
        - 0.018
        thickness: 0.008
        type: prismatic
        lower: -0.004
        upper: 0.0
        stiffness: 200.0
        damping: 1.0
        rest: 0.002
