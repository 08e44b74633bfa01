# @package _global_
# What the user says about pair_shoes_s3's objects (pwtf/segment/scene_objects.py): the task's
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
    - 0.4692
    - -0.1741
    - 0.0235
    shoe_0_right:
    - 0.6978
    - -0.0774
    - 0.0235
    shoe_1_left:
    - 0.5419
    - 0.1638
    - 0.0235
    shoe_1_right:
    - 0.6999
    - 0.1695
    - 0.0235
