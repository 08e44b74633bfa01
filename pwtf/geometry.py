"""Camera and frame conventions, pinned in one place.

* World frame = the **table frame**: metres, z up, origin at the chessboard's origin corner
  (see :mod:`pwtf.board`), table top at z = 0.
* Cameras are **camera-to-world 4x4 in OpenCV convention** (x right, y down, z forward).
  Conversions to OpenGL/nerfstudio and to pybullet's view matrices happen only here.
* Intrinsics are a 3x3 pinhole ``K`` for undistorted images; pixel centres are at integer
  coordinates (OpenCV convention), so the centre of a W x H image is ((W-1)/2, (H-1)/2).
"""

from __future__ import annotations

import numpy as np

# OpenCV camera axes -> OpenGL camera axes (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """A 3x3 pinhole matrix."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world (OpenCV) for a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, float)
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, float))
    if np.linalg.norm(right) < 1e-9:  # looking straight along `up`: pick any right vector
        right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, down, forward, eye
    return c2w


def project(points_world: np.ndarray, K: np.ndarray, c2w: np.ndarray):
    """Project (N,3) world points. Returns (N,2) pixels and (N,) depth along the optical axis."""
    w2c = np.linalg.inv(c2w)
    pc = points_world @ w2c[:3, :3].T + w2c[:3, 3]
    z = pc[:, 2]
    uv = (pc[:, :2] / z[:, None]) @ K[:2, :2].T + K[:2, 2]
    return uv, z


def opencv_to_opengl(c2w: np.ndarray) -> np.ndarray:
    """Camera-to-world OpenCV -> OpenGL (nerfstudio ``transform_matrix``). Self-inverse."""
    return np.asarray(c2w) @ _CV_TO_GL


opengl_to_opencv = opencv_to_opengl


def pybullet_view_matrix(c2w: np.ndarray) -> list[float]:
    """pybullet expects the OpenGL world-to-camera matrix, column-major, flattened."""
    w2c_gl = np.linalg.inv(opencv_to_opengl(c2w))
    return w2c_gl.T.reshape(-1).tolist()


def pybullet_projection_matrix(
    K: np.ndarray, width: int, height: int, near: float = 0.01, far: float = 10.0
) -> list[float]:
    """OpenGL projection matrix (column-major) that reproduces ``K`` on a W x H image.

    TinyRenderer maps NDC x to pixel (x+1)W/2 and NDC y to pixel (1-y)H/2 - 1 (its principal
    point is effectively (W/2, H/2 - 1)); the offsets below undo that, so a point renders at
    exactly the pixel ``project`` gives (pinned to 0.25 px in tests/foundation/test_geometry.py).
    """
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    proj = np.zeros((4, 4))
    proj[0, 0] = 2 * fx / width
    proj[1, 1] = 2 * fy / height
    proj[0, 2] = 1 - 2 * cx / width
    proj[1, 2] = 2 * (cy + 1) / height - 1
    proj[2, 2] = -(far + near) / (far - near)
    proj[2, 3] = -2 * far * near / (far - near)
    proj[3, 2] = -1.0
    return proj.T.reshape(-1).tolist()


def pybullet_depth_to_metric(zbuffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """pybullet's non-linear z-buffer in [0,1] -> metric depth along the optical axis."""
    return far * near / (far - (far - near) * zbuffer)


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Geodesic angle between two rotation matrices, degrees."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def umeyama_sim3(src: np.ndarray, dst: np.ndarray):
    """Least-squares similarity (s, R, t) with dst ≈ s * R @ src + t. (N,3) each, N >= 3."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    var_s = (xs**2).sum() / len(src)
    s = float(np.trace(np.diag(S) @ D) / var_s)
    t = mu_d - s * R @ mu_s
    return s, R, t
