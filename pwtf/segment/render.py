"""Renders of the scene mesh with per-pixel face ids (open3d ``RaycastingScene``).

Every pixel records which triangle it sees, so a 2-D mask maps straight back onto mesh faces and
vertices: the link the paper's segmentation uses between its 2-D masks and the 3-D mesh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from pwtf.geometry import intrinsics, look_at

INVALID = np.iinfo(np.uint32).max


@dataclass
class View:
    K: np.ndarray
    c2w: np.ndarray
    width: int
    height: int


@dataclass
class Render:
    """One view of the mesh. ``face`` is -1 where nothing is hit."""

    view: View
    face: np.ndarray
    """(H, W) int64 face index."""
    depth: np.ndarray
    """(H, W) float32 depth along the optical axis, 0 where nothing is hit."""
    rgb: np.ndarray
    """(H, W, 3) uint8, vertex colours interpolated and shaded (white where nothing is hit)."""


class MeshRenderer:
    """Casts camera rays at a triangle mesh."""

    def __init__(self, mesh: trimesh.Trimesh):
        import open3d as o3d
        import open3d.core as o3c

        self.mesh = mesh
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(
            o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
        )
        colors = getattr(mesh.visual, "vertex_colors", None)
        self.colors = (
            np.asarray(colors)[:, :3].astype(np.float32)
            if colors is not None and len(colors) == len(mesh.vertices)
            else np.full((len(mesh.vertices), 3), 200, np.float32)
        )
        self.face_normals = np.asarray(mesh.face_normals, np.float32)

    def cast(self, origins: np.ndarray, dirs: np.ndarray) -> dict:
        import open3d.core as o3c

        rays = np.concatenate([origins, dirs], 1).astype(np.float32)
        return {k: v.numpy() for k, v in self.scene.cast_rays(o3c.Tensor(rays)).items()}

    def render(self, view: View) -> Render:
        h, w = view.height, view.width
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        cam = np.stack(
            [(u - view.K[0, 2]) / view.K[0, 0], (v - view.K[1, 2]) / view.K[1, 1], np.ones_like(u)], -1
        )
        cam = cam.reshape(-1, 3)
        dirs = cam @ view.c2w[:3, :3].T
        origins = np.broadcast_to(view.c2w[:3, 3], dirs.shape)
        hit = self.cast(origins, dirs)  # t along dirs (z = 1 in camera frame): t is the depth
        prim = hit["primitive_ids"].astype(np.int64)
        ok = prim != INVALID
        prim[~ok] = -1
        depth = np.where(ok, hit["t_hit"], 0.0).astype(np.float32)
        rgb = np.full((h * w, 3), 255.0, np.float32)
        if ok.any():
            f = np.asarray(self.mesh.faces)[prim[ok]]
            bu, bv = hit["primitive_uvs"][ok, 0:1], hit["primitive_uvs"][ok, 1:2]
            col = (1 - bu - bv) * self.colors[f[:, 0]] + bu * self.colors[f[:, 1]] + bv * self.colors[f[:, 2]]
            d = dirs[ok] / np.linalg.norm(dirs[ok], axis=1, keepdims=True)
            shade = 0.55 + 0.45 * np.abs((self.face_normals[prim[ok]] * d).sum(1))
            rgb[ok] = col * shade[:, None]
        return Render(
            view,
            prim.reshape(h, w),
            depth.reshape(h, w),
            np.clip(rgb, 0, 255).astype(np.uint8).reshape(h, w, 3),
        )


def make_view(eye, target, width: int, height: int, fov_deg: float) -> View:
    f = width / 2 / math.tan(math.radians(fov_deg) / 2)
    return View(intrinsics(f, f, (width - 1) / 2, (height - 1) / 2), look_at(eye, target), width, height)


def orbit_views(
    centre, radius: float, count: int, elevations_deg, width: int, height: int, fov_deg: float
) -> list[View]:
    """``count`` views on rings at the given elevations around ``centre``, in orbit order (each
    view's neighbour in the list sees much the same, as in a tracked video)."""
    centre = np.asarray(centre, float)
    rings = len(elevations_deg)
    views = []
    for i in range(count):
        el = math.radians(elevations_deg[i % rings])
        az = 2 * math.pi * i / count
        eye = centre + radius * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        views.append(make_view(eye, centre, width, height, fov_deg))
    return views
