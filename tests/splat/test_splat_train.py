"""Fitting surfels: a small pybullet scene is learnt (held-out PSNR floor), checkpoints resume exactly."""

import dataclasses

import numpy as np
import pytest
import torch

from pwtf import geometry
from pwtf.io import StageError
from pwtf.splat.model import from_points
from pwtf.splat.render import render
from pwtf.splat.train import SplatTrainConfig, depth_normals, evaluate, fit, ssim

WHITE = (1.0, 1.0, 1.0)  # TinyRenderer's empty background


def textured_scene(W=64, H=48, n_views=12, f=55.0, radius=0.5, height=0.35):
    """RGB (V,H,W,3), depth (V,H,W; 0 = sky), K, c2ws of a textured pybullet tabletop.

    pwtf.geometry's projection matrix makes TinyRenderer's pixels match ``K`` (checked in the
    renderer tests against a box's depth to < 1 mm).
    """
    pb = pytest.importorskip("pybullet")
    import pybullet_data

    K = geometry.intrinsics(f, f, (W - 1) / 2, (H - 1) / 2)
    near, far = 0.05, 5.0
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        tex = pb.loadTexture("checker_grid.jpg", physicsClientId=cid)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.3, 0.3, 0.005], physicsClientId=cid)
        ground = pb.createMultiBody(0, -1, vis, [0, 0, -0.005], physicsClientId=cid)
        pb.changeVisualShape(ground, -1, textureUniqueId=tex, physicsClientId=cid)
        pb.loadURDF("cube.urdf", [0.02, 0.03, 0.05], globalScaling=0.1, physicsClientId=cid)
        box = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=[0.03, 0.05, 0.04], rgbaColor=[0.1, 0.7, 0.2, 1], physicsClientId=cid
        )
        pb.createMultiBody(
            0, -1, box, [-0.12, -0.08, 0.04], pb.getQuaternionFromEuler([0, 0, 0.4]), physicsClientId=cid
        )
        ball = pb.createVisualShape(
            pb.GEOM_SPHERE, radius=0.04, rgbaColor=[0.8, 0.2, 0.1, 1], physicsClientId=cid
        )
        pb.createMultiBody(0, -1, ball, [0.12, -0.1, 0.04], physicsClientId=cid)
        imgs, depths, c2ws = [], [], []
        for k in range(n_views):
            a = 2 * np.pi * k / n_views
            c2w = geometry.look_at(
                [radius * np.cos(a), radius * np.sin(a), height * (1 + 0.25 * np.sin(3 * a))], [0, 0, 0.03]
            )
            _, _, rgb, zb, _ = pb.getCameraImage(
                W,
                H,
                geometry.pybullet_view_matrix(c2w),
                geometry.pybullet_projection_matrix(K, W, H, near, far),
                renderer=pb.ER_TINY_RENDERER,
                physicsClientId=cid,
            )
            imgs.append(np.reshape(rgb, (H, W, 4))[..., :3].astype(np.float32) / 255)
            d = geometry.pybullet_depth_to_metric(np.reshape(zb, (H, W)), near, far)
            depths.append(np.where(d < far * 0.99, d, 0.0))
            c2ws.append(c2w)
    finally:
        pb.disconnect(cid)
    return np.stack(imgs), np.stack(depths), K, np.stack(c2ws)


def backproject(imgs, depths, K, c2ws, step=3, n_max=1500, noise=0.002, seed=0):
    """SfM-like init: points on the true surfaces (2 mm noise) with their pixel colours."""
    rng = np.random.default_rng(seed)
    H, W = depths.shape[1:]
    v, u = np.mgrid[0:H:step, 0:W:step]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
    pts, cols = [], []
    for img, d, c2w in zip(imgs, depths, c2ws):
        z = d[v, u]
        ok = z > 0
        pts.append((rays * z[..., None])[ok] @ c2w[:3, :3].T + c2w[:3, 3])
        cols.append(img[v, u][ok])
    pts, cols = np.concatenate(pts), np.concatenate(cols)
    idx = rng.choice(len(pts), min(n_max, len(pts)), replace=False)
    return pts[idx] + rng.normal(scale=noise, size=(len(idx), 3)), cols[idx]


