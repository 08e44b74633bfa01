# @package _global_
# What the user says about lowest_tune_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layouts by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks): one set per layout
# (segment.layouts; the chessboard's squares move the layout), picked by the composed boards.
# twin.build.parts: xylophone_bar_0 .. xylophone_bar_4, each a body of its own cut out of the xylophone:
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
        - 0.5251
        - -0.1534
        - 0.0155
        xylophone:
        - 0.6675
        - 0.0741
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.659
          - 0.1416
          - 0.042
          yaw_deg: -172.84
        xylophone_bar_1:
          point:
          - 0.6633
          - 0.1078
          - 0.042
          yaw_deg: -172.84
        xylophone_bar_2:
          point:
          - 0.6675
          - 0.0741
          - 0.042
          yaw_deg: -172.84
        xylophone_bar_3:
          point:
          - 0.6717
          - 0.0404
          - 0.042
          yaw_deg: -172.84
        xylophone_bar_4:
          point:
          - 0.676
          - 0.0066
          - 0.042
          yaw_deg: -172.84
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.482
        - -0.1174
        - 0.0155
        xylophone:
        - 0.6675
        - 0.0741
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.6779
          - 0.0069
          - 0.042
          yaw_deg: 8.81
        xylophone_bar_1:
          point:
          - 0.6727
          - 0.0405
          - 0.042
          yaw_deg: 8.81
        xylophone_bar_2:
          point:
          - 0.6675
          - 0.0741
          - 0.042
          yaw_deg: 8.81
        xylophone_bar_3:
          point:
          - 0.6623
          - 0.1077
          - 0.042
          yaw_deg: 8.81
        xylophone_bar_4:
          point:
          - 0.6571
          - 0.1413
          - 0.042
          yaw_deg: 8.81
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
        - 0.1607
        - 0.028
        thickness: 0.012
      xylophone_bar_1:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.yaw_deg}
        size:
        - 0.1437
        - 0.028
        thickness: 0.012
      xylophone_bar_2:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.yaw_deg}
        size:
        - 0.1267
        - 0.028
        thickness: 0.012
      xylophone_bar_3:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.yaw_deg}
        size:
        - 0.1097
        - 0.028
        thickness: 0.012
      xylophone_bar_4:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.yaw_deg}
        size:
        - 0.0927
        - 0.028
        thickness: 0.012
  gt:
    materials:
      drum_stick: wood
