# Root of the Hydra tree. Structured schema: pwtf/config.py (PwtfConfig, with each stage's own
# dataclass config); unknown keys and wrong types fail with the key's name.
# A plain `dvc repro` picks scenes and profile from pipeline.yaml.
defaults:
  - pwtf_schema
  - scene: cucumber_basket_s0
  - profile: default
  # a synthetic scene's named objects and clicks (conf/objects/<scene>.yaml; a capture sets them itself)
  - optional objects: ${scene}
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

# The synthetic table spans x -0.3..0.9 (centre 0.3, 1.2 m long): the task objects stand up to
# x ~0.8, beyond pwtf.mesh's default box (x_max 0.65), which cut them out of the scene mesh.
mesh:
  x_max: 0.95

# The critic that names objects in the segment stage (oracle: declines, the clicks decide).
segment:
  critic:
    backend: oracle
    cache_dir: ${oc.env:PWTF_CRITIC_CACHE,.critic_cache}

# Scoring judges the episode of the same method, planned in the same twin.
score:
  method: ${plan.method}
  twin: ${plan.twin}
