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

# Hydra's own output folders for `stages/plan.py --multirun ...` (outside DVC's outputs).
hydra:
  run:
    dir: sweeps/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}

# The critic's response cache lives outside DVC's outputs, shareable between runs and machines.
plan:
  critic:
    cache_dir: ${oc.env:PWTF_CRITIC_CACHE,.critic_cache}

# Scoring judges the episode of the same method, planned in the same twin.
score:
  method: ${plan.method}
  twin: ${plan.twin}
