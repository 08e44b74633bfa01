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


def visual_bodies(world_dir, obj: schemas.WorldObject) -> list[trimesh.Trimesh]:
    """One world object's true *visual* geometry (what it looks like, what a scan sees), posed in
    the table frame: the closed bodies of every link's visual meshes, each link placed by its
    joint chain at zero joint displacement (a spacebar at rest). Empty when the URDF has no
    visual mesh. The world's ``mesh`` (:func:`object_surface`) may instead be a simplification
    the physics collides with (a drum stick's or a shoe's convex hull, a cup closed at its rim)."""
    import xml.etree.ElementTree as ET

    import pybullet as p

    from pwtf.twin.load import link_rest_frames, urdf_origin

    urdf = Path(world_dir) / obj.urdf
    root = ET.parse(urdf).getroot()
    frames = link_rest_frames(urdf)  # each link's frame at zero joint displacement

    W = np.eye(4)
    W[:3, :3] = np.array(p.getMatrixFromQuaternion(obj.pose.quaternion)).reshape(3, 3)
    W[:3, 3] = obj.pose.position
    out = []
    for link in root.iter("link"):
        for vis in link.iter("visual"):
            mf = vis.find("geometry/mesh")
            if mf is None:
                continue
            m = trimesh.load(urdf.parent / mf.get("filename"), force="mesh")
            m = trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.faces))
            m.merge_vertices(merge_tex=True, merge_norm=True)  # a textured OBJ splits at UV seams
            scale = [float(v) for v in mf.get("scale", "1 1 1").split()]
            m.apply_scale(scale)
            m.apply_transform(W @ frames.get(link.get("name"), np.eye(4)) @ urdf_origin(vis.find("origin")))
            out += [b for b in m.split(only_watertight=False) if len(b.faces)]
    return out


def object_visual(world_dir, obj: schemas.WorldObject) -> trimesh.Trimesh | None:
    """:func:`visual_bodies` as one mesh (its bodies disjoint in connectivity), None if none."""
    bodies = visual_bodies(world_dir, obj)
    return trimesh.util.concatenate(bodies) if bodies else None
