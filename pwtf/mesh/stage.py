"""The mesh stage: cameras + per-frame depth/colour -> ``scene.ply``, ``metrics.json``, ``mesh.png``.

``depth_source`` is where depth comes from, so the same stage serves ground-truth depth in tests and
the splat's rendered median depth in the pipeline. All outputs land together (the output folder is
written to a temporary sibling and renamed), so a failure leaves the previous results intact.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import trimesh

from pwtf import schemas
from pwtf.io import StageError, atomic_path, dumps
from pwtf.mesh import metrics as mesh_metrics
from pwtf.mesh.render import render_vertices, save_png
from pwtf.mesh.tsdf import MeshConfig, fuse, resolve_depth_trunc

STAGE = "mesh"
DepthSource = Callable[[int], tuple[np.ndarray, np.ndarray]] | Sequence[tuple[np.ndarray, np.ndarray]]


def _numpy(x) -> np.ndarray:
    """A torch tensor or array-like as a numpy array (no torch import needed)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def rendered_depth_source(render, gaussians, cams: schemas.Cameras, alpha_min: float = 0.5, **render_kwargs):
    """A depth source from a splat renderer (``pwtf.splat.render.render``'s signature: gaussians, K,
    c2w, width, height -> an object with ``median_depth``, ``alpha`` and ``rgb`` in [0, 1]).

    Pixels whose accumulated opacity is below ``alpha_min`` get no depth, so empty background never
    carves the volume. Duck-typed: this module does not import the splat package."""
    K = np.asarray(cams.K, dtype=np.float64)

    def frame(i: int):
        out = render(gaussians, K, np.asarray(cams.frames[i].c2w), cams.width, cams.height, **render_kwargs)
        depth = _numpy(out.median_depth).astype(np.float32)
        depth[_numpy(out.alpha) < alpha_min] = 0.0
        rgb = np.clip(_numpy(out.rgb) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        return depth, rgb

    return frame


def load_cameras(cameras) -> tuple[schemas.Cameras, Path | None]:
    """A validated :class:`~pwtf.schemas.Cameras` from a path (or one passed through)."""
    if isinstance(cameras, schemas.Cameras):
        return cameras, None
    path = Path(cameras)
    return schemas.load(path, schemas.Cameras, stage=STAGE), path


def camera_matrices(cams: schemas.Cameras, path) -> tuple[np.ndarray, list[np.ndarray]]:
    """(K, c2ws) as float arrays; refuses non-finite or non-rigid cameras, naming the frame."""
    K = np.asarray(cams.K, dtype=np.float64)
    if not np.all(np.isfinite(K)):
        raise StageError(
            STAGE,
            "camera intrinsics K contain NaN or inf",
            path,
            "re-run the poses stage; the calibration failed",
        )
    c2ws = []
    for i, frame in enumerate(cams.frames):
        c2w = np.asarray(frame.c2w, dtype=np.float64)
        if not np.all(np.isfinite(c2w)):
            raise StageError(
                STAGE,
                f"camera {i} ({frame.file}) has a NaN or inf camera-to-world matrix",
                path,
                "re-run the poses stage or drop the frames it could not register",
            )
        R = c2w[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
            raise StageError(
                STAGE,
                f"camera {i} ({frame.file}) rotation is not orthonormal",
                path,
                "cameras.json must hold rigid camera-to-world matrices (OpenCV, metres)",
            )
        c2ws.append(c2w)
    return K, c2ws


def read_frames(depth_source: DepthSource, count: int, width: int, height: int, path):
    """(depths, colors) lists of ``count`` frames from a callable or a sequence, shape-checked."""
    if depth_source is None:
        raise StageError(
            STAGE,
            "no depth source given",
            path,
            "pass depth maps (e.g. the splat's rendered median depth) for every camera",
        )
    if not callable(depth_source):
        n = len(depth_source)
        if n == 0:
            raise StageError(
                STAGE,
                "no depth maps were given",
                path,
                "render depth for every camera first (the splat stage)",
            )
        if n != count:
            raise StageError(
                STAGE,
                f"{count} cameras in cameras.json but {n} depth maps",
                path,
                "depth maps must correspond one to one with cameras.json's frames",
            )
    depths, colors = [], []
    for i in range(count):
        try:
            item = depth_source(i) if callable(depth_source) else depth_source[i]
        except (IndexError, KeyError) as exc:
            raise StageError(
                STAGE,
                f"{count} cameras in cameras.json but no depth map for frame {i}",
                path,
                "depth maps must correspond one to one with cameras.json's frames",
            ) from exc
        if item is None:
            raise StageError(
                STAGE,
                f"no depth map for frame {i}",
                path,
                "the depth source returned None; render depth for every camera",
            )
        depth, color = (np.asarray(a) for a in item)
        if depth.shape != (height, width) or color.shape[:2] != (height, width):
            raise StageError(
                STAGE,
                f"frame {i}: depth {depth.shape} / colour {color.shape} do not match the "
                f"cameras' {height}x{width}",
                path,
                "render depth at the resolution of cameras.json",
            )
        depths.append(depth.astype(np.float32))
        colors.append(color)
    valid = sum(int(np.count_nonzero(np.isfinite(d) & (d > 0))) for d in depths)
    if valid == 0:
        raise StageError(
            STAGE,
            "no depth: every depth map is empty (0, NaN or negative everywhere)",
            path,
            "check the depth renderer; depth must be metres along the optical axis",
        )
    return depths, colors


def load_gt(gt_mesh) -> trimesh.Trimesh | None:
    if gt_mesh is None or isinstance(gt_mesh, trimesh.Trimesh):
        return gt_mesh
    path = Path(gt_mesh)
    if not path.is_file():
        raise StageError(
            STAGE, "ground-truth mesh not found", path, "pass the scene's true surface mesh or None"
        )
    return trimesh.load(path, force="mesh")


def mesh_stats(mesh: trimesh.Trimesh, gt: trimesh.Trimesh | None, cfg: MeshConfig) -> dict:
    out = {"num_vertices": int(len(mesh.vertices)), "num_faces": int(len(mesh.faces))}
    if gt is not None:
        out.update(mesh_metrics.surface_metrics(mesh, gt, cfg))
    return out


def main(
    cameras_json_path, depth_source: DepthSource, out_dir, cfg: MeshConfig | None = None, gt_mesh=None
) -> dict:
    """Fuse ``depth_source`` (frame index -> (depth HxW metres, rgb HxWx3 uint8), or a sequence of such
    pairs, one per frame of ``cameras_json_path``) into ``out_dir/scene.ply`` with vertex colours,
    ``out_dir/metrics.json`` (num_vertices, num_faces; accuracy/completeness/chamfer in mm and the
    F-score when ``gt_mesh`` — a trimesh or a mesh file in the table frame — is given) and
    ``out_dir/mesh.png``. Returns the metrics."""
    cfg = cfg or MeshConfig()
    try:
        cfg.validate()
    except ValueError as exc:
        raise StageError(STAGE, f"bad mesh config: {exc}", fix="fix conf/mesh") from exc
    cams, path = load_cameras(cameras_json_path)
    if cams.frame != "table" and cfg.table_clamp_m > 0:
        cfg = dataclasses.replace(cfg, table_clamp_m=0.0)  # no table top at z = 0 to clamp to
    K, c2ws = camera_matrices(cams, path)
    depths, colors = read_frames(depth_source, len(c2ws), cams.width, cams.height, path)
    gt = load_gt(gt_mesh)
    t0 = time.perf_counter()
    depth_stats: dict = {}
    mesh = fuse(depths, colors, K, c2ws, cfg, stats=depth_stats)
    fuse_s = time.perf_counter() - t0
    if len(mesh.faces) == 0:
        raise StageError(
            STAGE,
            f"the fused mesh is empty inside the workspace box {cfg.box_min.tolist()} .. {cfg.box_max.tolist()} "
            f"(depth_trunc {resolve_depth_trunc(c2ws, cfg):.3f} m): check the table frame / depth_trunc",
            path,
            "cameras must be in the table frame (metres, z up, table top z = 0); widen the box or "
            "leave depth_trunc_m unset",
        )
    stats = mesh_stats(mesh, gt, cfg)
    stats.update(
        {
            "frames": len(c2ws),
            "fuse_time_s": fuse_s,
            "time_per_frame_s": fuse_s / len(c2ws),
            "depth_trunc_m": resolve_depth_trunc(c2ws, cfg),
            "backend": cfg.backend,
            "voxel_m": cfg.voxel_m,
            "sdf_trunc_m": cfg.sdf_trunc_m,
            "clamped_to_table_pixels": depth_stats["clamped_to_table_pixels"],
            "clamped_to_table_fraction": depth_stats["clamped_to_table_pixels"]
            / max(depth_stats["depth_pixels"], 1),
            "filled_as_table_pixels": depth_stats["filled_as_table_pixels"],
        }
    )
    with atomic_path(out_dir, STAGE) as tmp:
        tmp.mkdir()
        mesh.export(tmp / "scene.ply")
        (tmp / "metrics.json").write_text(dumps(stats))
        save_png(tmp / "mesh.png", render_vertices(mesh))
    return stats
