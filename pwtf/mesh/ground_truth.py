"""GROUND TRUTH for metrics only: a synthetic world's true surfaces in the table frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas


def object_surface(world_dir, obj: schemas.WorldObject) -> trimesh.Trimesh | None:
    """One world object's true mesh, posed in the table frame (None if it has no mesh)."""
    import pybullet as p

    if not obj.mesh:
        return None
    mesh = trimesh.load(Path(world_dir) / obj.mesh, force="mesh")
    T = np.eye(4)
    T[:3, :3] = np.array(p.getMatrixFromQuaternion(obj.pose.quaternion)).reshape(3, 3)
    T[:3, 3] = obj.pose.position
    return mesh.apply_transform(T)


def world_surface(world_json) -> trimesh.Trimesh:
    """Union (concatenation) of every object's true mesh, posed; the table and board included."""
    world_json = Path(world_json)
    world = schemas.load(world_json, schemas.World, "mesh")
    parts = [object_surface(world_json.parent, o) for o in world.objects]
    return trimesh.util.concatenate([m for m in parts if m is not None])
