# @package _global_
# What the user says about clean_up_s2's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - sponge
  targets:
  - spill
  points:
    sponge:
    - 0.589
    - -0.1298
    - 0.0137
    spill:
    - 0.7714
    - 0.0691
    - 0.0003
twin:
  build:
    materials:
      sponge: foam
  gt:
    materials:
      sponge: foam
