"""Pictures of a twin and the renders they are made of.

* :func:`compose_gaussians` — the twin's Gaussians (background + each object's, object-local)
  placed at given object poses: what the twin "looks like" in a simulated state.
* :func:`pybullet_rgb` — the twin's pybullet world from a camera (TinyRenderer, OpenCV camera).
* :func:`twin_pictures` — ``twin_vs_splat.png``: per keyframe, the twin in pybullet beside the
  twin's Gaussians rendered from the same camera (the twin stage writes it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p

from pwtf import schemas
from pwtf.geometry import pybullet_projection_matrix, pybullet_view_matrix


def pose_matrix(position, quaternion) -> np.ndarray:
    """4x4 from a position and an xyzw quaternion (pybullet order)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(list(quaternion))).reshape(3, 3)
    T[:3, 3] = position
    return T


def scaled_camera(K, width: int, height: int, out_width: int) -> tuple[np.ndarray, int, int]:
    """``K`` for an image ``out_width`` wide (same aspect; pixel centres at integers)."""
    s = out_width / width
    K2 = np.asarray(K, float).copy()
    K2[:2, :2] *= s
    K2[0, 2] = (K2[0, 2] + 0.5) * s - 0.5
    K2[1, 2] = (K2[1, 2] + 0.5) * s - 0.5
    return K2, int(out_width), int(round(height * s))


def compose_gaussians(twin_json, poses: dict[str, np.ndarray] | None = None, exclude=()):
    """All of the twin's Gaussians in the table frame, each object's placed at ``poses[name]``
    (4x4; default its pose in twin.json). None when the twin has no Gaussians."""
    from pwtf.splat.model import Gaussians
    from pwtf.splat.ply import read_ply

    twin_json = Path(twin_json)
    twin = schemas.load(twin_json, schemas.Twin, stage="twin")
    parts = []
    if twin.background_gaussians:
        parts.append(read_ply(twin_json.parent / twin.background_gaussians))
    for o in twin.objects:
        if not o.gaussians or o.name in exclude:
            continue
        T = (poses or {}).get(o.name)
        if T is None:
            T = pose_matrix(o.pose.position, o.pose.quaternion)
        g = read_ply(twin_json.parent / o.gaussians)
        if len(g.means):
            parts.append(g.transformed(T))
        if o.link_gaussians:  # jointed parts, each in its link's frame: at rest (joints at 0)
            from pwtf.twin.load import link_rest_frames

            frames = link_rest_frames(twin_json.parent / o.urdf)
            for link, rel in o.link_gaussians.items():
                g = read_ply(twin_json.parent / rel)
                if len(g.means):
                    parts.append(g.transformed(np.asarray(T) @ frames.get(link, np.eye(4))))
    parts = [g for g in parts if len(g.means)]
    return Gaussians.cat(parts) if parts else None


def pybullet_rgb(client: int, K, c2w, width: int, height: int, segmentation: bool = False):
    """RGB (H, W, 3) uint8 of a pybullet world from an OpenCV camera; with ``segmentation`` also
    the (H, W) body-id mask."""
    flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
    _, _, rgba, _, seg = p.getCameraImage(
        width,
        height,
        viewMatrix=pybullet_view_matrix(np.asarray(c2w, float)),
        projectionMatrix=pybullet_projection_matrix(np.asarray(K, float), width, height, 0.02, 5.0),
        renderer=p.ER_TINY_RENDERER,
        shadow=0,
        flags=flags,
        physicsClientId=client,
    )
    rgb = np.asarray(rgba, np.uint8).reshape(height, width, 4)[..., :3].copy()
    if segmentation:
        return rgb, np.asarray(seg).reshape(height, width)
    return rgb


def splat_rgb(gaussians, K, c2w, width: int, height: int, background=(0.0, 0.0, 0.0)) -> np.ndarray:
    from pwtf.splat.render import render

    out = render(gaussians, K, c2w, width, height, backend="numba", background=background)
    return (out.rgb.detach().cpu().numpy().clip(0, 1) * 255).round().astype(np.uint8)


def twin_pictures(folder, twin_json, gaussians, cameras, frames: int = 2, width: int = 320) -> Path | None:
    """``folder/twin_vs_splat.png``: for a few keyframes, the settled twin in pybullet (left) beside
    the twin's own Gaussians (right) from the same camera. Nothing without cameras."""
    from PIL import Image

    from pwtf.twin.load import load

    if cameras is None or not cameras.frames:
        return None
    idx = np.linspace(0, len(cameras.frames), frames, endpoint=False).astype(int)
    g = compose_gaussians(twin_json)
    tw = load(twin_json)
    rows = []
    try:
        for i in idx:
            K, w, h = scaled_camera(cameras.K, cameras.width, cameras.height, width)
            c2w = np.asarray(cameras.frames[i].c2w, float)
            left = pybullet_rgb(tw.client, K, c2w, w, h)
            right = splat_rgb(g, K, c2w, w, h) if g is not None else np.zeros_like(left)
            rows.append(np.concatenate([left, right], 1))
    finally:
        tw.close()
    out = Path(folder) / "twin_vs_splat.png"
    Image.fromarray(np.concatenate(rows, 0)).save(out)
    return out
