"""Stage `mesh`: TSDF fusion (open3d) of the splats' median depth from the training cameras.

    python stages/mesh.py <scene>      (normally via `dvc repro mesh@<scene>`)

The true surface, where a synthetic scene has one, is read for metrics only.
"""

import sys

from _stage import run

from pwtf import schemas
from pwtf.config import as_dataclass
from pwtf.mesh.ground_truth import world_surface
from pwtf.mesh.stage import main, rendered_depth_source
from pwtf.mesh.tsdf import MeshConfig
from pwtf.scenes import load_scene
from pwtf.splat.ply import read_ply
from pwtf.splat.render import render


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "mesh")
    cams_json = paths.stage("poses") / "cameras.json"
    cams = schemas.load(cams_json, schemas.Cameras, "mesh")
    gaussians = read_ply(paths.stage("splat") / "gaussians.ply")
    depth = rendered_depth_source(render, gaussians, cams, backend="numba")
    gt = world_surface(paths.scan / manifest.ground_truth / "world.json") if manifest.ground_truth else None
    m = main(cams_json, depth, paths.stage("mesh"), as_dataclass(MeshConfig, cfg.mesh), gt_mesh=gt)
    text = f"{m['num_vertices']} vertices"
    if "chamfer_mm" in m:
        text += f", chamfer {m['chamfer_mm']:.1f} mm vs the true surface"
    return text


if __name__ == "__main__":
    sys.exit(run("mesh", body, __doc__))