@pytest.fixture(scope="module")
def scene():
    imgs, depths, K, c2ws = textured_scene()
    test = np.arange(len(imgs)) % 4 == 1
    pts, cols = backproject(imgs[~test], depths[~test], K, c2ws[~test])
    return dict(imgs=imgs, depths=depths, K=K, c2ws=c2ws, test=test, pts=pts, cols=cols)


def _cfg(**kw):
    base = dict(
        iterations=200,
        progress=False,
        background=WHITE,
        reg_from_iter=100,
        densify_from_iter=50,
        densify_until_iter=150,
        densify_every=50,
        max_gaussians=4000,
    )
    return SplatTrainConfig(**{**base, **kw})


PSNR_FLOOR = 16.0  # held-out dB after 200 steps at 64x48: measured 18.6; init alone 8.5; shuffled cameras 8.3


def test_small_fit_reaches_psnr_floor_that_init_misses(scene):
    s, test = scene, scene["test"]
    held = (s["imgs"][test], s["K"], s["c2ws"][test])
    g = fit(s["imgs"][~test], s["K"], s["c2ws"][~test], s["pts"], s["cols"], _cfg())
    res = evaluate(g, *held, depths=s["depths"][test], background=WHITE)
    init = from_points(s["pts"], s["cols"], opacity=0.1)
    res0 = evaluate(init, *held, background=WHITE)
    print(f"held-out PSNR {res['psnr']:.2f} dB (init {res0['psnr']:.2f}), SSIM {res['ssim']:.3f}, "
          f"median depth error {res['depth_abs_median'] * 1e3:.1f} mm, surfels {len(g)}")  # fmt: skip
    assert res["psnr"] > PSNR_FLOOR > res0["psnr"] + 3
    assert res["depth_abs_median"] < 0.012 and res["depth_coverage"] > 0.8  # measured 6.1 mm
    assert torch.get_num_threads() >= 1 and len(g) > len(s["pts"])  # density control grew it


@pytest.mark.slow
def test_shuffled_cameras_miss_the_floor(scene):
    s, test = scene, scene["test"]
    cams = s["c2ws"][~test][np.roll(np.arange((~test).sum()), 3)]
    g = fit(s["imgs"][~test], s["K"], cams, s["pts"], s["cols"], _cfg())
    res = evaluate(g, s["imgs"][test], s["K"], s["c2ws"][test], background=WHITE)
    print(f"held-out PSNR with shuffled training cameras {res['psnr']:.2f} dB")
    assert res["psnr"] < PSNR_FLOOR - 1


def test_checkpoint_resume_is_bit_identical(scene, tmp_path):
    s, test = scene, scene["test"]
    args = (
        s["imgs"][~test][:, ::2, ::2],
        s["K"] * [[0.5], [0.5], [1]],
        s["c2ws"][~test],
        s["pts"][:300],
        s["cols"][:300],
    )
    kw = dict(iterations=40, densify_from_iter=10, densify_until_iter=30, densify_every=10, reg_from_iter=15)
    ref = fit(*args, _cfg(**kw))
    cfg = _cfg(**kw, checkpoint_dir=str(tmp_path), checkpoint_every=10)

    def stop(it, stats):
        if it == 24:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        fit(*args, cfg, callback=stop)
    state = torch.load(tmp_path / "splat_checkpoint.pt", weights_only=True)
    assert state["iteration"] == 20
    assert 0 < state["fit_time_s"] and 0 < state["fit_cpu_s"]  # the interrupted run's, up to it
    seen, timing = [], {}
    out = fit(*args, cfg, callback=lambda it, st: seen.append(it), timing=timing)
    assert seen[0] == 20
    # The resumed fit knows what the earlier run took; its last checkpoint holds both runs' time.
    assert timing == dict(
        resumed_from_iteration=20,
        earlier_fit_time_s=state["fit_time_s"],
        earlier_fit_cpu_s=state["fit_cpu_s"],
    )
    final = torch.load(tmp_path / "splat_checkpoint.pt", weights_only=True)
    assert final["iteration"] == 40 and final["fit_time_s"] > state["fit_time_s"]
    for name, v in ref.state_dict().items():
        assert torch.equal(v, getattr(out, name)), name
    # a different config must not silently reuse the checkpoint
    with pytest.raises(StageError, match="different config"):
        fit(*args, dataclasses.replace(cfg, lr_opacity=0.01))


