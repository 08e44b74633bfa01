"""A headless preview of a vertex-coloured mesh: shaded vertex splats with a z-buffer, in numpy.

open3d's offscreen renderer needs a display and pybullet ignores OBJ vertex colours, so the
preview projects vertices (dense after TSDF fusion) and keeps the nearest per pixel.
"""

from __future__ import annotations

import numpy as np
import trimesh

from pwtf import geometry


def preview_camera(mesh: trimesh.Trimesh, width: int, height: int):
    """(K, c2w): a camera up and in front of the mesh's bounds (-y side), looking at its centre."""
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    eye = centre + radius * np.array([0.0, -1.6, 1.4])
    f = 0.9 * width
    K = geometry.intrinsics(f, f, (width - 1) / 2, (height - 1) / 2)
    return K, geometry.look_at(eye, centre)


def render_vertices(
    mesh: trimesh.Trimesh, width: int = 640, height: int = 480, splat: int | None = None
) -> np.ndarray:
    """(H, W, 3) uint8 image of the mesh from :func:`preview_camera`; white background.

    ``splat``: square size in pixels drawn per vertex; None sizes it from the projected edge length."""
    img = np.full((height, width, 3), 255, np.uint8)
    if len(mesh.vertices) == 0:
        return img
    K, c2w = preview_camera(mesh, width, height)
    uv, z = geometry.project(np.asarray(mesh.vertices), K, c2w)
    if splat is None:
        edge = float(np.median(mesh.edges_unique_length)) if len(mesh.faces) else 0.0
        splat = int(np.clip(np.ceil(1.5 * edge * K[0, 0] / max(float(np.median(z)), 1e-6)), 1, 8))
    colors = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(np.float64)
    view = c2w[:3, 3] - np.asarray(mesh.vertices)
    view /= np.linalg.norm(view, axis=1, keepdims=True) + 1e-12
    shade = 0.35 + 0.65 * np.abs((np.asarray(mesh.vertex_normals) * view).sum(1))
    colors = np.clip(colors * shade[:, None], 0, 255).astype(np.uint8)
    zbuf = np.full((height, width), np.inf)
    order = np.argsort(-z)  # far to near: nearer points overwrite
    u0 = np.round(uv[order, 0]).astype(int)
    v0 = np.round(uv[order, 1]).astype(int)
    zs, cs = z[order], colors[order]
    for du in range(-(splat // 2), splat - splat // 2):
        for dv in range(-(splat // 2), splat - splat // 2):
            u, v = u0 + du, v0 + dv
            ok = (zs > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
            uu, vv, zz, cc = u[ok], v[ok], zs[ok], cs[ok]
            # numpy fancy assignment keeps the last write per pixel: the nearest point
            nearer = zz <= zbuf[vv, uu]
            img[vv[nearer], uu[nearer]] = cc[nearer]
            zbuf[vv[nearer], uu[nearer]] = np.minimum(zbuf[vv[nearer], uu[nearer]], zz[nearer])
    return img


def save_png(path, image: np.ndarray):
    from PIL import Image

    Image.fromarray(image).save(path, format="PNG")
