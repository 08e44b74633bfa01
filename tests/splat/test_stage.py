"""The splat stage end to end on a small posed pybullet scene: outputs exist and are readable, the
held-out PSNR clears a floor, and cameras 2 cm / 2 degrees off miss it."""

import json

import cv2
import numpy as np
import pytest
from test_splat_train import backproject, textured_scene

from pwtf import schemas
from pwtf.poses.export import write_ply
from pwtf.splat.ply import read_ply
from pwtf.splat.stage import SplatStageConfig, background_colour, main, split_holdout
from pwtf.splat.train import SplatTrainConfig

W, H, VIEWS = 64, 48, 24
# held-out dB of the ci-like fit below (3 held-out views, 19 training views, no densification):
# measured 19.3 (17.2 before PCA initial normals); on cameras 2 cm / 2 degrees off it gets 10.6
PSNR_FLOOR = 17.0


def _cfg(tmp_path) -> SplatStageConfig:
    train = SplatTrainConfig(
        iterations=200,
        max_gaussians=3000,
        reg_from_iter=100,
        densify_until_iter=0,
        checkpoint_every=100,
        progress=False,
    )
    return SplatStageConfig(
        train=train, train_width=W, eval_width=W, holdout_gap=1, work_dir=str(tmp_path / "work")
    )


def _perturb(c2w: np.ndarray, rng, shift_m=0.02, angle_deg=2.0) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rot, _ = cv2.Rodrigues(axis * np.deg2rad(angle_deg))
    step = rng.normal(size=3)
    out = np.array(c2w, float)
    out[:3, :3] = rot @ out[:3, :3]
    out[:3, 3] += step / np.linalg.norm(step) * shift_m
    return out


def _write_poses(folder, imgs, K, c2ws, pts, cols):
    (folder / "images").mkdir(parents=True)
    frames = []
    for i, (img, c2w) in enumerate(zip(imgs, c2ws)):
        name = f"images/frame_{i:06d}.png"
        cv2.imwrite(str(folder / name), cv2.cvtColor((img * 255).round().astype(np.uint8), cv2.COLOR_RGB2BGR))
        frames.append(schemas.CameraFrame(file=name, c2w=np.asarray(c2w).tolist(), source_index=i))
    cams = schemas.Cameras(width=W, height=H, K=np.asarray(K).tolist(), frames=frames, source="test")
    schemas.save(folder / "cameras.json", cams)
    write_ply(folder / "points.ply", pts, (cols * 255).round().astype(np.uint8))


@pytest.fixture(scope="module")
def posed(tmp_path_factory):
    f = 55.0 * W / 64
    imgs, depths, K, c2ws = textured_scene(W=W, H=H, n_views=VIEWS, f=f)
    train, held = split_holdout(VIEWS, SplatStageConfig.holdout_fraction, 1)
    pts, cols = backproject(imgs[train], depths[train], K, c2ws[train], n_max=1200)
    root = tmp_path_factory.mktemp("splat_stage")
    _write_poses(root / "poses", imgs, K, c2ws, pts, cols)
    rng = np.random.default_rng(3)
    _write_poses(root / "poses_off", imgs, K, [_perturb(c, rng) for c in c2ws], pts, cols)
    gt = root / "gt" / "frames"
    gt.mkdir(parents=True)
    for i in held:
        d = depths[i].astype(np.float32)
        np.savez(gt / f"{i:04d}.npz", rgb=imgs[i], depth=d, K=K, c2w=c2ws[i])
    return root


