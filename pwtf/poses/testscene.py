"""A small synthetic tabletop for testing and benchmarking the poses stage.

Random-noise textured boxes on a noise-textured table whose texture carries the chessboard at
the table-frame origin (so the board defines the frame exactly as in :mod:`pwtf.board`),
rendered with pybullet's TinyRenderer on a jittered orbit. Returns the ground-truth cameras as
a :class:`pwtf.schemas.Cameras`. Non-repeating textures on purpose: a tiled texture can flip a
camera to the wrong side of the scene.
"""

from __future__ import annotations

import functools
from pathlib import Path

import cv2
import numpy as np

from pwtf import board as boardlib
from pwtf import schemas
from pwtf.geometry import intrinsics, look_at, pybullet_projection_matrix, pybullet_view_matrix

DEFAULT_BOARD = boardlib.BoardSpec(7, 6, 0.04)
"""The board of the test scene: 40 mm squares are found reliably at 640x480."""

TINY_RENDERER_OFFSET = (0.0, 0.0)  # pwtf.geometry.pybullet_projection_matrix now renders exactly at K
"""Where TinyRenderer's principal point lands relative to the K given to
:func:`pwtf.geometry.pybullet_projection_matrix`, pixels (u, v)."""

TABLE = (-0.30, 0.58, -0.30, 0.52)
"""Table extent in the table frame: x_min, x_max, y_min, y_max (metres)."""


