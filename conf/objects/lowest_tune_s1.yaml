# @package _global_
# What the user says about lowest_tune_s1's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.5171
        - -0.1464
        - 0.0161
        xylophone:
        - 0.7363
        - 0.1276
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.8376
          - 0.1397
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_1:
          point:
          - 0.8039
          - 0.1356
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_2:
          point:
          - 0.7701
          - 0.1316
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_3:
          point:
          - 0.7363
          - 0.1276
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_4:
          point:
          - 0.7026
          - 0.1235
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_5:
          point:
          - 0.6688
          - 0.1195
          - 0.042
          yaw_deg: 96.81
        xylophone_bar_6:
          point:
          - 0.6351
          - 0.1155
          - 0.042
          yaw_deg: 96.81
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.4764
        - -0.1467
        - 0.0161
        xylophone:
        - 0.721
        - 0.0432
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.6597
          - 0.1247
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_1:
          point:
          - 0.6801
          - 0.0976
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_2:
          point:
          - 0.7006
          - 0.0704
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_3:
          point:
          - 0.721
          - 0.0432
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_4:
          point:
          - 0.7414
          - 0.016
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_5:
          point:
          - 0.7618
          - -0.0112
          - 0.042
          yaw_deg: -143.07
        xylophone_bar_6:
          point:
          - 0.7823
          - -0.0383
          - 0.042
          yaw_deg: -143.07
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
        - 0.1612
        - 0.028
        thickness: 0.012
      xylophone_bar_1:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.yaw_deg}
        size:
        - 0.149
        - 0.028
        thickness: 0.012
      xylophone_bar_2:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.yaw_deg}
        size:
        - 0.1368
        - 0.028
        thickness: 0.012
      xylophone_bar_3:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.yaw_deg}
        size:
        - 0.1246
        - 0.028
        thickness: 0.012
      xylophone_bar_4:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.yaw_deg}
        size:
        - 0.1124
        - 0.028
        thickness: 0.012
      xylophone_bar_5:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.yaw_deg}
        size:
        - 0.1002
        - 0.028
        thickness: 0.012
      xylophone_bar_6:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.yaw_deg}
        size:
        - 0.088
        - 0.028
        thickness: 0.012
  gt:
    materials:
      drum_stick: wood
