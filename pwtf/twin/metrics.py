"""A written twin against a synthetic scene's ground truth (the `twin_metrics` stage; the only
reader of ground truth about the twin's objects).

Per object: F-score at 5 mm of its closed mesh (and of its segmented, open surface) against the
true object's surface, volumetric IoU against the watertight true object (objects larger than 4 cm),
centroid error (mm), volume error (%), the twin's mass against the world's (movable objects), and
the settling displacement (mm) when the twin is loaded with the Franka (the twin's own property,
reported here beside the rest). "True object" is its visual geometry by default (what it looks
like and what a scan sees; :func:`true_reference`), not the simplification some synthetic assets
collide with. A part cut out as a jointed link (a spacebar) counts with its
object; a named static part (twin.build.parts: a xylophone's bar, its own body) is measured on
its own against the true part of that name, and its object without it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas
from pwtf.io import StageError, read_json
from pwtf.segment.metrics import true_surface
from pwtf.segment.naming import slug

STAGE = "twin_metrics"
TARGETS = {"fscore_5mm": 0.8, "volume_iou": 0.7, "centroid_error_mm": 5.0, "settle_mm": 2.0}
"""The issue's targets on the default synthetic scenes (>= for scores, <= for errors)."""


def _occupancy(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    import open3d as o3d
    import open3d.core as o3c

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return scene.compute_occupancy(o3c.Tensor(points.astype(np.float32))).numpy() > 0.5


def true_solid(gt: trimesh.Trimesh, points: np.ndarray, voxel: float) -> tuple[np.ndarray, float, np.ndarray]:
    """GROUND TRUTH: (occupancy of ``points``, volume m^3, centroid) of a true object whose surface
    may be several closed bodies that overlap or touch (a power strip made of five boxes, a
    basket of five panels). Ray parity over the whole mesh miscounts where bodies overlap or share
    a face (unplug_charger_s0's strip: 10 % of its bounding grid wrong, 479 instead of 588 cm^3),
    so each body is tested on its own and the results are united. Watertight bodies that do not
    overlap (a charger's core and brick): their exact volumes and centres of mass, as for one
    watertight body; otherwise those of the united voxels (``points`` on a grid of ``voxel``).
    Open pieces (where touching bodies share vertices: a cup's wall on its floor, a sponge's pad
    on its foam) are put together: a closed body with volume (the cup's floor) counts, faces
    doubled at an interface (the sponge's) do not."""
    bodies = gt.split(only_watertight=False) if len(gt.faces) > 0 else []
    if len(bodies) <= 1:
        bodies = [gt]
    else:  # pieces of touching bodies that share vertices (a cup's floor under its wall)
        bodies, rest = [b for b in bodies if b.is_watertight], [b for b in bodies if not b.is_watertight]
        if rest:  # together: one closed body, or faces doubled where two bodies touch (no volume)
            rest = trimesh.util.concatenate(rest)
            rest.merge_vertices()
            solid = sum(float(b.volume) for b in bodies)
            if not bodies or (rest.is_watertight and abs(float(rest.volume)) > 1e-3 * solid):
                bodies.append(rest)
    occs = [_occupancy(b, points) for b in bodies]
    occ = np.logical_or.reduce(occs)
    if all(b.is_watertight for b in bodies) and sum(int(o.sum()) for o in occs) == int(occ.sum()):
        vols = np.array([float(b.volume) for b in bodies])
        coms = np.array([b.center_mass for b in bodies])
        return occ, float(vols.sum()), (vols[:, None] * coms).sum(0) / vols.sum()
    return occ, float(occ.sum()) * voxel**3, points[occ].mean(0) if occ.any() else np.asarray(gt.centroid)


REFERENCES = ("visual", "surface")
"""What a twin object is measured against: ``visual`` (default), the true object as it looks and
as a scan sees it (its URDF's visual meshes, :func:`pwtf.mesh.ground_truth.visual_bodies`);
``surface``, the world's ``mesh`` of it, which for some synthetic assets is the simplification
the physics collides with (the drum stick's and the shoes' convex hulls, the cup closed at its
rim, the charger without its cable, the pot without its plant, the keyboard without its caps)."""


def true_reference(world_json, name: str, reference: str = "visual") -> tuple[trimesh.Trimesh | None, str]:
    """GROUND TRUTH: (the true object ``name`` in the table frame, the reference used) for
    ``reference`` in :data:`REFERENCES`; ``visual`` falls back to ``surface`` for an object whose
    URDF has no visual mesh. (None, reference) when the world has no object of that name."""
    from pwtf.mesh.ground_truth import object_visual

    if reference not in REFERENCES:
        raise StageError(STAGE, f"unknown metric reference {reference!r}", fix=f"use one of {REFERENCES}")
    if reference == "visual":
        world = schemas.load(world_json, schemas.World, stage=STAGE)
        o = next((o for o in world.objects if o.name == name), None)
        if o is None:
            return None, reference
        vis = object_visual(Path(world_json).parent, o)
        if vis is not None:
            return vis, "visual"
    return true_surface(world_json, name), "surface"


def object_meshes(twin_json) -> dict[str, dict]:
    """name -> {closed: closed mesh in the table frame (None for flat objects), surface: the
    segmented surface, com, volume_m3, flat} from a written twin folder."""
    twin_json = Path(twin_json)
    twin = schemas.load(twin_json, schemas.Twin, stage=STAGE)
    stats = read_json(twin_json.parent / "metrics.json", STAGE).get("objects", {})
    out = {}
    for o in twin.objects:
        d = twin_json.parent / "objects" / slug(o.name)
        st = stats.get(o.name, {})
        if "com" not in st:
            raise StageError(
                STAGE,
                f"object '{o.name}' has no 'com' in the twin's metrics.json",
                twin_json.parent / "metrics.json",
                "re-run the twin stage",
            )
        com = np.asarray(st["com"], float)
        surface = trimesh.load(d / "surface.ply", force="mesh", process=False)
        closed = None
        if not st.get("flat"):
            closed = trimesh.load(d / "visual.obj", force="mesh", process=False)
            closed.apply_translation(com)
            parts = []
            for jt in o.joints:  # a user-declared part cut out as a link: measured with its object
                part = st.get("parts", {}).get(jt.name)
                if part and (d / f"{jt.link}_visual.obj").is_file():
                    m = trimesh.load(d / f"{jt.link}_visual.obj", force="mesh", process=False)
                    m.apply_translation(part["origin"])
                    parts.append(m)
            if parts:
                closed = trimesh.util.concatenate([closed, *parts])
        hulls = []
        if o.movable and (d / "collision.obj").is_file():
            from pwtf.twin.reconstruct import obj_hulls

            hulls = [h + com for h in obj_hulls(d / "collision.obj")]
        out[o.name] = {
            "closed": closed,
            "hulls": hulls,
            "surface": surface,
            "com": com,
            "volume_m3": st.get("volume_m3"),
            "flat": bool(st.get("flat")),
            "mass_kg": float(st.get("mass_kg", o.mass)) if o.movable else 0.0,
        }
    return out


def true_masses(world_json) -> dict[str, float]:
    """GROUND TRUTH: name -> the world's mass of each non-static object (kg)."""
    world = schemas.load(world_json, schemas.World, stage=STAGE)
    return {o.name: float(o.physics.mass) for o in world.objects if o.kind != "static" and o.physics.mass > 0}


def twin_object_metrics(
    twin_json, world_json, voxel: float = 0.002, count: int = 20_000, reference: str = "visual"
) -> dict:
    """Per twin object: F-score@5 mm, IoU, centroid and volume errors, mass ratio against the
    true object (``reference``: :data:`REFERENCES`; each object's ``reference`` says which)."""
    from pwtf.mesh.metrics import surface_metrics

    out = {}
    masses = true_masses(world_json)
    for name, ob in object_meshes(twin_json).items():
        gt, used = true_reference(world_json, name, reference)
        if gt is None:
            out[name] = {"note": "no ground-truth object of this name"}
            continue
        lo, hi = gt.bounds[0] - 0.03, gt.bounds[1] + 0.03
        seg_m = surface_metrics(ob["surface"], gt, (lo, hi), count=count)
        m = {
            "reference": used,
            "fscore_5mm_segmented_surface": seg_m["fscore"],
            "precision_segmented_surface": seg_m["precision"],
            "recall_segmented_surface": seg_m["recall"],
        }
        if ob["mass_kg"] > 0 and name in masses:  # the twin's volume x density guess vs the truth
            m.update(
                mass_kg=ob["mass_kg"], true_mass_kg=masses[name], mass_ratio=ob["mass_kg"] / masses[name]
            )
        if ob["flat"]:
            w = gt.area_faces[:, None]
            true_c = (gt.triangles_center * w).sum(0) / w.sum()
            m.update(flat=True, centroid_error_mm=float(np.linalg.norm((ob["com"] - true_c)[:2]) * 1000))
            out[name] = m
            continue
        closed = ob["closed"]
        cm = surface_metrics(closed, gt, (lo, hi), count=count)
        glo = np.minimum(gt.bounds[0], closed.bounds[0]) - voxel
        ghi = np.maximum(gt.bounds[1], closed.bounds[1]) + voxel
        axes = [np.arange(glo[i], ghi[i], voxel) + voxel / 2 for i in range(3)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        occ_gt, true_vol, true_c = true_solid(gt, pts, voxel)
        occ_pred = _occupancy(closed, pts)
        vol = float(ob["volume_m3"]) if ob["volume_m3"] else float(occ_pred.sum()) * voxel**3
        m.update(
            fscore_5mm=cm["fscore"],
            precision=cm["precision"],
            recall=cm["recall"],
            chamfer_mm=cm["chamfer_mm"],
            centroid_error_mm=float(np.linalg.norm(ob["com"] - true_c) * 1000),
            volume_m3=vol,
            true_volume_m3=true_vol,
            volume_error_pct=float(100 * (vol - true_vol) / true_vol),
            extent_m=float(np.ptp(gt.vertices, axis=0).max()),
        )
        if m["extent_m"] > 0.04:
            inter, union = int((occ_gt & occ_pred).sum()), int((occ_gt | occ_pred).sum())
            m["volume_iou"] = inter / max(union, 1)
        if ob["hulls"]:
            m.update(collision_excess(ob["hulls"], gt, voxel))
        out[name] = m
    return out


def collision_excess(hulls: list[np.ndarray], gt: trimesh.Trimesh, voxel: float, count: int = 4000) -> dict:
    """GROUND TRUTH: how far a movable object's collision hulls (vertex arrays, table frame) stand
    proud of the true object: over points sampled on the hulls' surfaces, the 95th percentile and
    the mean of their distance to the true surface where they lie outside the true solid (0
    inside), mm. What the fingers meet first: a hull 6 mm proud a side of a sponge 5.4 cm wide
    leaves the open hand (8 cm) 7 mm to spare where the true sponge leaves 13."""
    from pwtf.mesh.metrics import point_to_surface

    meshes = [trimesh.convex.convex_hull(h) for h in hulls if len(h) >= 4]
    if not meshes:
        return {}
    areas = np.array([mh.area for mh in meshes])
    counts = np.maximum(1, np.round(count * areas / areas.sum()).astype(int))
    pts = np.concatenate(
        [trimesh.sample.sample_surface(mh, int(n), seed=0)[0] for mh, n in zip(meshes, counts)]
    )
    occ, _, _ = true_solid(gt, pts, voxel)
    proud = np.where(occ, 0.0, point_to_surface(pts, gt)) * 1000
    return {
        "collision_excess_p95_mm": float(np.percentile(proud, 95)),
        "collision_excess_mean_mm": float(proud.mean()),
    }


def settle_displacements(twin_json) -> dict:
    """Load the twin with the Franka and settle it: displacement per object (mm) from its pose in
    twin.json (the pose before the drop)."""
    from pwtf.twin.load import load

    tw = load(twin_json)
    try:
        return dict(tw.settle_stats)
    finally:
        tw.close()


def against_targets(objects: dict, settle: dict, roles: dict[str, str]) -> dict:
    """Per target key: worst value over the movable objects and whether it meets the target."""
    movable = [n for n, r in roles.items() if r == "movable" and n in objects and not objects[n].get("flat")]
    out = {}
    for key, target in TARGETS.items():
        if key == "settle_mm":
            vals = [settle.get("displacement_mm", {}).get(n) for n in movable]
        else:
            vals = [objects[n].get(key) for n in movable]
        vals = [v for v in vals if v is not None]
        if not vals:
            continue
        worst = min(vals) if key in ("fscore_5mm", "volume_iou") else max(vals)
        ok = worst >= target if key in ("fscore_5mm", "volume_iou") else worst <= target
        out[key] = {"worst_movable": worst, "target": target, "met": bool(ok)}
    return out


def main(twin_json, world_json, out_dir, reference: str = "visual") -> dict:
    """metrics.json of one twin: per object, settling and the targets, against ``reference``
    (:data:`REFERENCES`; written as ``reference``, and per object where an object fell back)."""
    from pwtf.io import atomic_path, write_json

    t0 = time.perf_counter()
    twin_json = Path(twin_json)
    twin = schemas.load(twin_json, schemas.Twin, stage=STAGE)
    objects = twin_object_metrics(twin_json, world_json, reference=reference)
    settle = settle_displacements(twin_json)
    for name, m in objects.items():
        if name in settle.get("displacement_mm", {}):
            m["settle_mm"] = settle["displacement_mm"][name]
    roles = {o.name: o.role for o in twin.objects}
    metrics = {
        "scene": twin.scene,
        "source": twin.source,
        "reference": reference,
        "objects": objects,
        "settle": settle,
        "targets": against_targets(objects, settle, roles),
        "time_s": time.perf_counter() - t0,
    }
    with atomic_path(Path(out_dir), STAGE) as tmp:
        tmp.mkdir(parents=True)
        write_json(tmp / "metrics.json", metrics, STAGE)
    return metrics