def test_nan_loss_names_the_iteration(scene):
    s = scene
    imgs = s["imgs"][:2].copy()
    imgs[1, 5, 5, 0] = np.nan
    with pytest.raises(StageError, match=r"iteration \d+"):
        fit(imgs, s["K"], s["c2ws"][:2], s["pts"][:100], s["cols"][:100], _cfg(iterations=4))


def test_threads_are_set_and_restored(scene):
    s = scene
    before = torch.get_num_threads()
    seen = []
    cfg = _cfg(iterations=1, num_threads=1)
    fit(s["imgs"][:1], s["K"], s["c2ws"][:1], s["pts"][:50], s["cols"][:50], cfg,
        callback=lambda it, st: seen.append(torch.get_num_threads()))  # fmt: skip
    assert seen == [1] and torch.get_num_threads() == before


def test_ssim_and_depth_normals():
    img = torch.rand(20, 24, 3, generator=torch.Generator().manual_seed(0))
    assert abs(float(ssim(img, img)) - 1) < 1e-6 and float(ssim(img, 1 - img)) < 0.1
    # a fronto-parallel plane at 1 m gives normals pointing back at the camera
    K = torch.tensor(geometry.intrinsics(20.0, 20.0, 11.5, 9.5), dtype=torch.float32)
    c2w = torch.tensor(geometry.look_at([0, 0, 1], [0, 0, 0], up=(0, 1, 0)), dtype=torch.float32)
    n = depth_normals(torch.ones(20, 24), K, c2w)
    assert torch.allclose(n[1:-1, 1:-1], torch.tensor([0.0, 0.0, 1.0]), atol=1e-5)


def test_unknown_backend_is_refused(scene):
    s = scene
    with pytest.raises(StageError, match="differentiable"):
        fit(
            s["imgs"][:1],
            s["K"],
            s["c2ws"][:1],
            s["pts"][:20],
            s["cols"][:20],
            _cfg(iterations=1, backend="opengl"),
        )


def test_numba_and_torch_fits_agree(scene):
    """The compiled backward trains like the torch reference: 30 steps with density control and the
    regularisers, the same per-step losses (float32 forward vs float64 pair maths) and surfel count."""
    s, test = scene, scene["test"]
    args = (s["imgs"][~test][:, ::2, ::2], s["K"] * [[0.5], [0.5], [1]], s["c2ws"][~test], s["pts"][:400],
            s["cols"][:400])  # fmt: skip
    kw = dict(iterations=30, densify_from_iter=5, densify_until_iter=25, densify_every=10, reg_from_iter=10)
    hist, out = {}, {}
    for backend in ("torch", "numba"):
        hist[backend] = []
        out[backend] = fit(*args, _cfg(**kw, backend=backend), history=hist[backend])
    lt = np.array([h["loss"] for h in hist["torch"]])
    ln = np.array([h["loss"] for h in hist["numba"]])
    assert np.abs(lt - ln).max() < 2e-3, np.abs(lt - ln).max()  # measured 1.1e-5
    a, b = out["torch"], out["numba"]
    assert len(a) == len(b) > 400  # density control made the same choices
    init = torch.as_tensor(args[3], dtype=torch.float32)
    moved = float((a.means[:400] - init).norm(dim=1).median())
    apart = float((a.means - b.means).norm(dim=1).median())
    assert apart < 0.05 * moved, (apart, moved)


