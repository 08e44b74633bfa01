# @package _global_
# What the user says about lowest_tune_s3's objects (pwtf/segment/scene_objects.py): the task's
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
        - 0.7486
        - 0.171
        - 0.0162
        xylophone:
        - 0.6497
        - -0.1094
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.6552
          - -0.0075
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_1:
          point:
          - 0.6533
          - -0.0415
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_2:
          point:
          - 0.6515
          - -0.0754
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_3:
          point:
          - 0.6497
          - -0.1094
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_4:
          point:
          - 0.6478
          - -0.1433
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_5:
          point:
          - 0.646
          - -0.1773
          - 0.042
          yaw_deg: -3.09
        xylophone_bar_6:
          point:
          - 0.6442
          - -0.2112
          - 0.042
          yaw_deg: -3.09
    board0.04_scan0.0:
      points:
        drum_stick:
        - 0.4856
        - 0.1711
        - 0.0162
        xylophone:
        - 0.6497
        - -0.1094
        - 0.015
      parts:
        xylophone_bar_0:
          point:
          - 0.5883
          - -0.1909
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_1:
          point:
          - 0.6088
          - -0.1637
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_2:
          point:
          - 0.6292
          - -0.1365
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_3:
          point:
          - 0.6497
          - -0.1094
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_4:
          point:
          - 0.6701
          - -0.0822
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_5:
          point:
          - 0.6906
          - -0.0551
          - 0.042
          yaw_deg: 143.01
        xylophone_bar_6:
          point:
          - 0.711
          - -0.0279
          - 0.042
          yaw_deg: 143.01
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
        - 0.1589
        - 0.028
        thickness: 0.012
      xylophone_bar_1:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_1.yaw_deg}
        size:
        - 0.1469
        - 0.028
        thickness: 0.012
      xylophone_bar_2:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_2.yaw_deg}
        size:
        - 0.1348
        - 0.028
        thickness: 0.012
      xylophone_bar_3:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_3.yaw_deg}
        size:
        - 0.1228
        - 0.028
        thickness: 0.012
      xylophone_bar_4:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_4.yaw_deg}
        size:
        - 0.1107
        - 0.028
        thickness: 0.012
      xylophone_bar_5:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_5.yaw_deg}
        size:
        - 0.0987
        - 0.028
        thickness: 0.012
      xylophone_bar_6:
        object: xylophone
        point: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.point}
        yaw_deg: ${segment.layouts[${segment.layout}].parts.xylophone_bar_6.yaw_deg}
        size:
        - 0.0866
        - 0.028
        thickness: 0.012
  gt:
    materials:
      drum_stick: wood
