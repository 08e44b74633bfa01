"""The ground-truth twin: the reconstruction's upper bound, exported from a synthetic world.json.

What is copied and what is not:

* **copied**: every object's URDF and mesh/texture files (into ``out_dir/objects/<name>/``, so the
  twin folder is self-contained and loads after being moved), base poses, the true joints (axes,
  limits, springs), the breakable joints (a plug's hold and its break force) and named links, the
  robot spec.
* **not copied**: the per-seed physical parameters of world.json. A reconstruction cannot measure
  them either, so the twin estimates them the same way a reconstruction does
  (:func:`pwtf.twin.materials.estimated_mass`), from the geometry a perfect scan would see: mass =
  the solid of the object's visual meshes (its convex hull for a material priced by its enclosed
  volume: a cup) x its density (the user's ``materials`` / ``densities`` entry, else
  :attr:`GtTwinConfig.density`; the world's surface mesh when the URDF has no visual mesh, the
  collision AABB when there is neither), friction = :attr:`GtTwinConfig.friction`.

Four standard views (front, left, right, top) look at the workspace centre from a sphere of radius
``view_radius_factor`` x the scene radius (see :func:`standard_views`).
"""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pwtf import schemas
from pwtf.geometry import intrinsics, look_at
from pwtf.io import StageError, atomic_path
from pwtf.schemas import Pose, Twin, TwinObject, View, World, WorldObject

SCENERY_ROLES = ("table", "board")
"""Roles that are scenery, not task objects: they do not count towards the workspace centre."""


@dataclass
class GtTwinConfig:
    """How the ground-truth twin guesses physics and places its views."""

    density: float = 900.0
    """kg/m^3 for mass = visual solid volume x density (plastic / vegetable-like; keeps 0.1-1 kg objects)."""
    friction: float = 0.9
    """Lateral friction of every object (the paper's twin uses 0.9 dynamic friction)."""
    min_mass: float = 0.01
    """Floor on estimated masses, kg (thin meshes have tiny volumes)."""
    volume_voxel_m: float = 0.002
    """Grid on which overlapping visual bodies are united for their solid's volume (a drum stick's
    head on its handle: 111.28 cm^3 at 2 mm, 111.27 at 0.5 mm, 117.5 summed body by body)."""
    materials: dict[str, str] = field(default_factory=dict)
    """User-supplied object name -> material (pwtf.twin.materials.MATERIALS) replacing ``density``."""
    densities: dict[str, float] = field(default_factory=dict)
    """User-supplied object name -> bulk density, kg/m^3 (wins over ``materials``)."""
    view_size: int = 256
    """Width and height of the standard views, pixels."""
    view_fov_deg: float = 60.0
    """Horizontal field of view of the standard views."""
    view_radius_factor: float = 1.5
    """Camera distance from the workspace centre, in scene radii."""
    min_view_distance: float = 0.75
    """Lower bound on the camera distance, metres: the gripper, up to ~0.3 m above the objects, stays
    in view."""
    elevation_deg: float = 45.0
    """Elevation of the front/left/right cameras above the table plane."""


def mesh_volume(path: Path) -> float | None:
    """Volume of an OBJ in m^3 (open parts by their convex hulls); None if unreadable."""
    try:
        import trimesh

        mesh = trimesh.load(path, force="mesh")
    except Exception:  # noqa: BLE001 - any unreadable mesh just falls back
        return None
    if mesh.is_watertight and mesh.volume > 0:
        return float(mesh.volume)
    try:
        # Meshes made of several closed parts (a basket's walls): sum the parts, each closed
        # part exactly and any open one by its convex hull.
        parts = mesh.split(only_watertight=False) or [mesh]
        return float(sum(m.volume if m.is_watertight else m.convex_hull.volume for m in parts))
    except Exception:  # noqa: BLE001
        return None


