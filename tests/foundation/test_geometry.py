import numpy as np
import pybullet as p

from pwtf import geometry


def test_look_at_and_project_roundtrip():
    c2w = geometry.look_at([0.5, -0.4, 0.6], [0, 0, 0])
    K = geometry.intrinsics(500, 500, 319.5, 239.5)
    uv, z = geometry.project(np.zeros((1, 3)), K, c2w)
    np.testing.assert_allclose(uv[0], [319.5, 239.5], atol=1e-9)
    assert np.isclose(z[0], np.linalg.norm([0.5, -0.4, 0.6]))
    np.testing.assert_allclose(geometry.opengl_to_opencv(geometry.opencv_to_opengl(c2w)), c2w)


def test_umeyama_recovers_similarity():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(20, 3))
    R = geometry.look_at([1, 2, 3], [0, 0, 0])[:3, :3]
    dst = 2.5 * src @ R.T + [0.1, -0.2, 0.3]
    s, R_est, t = geometry.umeyama_sim3(src, dst)
    assert abs(s - 2.5) < 1e-9 and geometry.rotation_angle_deg(R, R_est) < 1e-6


def test_pybullet_matrices_reproduce_K():
    """A small sphere rendered by TinyRenderer lands where project() says (within a pixel)."""
    cid = p.connect(p.DIRECT)
    try:
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=0.01, rgbaColor=[1, 0, 0, 1], physicsClientId=cid)
        target = np.array([0.05, -0.03, 0.02])
        p.createMultiBody(0, -1, vis, basePosition=target.tolist(), physicsClientId=cid)
        W, H = 160, 120
        K = geometry.intrinsics(150, 150, 70.0, 65.0)  # off-centre on purpose
        c2w = geometry.look_at([0.4, 0.3, 0.3], [0, 0, 0])
        _, _, rgb, depth, _ = p.getCameraImage(
            W, H, geometry.pybullet_view_matrix(c2w), geometry.pybullet_projection_matrix(K, W, H),
            renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
        rgb = np.reshape(rgb, (H, W, 4))
        red = (rgb[..., 0] > 150) & (rgb[..., 1] < 80)
        vs, us = np.nonzero(red)
        uv, z = geometry.project(target[None], K, c2w)
        centroid = np.array([us.mean(), vs.mean()])
        assert np.linalg.norm(centroid - uv[0]) < 0.25, (centroid, uv[0])
        d = geometry.pybullet_depth_to_metric(np.reshape(depth, (H, W))[red], 0.01, 10.0)
        assert abs(d.min() - (z[0] - 0.01)) < 0.003
    finally:
        p.disconnect(cid)
