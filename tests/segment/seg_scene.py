"""A synthetic cucumber_basket world, its true depth on an orbit, and the TSDF mesh fused from it.

The segmentation tests start from this mesh so that they do not depend on the splat stage.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pybullet as p
import trimesh

from pwtf import geometry, schemas
from pwtf.mesh.tsdf import MeshConfig, fuse
from pwtf.synth import world as W
from pwtf.synth.scene import SceneConfig, generate_world

WIDTH, HEIGHT = 320, 240
K = geometry.intrinsics(280.0, 280.0, (WIDTH - 1) / 2, (HEIGHT - 1) / 2)
NEAR, FAR = 0.05, 5.0
BOX = MeshConfig(
    x_min=0.15,
    x_max=1.05,
    y_min=-0.4,
    y_max=0.45,
    z_min=-0.01,
    z_max=0.25,
    progress=False,
    min_cluster_triangles=200,
)


def orbit(centre, n: int = 30, radius: float = 0.55) -> list[np.ndarray]:
    """Cameras on two rings around ``centre`` (a handheld scan's coverage)."""
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        z = 0.3 if i % 2 else 0.55
        eye = [centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a), z]
        out.append(geometry.look_at(eye, [centre[0], centre[1], 0.02]))
    return out


def render(cid: int, c2w: np.ndarray):
    _, _, rgba, zbuf, _ = p.getCameraImage(
        WIDTH,
        HEIGHT,
        geometry.pybullet_view_matrix(c2w),
        geometry.pybullet_projection_matrix(K, WIDTH, HEIGHT, NEAR, FAR),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=cid,
    )
    zbuf = np.reshape(zbuf, (HEIGHT, WIDTH))
    depth = geometry.pybullet_depth_to_metric(zbuf, NEAR, FAR).astype(np.float32)
    depth[zbuf >= 0.9999] = 0.0
    rgb = np.reshape(np.asarray(rgba, np.uint8), (HEIGHT, WIDTH, 4))[..., :3].copy()
    return depth, rgb


def make_scene(
    root: Path, task: str = "cucumber_basket", seed: int = 0, views: int = 30, distractors: int = 0
) -> dict:
    """world/ (ground truth), scene.ply (TSDF of true depth), cameras.json; returns paths + timings."""
    root = Path(root)
    t0 = time.perf_counter()
    world, _ = generate_world(SceneConfig(task=task, seed=seed, distractors=distractors), root / "world")
    objs = [o for o in world.objects if o.role not in ("table", "board")]
    centre = np.mean([o.pose.position for o in objs], axis=0)
    c2ws = orbit(centre, views)
    cid = W.new_client()
    try:
        W.build_world(world, cid, robot=False, base_dir=root / "world")
        frames = [render(cid, c) for c in c2ws]
    finally:
        p.disconnect(cid)
    t_render = time.perf_counter() - t0
    mesh = fuse([f[0] for f in frames], [f[1] for f in frames], K, c2ws, BOX)
    t_fuse = time.perf_counter() - t0 - t_render
    mesh.export(root / "scene.ply")
    cams = schemas.Cameras(
        WIDTH,
        HEIGHT,
        K.tolist(),
        [schemas.CameraFrame(f"frames/{i:03d}.png", c.tolist(), i) for i, c in enumerate(c2ws)],
        source="ground_truth",
    )
    schemas.save(root / "cameras.json", cams)
    return {
        "root": root,
        "world_json": root / "world" / "world.json",
        "mesh": root / "scene.ply",
        "cameras": root / "cameras.json",
        "instruction": world.instruction,
        "timings": {"render_s": t_render, "fuse_s": t_fuse},
    }


def true_surface(world_json: Path, name: str) -> trimesh.Trimesh:
    """The object's watertight surface in the table frame (ground truth, for metrics only)."""
    from pwtf.segment.metrics import true_surface as _true

    return _true(world_json, name)


def flat_scene(spill: bool = True, box: bool = True) -> trimesh.Trimesh:
    """A small vertex-coloured tabletop: a 0.4 m grid at z = 0 (grey), a red disc painted on it
    (a spill, flat) and a 6 cm box standing on it."""
    n = 101
    xs = np.linspace(0.0, 0.4, n)
    gx, gy = np.meshgrid(xs, xs - 0.2)
    verts = np.stack([gx.ravel(), gy.ravel(), np.zeros(n * n)], 1)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)])
    rng = np.random.default_rng(0)
    rgb = np.clip(rng.normal(150, 6, (n * n, 3)), 0, 255)
    if spill:
        rgb[np.linalg.norm(verts[:, :2] - [0.28, 0.08], axis=1) < 0.04] = [200, 30, 30]
    parts = [
        trimesh.Trimesh(
            verts, faces, vertex_colors=np.c_[rgb, np.full(n * n, 255)].astype(np.uint8), process=False
        )
    ]
    if box:
        b = trimesh.creation.box([0.06, 0.06, 0.06])
        b = b.subdivide().subdivide().subdivide()
        b.apply_translation([0.12, -0.06, 0.03])
        keep = b.triangles_center[:, 2] > 1e-4  # no bottom: the table hides it
        b.update_faces(keep)
        b.remove_unreferenced_vertices()
        b.visual.vertex_colors = np.tile([40, 60, 200, 255], (len(b.vertices), 1)).astype(np.uint8)
        parts.append(b)
    return trimesh.util.concatenate(parts)


