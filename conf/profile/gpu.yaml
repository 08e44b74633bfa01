# @package _global_
# A CUDA machine: the default settings, gsplat as the splat backend where installed.
defaults:
  - default
profile: gpu
