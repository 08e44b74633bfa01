"""What a perfect reconstruction of an object's *visible* shape scores under twin_metrics.

    python bench/twin_visible_cap.py WORLD_JSON OBJECT [--hidden-below Z]

twin_metrics measures a twin object against the world's ``mesh`` of it (the "true surface"),
which for some synthetic assets is not what a scan can see: the drum stick's is the convex hull
of its handle and head (what pybullet collides with), the charger's includes the core plugged
into the power strip's socket. This takes the object's true *visual* mesh (its URDF's visual
OBJs, each closed body on its own), optionally drops the bodies whose top lies below
``--hidden-below`` (m over the table: hidden inside what the object stands in), and scores it
against that reference exactly as twin_metrics scores a twin (F-score at 5 mm, volumetric IoU
on a 1 mm grid, centroid error): the ceiling of those metrics for a faithful reconstruction.
GROUND TRUTH throughout (a benchmark, not part of any stage).
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas
from pwtf.mesh.metrics import surface_metrics
from pwtf.segment.metrics import true_surface
from pwtf.twin.metrics import _occupancy, true_solid


def visual_bodies(world_json, name: str) -> list[trimesh.Trimesh]:
    """The closed bodies of object ``name``'s visual meshes, posed in the table frame."""
    import pybullet as p

    world_json = Path(world_json)
    world = schemas.load(world_json, schemas.World)
    o = next(o for o in world.objects if o.name == name)
    urdf = world_json.parent / o.urdf
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(o.pose.quaternion)).reshape(3, 3)
    T[:3, 3] = o.pose.position
    out = []
    for vis in ET.parse(urdf).getroot().iter("visual"):
        mf = vis.find("geometry/mesh")
        if mf is None:
            continue
        m = trimesh.load(urdf.parent / mf.get("filename"), force="mesh")
        m = trimesh.Trimesh(m.vertices, m.faces)
        m.merge_vertices(merge_tex=True, merge_norm=True)  # UV seams split a textured OBJ
        org = vis.find("origin")
        if org is not None:
            m.apply_translation([float(x) for x in org.get("xyz", "0 0 0").split()])
        out += [b.apply_transform(T) for b in m.split(only_watertight=False)]
    return out


def visible_cap(world_json, name: str, hidden_below: float | None = None, voxel: float = 0.001) -> dict:
    """F@5mm, IoU and centroid error of the visual bodies (those reaching above
    ``hidden_below``) against twin_metrics' reference for ``name``."""
    gt = true_surface(world_json, name)
    bodies = visual_bodies(world_json, name)
    if hidden_below is not None:
        bodies = [b for b in bodies if b.bounds[1][2] > hidden_below]
    lo, hi = gt.bounds[0] - 0.03, gt.bounds[1] + 0.03
    axes = [np.arange(lo[i], hi[i], voxel) + 0.37 * voxel for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    occ_gt, _, true_c = true_solid(gt, pts, voxel)
    occ = np.logical_or.reduce([_occupancy(b, pts) for b in bodies])
    f = surface_metrics(trimesh.util.concatenate(bodies), gt, (lo, hi), count=20_000)
    return {
        "object": name,
        "visual_bodies": len(bodies),
        "fscore_5mm": f["fscore"],
        "precision": f["precision"],
        "recall": f["recall"],
        "volume_iou": float((occ & occ_gt).sum() / max((occ | occ_gt).sum(), 1)),
        "centroid_error_mm": float(np.linalg.norm(pts[occ].mean(0) - true_c) * 1000),
        "visual_volume_cm3": float(occ.sum() * voxel**3 * 1e6),
        "reference_volume_cm3": float(occ_gt.sum() * voxel**3 * 1e6),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("world_json")
    ap.add_argument("object")
    ap.add_argument(
        "--hidden-below", type=float, default=None, help="drop visual bodies whose top is below this (m)"
    )
    a = ap.parse_args()
    m = visible_cap(a.world_json, a.object, a.hidden_below)
    print(" ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in m.items()))


if __name__ == "__main__":
    main()
