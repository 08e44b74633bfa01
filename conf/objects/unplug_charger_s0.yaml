# @package _global_
# What the user says about unplug_charger_s0's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - charger
  targets:
  - power_strip
  points:
    charger:
    - 0.5839
    - 0.0247
    - 0.0414
    power_strip:
    - 0.5074
    - 0.0593
    - 0.018
twin:
  build:
    static:
    - power_strip
    materials:
      charger: electronics
  gt:
    materials:
      charger: electronics
