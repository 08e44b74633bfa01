"""The test scene's renders follow K exactly (TinyRenderer's principal point compensated)."""

import math

import numpy as np
from mesh_scene import FAR, H, K, W, render

from pwtf import geometry


def plane_depth(K_, c2w):
    """Analytic depth of the plane z = 0 for every pixel of a W x H image under K_."""
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - K_[0, 2]) / K_[0, 0], (v - K_[1, 2]) / K_[1, 1], np.ones(u.shape)], -1)
    dz = (rays @ c2w[:3, :3].T)[..., 2]
    return -c2w[2, 3] / dz


def test_render_follows_K(bullet):
    c2w = geometry.look_at([0.5, -0.45, 0.4], [-0.2, 0.25, 0.0])  # sees table only, no objects
    a = math.radians(25)
    roll = np.eye(4)
    roll[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    c2w = c2w @ roll  # roll so that both cx and cy matter
    depth, _ = render(bullet, c2w)
    truth = plane_depth(K, c2w)
    ok = (depth > 0) & (depth < FAR * 0.99) & (truth > 0)
    assert ok.mean() > 0.5
    err = np.abs(depth[ok] - truth[ok])
    assert np.median(err) < 2e-4, np.median(err)  # < 0.2 mm; half a pixel off would be ~2-3 mm
