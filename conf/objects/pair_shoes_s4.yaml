# @package _global_
# What the user says about pair_shoes_s4's objects (pwtf/segment/scene_objects.py): the task's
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
    - 0.7218
    - 0.1947
    - 0.0235
    shoe_0_right:
    - 0.4802
    - 0.1818
    - 0.0235
    shoe_1_left:
    - 0.6019
    - -0.1534
    - 0.0235
    shoe_1_right:
    - 0.4392
    - -0.1489
    - 0.0235
