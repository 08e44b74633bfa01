# What a plain `dvc repro` runs. dvc repro takes no command-line overrides, so the choice is
# written here: the profile (conf/profile/<name>.yaml), the scenes (conf/scene/<name>.yaml) and
# optional Hydra overrides applied to every scene (e.g. "plan.cem.samples=30").
profile: default
scenes:
  - cucumber_basket_s0
overrides: []
# The twin plan and score use (and depend on): twin (reconstructed from the scan) or twin_gt
# (exported from a synthetic scene's ground truth: the reconstruction upper bound).
twin: twin
