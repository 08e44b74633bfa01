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
