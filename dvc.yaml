# The pwtf pipeline, one chain per scene. Scenes and profile: pipeline.yaml (a plain `dvc repro`
# takes no overrides). Parameters: conf/ (Hydra), resolved per stage by the `config` stage into
# data/config/<scene>/<stage>.yaml, which is each stage's only parameter dependency.
vars:
  - pipeline.yaml

stages:
  config:
    foreach: ${scenes}
    do:
      cmd: python stages/config.py ${item}
      deps:
        - conf
        - pipeline.yaml
        - pwtf  # stage configs' defaults live beside their code
      outs:
        - data/config/${item}/scan.yaml
        - data/config/${item}/poses.yaml
        - data/config/${item}/splat.yaml
        - data/config/${item}/mesh.yaml
        - data/config/${item}/segment.yaml
        - data/config/${item}/twin.yaml
        - data/config/${item}/twin_gt.yaml
        - data/config/${item}/twin_metrics.yaml
        - data/config/${item}/plan.yaml
        - data/config/${item}/score.yaml

  scan:
    foreach: ${scenes}
    do:
      cmd: python stages/scan.py ${item}
      deps:
        - data/config/${item}/scan.yaml
        - stages/scan.py
        - stages/_stage.py
        - pwtf/scenes.py
        - data/captures
        - pwtf/synth
        - pwtf/tasks
        - pwtf/board.py
        - pwtf/geometry.py
      outs:
        - data/scenes/${item}

  poses:
    foreach: ${scenes}
    do:
      cmd: python stages/poses.py ${item}
      deps:
        - data/config/${item}/poses.yaml
        - data/scenes/${item}
        - stages/poses.py
        - stages/_stage.py
        - pwtf/poses
        - pwtf/capture
        - pwtf/board.py
      outs:
        - data/poses/${item}

  splat:
    foreach: ${scenes}
    do:
      cmd: python stages/splat.py ${item}
      deps:
        - data/config/${item}/splat.yaml
        - data/poses/${item}
        - data/scenes/${item}  # ground-truth depth frames, for metrics only
        - stages/splat.py
        - stages/_stage.py
        - pwtf/splat
      outs:
        - data/splat/${item}

  mesh:
    foreach: ${scenes}
    do:
      cmd: python stages/mesh.py ${item}
      deps:
        - data/config/${item}/mesh.yaml
        - data/splat/${item}
        - data/poses/${item}/cameras.json
        - data/scenes/${item}  # the true surface, for metrics only
        - stages/mesh.py
        - stages/_stage.py
        - pwtf/mesh
      outs:
        - data/mesh/${item}

  # segment and twin read no ground truth: only scene.json (instruction, robot mount), the
  # reconstruction's outputs and the config (object names; clicks when the critic declines).
  segment:
    foreach: ${scenes}
    do:
      cmd: python stages/segment.py ${item}
      deps:
        - data/config/${item}/segment.yaml
        - data/scenes/${item}/scene.json
        - data/mesh/${item}/scene.ply
        - data/poses/${item}/cameras.json
        - stages/segment.py
        - stages/_stage.py
        - pwtf/segment
        - pwtf/vlm
      outs:
        - data/segment/${item}

  twin:
    foreach: ${scenes}
    do:
      cmd: python stages/twin.py ${item}
      deps:
        - data/config/${item}/twin.yaml
        - data/scenes/${item}/scene.json
        - data/segment/${item}
        - data/mesh/${item}/scene.ply
        - data/splat/${item}/gaussians.ply
        - data/poses/${item}/cameras.json
        - stages/twin.py
        - stages/_stage.py
        - pwtf/twin
        - pwtf/segment
      outs:
        - data/twin/${item}

  # The only consumer of ground truth on this branch: the twin's objects against the true ones.
  twin_metrics:
    foreach: ${scenes}
    do:
      cmd: python stages/twin_metrics.py ${item}
      deps:
        - data/config/${item}/twin_metrics.yaml
        - data/twin/${item}
        - data/scenes/${item}
        - stages/twin_metrics.py
        - stages/_stage.py
        - pwtf/twin
      outs:
        - data/twin_metrics/${item}

  twin_gt:
    foreach: ${scenes}
    do:
      cmd: python stages/twin_gt.py ${item}
      deps:
        - data/config/${item}/twin_gt.yaml
        - data/scenes/${item}
        - stages/twin_gt.py
        - stages/_stage.py
        - pwtf/twin
      outs:
        - data/twin_gt/${item}

  plan:
    foreach: ${scenes}
    do:
      cmd: python stages/plan.py ${item}
      deps:
        - data/config/${item}/plan.yaml
        # pipeline.yaml's twin: twin (reconstructed, the default) or twin_gt (the upper bound)
        - data/${twin}/${item}
        # the oracle reads only the task's goal specification from it, never object states
        - data/scenes/${item}/gt/world.json
        - data/scenes/${item}/scene.json  # which scene kind, where its goal is
        - stages/plan.py
        - stages/_stage.py
        - pwtf/plan
        - pwtf/sim
        - pwtf/vlm
        - pwtf/tasks
      outs:
        - data/episodes/${item}

  score:
    foreach: ${scenes}
    do:
      cmd: python stages/score.py ${item}
      deps:
        - data/config/${item}/score.yaml
        - data/episodes/${item}
        - data/${twin}/${item}
        - data/scenes/${item}
        - stages/score.py
        - stages/_stage.py
        - pwtf/score
      outs:
        - data/score/${item}

  results:
    # The suite's success table over every scored scene and method: small files kept in git.
    cmd: python -m pwtf.score.suite data/score/*/*/metrics.json --out data/results
    deps:
      - data/score
      - pwtf/score/suite.py
    outs:
      - data/results/success_table.json:
          cache: false
      - data/results/success_table.md:
          cache: false
      - data/results/success_by_task.png:
          cache: false
      - data/results/index.html:
          cache: false
