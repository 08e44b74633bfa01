"""GROUND TRUTH for metrics only: a synthetic world's true surface as one mesh in the table frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas


def world_surface(world_json) -> trimesh.Trimesh:
    """Union (concatenation) of every object's true mesh, posed; the table and board included."""
    import pybullet as p

    world_json = Path(world_json)
    world = schemas.load(world_json, schemas.World, "mesh")
    parts = []
    for o in world.objects:
        if not o.mesh:
            continue
        m = trimesh.load(world_json.parent / o.mesh, force="mesh")
        T = np.eye(4)
        T[:3, :3] = np.array(p.getMatrixFromQuaternion(o.pose.quaternion)).reshape(3, 3)
        T[:3, 3] = o.pose.position
        parts.append(m.apply_transform(T))
    return trimesh.util.concatenate(parts)
