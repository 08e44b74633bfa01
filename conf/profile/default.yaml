# @package _global_
# A laptop CPU: the paper's settings where they fit, 640x480 scans.
profile: default
resolution:
  width: 640
  height: 480
scan:
  frames: 90
