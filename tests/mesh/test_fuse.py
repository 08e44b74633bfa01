"""TSDF fusion of true depth of the test tabletop, checked against its true surface."""

import dataclasses
import time

import numpy as np
import pytest
import trimesh

from pwtf.mesh import metrics, tsdf


def perturb(c2ws, shift_m=0.02, angle_deg=2.0, seed=0):
    """Every camera moved by ``shift_m`` and turned by ``angle_deg`` in random directions."""
    rng = np.random.default_rng(seed)
    out = []
    for c2w in c2ws:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        a = np.radians(angle_deg)
        X = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(a) * X + (1 - np.cos(a)) * X @ X
        d = rng.normal(size=3)
        c = c2w.copy()
        c[:3, :3] = R @ c2w[:3, :3]
        c[:3, 3] += shift_m * d / np.linalg.norm(d)
        out.append(c)
    return out


@pytest.fixture(scope="module")
def fused(scan):
    t0 = time.perf_counter()
    mesh = tsdf.fuse(scan["depths"], scan["colors"], scan["K"], scan["c2ws"], scan["cfg"])
    per_frame = (time.perf_counter() - t0) / len(scan["c2ws"])
    return mesh, metrics.surface_metrics(mesh, scan["gt"], scan["cfg"], count=50_000), per_frame


def test_true_depth_reconstructs_the_surface(fused):
    mesh, m, per_frame = fused
    print(f"\ntrue depth (voxelblockgrid): {m} {per_frame * 1000:.0f} ms/frame")
    assert len(mesh.faces) > 10_000
    assert m["chamfer_mm"] < 2.5  # seen ~1.05 mm
    assert m["accuracy_mm"] < 1.0  # seen ~0.38 mm
    assert m["completeness_mm"] < 3.0  # seen ~1.7 mm: the table under the boxes is never seen
    assert m["fscore"] > 0.9


def test_vertex_colours_follow_the_scene(fused, scan):
    mesh, _, _ = fused
    rgb = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(int)
    assert rgb.shape == (len(mesh.vertices), 3)
    v = mesh.vertices
    on_red_box_top = (
        (np.abs(v[:, 2] - 0.10) < 0.002) & (np.abs(v[:, 0] - 0.08) < 0.02) & (np.abs(v[:, 1] - 0.05) < 0.015)
    )
    assert on_red_box_top.sum() > 20
    top = rgb[on_red_box_top].mean(0)
    assert top[0] > 150 and top[1] < 100 and top[2] < 100, top
    table = (np.abs(v[:, 2]) < 0.002) & (np.abs(v[:, 0] + 0.2) < 0.03)
    assert np.abs(rgb[table].mean(0) - [191, 178, 153]).max() < 40  # the table's (0.75, 0.7, 0.6)


def test_crop_respected(fused, scan):
    mesh, _, _ = fused
    cfg = scan["cfg"]
    assert np.all(mesh.vertices >= cfg.box_min - 1e-6) and np.all(mesh.vertices <= cfg.box_max + 1e-6)


def test_uniform_backend_agrees(scan):
    cfg = dataclasses.replace(scan["cfg"], backend="uniform")
    mesh = tsdf.fuse(scan["depths"], scan["colors"], scan["K"], scan["c2ws"], cfg)
    m = metrics.surface_metrics(mesh, scan["gt"], cfg, count=50_000)
    print(f"\ntrue depth (uniform): {m}")
    assert m["chamfer_mm"] < 2.5 and m["accuracy_mm"] < 1.0


def test_no_table_bias(fused):
    """The table top (z = 0) comes out at z = 0: pins the VoxelBlockGrid half-pixel fix."""
    mesh, _, _ = fused
    v = mesh.vertices
    table = (np.abs(v[:, 2]) < 0.004) & (np.abs(v[:, 0]) > 0.17)
    assert abs(np.median(v[table, 2])) < 0.0005


def test_perturbed_cameras_are_clearly_worse(scan, fused):
    _, good, _ = fused
    bad_cams = perturb(scan["c2ws"])
    mesh = tsdf.fuse(scan["depths"], scan["colors"], scan["K"], bad_cams, scan["cfg"])
    bad = metrics.surface_metrics(mesh, scan["gt"], scan["cfg"], count=50_000)
    print(f"\nperturbed cameras (2 cm / 2 deg): {bad}")
    assert bad["chamfer_mm"] > max(3.0, 2.5 * good["chamfer_mm"])
    assert bad["fscore"] < good["fscore"] - 0.1


def test_auto_depth_trunc_covers_the_box(scan):
    cfg = scan["cfg"]
    trunc = tsdf.resolve_depth_trunc(scan["c2ws"], cfg)
    corners = tsdf.box_corners(cfg)
    for c2w in scan["c2ws"]:
        assert np.linalg.norm(corners - c2w[:3, 3], axis=1).max() < trunc
    with pytest.warns(UserWarning, match="holes"):
        assert tsdf.resolve_depth_trunc(scan["c2ws"], dataclasses.replace(cfg, depth_trunc_m=0.7)) == 0.7


def test_small_clusters_dropped_and_largest_kept():
    big = trimesh.creation.icosphere(3, 0.05)  # 1280 faces
    mid = trimesh.creation.icosphere(2, 0.02).apply_translation([0.2, 0, 0.1])  # 320 faces
    speck = trimesh.creation.box(extents=[0.004] * 3).apply_translation([-0.2, 0, 0.1])  # 12 faces
    mesh = trimesh.util.concatenate([big, mid, speck])
    cfg = tsdf.MeshConfig(min_cluster_triangles=100)
    assert len(tsdf.drop_small_clusters(mesh, cfg).faces) == 1280 + 320
    assert len(tsdf.drop_small_clusters(mesh, dataclasses.replace(cfg, keep_clusters=1)).faces) == 1280
    assert (
        len(tsdf.drop_small_clusters(mesh, dataclasses.replace(cfg, min_cluster_triangles=1)).faces) == 1612
    )


def test_bad_config_rejected():
    with pytest.raises(ValueError, match="empty workspace box"):
        tsdf.fuse(
            [np.ones((4, 4), np.float32)],
            [np.zeros((4, 4, 3), np.uint8)],
            np.eye(3),
            [np.eye(4)],
            tsdf.MeshConfig(x_min=1.0, x_max=0.0),
        )
    with pytest.raises(ValueError, match="backend"):
        tsdf.MeshConfig(backend="scalable").validate()
