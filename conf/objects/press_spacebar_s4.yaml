# @package _global_
# What the user says about press_spacebar_s4's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable: []
  targets:
  - keyboard
  points:
    keyboard:
    - 0.6191
    - 0.0592
    - 0.0155
twin:
  build:
    static:
    - keyboard
    joints:
      spacebar_joint:
        object: keyboard
        link: spacebar
        point:
        - 0.6279
        - 0.0196
        - 0.031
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
