"""Surfels fitted to real photos with their true cameras: Middlebury's temple (sparse ring, 16 views).

Held-out views are four spread around the ring, each 23-31 degrees from its nearest training view
(the ring's spacing; views 0001 and 0011 are the same viewpoint, so neither is held out). Skipped
when ../shared/datasets/temple_sparse_ring is absent.
"""

from __future__ import annotations

import numpy as np
import pytest

from pwtf.splat.datasets import load_middlebury, visual_hull_points
from pwtf.splat.model import from_points
from pwtf.splat.train import SplatTrainConfig, evaluate, fit_scene

HELD = ("templeSR0004.png", "templeSR0007.png", "templeSR0009.png", "templeSR0012.png")
# held-out dB at 128x96, 150 steps, 3000 hull points: measured 22.8 (SSIM 0.74) on a loaded 2-core
# machine in ~2-3 min; the hull initialisation alone scores 19.0 (SSIM 0.55)
FAST_FLOOR = 21.0
# 192x144, 400 steps, 6000 hull points, density control to 10k: measured 25.0 dB (SSIM 0.80), 9.4 min
# on a loaded 2-core machine
SLOW_FLOOR = 23.5


def _fit(datasets_dir, width, iterations, n_points, **kw):
    d = datasets_dir / "temple_sparse_ring"
    if not d.is_dir():
        pytest.skip(f"dataset temple_sparse_ring not found at {d}")
    ps = load_middlebury(d, width=width)
    held = [ps.names.index(n) for n in HELD]
    train = [i for i in range(len(ps.names)) if i not in held]
    pts, cols = visual_hull_points(ps.images[train], ps.Ks[train], ps.c2ws[train], ps.bbox, n=n_points)
    cfg = SplatTrainConfig(
        iterations=iterations,
        background=(0.0, 0.0, 0.0),
        learn_background=True,
        bg_sh_degree=2,
        init_normals="pca",
        progress=False,
        **kw,
    )
    g, app = fit_scene(ps.images[train], ps.Ks[train], ps.c2ws[train], pts, cols, cfg)
    ev = evaluate(g, ps.images[held], ps.Ks[held], ps.c2ws[held], backend="numba", appearance=app)
    return ps, g, app, ev, (pts, cols, held)


def test_loader_reads_true_cameras(datasets_dir):
    d = datasets_dir / "temple_sparse_ring"
    if not d.is_dir():
        pytest.skip(f"dataset temple_sparse_ring not found at {d}")
    ps = load_middlebury(d, width=160)
    assert len(ps.names) == 16 and ps.images.shape == (16, 120, 160, 3)
    assert ps.bbox is not None and np.all(ps.bbox[1] > ps.bbox[0])
    # the object's box centre projects inside every image, in front of the camera
    c = ps.bbox.mean(0)
    for K, c2w in zip(ps.Ks, ps.c2ws):
        pc = np.linalg.inv(c2w)[:3] @ np.r_[c, 1.0]
        uv = K @ pc
        assert pc[2] > 0 and 0 <= uv[0] / uv[2] < 160 and 0 <= uv[1] / uv[2] < 120
    pts, cols = visual_hull_points(ps.images, ps.Ks, ps.c2ws, ps.bbox, n=500)
    assert len(pts) == 500 and np.all((pts >= ps.bbox[0]) & (pts <= ps.bbox[1]))
    assert cols.mean() > 60  # the plaster, not the black backdrop


def test_temple_fit_clears_held_out_floor(datasets_dir):
    ps, g, app, ev, (pts, cols, held) = _fit(
        datasets_dir, 128, 150, 3000, max_gaussians=3000, densify_until_iter=0, reg_from_iter=75
    )
    print(f"temple 128 px / 150 steps: held-out PSNR {ev['psnr']:.2f} dB, SSIM {ev['ssim']:.3f}")
    assert ev["psnr"] > FAST_FLOOR and ev["ssim"] > 0.65
    # the floor needs the fit: the initial surfels alone miss it
    init = from_points(pts, cols, normals="pca", opacity=0.1)
    ev0 = evaluate(init, ps.images[held], ps.Ks[held], ps.c2ws[held], backend="numba", background=(0, 0, 0))
    assert ev0["psnr"] < FAST_FLOOR - 1.5


@pytest.mark.slow
def test_temple_longer_fit(datasets_dir):
    ps, g, app, ev, _ = _fit(
        datasets_dir, 192, 400, 6000, max_gaussians=10000, densify_until_iter=300, reg_from_iter=200
    )
    print(f"temple 192 px / 400 steps: held-out PSNR {ev['psnr']:.2f} dB, SSIM {ev['ssim']:.3f}")
    assert ev["psnr"] > SLOW_FLOOR
