# @package _global_
# What the user says about water_plant_s0's objects (pwtf/segment/scene_objects.py): the task's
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
    - 0.7091
    - 0.0362
    - 0.045
    plant_pot:
    - 0.4341
    - -0.0672
    - 0.0407
twin:
  build:
    materials:
      cup: hollow_container
      plant_pot: soil
  gt:
    materials:
      cup: hollow_container
      plant_pot: soil
