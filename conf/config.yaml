# Root of the Hydra tree. Structured schema: pwtf/config.py (PwtfConfig); unknown keys and wrong
# types fail with the key's name. A plain `dvc repro` picks scenes and profile from pipeline.yaml.
defaults:
  - pwtf_schema
  - scene: cucumber_basket_s0
  - profile: default
  - _self_
