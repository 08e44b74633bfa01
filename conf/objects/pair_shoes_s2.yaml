# @package _global_
# What the user says about pair_shoes_s2's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - shoe_0_left
  - shoe_0_right
  - shoe_1_left
  - shoe_1_right
  targets: []
  points:
    shoe_0_left:
    - 0.5115
    - -0.1687
    - 0.0235
    shoe_0_right:
    - 0.8016
    - -0.0212
    - 0.0235
    shoe_1_left:
    - 0.6719
    - 0.1481
    - 0.0235
    shoe_1_right:
    - 0.4997
    - 0.0308
    - 0.0235
