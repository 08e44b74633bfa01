"""Alignment of an SfM model into the metric table frame defined by the chessboard.

The board is detected in every undistorted keyframe (:func:`pwtf.board.detect`); a PnP pose per
frame with the SfM intrinsics gives that camera's centre in the table frame. A RANSAC over
Umeyama fits the similarity (s, R, t) that maps the SfM camera centres onto the board-frame
centres, robust to a wrong PnP or a wrong SfM pose. Independent checks: the board corners are
triangulated with the aligned SfM cameras and compared with the printed board (spacing ->
``scale_error_pct``, position -> ``board_corner_error_mm``).

Without a board, :func:`no_board_transform` puts the model upright (mean camera "up" -> +z) with
an arbitrary or a known-distance scale, and the caller records a loud warning.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from pwtf import board as boardlib
from pwtf.geometry import umeyama_sim3

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class AlignConfig:
    require_board: bool = True
    """Fail when the chessboard is not seen in ``min_board_frames`` frames (else: no metric frame)."""
    detector: str = "fast"
    """'fast' (classic OpenCV corners + sub-pixel, falling back to pwtf.board.detect) or
    'accurate' (pwtf.board.detect on every frame: ~20x slower)."""
    min_board_frames: int = 3
    """Frames with a board pose needed for the Sim(3) fit."""
    pnp_max_error_px: float = 2.0
    """A board pose whose corner reprojection RMS exceeds this is not used."""
    ransac_iterations: int = 500
    """RANSAC samples of 3 camera centres."""
    inlier_m: float = 0.01
    """Inlier threshold on the aligned camera centre distance, metres ..."""
    inlier_rel: float = 0.03
    """... or this fraction of the median camera-to-board distance, whichever is larger."""
    seed: int = 0
    """RANSAC seed."""
    known_distance: list[float] | None = None
    """Without a board: (source_index_a, source_index_b, metres) between two camera centres sets
    the scale; None leaves the scale arbitrary (a warning goes into metrics)."""


ALIGN_PRESETS: dict[str, AlignConfig] = {
    "board": AlignConfig(),
    "optional_board": AlignConfig(require_board=False),
}
"""Named alignment configurations."""


@dataclass
class Sim3:
    s: float = 1.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def matrix(self) -> np.ndarray:
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.s * self.R, self.t
        return m

    def points(self, X: np.ndarray) -> np.ndarray:
        return self.s * np.asarray(X) @ self.R.T + self.t

    def c2w(self, c2w: np.ndarray) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = self.R @ c2w[:3, :3]
        out[:3, 3] = self.points(c2w[:3, 3])
        return out


@dataclass
class BoardPose:
    name: str
    corners: np.ndarray
    """(N,2) detected corners, ordered like :func:`pwtf.board.object_points`."""
    c2w: np.ndarray
    """Camera-to-board (table) 4x4 from PnP."""
    rms_px: float


def detect_fast(gray: np.ndarray, spec: boardlib.BoardSpec) -> np.ndarray | None:
    """Classic OpenCV corner detection + sub-pixel refinement, ordered by :func:`pwtf.board.order_corners`.

    About 20x faster than :func:`pwtf.board.detect` (the sector-based detector with exhaustive
    search) at 640x480; returns None where it fails so the caller can fall back.
    """
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, c = cv2.findChessboardCorners(gray, spec.pattern_size, flags=flags)
    if not found:
        return None
    c = c.reshape(-1, 2).astype(np.float32)
    grid = c.reshape(spec.inner_rows, spec.inner_cols, 2)
    step = min(
        np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
        np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
    )
    win = int(np.clip(0.4 * step, 2, 11))
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)
    c = cv2.cornerSubPix(gray, c.reshape(-1, 1, 2), (win, win), (-1, -1), crit).reshape(-1, 2)
    return boardlib.order_corners(gray, c.astype(np.float64), spec)


def detect_board(gray: np.ndarray, spec: boardlib.BoardSpec, detector: str = "fast") -> np.ndarray | None:
    """Ordered board corners or None. 'fast': :func:`detect_fast`, falling back to
    :func:`pwtf.board.detect`; 'accurate': :func:`pwtf.board.detect` only."""
    if detector == "fast":
        c = detect_fast(gray, spec)
        if c is not None:
            return c
    elif detector != "accurate":
        raise ValueError(f"unknown board detector {detector!r} (use 'fast' or 'accurate')")
    return boardlib.detect(gray, spec)


def detect_boards(
    images: dict[str, Path], spec: boardlib.BoardSpec, detector: str = "fast"
) -> dict[str, np.ndarray]:
    """{name: ordered corners} for the images where the board is found."""
    found = {}
    for name, path in images.items():
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            continue
        c = detect_board(img, spec, detector)
        if c is not None:
            found[name] = c
    return found


def board_pose(corners: np.ndarray, K: np.ndarray, spec: boardlib.BoardSpec) -> tuple[np.ndarray, float]:
    """Camera-to-table 4x4 of a pinhole camera ``K`` from ordered board corners, and the RMS px."""
    obj = boardlib.object_points(spec)
    img = np.asarray(corners, np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, None, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, None)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
    Rw2c = cv2.Rodrigues(rvec)[0]
    c2w = np.eye(4)
    c2w[:3, :3] = Rw2c.T
    c2w[:3, 3] = -Rw2c.T @ tvec.ravel()
    return c2w, rms


def board_poses(
    corners: dict[str, np.ndarray], K: np.ndarray, spec: boardlib.BoardSpec, max_error_px: float = 2.0
) -> list[BoardPose]:
    out = []
    for name, c in corners.items():
        c2w, rms = board_pose(c, K, spec)
        if rms <= max_error_px and c2w[2, 3] > 0:  # camera above the table
            out.append(BoardPose(name, c, c2w, rms))
        else:
            log.warning("board pose of %s rejected (rms %.2f px, height %.3f m)", name, rms, c2w[2, 3])
    return out


def ransac_sim3(
    src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 500, seed: int = 0
) -> tuple[Sim3, np.ndarray]:
    """Similarity with dst ≈ s R src + t by RANSAC over Umeyama on 3-point samples.

    Returns the fit refined on its inliers and the boolean inlier mask.
    """
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    n = len(src)
    if n < 3:
        raise ValueError(f"need >= 3 correspondences, got {n}")
    rng = np.random.default_rng(seed)

    def fit(mask):
        s, R, t = umeyama_sim3(src[mask], dst[mask])
        return Sim3(s, R, t)

    def residual(sim):
        return np.linalg.norm(sim.points(src) - dst, axis=1)

    best_mask, best_cost = np.ones(n, bool), np.inf
    samples = [np.arange(n)] if n == 3 else []
    samples += [rng.choice(n, 3, replace=False) for _ in range(iterations if n > 3 else 0)]
    for idx in samples:
        a, b, c = src[idx]
        if np.linalg.norm(np.cross(b - a, c - a)) < 1e-12 * max(1.0, np.linalg.norm(b - a) ** 2):
            continue  # collinear sample
        m = np.zeros(n, bool)
        m[idx] = True
        sim = fit(m)
        if not np.isfinite(sim.s) or sim.s <= 0:
            continue
        r = residual(sim)
        inl = r < threshold
        cost = np.minimum(r, threshold).sum()  # MSAC
        if inl.sum() >= 3 and cost < best_cost:
            best_cost, best_mask = cost, inl
    sim = fit(best_mask)
    for _ in range(3):  # refit on the inliers until stable
        inl = residual(sim) < threshold
        if inl.sum() < 3 or np.array_equal(inl, best_mask):
            break
        best_mask = inl
        sim = fit(best_mask)
    return sim, best_mask


def triangulate(obs: list[tuple[np.ndarray, np.ndarray]], K: np.ndarray) -> np.ndarray:
    """Linear multi-view triangulation of one point from [(uv (2,), c2w 4x4), ...]."""
    rows = []
    for uv, c2w in obs:
        w2c = np.linalg.inv(c2w)
        P = K @ w2c[:3]
        rows.append(uv[0] * P[2] - P[0])
        rows.append(uv[1] * P[2] - P[1])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    X = vt[-1]
    return X[:3] / X[3]


def board_checks(
    poses: list[BoardPose], c2w_aligned: dict[str, np.ndarray], K: np.ndarray, spec: boardlib.BoardSpec
) -> dict:
    """Triangulate the board corners with the aligned SfM cameras; compare with the printed board."""
    views = [p for p in poses if p.name in c2w_aligned]
    if len(views) < 2:
        return {}
    obj = boardlib.object_points(spec)
    X = np.array(
        [triangulate([(p.corners[k], c2w_aligned[p.name]) for p in views], K) for k in range(len(obj))]
    )
    grid = X.reshape(spec.inner_rows, spec.inner_cols, 3)
    d = np.concatenate(
        [
            np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel(),
            np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel(),
        ]
    )
    err = np.linalg.norm(X - obj, axis=1)
    return {
        "scale_error_pct": float(100.0 * (np.median(d) / spec.square_m - 1.0)),
        "board_corner_error_mm": float(1000 * np.sqrt(np.mean(err**2))),
        "board_flatness_mm": float(1000 * np.sqrt(np.mean(X[:, 2] ** 2))),
        "board_triangulation_views": len(views),
    }


def align_to_board(
    sfm_c2w: dict[str, np.ndarray], poses: list[BoardPose], cfg: AlignConfig
) -> tuple[Sim3, dict]:
    """RANSAC Sim(3) from SfM camera centres to board-frame (PnP) centres of the same frames."""
    common = [p for p in poses if p.name in sfm_c2w]
    src = np.array([sfm_c2w[p.name][:3, 3] for p in common])
    dst = np.array([p.c2w[:3, 3] for p in common])
    dist = float(np.median(np.linalg.norm(dst, axis=1)))
    thr = max(cfg.inlier_m, cfg.inlier_rel * dist)
    sim, inl = ransac_sim3(src, dst, thr, cfg.ransac_iterations, cfg.seed)
    res = np.linalg.norm(sim.points(src) - dst, axis=1)
    # rotation agreement between SfM (aligned) and PnP, inliers only
    from pwtf.geometry import rotation_angle_deg

    rot = [
        rotation_angle_deg(sim.R @ sfm_c2w[p.name][:3, :3], p.c2w[:3, :3]) for p, ok in zip(common, inl) if ok
    ]
    metrics = {
        "alignment_residual_mm": float(1000 * np.sqrt(np.mean(res[inl] ** 2))),
        "alignment_residual_mm_max": float(1000 * res[inl].max()),
        "alignment_rotation_deg_median": float(np.median(rot)),
        "alignment_inliers": int(inl.sum()),
        "alignment_threshold_mm": 1000 * thr,
        "board_frames": len(common),
        "board_outliers": [p.name for p, ok in zip(common, inl) if not ok],
        "sim3_scale": sim.s,
    }
    return sim, metrics


def no_board_transform(
    sfm_c2w: dict[str, np.ndarray], points: np.ndarray, source_index: dict[str, int], known_distance=None
) -> tuple[Sim3, dict]:
    """Upright model (mean camera up -> +z), origin at the median sparse point; scale from
    ``known_distance`` = (source_index_a, source_index_b, metres) or arbitrary."""
    ups = np.array([-c[:3, 1] for c in sfm_c2w.values()])  # OpenCV y points down in the image
    up = ups.mean(0)
    up /= np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(up, z), float(up @ z)
    if np.linalg.norm(v) < 1e-9:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R = np.eye(3) + vx + vx @ vx / (1 + c)
    s, warning = (
        1.0,
        "no chessboard: the scale is ARBITRARY (not metres) and the frame is not the table frame",
    )
    if known_distance is not None:
        a, b, metres = int(known_distance[0]), int(known_distance[1]), float(known_distance[2])
        by_src = {source_index[n]: m for n, m in sfm_c2w.items()}
        if a in by_src and b in by_src:
            d = np.linalg.norm(by_src[a][:3, 3] - by_src[b][:3, 3])
            s = float(metres / d)
            warning = (
                "no chessboard: metric scale from a known camera distance, but the origin and "
                "axes are only approximate (upright from the mean camera up vector)"
            )
        else:
            warning += f"; known_distance frames {a}, {b} are not both registered"
    origin = np.median(points, axis=0) if len(points) else np.zeros(3)
    t = -s * R @ origin
    return Sim3(s, R, t), {"warning": warning, "alignment_residual_mm": None, "scale_error_pct": None}


def calibrate(images: list[np.ndarray], spec: boardlib.BoardSpec, flags: int = 0, detector: str = "fast"):
    """OpenCV calibration from board views (grey or BGR): (K, dist, rms_px, views_used)."""
    obj, img, size = [], [], None
    for im in images:
        im = im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)
        c = detect_board(im, spec, detector)
        size = im.shape[1::-1]
        if c is not None:
            obj.append(boardlib.object_points(spec).astype(np.float32))
            img.append(c.astype(np.float32).reshape(-1, 1, 2))
    if len(obj) < 3:
        raise ValueError(f"chessboard seen in {len(obj)} image(s), need 3 for calibration")
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    return K, dist.ravel(), float(rms), len(obj)
