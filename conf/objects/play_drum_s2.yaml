# @package _global_
# What the user says about play_drum_s2's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, what they are made of, which parts move on a joint, and one
# click on each (a table-frame point, metres) that names the nearest segmented candidate when the
# naming critic declines. Written from the synthetic layout by
# `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable:
  - drum_stick
  targets:
  - drum
  points:
    drum_stick:
    - 0.7038
    - 0.0825
    - 0.0155
    drum:
    - 0.4472
    - 0.0664
    - 0.0499
twin:
  build:
    static:
    - drum
    materials:
      drum_stick: wood
  gt:
    materials:
      drum_stick: wood
