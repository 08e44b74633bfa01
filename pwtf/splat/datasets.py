"""Real photo sets with true cameras, for fitting surfels outside the synthetic pipeline.

``load_middlebury(folder)`` reads a Middlebury multi-view stereo set (e.g.
``../shared/datasets/temple_sparse_ring``): ``*_par.txt`` holds one line per image,
``name k11..k33 r11..r33 t1 t2 t3`` with the projection ``K [R t]`` (world to camera, OpenCV axes,
origin top-left), and ``README.txt`` the object's tight bounding box. There are no SfM points, so
``visual_hull_points`` seeds surfels where a point in the box projects onto the foreground (not the
black backdrop) in every view that sees it: a space-carved hull, from the images and cameras only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pwtf.io import StageError

STAGE = "splat"


@dataclass
class PhotoSet:
    """Images with their true cameras.

    Attributes:
        names: image file names, in the order of the parameter file.
        images: (V,H,W,3) uint8 RGB (resized if asked).
        Ks: (V,3,3) intrinsics of the (resized) images, pixel centres at integers.
        c2ws: (V,4,4) camera-to-world, OpenCV axes.
        bbox: (2,3) the object's bounding box (min, max) or None.
    """

    names: list[str]
    images: np.ndarray
    Ks: np.ndarray
    c2ws: np.ndarray
    bbox: np.ndarray | None


def _bbox_from_readme(path: Path) -> np.ndarray | None:
    if not path.is_file():
        return None
    rows = re.findall(
        r"\(\s*([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s*\)", path.read_text(errors="replace")
    )
    if len(rows) < 2:
        return None
    box = np.array(rows[:2], float)
    return np.stack([box.min(0), box.max(0)])


def load_middlebury(folder, width: int | None = None) -> PhotoSet:
    """Read a Middlebury MVS folder (``*_par.txt``, the PNGs, README.txt's bounding box).

    ``width`` resizes the images (area filter) and scales the intrinsics to match.
    """
    from pwtf.splat.stage import scaled_K

    folder = Path(folder)
    pars = sorted(folder.glob("*_par.txt"))
    if not pars:
        raise StageError(STAGE, "no *_par.txt camera file in the photo folder", folder)
    par = pars[0]
    names, Ks, c2ws, imgs = [], [], [], []
    for ln, line in enumerate(par.read_text().splitlines()[1:], start=2):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 22:
            raise StageError(STAGE, f"line {ln} has {len(parts)} fields, expected 22 (name K R t)", par)
        v = np.array(parts[1:], float)
        K, R, t = v[:9].reshape(3, 3), v[9:18].reshape(3, 3), v[18:21]
        if not np.isfinite(v).all() or abs(np.linalg.det(R) - 1) > 1e-3:
            raise StageError(STAGE, f"line {ln}: camera is not finite or R is not a rotation", par)
        c2w = np.eye(4)
        c2w[:3, :3] = R.T
        c2w[:3, 3] = -R.T @ t
        img = cv2.imread(str(folder / parts[0]), cv2.IMREAD_COLOR)
        if img is None:
            raise StageError(
                STAGE, "image named in the camera file is missing or unreadable", folder / parts[0]
            )
        if width is not None and width != img.shape[1]:
            s = width / img.shape[1]
            img = cv2.resize(img, (width, int(round(img.shape[0] * s))), interpolation=cv2.INTER_AREA)
            K = scaled_K(K, s)
        names.append(parts[0])
        Ks.append(K)
        c2ws.append(c2w)
        imgs.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    if len({im.shape for im in imgs}) != 1:
        raise StageError(STAGE, "the photos differ in size", folder)
    return PhotoSet(
        names, np.stack(imgs), np.stack(Ks), np.stack(c2ws), _bbox_from_readme(folder / "README.txt")
    )


def visual_hull_points(
    images: np.ndarray,
    Ks: np.ndarray,
    c2ws: np.ndarray,
    bbox: np.ndarray,
    n: int = 5000,
    threshold: int = 30,
    seed: int = 0,
    max_tries: int = 40,
) -> tuple[np.ndarray, np.ndarray]:
    """(points (n,3), colours (n,3) uint8): samples of the box whose projection is foreground (any
    channel above ``threshold``) in every view it falls inside; colour = median over those views.
    """
    rng = np.random.default_rng(seed)
    V, H, W, _ = images.shape
    fg = images.max(-1) > threshold
    lo, hi = np.asarray(bbox, float)
    pts, cols = [], []
    got = 0
    for _ in range(max_tries):
        p = rng.uniform(lo, hi, (max(4 * n, 20000), 3))
        keep = np.ones(len(p), bool)
        samples = np.zeros((V, len(p), 3), np.float32)
        inside = np.zeros((V, len(p)), bool)
        for v in range(V):
            w2c = np.linalg.inv(c2ws[v])
            pc = p @ w2c[:3, :3].T + w2c[:3, 3]
            uv = pc @ Ks[v].T
            z = uv[:, 2]
            x = np.round(uv[:, 0] / np.maximum(z, 1e-9)).astype(int)
            y = np.round(uv[:, 1] / np.maximum(z, 1e-9)).astype(int)
            ok = (z > 0) & (x >= 0) & (x < W) & (y >= 0) & (y < H)
            xs, ys = x.clip(0, W - 1), y.clip(0, H - 1)
            keep &= ~ok | fg[v, ys, xs]
            inside[v] = ok
            samples[v] = images[v, ys, xs]
        keep &= inside.sum(0) >= 2
        if keep.any():
            s = np.where(inside[:, keep, None], samples[:, keep], np.nan)
            pts.append(p[keep])
            cols.append(np.nanmedian(s, axis=0))
            got += int(keep.sum())
        if got >= n:
            break
    if got == 0:
        raise StageError(STAGE, "no point of the bounding box projects onto the foreground in every view")
    pts, cols = np.concatenate(pts)[:n], np.concatenate(cols)[:n]
    return pts, np.clip(cols, 0, 255).astype(np.uint8)
