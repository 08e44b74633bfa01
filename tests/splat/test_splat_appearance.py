"""Learned appearance: per-frame exposure gains are recovered, the folded mean keeps every frame's
image, the direction-dependent background follows a shaded backdrop, and a resumed fit with
appearance is bit-identical."""

import numpy as np
import pytest
import torch
from test_splat_train import backproject, textured_scene

from pwtf.splat.appearance import Appearance, fold_mean_gain, matched_gain
from pwtf.splat.model import random_gaussians
from pwtf.splat.render import render
from pwtf.splat.train import SplatTrainConfig, evaluate, fit_scene

WHITE = (1.0, 1.0, 1.0)


@pytest.fixture(scope="module")
def gained():
    imgs, depths, K, c2ws = textured_scene(n_views=12)
    test = np.arange(len(imgs)) % 4 == 1
    pts, cols = backproject(imgs[~test], depths[~test], K, c2ws[~test])
    gains = np.interp(np.sin(np.arange(len(imgs)) * 1.3), [-1, 1], [0.75, 1.2])
    shot = np.clip(imgs * gains[:, None, None, None], 0, 1).astype(np.float32)
    return dict(imgs=shot, clean=imgs, K=K, c2ws=c2ws, test=test, pts=pts, cols=cols, gains=gains)


def _cfg(**kw):
    base = dict(iterations=150, progress=False, background=WHITE, reg_from_iter=100, densify_until_iter=0)
    return SplatTrainConfig(**{**base, **kw})


def test_exposure_gains_are_recovered(gained):
    s, test = gained, gained["test"]
    args = (s["imgs"][~test], s["K"], s["c2ws"][~test], s["pts"], s["cols"])
    held = (s["imgs"][test], s["K"], s["c2ws"][test])
    g1, app1 = fit_scene(*args, _cfg(exposure=True, learn_background=True, clamp_render=True))
    g0, app0 = fit_scene(*args, _cfg())
    ev1 = evaluate(g1, *held, appearance=app1, match_exposure=True)
    ev0 = evaluate(g0, *held, appearance=app0, match_exposure=True)
    learned = app1.log_gains.exp().mean(1).numpy()
    true = s["gains"][~test] / np.exp(np.log(s["gains"][~test]).mean())
    r = np.corrcoef(learned, true)[0, 1]
    print(f"gain correlation {r:.3f}; held-out matched PSNR {ev1['psnr']:.2f} vs {ev0['psnr']:.2f} without")
    assert r > 0.9
    assert np.abs(np.log(app1.log_gains.exp().numpy()).mean()) < 1e-5  # folded: mean log gain 0
    # at this size (9 views of 64x48, 150 steps) the held-out gain is small: measured +0.2 dB
    assert ev1["psnr"] > ev0["psnr"] - 0.3
    assert ev1["psnr_raw"] <= ev1["psnr"] + 1e-6


def test_fold_keeps_every_training_frame():
    g = random_gaussians(200, extent=0.2, sh_degree=1, seed=1)
    g = g.replace(sh_dc=g.sh_dc.abs())  # colours well above 0 (the fold is exact there)
    app = Appearance.create((0.6, 0.5, 0.4), degree=2, views=3)
    app.bg_rest.normal_(0, 0.05, generator=torch.Generator().manual_seed(0))
    app.log_gains.copy_(torch.tensor([[0.1, 0.0, -0.1], [0.2, 0.1, 0.0], [-0.05, 0.3, 0.1]]))
    g2, app2 = fold_mean_gain(g, app)
    K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    c2w = np.eye(4)
    c2w[2, 3] = -1.0
    for v in range(3):
        a = render(g, K, c2w, 64, 48, backend="torch")
        b = render(g2, K, c2w, 64, 48, backend="torch")
        img_a = app.composite(a.rgb, a.alpha, K, c2w, v)
        img_b = app2.composite(b.rgb, b.alpha, K, c2w, v)
        assert torch.allclose(img_a, img_b, atol=1e-5)


def test_background_follows_direction_and_matched_gain():
    app = Appearance.create((0.5, 0.5, 0.5), degree=1)
    app.bg_rest[1] = torch.tensor([0.4, 0.4, 0.4])  # band-1 z term: brighter looking up (+z)
    K = np.array([[30.0, 0, 15.5], [0, 30.0, 15.5], [0, 0, 1]])
    up = np.eye(4)
    up[:3, :3] = np.diag([1.0, -1.0, -1.0])  # camera looks along world -z
    down_img = app.background(K, up, 32, 32)
    look_up = np.eye(4)  # camera z axis = world +z
    up_img = app.background(K, look_up, 32, 32)
    assert float(up_img.mean()) > float(down_img.mean()) + 0.2
    truth = np.random.default_rng(0).uniform(0.1, 0.9, (20, 20, 3))
    assert matched_gain(truth / 1.25, truth) == pytest.approx([1.25] * 3)


def test_resume_with_appearance_is_bit_identical(gained, tmp_path):
    s, test = gained, gained["test"]
    args = (s["imgs"][~test], s["K"], s["c2ws"][~test], s["pts"], s["cols"])
    kw = dict(iterations=40, exposure=True, learn_background=True, bg_sh_degree=1, checkpoint_every=20)
    full, app_full = fit_scene(*args, _cfg(**kw))

    class Stop(Exception):
        pass

    def stop(it, stats):
        if it == 24:
            raise Stop

    cfg = _cfg(**kw, checkpoint_dir=str(tmp_path))
    with pytest.raises(Stop):
        fit_scene(*args, cfg, callback=stop)
    resumed, app_res = fit_scene(*args, cfg)
    assert torch.equal(full.means, resumed.means)
    assert torch.equal(app_full.log_gains, app_res.log_gains)
    assert torch.equal(app_full.bg_rest, app_res.bg_rest)