def test_hull_masks_cover_the_projected_points():
    """A square of points seen from above fills its projected square (eroded), nothing else; points
    behind the camera are ignored."""
    from pwtf.splat.train import hull_masks

    g = np.linspace(-0.1, 0.1, 11)
    pts = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pts = np.c_[pts, np.zeros(len(pts))]
    behind = np.array([[3.0, 3.0, 2.0]])  # above the camera at z = 1: behind it
    K = torch.tensor(geometry.intrinsics(100.0, 100.0, 31.5, 23.5), dtype=torch.float32)
    c2w = torch.tensor(geometry.look_at([0, 0, 1.0], [0, 0, 0], up=(0, 1, 0)), dtype=torch.float32)
    m = hull_masks(np.r_[pts, behind], K[None], c2w[None], 64, 48, erode_px=1)[0].numpy()
    # the square spans 0.2 m at 1 m with f = 100: 20 px wide, centred on the principal point
    assert m[23, 31] and m.sum() == pytest.approx(19 * 19, abs=25)
    ys, xs = np.nonzero(m)
    assert abs(xs.mean() - 31.5) < 1 and abs(ys.mean() - 23.5) < 1


def test_hull_alpha_prior_makes_the_table_opaque(scene):
    """With a learned background (white, as the backdrop), the opacity prior leaves fewer see-through
    pixels inside the hull of the points than a fit without it."""
    from pwtf.splat.train import hull_masks

    s, test = scene, scene["test"]
    imgs, K, c2ws = s["imgs"][~test][:, ::2, ::2], s["K"] * [[0.5], [0.5], [1]], s["c2ws"][~test]
    args = (imgs, K, c2ws, s["pts"][:400], s["cols"][:400])
    kw = dict(iterations=60, densify_from_iter=20, densify_until_iter=50, densify_every=20, reg_from_iter=30,
              learn_background=True, hull_alpha_from_iter=0)  # fmt: skip
    H, W = imgs.shape[1:3]
    Ks = torch.tensor(K, dtype=torch.float32).expand(len(c2ws), 3, 3)
    masks = hull_masks(args[3], Ks, torch.tensor(c2ws, dtype=torch.float32), W, H)
    holes = {}
    for lam in (0.0, 0.5):
        g = fit(*args, _cfg(**kw, hull_alpha_lambda=lam))
        a = [
            render(g, K, c2ws[v], W, H, backend="numba").alpha.numpy()[masks[v].numpy()]
            for v in range(len(c2ws))
        ]
        holes[lam] = float((np.concatenate(a) < 0.5).mean())
    print(holes)
    assert holes[0.5] < 0.5 * holes[0.0] + 1e-3


def test_coarse_views_average_blocks_and_keep_the_projection():
    from pwtf.splat.stage import scaled_K
    from pwtf.splat.train import _coarse_views

    rng = np.random.default_rng(0)
    imgs = torch.tensor(rng.random((2, 9, 13, 3)), dtype=torch.float32)
    K = np.array([[20.0, 0, 6.2], [0, 21.0, 4.1], [0, 0, 1]])
    small, K2 = _coarse_views(imgs, torch.tensor(K, dtype=torch.float32).expand(2, 3, 3), 2)
    assert small.shape == (2, 4, 6, 3)
    assert torch.allclose(small[1, 2, 3], imgs[1, 4:6, 6:8].reshape(-1, 3).mean(0), atol=1e-6)
    np.testing.assert_allclose(K2[0].numpy(), scaled_K(K, 0.5), atol=1e-6)


def test_coarse_to_fine_fit_reaches_the_floor(scene):
    """Half the steps on half-size images: the held-out floor of the full-size fit still holds."""
    s, test = scene, scene["test"]
    g = fit(s["imgs"][~test], s["K"], s["c2ws"][~test], s["pts"], s["cols"], _cfg(coarse_until_iter=100))
    res = evaluate(g, s["imgs"][test], s["K"], s["c2ws"][test], background=WHITE)
    print(f"coarse-to-fine held-out PSNR {res['psnr']:.2f} dB, surfels {len(g)}")
    assert res["psnr"] > PSNR_FLOOR
