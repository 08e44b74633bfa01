"""A height-field table with raised blocks, as one connected grid mesh (the way TSDF fusion makes
one), shared by the segmentation and twin tests. Importable from any test: pytest puts tests/ on
sys.path for tests/conftest.py."""

import numpy as np
import trimesh


def heightfield_mesh(blocks, step=0.0025, size=(0.3, 0.2), x_start=0.0, grey=False) -> trimesh.Trimesh:
    """Table at z = 0 over x in [x_start, x_start + size[0]], y in +-size[1]/2; each block
    (x0, x1, y0, y1, height) raised out of it, so touching blocks share edges. ``grey``: vertex
    colours of a grey table with a little noise (seeded)."""
    xs = np.arange(x_start, x_start + size[0] + 1e-9, step)
    ys = np.arange(-size[1] / 2, size[1] / 2 + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    z = np.zeros_like(gx)
    for x0, x1, y0, y1, h in blocks:
        z[(gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)] = h
    ny, nx = gx.shape
    verts = np.stack([gx.ravel(), gy.ravel(), z.ravel()], 1)
    i, j = np.meshgrid(np.arange(ny - 1), np.arange(nx - 1), indexing="ij")
    a = (i * nx + j).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + nx + 1], 1), np.stack([a, a + nx + 1, a + nx], 1)])
    if not grey:
        return trimesh.Trimesh(verts, faces, process=False)
    rgb = np.clip(np.random.default_rng(0).normal(150, 5, (len(verts), 3)), 0, 255)
    colours = np.c_[rgb, np.full(len(verts), 255)].astype(np.uint8)
    return trimesh.Trimesh(verts, faces, vertex_colors=colours, process=False)


def topdown_scan(
    obj: trimesh.Trimesh, margin: float, object_rgb, spacing=0.002, noise=0.0005
) -> trimesh.Trimesh:
    """What a top-down TSDF scan of the table with ``obj`` (the true surfaces, table frame) on it
    sees: one connected height field over its bounds plus ``margin`` (nothing under an overhang),
    a little noise (seeded), a grey table and ``object_rgb`` wherever it rises above 2 mm."""
    import open3d as o3d
    import open3d.core as o3c

    lo, hi = obj.bounds[0][:2] - margin, obj.bounds[1][:2] + margin
    xs, ys = np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(obj.vertices, np.float32)), o3c.Tensor(np.asarray(obj.faces, np.uint32))
    )
    rays = np.stack(
        [gx.ravel(), gy.ravel(), np.full(gx.size, 1.0), *np.zeros((2, gx.size)), -np.ones(gx.size)], 1
    )
    t = scene.cast_rays(o3c.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    z = np.where(np.isfinite(t), 1.0 - t, 0.0)
    rng = np.random.default_rng(0)
    verts = np.stack([gx.ravel(), gy.ravel(), z + rng.normal(0, noise, z.shape)], 1)
    nx, ny = gx.shape
    a = (np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + ny, a + ny + 1], 1), np.stack([a, a + ny + 1, a + 1], 1)])
    rgb = np.where((z > 0.002)[:, None], list(object_rgb), [170, 170, 160]) + rng.normal(0, 4, (len(z), 3))
    colours = np.c_[np.clip(rgb, 0, 255), np.full(len(z), 255)].astype(np.uint8)
    return trimesh.Trimesh(verts, faces, vertex_colors=colours, process=False)
