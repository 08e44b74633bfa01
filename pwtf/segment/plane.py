"""The table plane by RANSAC over mesh vertices, and heights above it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pwtf.io import StageError


@dataclass
class Plane:
    """Points x with ``normal . x + offset = 0``; ``normal`` points up (+z side)."""

    normal: np.ndarray
    offset: float
    inliers: int = 0

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of (N,3) points above the plane."""
        return np.asarray(points) @ self.normal + self.offset

    def project(self, points: np.ndarray) -> np.ndarray:
        """(N,3) points dropped onto the plane along its normal."""
        pts = np.asarray(points, float)
        return pts - self.height(pts)[:, None] * self.normal

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        """Two unit vectors spanning the plane (the first close to x)."""
        e1 = np.array([1.0, 0.0, 0.0]) - self.normal[0] * self.normal
        e1 /= np.linalg.norm(e1)
        return e1, np.cross(self.normal, e1)

    def to_dict(self) -> dict:
        return {"normal": self.normal.tolist(), "offset": float(self.offset), "inliers": int(self.inliers)}


def fit_plane(
    points: np.ndarray,
    iterations: int = 300,
    threshold: float = 0.003,
    max_tilt_deg: float = 20.0,
    seed: int = 0,
    path=None,
) -> Plane:
    """The dominant near-horizontal plane: RANSAC, then a least-squares refit on its inliers.

    Among near-horizontal planes with many inliers the lowest-lying wins ties (a table under
    boxes has more support than their tops anyway)."""
    pts = np.asarray(points, float)
    if len(pts) < 3:
        raise StageError(
            "segment",
            f"the scene mesh has {len(pts)} vertices: no table plane to find",
            path,
            "re-run the mesh stage; check its workspace box and depth truncation",
        )
    rng = np.random.default_rng(seed)
    sample = pts if len(pts) <= 50_000 else pts[rng.choice(len(pts), 50_000, replace=False)]
    cos_tilt = math.cos(math.radians(max_tilt_deg))
    best, best_count = None, 0
    for _ in range(iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue
        n /= norm
        if n[2] < 0:
            n = -n
        if n[2] < cos_tilt:
            continue
        d = -n @ a
        count = int((np.abs(sample @ n + d) < threshold).sum())
        if count > best_count:
            best, best_count = (n, d), count
    if best is None or best_count < 0.05 * len(sample):
        raise StageError(
            "segment",
            "no near-horizontal table plane found in the scene mesh",
            path,
            "the mesh must contain the table top; check the mesh stage's workspace box",
        )
    n, d = best
    inl = pts[np.abs(pts @ n + d) < threshold]
    centre = inl.mean(0)
    _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
    n = vt[2] if vt[2][2] > 0 else -vt[2]
    return Plane(n, float(-n @ centre), len(inl))