def noise_texture(h: int, w: int, rng: np.random.Generator, octaves=(4, 16, 64, 256)) -> np.ndarray:
    """Coloured multi-scale value noise, uint8 (h, w, 3), no repetition; fine detail for SIFT."""
    img = np.zeros((h, w, 3), np.float32)
    for o in octaves:
        g = rng.random((max(2, o * h // w), o, 3)).astype(np.float32)
        img += cv2.resize(g, (w, h), interpolation=cv2.INTER_LINEAR)
    img -= img.min()
    img /= img.max()
    return (img * 255).astype(np.uint8)


def table_texture(spec: boardlib.BoardSpec, px_per_m: float, rng) -> np.ndarray:
    """Noise texture of the table with the printed board pasted at its place. Row 0 = y_max."""
    x0, x1, y0, y1 = TABLE
    w, h = int(round((x1 - x0) * px_per_m)), int(round((y1 - y0) * px_per_m))
    tex = noise_texture(h, w, rng)
    bx0, bx1, by0, by1 = spec.extent()
    ppsq = int(round(spec.square_m * px_per_m))
    b = boardlib.board_image(spec, px_per_square=ppsq)
    c0 = int(round((bx0 - x0) * px_per_m))
    r0 = int(round((y1 - by1) * px_per_m))
    tex[r0 : r0 + b.shape[0], c0 : c0 + b.shape[1]] = b[..., None]
    return tex


def _quad(p, x0, x1, y0, y1, tex_id):
    # OpenGL texture convention: v = 0 is the image's last row (y_min), v = 1 its first (y_max)
    verts = [[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]]
    uvs = [[0, 0], [1, 0], [1, 1], [0, 1]]
    vis = p.createVisualShape(
        p.GEOM_MESH, vertices=verts, indices=[0, 1, 2, 0, 2, 3], uvs=uvs, normals=[[0, 0, 1]] * 4
    )
    body = p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=[0, 0, 0])
    p.changeVisualShape(body, -1, textureUniqueId=tex_id, rgbaColor=[1, 1, 1, 1])
    return body


class _Bound:
    """pybullet with every call bound to one client: other tests' leftover connections must not
    receive this scene's bodies (client 0 is not necessarily ours)."""

    def __init__(self, p, cid: int):
        self._p, self._cid = p, cid

    def __getattr__(self, name):
        attr = getattr(self._p, name)
        return functools.partial(attr, physicsClientId=self._cid) if callable(attr) else attr


def build_scene(p, spec: boardlib.BoardSpec, folder: Path, seed: int = 0, px_per_m: float = 2400.0):
    rng = np.random.default_rng(seed)
    tex = table_texture(spec, px_per_m, rng)
    path = folder / "table_texture.png"
    cv2.imwrite(str(path), cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
    _quad(p, *TABLE, p.loadTexture(str(path)))
    bx0, bx1, by0, by1 = spec.extent()
    boxes = [
        ((bx1 + 0.09, 0.05, 0.05), (0.05, 0.04, 0.05)),
        ((0.05, by1 + 0.08, 0.04), (0.06, 0.035, 0.04)),
        ((bx0 - 0.08, by1 - 0.02, 0.06), (0.035, 0.05, 0.06)),
        ((bx1 - 0.02, by0 - 0.08, 0.03), (0.07, 0.03, 0.03)),
    ]
    for k, (pos, half) in enumerate(boxes):
        t = noise_texture(256, 256, rng, octaves=(4, 16, 64))
        tp = folder / f"box_texture_{k}.png"
        cv2.imwrite(str(tp), t)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half)
        body = p.createMultiBody(
            baseMass=0,
            baseVisualShapeIndex=vis,
            basePosition=pos,
            baseOrientation=p.getQuaternionFromEuler([0, 0, rng.uniform(-0.5, 0.5)]),
        )
        p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(str(tp)), rgbaColor=[1, 1, 1, 1])


def orbit(n: int, centre, radius: float, height: float, seed: int = 0, sweep_deg: float = 360.0):
    """Camera-to-world poses on a jittered circle around ``centre``, looking at it."""
    rng = np.random.default_rng(seed + 1)
    centre = np.asarray(centre, float)
    out = []
    for k in range(n):
        a = np.radians(sweep_deg) * k / (n if sweep_deg >= 360 else max(n - 1, 1)) + rng.normal(0, 0.01)
        r = radius * (1 + rng.normal(0, 0.03))
        eye = centre + [r * np.cos(a), r * np.sin(a), height * (1 + rng.normal(0, 0.05)) - centre[2]]
        out.append(look_at(eye, centre + rng.normal(0, 0.01, 3)))
    return out


def render(
    out_dir,
    n_views: int = 30,
    width: int = 640,
    height: int = 480,
    spec: boardlib.BoardSpec = DEFAULT_BOARD,
    seed: int = 0,
    video: bool = False,
    fps: float = 10.0,
    radius: float = 0.6,
    cam_height: float = 0.5,
    focal: float | None = None,
    sweep_deg: float = 360.0,
):
    """Render the orbit into ``out_dir/frames/*.png`` (and, with ``video``, ``out_dir/scan.avi``).

    Returns (path of the folder or video, ground-truth Cameras with source_index = frame index).
    """
    import pybullet as p

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cid = p.connect(p.DIRECT)
    try:
        build_scene(_Bound(p, cid), spec, out_dir, seed)
        f = focal or 0.9 * width
        K = intrinsics(f, f, (width - 1) / 2, (height - 1) / 2)
        bx0, bx1, by0, by1 = spec.extent()
        centre = [(bx0 + bx1) / 2, (by0 + by1) / 2, 0.02]
        poses = orbit(n_views, centre, radius, cam_height, seed, sweep_deg)
        # TinyRenderer puts the principal point at (W/2, H/2 - 1) for a centred projection, i.e.
        # (+0.5, -0.5) px off pybullet_projection_matrix's K (measured with the board corners):
        # ask for the compensated K so the images really have K.
        K_req = intrinsics(f, f, K[0, 2] - TINY_RENDERER_OFFSET[0], K[1, 2] - TINY_RENDERER_OFFSET[1])
        proj = pybullet_projection_matrix(K_req, width, height, 0.02, 5.0)
        frames_dir = out_dir / "frames"
        frames_dir.mkdir(exist_ok=True)
        writer = None
        if video:
            writer = cv2.VideoWriter(
                str(out_dir / "scan.avi"), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height)
            )
        gt = []
        for k, c2w in enumerate(poses):
            img = p.getCameraImage(
                width,
                height,
                viewMatrix=pybullet_view_matrix(c2w),
                projectionMatrix=proj,
                renderer=p.ER_TINY_RENDERER,
                physicsClientId=cid,
                shadow=0,
                lightDirection=[0.3, 0.2, 1.0],
                lightAmbientCoeff=0.7,
                lightDiffuseCoeff=0.35,
                lightSpecularCoeff=0.0,
            )[2]
            bgr = cv2.cvtColor(
                np.reshape(img, (height, width, 4))[..., :3].astype(np.uint8), cv2.COLOR_RGB2BGR
            )
            if writer is not None:
                writer.write(bgr)
            cv2.imwrite(str(frames_dir / f"view_{k:04d}.png"), bgr)
            gt.append(schemas.CameraFrame(f"frames/view_{k:04d}.png", c2w.tolist(), k))
        if writer is not None:
            writer.release()
    finally:
        p.disconnect(cid)
    cams = schemas.Cameras(width, height, K.tolist(), gt, source="ground_truth")
    return (out_dir / "scan.avi" if video else frames_dir), cams
