"""Issue #5: the white chessboard squares came out as holes in the scene mesh (objects set down there
fell through the twin's table). Cause, measured on cucumber_basket_s0 (ci): the splat's background
is white like the squares, so the fit left them semi-transparent; the rendered median depth then
landed on surfels under the table, ~24 mm too far, and those depths carved the table out of the
TSDF. This miniature rebuilds that splat (opaque black squares, semi-transparent white ones over an
opaque layer 24 mm below) and fuses it through the stage's real path (splat render -> median depth ->
TSDF -> scene.ply); a second variant leaves the white squares with no depth at all (alpha < 0.5),
which the table-enclosed hole fill must close."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from pwtf import geometry, schemas
from pwtf.mesh import stage
from pwtf.mesh.tsdf import MeshConfig
from pwtf.splat.model import from_points
from pwtf.splat.render import render

HALF, SQUARE, STEP, TABLE = 0.15, 0.05, 0.004, 0.19
W, H = 128, 96
CFG = MeshConfig(
    x_min=-0.2,
    x_max=0.2,
    y_min=-0.2,
    y_max=0.2,
    z_min=-0.01,
    z_max=0.1,
    min_cluster_triangles=20,
    progress=False,
)


def board_splat(under: bool = True):
    """A 30 cm board of 5 cm squares on a 38 cm grey table: black squares opaque, white ones at opacity 0.02 (what the fit
    leaves where the background colour explains the pixel), an opaque grey layer 24 mm below them
    (``under``; without it the white squares render with no depth at all)."""
    g = np.arange(-TABLE + STEP / 2, TABLE, STEP)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    board = np.maximum(np.abs(x), np.abs(y)) < HALF
    white = board & ((np.floor((x + HALF) / SQUARE) + np.floor((y + HALF) / SQUARE)) % 2).astype(bool)
    top = np.stack([x, y, np.zeros_like(x)], 1)
    under = np.stack([x[white], y[white], np.full(white.sum(), -0.024)], 1)[: None if under else 0]
    pts = np.concatenate([top, under])
    shade = np.where(white, 0.98, np.where(board, 0.05, 0.6))  # table around the board: grey
    rgb = np.concatenate([shade[:, None].repeat(3, 1), np.full((len(under), 3), 0.5)])
    opacity = np.concatenate([np.where(white, 0.02, 0.95), np.full(len(under), 0.95)])
    gs = from_points(pts, rgb, normals="up", scale_factor=1.5)
    return gs.replace(opacity_logits=torch.logit(torch.as_tensor(opacity, dtype=gs.means.dtype)))


def cameras(n=8):
    f = 0.9 * W
    K = geometry.intrinsics(f, f, (W - 1) / 2, (H - 1) / 2)
    frames = []
    for i in range(n):
        a = 2 * np.pi * i / n
        eye = np.array([0.42 * np.cos(a), 0.42 * np.sin(a), 0.38])
        frames.append(
            schemas.CameraFrame(file=f"{i:03d}.png", c2w=geometry.look_at(eye, np.zeros(3)).tolist())
        )
    return schemas.Cameras(width=W, height=H, K=K.tolist(), frames=frames, source="test")


def board_coverage(mesh: trimesh.Trimesh, inset=0.02) -> float:
    """Fraction of a 4 mm grid on the board (inset from its edge) where a vertical ray from above
    meets the mesh within 4 mm of the board top: where an object set down would rest on it."""
    import open3d as o3d
    import open3d.core as o3c

    g = np.arange(-HALF + inset, HALF - inset, 0.004)
    x, y = (a.ravel() for a in np.meshgrid(g, g))
    rays = np.stack([x, y, np.full_like(x, 0.05), 0 * x, 0 * x, -np.ones_like(x)], 1).astype(np.float32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    z_hit = 0.05 - scene.cast_rays(o3c.Tensor(rays))["t_hit"].numpy()
    return float((np.abs(z_hit) < 0.004).mean())


@pytest.fixture(scope="module")
def fused(tmp_path_factory):
    root = tmp_path_factory.mktemp("board_holes")
    cams = cameras()
    out = {}
    for name, under, cfg in (
        ("fixed", True, CFG),
        ("unclamped", True, dataclasses.replace(CFG, table_clamp_m=0.0)),
        ("transparent", False, CFG),
        ("transparent_unfilled", False, dataclasses.replace(CFG, fill_table_holes=False)),
    ):
        depth = stage.rendered_depth_source(render, board_splat(under), cams, backend="numba")
        m = stage.main(cams, depth, root / name, cfg)
        out[name] = (trimesh.load(root / name / "scene.ply", force="mesh"), m)
    return out


def test_white_board_squares_leave_no_holes(fused):
    mesh, m = fused["fixed"]
    cover = board_coverage(mesh)
    print(f"\nboard covered {cover:.3f}, {m['clamped_to_table_fraction']:.3f} of depth pixels clamped")
    assert cover > 0.98  # seen 1.000 (0.80 without the clamp)
    assert m["clamped_to_table_fraction"] > 0.04  # seen 0.079: the white squares moved onto the table
    v = mesh.vertices[np.all(np.abs(mesh.vertices[:, :2]) < HALF - 0.02, axis=1)]
    assert np.abs(v[:, 2]).max() < 0.006  # a flat board: nothing of the under layer was kept


def test_the_miniature_reproduces_the_holes_without_the_clamp(fused):
    """The scene does reproduce the bug: fused as it was before the fix, the white squares are holes."""
    cover = board_coverage(fused["unclamped"][0])
    print(f"\nboard covered without the clamp: {cover:.3f}")
    assert cover < 0.9  # seen 0.80


def test_depthless_white_squares_are_filled_as_table(fused):
    """Without the layer below, the white squares render with alpha < 0.5: no depth at all. The table
    encloses those regions in every image, so they are filled with the table top."""
    mesh, m = fused["transparent"]
    cover = board_coverage(mesh)
    unfilled = board_coverage(fused["transparent_unfilled"][0])
    print(
        f"\nboard covered {cover:.3f} ({m['filled_as_table_pixels']} pixels filled), {unfilled:.3f} unfilled"
    )
    assert cover > 0.98  # seen 1.000
    assert unfilled < 0.9  # seen 0.79


def test_no_table_prior_without_a_table_frame(tmp_path):
    """A board-less capture is posed in an arbitrary frame: z = 0 is no table, nothing is clamped."""
    cams = dataclasses.replace(cameras(4), frame="arbitrary")
    depth = stage.rendered_depth_source(render, board_splat(), cams, backend="numba")
    m = stage.main(cams, depth, tmp_path / "mesh", CFG)
    assert m["clamped_to_table_pixels"] == 0 and m["filled_as_table_pixels"] == 0