def _urdf_aabb_volume(urdf: Path) -> float:
    """Volume of the AABB of a URDF's collision shapes at its rest configuration (fallback)."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf), physicsClientId=cid)
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for link in range(-1, p.getNumJoints(body, physicsClientId=cid)):
            a, b = p.getAABB(body, link, physicsClientId=cid)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
        return float(np.prod(np.maximum(hi - lo, 0.0)))
    finally:
        p.disconnect(cid)


def visual_volumes(world_dir: Path, obj: WorldObject, voxel: float) -> tuple[float, float] | None:
    """(solid, convex hull) volumes, m^3, of the object's visual meshes (what a scan sees of it,
    :func:`pwtf.mesh.ground_truth.visual_bodies`): the solid its closed bodies fill, overlaps
    counted once (:func:`pwtf.twin.metrics.true_solid`); None without visual meshes."""
    import trimesh

    from pwtf.mesh.ground_truth import visual_bodies
    from pwtf.twin.metrics import true_solid

    bodies = visual_bodies(world_dir, obj)
    if not bodies:
        return None
    mesh = trimesh.util.concatenate(bodies)
    lo, hi = mesh.bounds[0] - voxel, mesh.bounds[1] + voxel
    axes = [np.arange(lo[i], hi[i], voxel) + voxel / 2 for i in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    solid = true_solid(mesh, points, voxel)[1]
    return (solid, float(mesh.convex_hull.volume)) if solid > 0 else None


def estimate_mass(obj: WorldObject, world_dir: Path, cfg: GtTwinConfig) -> float:
    """Mass guessed from geometry alone (never from ``obj.physics``), as a reconstruction does."""
    from pwtf.twin.materials import estimated_mass

    volumes = visual_volumes(world_dir, obj, cfg.volume_voxel_m)
    if volumes is None:
        surface = mesh_volume(world_dir / obj.mesh) if obj.mesh else None
        volume = surface if surface is not None else _urdf_aabb_volume(world_dir / obj.urdf)
        volumes = (volume, volume)
    try:
        return estimated_mass(obj.name, *volumes, cfg.density, cfg.materials, cfg.densities, cfg.min_mass)
    except ValueError as exc:
        raise StageError("twin", str(exc), None, "fix twin.gt.materials / twin.gt.densities") from exc


def scene_extent(world: World) -> tuple[np.ndarray, float]:
    """Workspace centre (on the table) and radius from the task objects' positions."""
    pts = np.array(
        [o.pose.position for o in world.objects if o.role not in SCENERY_ROLES] or [[0.3, 0.0, 0.0]]
    )
    centre = pts.mean(0)
    centre[2] = 0.0
    # Objects are ~0.1-0.35 m across: pad each position by 0.15 m.
    radius = float(np.max(np.linalg.norm(pts[:, :2] - centre[:2], axis=1)) + 0.15)
    return centre, radius


def standard_views(world: World, cfg: GtTwinConfig | None = None) -> list[View]:
    """front / left / right / top cameras around the workspace centre.

    'front' faces the robot from the far side of the table (the robot's +x direction, i.e. the
    camera sits in front of the robot looking back at it); 'left' and 'right' are the robot's left
    and right; 'top' looks straight down, image 'up' towards the far side.
    """
    cfg = cfg or GtTwinConfig()
    centre, radius = scene_extent(world)
    dist = max(cfg.min_view_distance, cfg.view_radius_factor * radius)
    qx, qy, qz, qw = world.robot.base_pose.quaternion
    yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    forward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    el = math.radians(cfg.elevation_deg)
    up = np.array([0.0, 0.0, 1.0])
    dirs = {"front": forward, "left": left, "right": -left}
    f = cfg.view_size / 2 / math.tan(math.radians(cfg.view_fov_deg) / 2)
    c = (cfg.view_size - 1) / 2
    K = intrinsics(f, f, c, c).tolist()
    views = []
    for name, d in dirs.items():
        eye = centre + dist * (math.cos(el) * d + math.sin(el) * up)
        views.append(View(name, cfg.view_size, cfg.view_size, K, look_at(eye, centre).tolist()))
    # Top-down: up-vector = the robot's forward so the image is not rolled arbitrarily.
    eye = centre + dist * up
    views.append(View("top", cfg.view_size, cfg.view_size, K, look_at(eye, centre, up=forward).tolist()))
    return views


def _copy_object(world_dir: Path, obj: WorldObject, dest: Path) -> str:
    """Copy the folder holding the object's URDF (meshes, textures); return the new URDF path."""
    src = (world_dir / obj.urdf).parent
    if not (world_dir / obj.urdf).is_file():
        raise StageError(
            "twin",
            f"object '{obj.name}': URDF is missing",
            world_dir / obj.urdf,
            "re-run the scan stage to regenerate the world",
        )
    target = dest / "objects" / obj.name
    shutil.copytree(src, target, dirs_exist_ok=True)
    return str(Path("objects") / obj.name / Path(obj.urdf).name)


def export_ground_truth_twin(world_json, out_dir, scene: str, cfg: GtTwinConfig | None = None) -> Path:
    """Write ``out_dir`` (atomically, as a whole) holding twin.json and the copied assets.

    Returns the path of twin.json.
    """
    cfg = cfg or GtTwinConfig()
    world_json = Path(world_json)
    world = schemas.load(world_json, World, stage="twin")
    world_dir = world_json.parent
    out_dir = Path(out_dir)
    with atomic_path(out_dir, stage="twin") as tmp:
        tmp.mkdir(parents=True)
        objects = []
        for o in world.objects:
            urdf = _copy_object(world_dir, o, tmp)
            static = o.kind == "static"
            objects.append(
                TwinObject(
                    name=o.name,
                    role=o.role,
                    urdf=urdf,
                    pose=Pose(list(o.pose.position), list(o.pose.quaternion)),
                    movable=not static,
                    mass=0.0 if static else estimate_mass(o, world_dir, cfg),
                    lateral_friction=cfg.friction,
                    joints=[schemas.Joint(**schemas.to_dict(j)) for j in o.joints],
                    links=dict(o.links),
                    breakable_joints=[
                        schemas.from_dict(schemas.BreakableJoint, schemas.to_dict(b))
                        for b in o.breakable_joints
                    ],
                )
            )
        twin = Twin(
            scene=scene,
            source="ground_truth",
            robot=world.robot,
            objects=objects,
            regions=list(world.regions),
            views=standard_views(world, cfg),
        )
        schemas.save(tmp / "twin.json", twin, stage="twin")
    return out_dir / "twin.json"
