"""Synthetic ground-truth worlds in pybullet and their handheld-like scans.

Entry points:

* :func:`pwtf.synth.scan.main` (scene_cfg, scan_cfg, out_dir) -> metrics: the scan stage.
* :func:`pwtf.synth.scene.generate_world` (SceneConfig, root) -> (World, settle stats): a task's
  world.json + assets, settled.
* :func:`pwtf.synth.world.build_world` (world or world.json, client, robot=False) -> LoadedWorld:
  the one loader (scan, scoring, ground-truth twin); ``LoadedWorld.step`` applies joint springs.
* :func:`pwtf.tasks.state.capture` (LoadedWorld) -> SceneState: what task criteria read.
"""
