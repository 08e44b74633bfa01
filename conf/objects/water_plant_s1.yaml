# @package _global_
# What the user says about water_plant_s1's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - cup
  targets:
  - plant_pot
  points:
    cup:
    - 0.3995
    - 0.1243
    - 0.0473
    plant_pot:
    - 0.669
    - -0.0166
    - 0.0409
twin:
  build:
    materials:
      cup: hollow_container
      plant_pot: soil
  gt:
    materials:
      cup: hollow_container
      plant_pot: soil
