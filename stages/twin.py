"""Stage `twin`: the interactive pybullet twin reconstructed from the scan.

    python stages/twin.py <scene>      (normally via `dvc repro twin@<scene>`)

Builds, from the segment stage's named objects, the scene mesh and the splats: closed object
meshes, convex collision hulls, URDFs, masses from volume x density, object-local Gaussians, the
background as a static body, twin.json (paths relative to it: a copied or pulled twin loads
anywhere with `pwtf.twin.load.load`), and pictures. Never reads ground truth (metrics against
it: the `twin_metrics` stage).
"""

import sys

from _stage import run
from omegaconf import OmegaConf

from pwtf.config import as_dataclass
from pwtf.scenes import load_scene
from pwtf.twin.pictures import twin_pictures
from pwtf.twin.reconstruct import ReconstructConfig, main


def body(cfg, paths):
    manifest, _ = load_scene(paths.scan, "twin")
    node = {**OmegaConf.to_container(cfg.twin.build), "segment": OmegaConf.to_container(cfg.segment)}
    rc = as_dataclass(ReconstructConfig, node)
    out = main(
        paths.stage("mesh") / "scene.ply",
        paths.stage("splat") / "gaussians.ply",
        paths.stage("poses") / "cameras.json",
        manifest.instruction,
        None,
        paths.stage("twin"),
        rc,
        robot=manifest.robot,
        scene=manifest.name,
        segmentation=paths.stage("segment") / "objects.json",
        pictures=twin_pictures,
    )
    from pwtf import schemas

    twin = schemas.load(out, schemas.Twin, "twin")
    objs = ", ".join(
        f"{o.name} ({'movable' if o.movable else 'static'}, {o.mass:.3f} kg)" for o in twin.objects
    )
    return f"{len(twin.objects)} objects: {objs or 'none'} -> {out}"


if __name__ == "__main__":
    sys.exit(run("twin", body, __doc__))