def test_stage_writes_outputs_and_clears_psnr_floor(posed, tmp_path):
    out = tmp_path / "splat"
    m = main(posed / "poses", out, _cfg(tmp_path), gt_dir=posed / "gt")
    print({k: v for k, v in m.items() if k != "held_out_views"})
    for name in ("gaussians.ply", "metrics.json", "preview.png", "appearance.json"):
        assert (out / name).is_file(), name
    saved = json.loads((out / "metrics.json").read_text())
    for key in ("psnr", "psnr_raw", "ssim", "num_gaussians", "fit_time_s", "fit_cpu_s", "peak_memory_mb"):
        assert key in saved, key
    g = read_ply(out / "gaussians.ply")
    assert len(g) == saved["num_gaussians"] > 0
    assert cv2.imread(str(out / "preview.png")) is not None
    assert m["background"] == pytest.approx([1.0, 1.0, 1.0], abs=0.02)  # TinyRenderer's white sky
    assert m["psnr"] > PSNR_FLOOR and m["ssim"] > 0.5
    assert m["depth_error_mm_median"] < 15.0  # measured 5.8 mm at 64x48
    assert saved["resumed_from_iteration"] == 0 and saved["fit_time_total_s"] == saved["fit_time_s"]
    # Rerun on the same checkpoint folder (the fit's last checkpoint is the finished fit): nothing
    # left to fit, and the total counts the first run's fit, kept in the checkpoint.
    again = main(posed / "poses", tmp_path / "again", _cfg(tmp_path), gt_dir=posed / "gt")
    assert again["resumed_from_iteration"] == 200 and again["num_gaussians"] == m["num_gaussians"]
    earlier = again["fit_time_total_s"] - again["fit_time_s"]
    print({k: again[k] for k in ("fit_time_s", "fit_time_total_s", "fit_cpu_s", "fit_cpu_total_s")})
    assert 0.8 * m["fit_time_s"] <= earlier <= m["fit_time_s"] + 0.02
    assert again["fit_cpu_total_s"] - again["fit_cpu_s"] <= m["fit_cpu_s"] + 0.02


@pytest.mark.slow  # a second fit: 35-85 s on a loaded 2-core machine
def test_perturbed_cameras_miss_the_floor(posed, tmp_path):
    m = main(posed / "poses_off", tmp_path / "splat", _cfg(tmp_path))
    print(f"held-out PSNR on cameras 2 cm / 2 deg off: {m['psnr']:.2f} dB")
    assert m["psnr"] < PSNR_FLOOR - 1


def test_background_colour():
    imgs = np.zeros((2, 40, 50, 3), np.uint8)
    imgs[:] = (200, 210, 220)
    imgs[:, 10:35, 5:45] = (255, 0, 0)  # the scene in the middle, a few pixels touching the ring
    imgs[:, 38:, 20:30] = (0, 255, 0)
    assert background_colour(imgs) == pytest.approx((200 / 255, 210 / 255, 220 / 255))
    assert background_colour(imgs, "black") == (0.0, 0.0, 0.0)
    assert background_colour(imgs, "0.5,0.25,1") == (0.5, 0.25, 1.0)
    with pytest.raises(Exception, match="background"):
        background_colour(imgs, "grey")


def test_seeds_above_the_table_fill_the_points_footprint():
    """splat.init_above_table: grey seeds over the central 96 % of the SfM points' footprint,
    between the two heights over the table, after the SfM points (which stay as they were)."""
    from pwtf.splat.stage import seed_above_table

    rng = np.random.default_rng(0)
    xyz = np.c_[rng.uniform(-0.4, 0.6, (500, 2)), rng.normal(0, 0.001, 500)]
    rgb = rng.integers(0, 255, (500, 3)).astype(np.uint8)
    cfg = SplatStageConfig(init_above_table=300, init_above_table_min_m=0.01, init_above_table_max_m=0.15)
    pts, cols = seed_above_table(xyz, rgb, cfg)
    assert pts.shape == (800, 3) and cols.shape == (800, 3) and cols.dtype == np.uint8
    assert np.array_equal(pts[:500], xyz) and np.array_equal(cols[:500], rgb)
    seeds = pts[500:]
    assert seeds[:, 2].min() >= 0.01 and seeds[:, 2].max() <= 0.15
    assert seeds[:, 0].min() > -0.4 and seeds[:, 0].max() < 0.6 and np.all(cols[500:] == 128)
    assert np.ptp(seeds[:, 0]) > 0.8  # spread over the footprint, not clumped