_CACHE: dict = {}


def cached_scene(tmp_path_factory, task: str = "cucumber_basket", seed: int = 0) -> dict:
    """:func:`make_scene` once per pytest session (tests/segment and tests/twin share it)."""
    if (task, seed) not in _CACHE:
        _CACHE[(task, seed)] = make_scene(tmp_path_factory.mktemp(f"{task}_{seed}_scene"), task, seed)
    return _CACHE[(task, seed)]


def surface_gaussians(world_json: Path, names, count: int = 3000, seed: int = 0):
    """Test Gaussians on the true surfaces (objects + the table around them) with their true owner
    (1-based index into ``names``, 0 = table): a stand-in for the splat stage's output."""
    from pwtf.splat.model import from_points

    rng = np.random.default_rng(seed)
    pts, owner = [], []
    solids = []
    for k, name in enumerate(names):
        gt = true_surface(world_json, name)
        solids.append(gt)
        p_, _ = trimesh.sample.sample_surface(gt, count, seed=seed + k)
        pts.append(p_)
        owner.append(np.full(len(p_), k + 1))
    lo = np.min([s.bounds[0] for s in solids], 0) - 0.08
    hi = np.max([s.bounds[1] for s in solids], 0) + 0.08
    xy = rng.uniform(lo[:2], hi[:2], (2 * count, 2))
    table = np.c_[xy, np.zeros(len(xy))]
    under = np.zeros(len(table), bool)
    for s in solids:
        under |= _inside(s, table + [0.0, 0.0, 0.002])
    pts.append(table[~under])
    owner.append(np.zeros(int((~under).sum()), int))
    pts, owner = np.concatenate(pts), np.concatenate(owner)
    pts = pts + rng.normal(0.0, 0.001, pts.shape)
    colors = np.where(owner[:, None] > 0, [0.2, 0.6, 0.2], [0.5, 0.4, 0.3])
    return from_points(pts, colors, normals="up", object_id=np.zeros(len(pts), np.int64)), owner


def _inside(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    import open3d as o3d
    import open3d.core as o3c

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(mesh.vertices, np.float32)), o3c.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return scene.compute_occupancy(o3c.Tensor(points.astype(np.float32))).numpy() > 0.5


def cached_segmentation(tmp_path_factory, views: int = 30) -> dict:
    """The cucumber_basket scene segmented once per session (ORACLE namer: the true object
    positions stand in for a VLM's pointing) and written by the segment stage."""
    key = ("segmentation", views)
    if key not in _CACHE:
        from pwtf.segment import SegmentConfig, segment
        from pwtf.segment.naming import oracle_points
        from pwtf.segment.stage import load_mesh, write_segmentation

        scene = cached_scene(tmp_path_factory)
        cfg = SegmentConfig(
            movable=["cucumber"], targets=["basket"], points=oracle_points(scene["world_json"]), views=views
        )
        t0 = time.perf_counter()
        seg = segment(load_mesh(scene["mesh"]), scene["instruction"], None, cfg)
        seconds = time.perf_counter() - t0
        out = write_segmentation(seg, tmp_path_factory.mktemp("segment") / "segment", cfg)
        _CACHE[key] = {"seg": seg, "cfg": cfg, "seconds": seconds, "objects_json": out, "scene": scene}
    return _CACHE[key]


def bumpy_scene(seed: int = 0) -> trimesh.Trimesh:
    """One connected height-field mesh like a TSDF table fused from estimated poses: a 0.4 m
    table (4 mm grid) that bulges by +-5 mm (smooth) with 1.5 mm noise, and a small low object
    (a cucumber: 15 x 3.2 cm footprint, 2.6 cm tall) centred at (0.2, 0.0) grown out of it."""
    n = 101
    xs = np.linspace(0.0, 0.4, n)
    gx, gy = np.meshgrid(xs, xs - 0.2)
    rng = np.random.default_rng(seed)
    z = 0.005 * np.sin(2 * np.pi * gx / 0.2) * np.cos(2 * np.pi * gy / 0.25)
    z += rng.normal(0.0, 0.0015, z.shape)
    rho2 = ((gx - 0.2) / 0.075) ** 2 + (gy / 0.016) ** 2
    z += np.where(rho2 < 1, 0.026 * np.sqrt(np.clip(1 - rho2, 0, 1)), 0.0)
    verts = np.stack([gx.ravel(), gy.ravel(), z.ravel()], 1)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)])
    rgb = np.clip(rng.normal(150, 6, (n * n, 3)), 0, 255)
    rgb[rho2.ravel() < 1] = [60, 160, 60]
    return trimesh.Trimesh(
        verts, faces, vertex_colors=np.c_[rgb, np.full(n * n, 255)].astype(np.uint8), process=False
    )
