# @package _global_
# What the user says about lowest_tune_s0's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.7634
        - -0.1116
        - 0.0156
        xylophone:
        - 0.6322
        - 0.152
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.6639
          - 0.055
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_1:
          point:
          - 0.6533
          - 0.0873
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_2:
          point:
          - 0.6428
          - 0.1197
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_3:
          point:
          - 0.6322
          - 0.152
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_4:
          point:
          - 0.6216
          - 0.1843
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_5:
          point:
          - 0.6111
          - 0.2166
          - 0.042
          yaw_deg: -161.9
        xylophone_bar_6:
          point:
          - 0.6005
          - 0.2489
          - 0.042
          yaw_deg: -161.9
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.4751
        - 0.1353
        - 0.0156
        xylophone:
        - 0.7227
        - -0.0257
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.6373
          - -0.0816
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_1:
          point:
          - 0.6658
          - -0.0629
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_2:
          point:
          - 0.6942
          - -0.0443
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_3:
          point:
          - 0.7227
          - -0.0257
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_4:
          point:
          - 0.7511
          - -0.0071
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_5:
          point:
          - 0.7796
          - 0.0115
          - 0.042
          yaw_deg: 123.2
        xylophone_bar_6:
          point:
          - 0.808
          - 0.0302
          - 0.042
          yaw_deg: 123.2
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
        - 0.1637
        - 0.028
        thickness: 0.012
      xylophone_bar_1:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.yaw_deg}
        size:
        - 0.1522
        - 0.028
        thickness: 0.012
      xylophone_bar_2:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.yaw_deg}
        size:
        - 0.1407
        - 0.028
        thickness: 0.012
      xylophone_bar_3:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.yaw_deg}
        size:
        - 0.1292
        - 0.028
        thickness: 0.012
      xylophone_bar_4:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.yaw_deg}
        size:
        - 0.1177
        - 0.028
        thickness: 0.012
      xylophone_bar_5:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.yaw_deg}
        size:
        - 0.1062
        - 0.028
        thickness: 0.012
      xylophone_bar_6:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.yaw_deg}
        size:
        - 0.0947
        - 0.028
        thickness: 0.012
  gt:
    materials:
      drum_stick: wood
