# @package _global_
# What the user says about lowest_tune_s3's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - drum_stick
  targets:
  - xylophone
  points:
    drum_stick:
    - 0.4856
    - 0.1711
    - 0.0162
    xylophone:
    - 0.6497
    - -0.1094
    - 0.015
twin:
  build:
    static:
    - xylophone
    materials:
      drum_stick: wood
  gt:
    materials:
      drum_stick: wood
