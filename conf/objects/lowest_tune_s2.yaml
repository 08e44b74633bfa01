# @package _global_
# What the user says about lowest_tune_s2's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
# twin.build.parts: xylophone_bar_0 .. xylophone_bar_6, each a body of its own cut out of the xylophone:
# a click on each and the direction of its length per layout (segment.layouts.*.parts), and its
# size ([length, width]) and thickness as a user measures them on the xylophone (here written from
# the generated xylophone's bars, like the clicks).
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
      parts:
        xylophone_bar_0:
          point:
          - 0.5456
          - -0.1144
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_1:
          point:
          - 0.5795
          - -0.1169
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_2:
          point:
          - 0.6134
          - -0.1194
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_3:
          point:
          - 0.6473
          - -0.122
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_4:
          point:
          - 0.6812
          - -0.1245
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_5:
          point:
          - 0.7151
          - -0.127
          - 0.042
          yaw_deg: -94.25
        xylophone_bar_6:
          point:
          - 0.7491
          - -0.1295
          - 0.042
          yaw_deg: -94.25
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
      parts:
        xylophone_bar_0:
          point:
          - 0.5483
          - -0.0673
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_1:
          point:
          - 0.5367
          - -0.0354
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_2:
          point:
          - 0.525
          - -0.0035
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_3:
          point:
          - 0.5133
          - 0.0285
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_4:
          point:
          - 0.5017
          - 0.0604
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_5:
          point:
          - 0.49
          - 0.0923
          - 0.042
          yaw_deg: 20.06
        xylophone_bar_6:
          point:
          - 0.4783
          - 0.1243
          - 0.042
          yaw_deg: 20.06
  points: ${segment.layouts[${segment.layout}].points}
twin:
  build:
    static:
    - xylophone
    materials:
      drum_stick: wood
    parts:
      xylophone_bar_0:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_0.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_0.yaw_deg}
        size:
        - 0.1698
        - 0.028
        thickness: 0.012
      xylophone_bar_1:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.yaw_deg}
        size:
        - 0.1562
        - 0.028
        thickness: 0.012
      xylophone_bar_2:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.yaw_deg}
        size:
        - 0.1426
        - 0.028
        thickness: 0.012
      xylophone_bar_3:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.yaw_deg}
        size:
        - 0.129
        - 0.028
        thickness: 0.012
      xylophone_bar_4:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.yaw_deg}
        size:
        - 0.1154
        - 0.028
        thickness: 0.012
      xylophone_bar_5:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.yaw_deg}
        size:
        - 0.1018
        - 0.028
        thickness: 0.012
      xylophone_bar_6:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.yaw_deg}
        size:
        - 0.0882
        - 0.028
        thickness: 0.012
  gt:
    materials:
      drum_stick: wood
