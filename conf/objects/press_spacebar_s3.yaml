# @package _global_
# What the user says about press_spacebar_s3's objects (pwtf/segment/scene_objects.py): the task's
# objects by name, which stay put, and one click on each (a table-frame point, metres) that
# names the nearest segmented candidate when the naming critic declines. Written from the
# synthetic layout by `python -m pwtf.segment.scene_objects` (a stand-in for a user's clicks).
segment:
  movable: []
  targets:
  - keyboard
  points:
    keyboard:
    - 0.5817
    - 0.0457
    - 0.0155
twin:
  build:
    static:
    - keyboard
