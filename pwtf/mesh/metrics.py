"""Surface distances between a reconstructed mesh and the true one, in millimetres.

Both meshes are cut to the workspace box (exact plane slices, so no triangle sticks out), then the
same number of points is sampled on each surface, area-weighted, with a fixed seed.

Distances are point-to-surface (open3d ``RaycastingScene``), so there is no sampling floor: a mesh
against itself scores 0 and a mesh shifted by 5 mm scores about 5 mm.

* accuracy_mm: mean distance from predicted samples to the true surface (pred -> gt).
* completeness_mm: mean distance from true samples to the predicted surface (gt -> pred).
* chamfer_mm: the mean of the two.
* fscore: harmonic mean of precision and recall at a distance threshold.
"""

from __future__ import annotations

import numpy as np
import trimesh

from pwtf.mesh.tsdf import MeshConfig


def crop_mesh_to_box(mesh: trimesh.Trimesh, box_min, box_max) -> trimesh.Trimesh:
    """Slice ``mesh`` with the six faces of an axis-aligned box (no caps)."""
    out = mesh
    for axis in range(3):
        for bound, sign in ((box_min[axis], 1.0), (box_max[axis], -1.0)):
            if len(out.faces) == 0:
                return out
            normal = np.zeros(3)
            normal[axis] = sign
            origin = np.zeros(3)
            origin[axis] = bound
            verts, faces, _ = trimesh.intersections.slice_faces_plane(
                out.vertices, out.faces, plane_normal=normal, plane_origin=origin
            )
            out = trimesh.Trimesh(verts, faces, process=False)
    return out


def sample_surface(mesh: trimesh.Trimesh, count: int, seed: int = 0) -> np.ndarray:
    """``count`` area-weighted surface points, (count, 3); empty if the mesh has no area."""
    if len(mesh.faces) == 0 or mesh.area <= 0:
        return np.zeros((0, 3))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points)


def _box(box):
    if box is None:
        cfg = MeshConfig()
        return cfg.box_min, cfg.box_max
    if isinstance(box, MeshConfig):
        return box.box_min, box.box_max
    lo, hi = box
    return np.asarray(lo, float), np.asarray(hi, float)


def point_to_surface(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Unsigned distance (metres) from each point to the nearest point of ``mesh``'s triangles."""
    import open3d as o3d
    import open3d.core as o3c

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return scene.compute_distance(o3c.Tensor(np.asarray(points, np.float32))).numpy().astype(np.float64)


def _distances(pred, gt, box, count: int, seed: int):
    """(pred -> gt, gt -> pred) distances in mm for ``count`` samples on each cropped surface."""
    lo, hi = _box(box)
    pred_c, gt_c = crop_mesh_to_box(pred, lo, hi), crop_mesh_to_box(gt, lo, hi)
    pred_pts, gt_pts = sample_surface(pred_c, count, seed), sample_surface(gt_c, count, seed + 1)
    if len(pred_pts) == 0 or len(gt_pts) == 0:
        raise ValueError(f"no surface inside the box: {len(pred_pts)} predicted, {len(gt_pts)} true samples")
    return point_to_surface(pred_pts, gt_c) * 1000.0, point_to_surface(gt_pts, pred_c) * 1000.0


def surface_metrics(
    pred, gt, box=None, count: int = 100_000, threshold_mm: float = 5.0, seed: int = 0
) -> dict:
    """accuracy/completeness/chamfer (mm), precision/recall/fscore at ``threshold_mm``, in one pass."""
    d_pg, d_gp = _distances(pred, gt, box, count, seed)
    acc, comp = float(d_pg.mean()), float(d_gp.mean())
    precision = float((d_pg < threshold_mm).mean())
    recall = float((d_gp < threshold_mm).mean())
    f = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return {
        "accuracy_mm": acc,
        "completeness_mm": comp,
        "chamfer_mm": 0.5 * (acc + comp),
        "precision": precision,
        "recall": recall,
        "fscore": float(f),
        "fscore_threshold_mm": float(threshold_mm),
        "accuracy_median_mm": float(np.median(d_pg)),
        "completeness_median_mm": float(np.median(d_gp)),
    }


def accuracy_mm(pred, gt, box=None, count: int = 100_000, seed: int = 0) -> float:
    """Mean distance from the predicted surface to the true one (mm)."""
    return float(_distances(pred, gt, box, count, seed)[0].mean())


def completeness_mm(pred, gt, box=None, count: int = 100_000, seed: int = 0) -> float:
    """Mean distance from the true surface to the predicted one (mm)."""
    return float(_distances(pred, gt, box, count, seed)[1].mean())


def chamfer_mm(pred, gt, box=None, count: int = 100_000, seed: int = 0) -> float:
    """Symmetric chamfer distance: mean of accuracy and completeness (mm)."""
    return surface_metrics(pred, gt, box, count, seed=seed)["chamfer_mm"]


def fscore(pred, gt, threshold_mm: float = 5.0, box=None, count: int = 100_000, seed: int = 0) -> float:
    """F-score at ``threshold_mm``: harmonic mean of precision (pred near gt) and recall (gt near pred)."""
    return surface_metrics(pred, gt, box, count, threshold_mm, seed)["fscore"]
