"""A small pybullet tabletop (table plane, boxes, spheres), its true surface as a trimesh, and
true depth + colour rendered by TinyRenderer on an orbit of cameras."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import trimesh

from pwtf import geometry
from pwtf.mesh.tsdf import MeshConfig

W, H = 160, 120
K = geometry.intrinsics(140.0, 140.0, (W - 1) / 2, (H - 1) / 2)
NEAR, FAR = 0.05, 5.0
# pwtf.geometry's projection matrix already undoes TinyRenderer's principal-point offset
# (REFERENCE: (W/2, H/2 - 1)); test_render_follows_K pins that the images follow K exactly.
PP_SHIFT = np.array([0.0, 0.0])

BOX = MeshConfig(x_min=-0.25, x_max=0.25, y_min=-0.25, y_max=0.25, z_min=-0.01, z_max=0.2, progress=False)

# (half extents, position, yaw rad, rgba)
BOXES = [
    ((0.04, 0.03, 0.05), (0.08, 0.05, 0.05), 0.0, (0.9, 0.2, 0.2, 1)),
    ((0.05, 0.05, 0.02), (-0.1, -0.08, 0.02), math.radians(30), (0.2, 0.7, 0.2, 1)),
]
# (radius, position, rgba)
SPHERES = [
    (0.04, (-0.06, 0.12, 0.04), (0.2, 0.3, 0.9, 1)),
    (0.03, (0.13, -0.1, 0.03), (0.9, 0.8, 0.1, 1)),
]
TABLE_HALF = (0.6, 0.6, 0.01)


def render_K(K_: np.ndarray) -> np.ndarray:
    """The K to hand pybullet so that its image matches ``K_``."""
    Kr = np.array(K_, float)
    Kr[:2, 2] += PP_SHIFT
    return Kr


def build_world(cid: int):
    table = p.createVisualShape(
        p.GEOM_BOX, halfExtents=TABLE_HALF, rgbaColor=[0.75, 0.7, 0.6, 1], physicsClientId=cid
    )
    p.createMultiBody(0, -1, table, basePosition=[0, 0, -TABLE_HALF[2]], physicsClientId=cid)
    for half, pos, yaw, rgba in BOXES:
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=cid)
        p.createMultiBody(
            0,
            -1,
            vis,
            basePosition=pos,
            baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=cid,
        )
    for radius, pos, rgba in SPHERES:
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=rgba, physicsClientId=cid)
        p.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=cid)


def true_surface() -> trimesh.Trimesh:
    parts = [
        trimesh.creation.box(
            extents=2 * np.array(TABLE_HALF),
            transform=trimesh.transformations.translation_matrix([0, 0, -TABLE_HALF[2]]),
        )
    ]
    for half, pos, yaw, _ in BOXES:
        T = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
        T[:3, 3] = pos
        parts.append(trimesh.creation.box(extents=2 * np.array(half), transform=T))
    for radius, pos, _ in SPHERES:
        s = trimesh.creation.icosphere(subdivisions=4, radius=radius)
        s.apply_translation(pos)
        parts.append(s)
    return trimesh.util.concatenate(parts)


def orbit(n: int = 24, radius: float = 0.55, target=(0.0, 0.0, 0.03)):
    c2ws = []
    for i in range(n):
        a = 2 * math.pi * i / n
        z = 0.35 if i % 2 else 0.55
        c2ws.append(geometry.look_at([radius * math.cos(a), radius * math.sin(a), z], target))
    return c2ws


def render(cid: int, c2w: np.ndarray, K_: np.ndarray = K, width: int = W, height: int = H):
    """(metric depth float32 with 0 where nothing was hit, rgb uint8)."""
    _, _, rgba, zbuf, _ = p.getCameraImage(
        width,
        height,
        geometry.pybullet_view_matrix(c2w),
        geometry.pybullet_projection_matrix(render_K(K_), width, height, NEAR, FAR),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=cid,
    )
    zbuf = np.reshape(zbuf, (height, width))
    depth = geometry.pybullet_depth_to_metric(zbuf, NEAR, FAR).astype(np.float32)
    depth[zbuf >= 0.9999] = 0.0
    rgb = np.reshape(np.asarray(rgba, np.uint8), (height, width, 4))[..., :3].copy()
    return depth, rgb
