# Root of the Hydra tree. Structured schema: pwtf/config.py (PwtfConfig, with each stage's own
# dataclass config); unknown keys and wrong types fail with the key's name.
# A plain `dvc repro` picks scenes and profile from pipeline.yaml.
defaults:
  - pwtf_schema
  - scene: cucumber_basket_s0
  - profile: default
  - _self_

# Stages that render at scan resolution read it from one place.
scan:
  width: ${resolution.width}
  height: ${resolution.height}
