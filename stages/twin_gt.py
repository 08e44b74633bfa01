"""Stage `twin_gt`: the twin exported from a synthetic scene's ground truth (true geometry and
joints; physics estimated like a reconstructed twin's) — the reconstruction upper bound.

    python stages/twin_gt.py <scene>      (normally via `dvc repro twin_gt@<scene>`)
"""

import sys

from _stage import run

from pwtf.config import as_dataclass
from pwtf.io import StageError
from pwtf.scenes import load_scene
from pwtf.twin.export_gt import GtTwinConfig, export_ground_truth_twin


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "twin_gt")
    if not manifest.ground_truth:
        raise StageError("twin_gt", f"scene {manifest.name} is a capture: it has no ground truth to export",
                         paths.scan / "scene.json", "plan with plan.twin=reconstruction for captures")
    world_json = paths.scan / manifest.ground_truth / "world.json"
    out = export_ground_truth_twin(world_json, paths.stage("twin_gt"), manifest.name,
                                   as_dataclass(GtTwinConfig, cfg.twin.gt))
    return f"ground-truth twin -> {out}"


if __name__ == "__main__":
    sys.exit(run("twin_gt", body, __doc__))
