"""The splat stage: fit 2D Gaussian surfels to the posed keyframes of the poses stage.

Evaluation means something: the held-out frames are one contiguous stretch of the orbit with a gap
of ``holdout_gap`` frames on each side removed from training, so no held-out view has a training
neighbour a few degrees away. Where a synthetic scene has ground-truth depth frames, the fitted
surfels are rendered from those true cameras and their median depth compared with the true depth.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import resource
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pwtf import schemas
from pwtf.io import StageError, atomic_path, dumps

STAGE = "splat"


def _train_default():
    from pwtf.splat.train import SplatTrainConfig

    return SplatTrainConfig()


@dataclass
class SplatStageConfig:
    train: Any = field(default_factory=_train_default)
    """pwtf.splat.train.SplatTrainConfig: iterations, learning rates, regularisers, density control."""
    train_width: int = 320
    """Keyframes are resized to this width for fitting (height keeps the aspect ratio)."""
    eval_width: int = 344
    """Held-out evaluation resolution (>= 256 px on each side: the planning render size)."""
    holdout_fraction: float = 0.12
    """Fraction of the keyframes held out, as one contiguous stretch of the orbit."""
    holdout_gap: int = 2
    """Frames on each side of the held-out stretch used for neither training nor evaluation."""
    max_init_points: int = 20000
    """Cap on SfM points used to initialise the surfels (random subset)."""
    init_above_table: int = 0
    """Extra surfels seeded at random above the table (uniform over the SfM points' footprint, from
    ``init_above_table_min_m`` to ``init_above_table_max_m`` over the table plane z = 0), grey and
    as transparent as the rest. SfM triangulates the table's texture and next to nothing on the
    objects (play_drum_s0: 35 of 10,710 points near the drum), so the objects' surfels otherwise
    have to grow out of the table's, and end up centimetres behind their surfaces. 0: off."""
    init_above_table_min_m: float = 0.005
    """Lowest seed height over the table plane."""
    init_above_table_max_m: float = 0.2
    """Highest seed height over the table plane (taller than the tabletop objects)."""
    background: str = "auto"
    """Colour behind the surfels in training and evaluation: "auto" = the commonest colour of the
    training images' border ring (a scan's plain backdrop has no SfM points, so no surfels there),
    else "black" / "white" or "r,g,b" in [0,1]."""
    planning_views: bool = True
    """Synthetic scenes: also score the four planning views (front/left/right/top) against
    renders of the ground-truth world (truth used for this metric only)."""
    preview_views: int = 3
    """Held-out views shown in preview.png (truth | render | depth | normals)."""
    work_dir: str = ".pwtf_work/splat"
    """Resumable checkpoints live here (outside DVC's outputs), keyed by inputs and config."""


def scaled_K(K: np.ndarray, s: float) -> np.ndarray:
    """Intrinsics of an image resized by ``s`` (pixel centres at integers)."""
    K2 = np.array(K, float)
    K2[0, 0] *= s
    K2[1, 1] *= s
    K2[0, 2] = (K[0, 2] + 0.5) * s - 0.5
    K2[1, 2] = (K[1, 2] + 0.5) * s - 0.5
    return K2


def split_holdout(n: int, fraction: float, gap: int) -> tuple[list[int], list[int]]:
    """(train, held-out) indices: one contiguous held-out stretch in the middle of the orbit."""
    k = max(1, int(round(n * fraction)))
    start = (n - k) // 2
    held = list(range(start, start + k))
    banned = set(range(start - gap, start + k + gap))
    train = [i for i in range(n) if i not in banned]
    if len(train) < 3:
        raise StageError(
            STAGE,
            f"only {n} keyframes: too few to hold {k} out with a gap of {gap}",
            fix="use more keyframes (poses.keyframes.num) or splat.holdout_gap=0",
        )
    return train, held


def _load_images(cams: schemas.Cameras, root: Path, idx: list[int], width: int):
    s = width / cams.width
    height = int(round(cams.height * s))
    imgs = []
    for i in idx:
        f = root / cams.frames[i].file
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            raise StageError(
                STAGE,
                "keyframe image is missing or unreadable",
                f,
                "re-run the poses stage (dvc repro poses@<scene>)",
            )
        if img.shape[1] != cams.width or img.shape[0] != cams.height:
            raise StageError(
                STAGE,
                f"image is {img.shape[1]}x{img.shape[0]} but cameras.json says {cams.width}x{cams.height}",
                f,
                "re-run the poses stage",
            )
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
        imgs.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    c2ws = np.array([np.array(cams.frames[i].c2w, float) for i in idx])
    if not np.isfinite(c2ws).all():
        raise StageError(STAGE, "cameras.json holds NaN or infinite poses", root / "cameras.json")
    return np.stack(imgs), scaled_K(np.array(cams.K), s), c2ws


def _points(poses_dir: Path, cap: int, seed: int):
    from pwtf.poses.export import read_ply

    path = poses_dir / "points.ply"
    if not path.is_file():
        raise StageError(STAGE, "SfM points are missing", path, "re-run the poses stage")
    xyz, rgb = read_ply(path)
    if len(xyz) == 0:
        raise StageError(
            STAGE,
            "zero SfM points to initialise the surfels from",
            path,
            "the poses stage registered no structure: check its metrics.json",
        )
    if len(xyz) > cap:
        keep = np.random.default_rng(seed).choice(len(xyz), cap, replace=False)
        xyz, rgb = xyz[keep], rgb[keep]
    return xyz, rgb


def seed_above_table(xyz: np.ndarray, rgb: np.ndarray, cfg: SplatStageConfig):
    """``xyz`` (N,3), ``rgb`` (N,3 uint8) plus :attr:`SplatStageConfig.init_above_table` random
    grey points above the table plane over the central 96 % of the points' footprint."""
    rng = np.random.default_rng(cfg.train.seed + 1)
    lo, hi = np.quantile(xyz[:, :2], [0.02, 0.98], axis=0)
    n = cfg.init_above_table
    seeds = np.c_[
        rng.uniform(lo, hi, (n, 2)), rng.uniform(cfg.init_above_table_min_m, cfg.init_above_table_max_m, n)
    ]
    grey = np.full((n, 3), 128, dtype=np.asarray(rgb).dtype)
    return np.r_[xyz, seeds], np.r_[rgb, grey]


def background_colour(imgs: np.ndarray, spec: str = "auto", ring: float = 0.05) -> tuple[float, ...]:
    """RGB in [0,1] for ``spec`` (see SplatStageConfig.background); "auto" takes the commonest
    coarse colour (4 levels per channel) among the pixels of each image's outer ``ring`` and
    averages the pixels in that bin (the L2-best constant for a backdrop that shades from grey
    to white: on cucumber_basket_s0 0.94, held-out +0.4 dB over the 8-level bin's 0.97)."""
    named = {"black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0)}
    if spec in named:
        return named[spec]
    if spec != "auto":
        try:
            rgb = tuple(float(x) for x in str(spec).split(","))
        except ValueError:
            rgb = ()
        if len(rgb) != 3 or not all(0.0 <= x <= 1.0 for x in rgb):
            raise StageError(STAGE, f"splat.background {spec!r} is not auto, black, white or r,g,b in [0,1]")
        return rgb
    imgs = np.asarray(imgs)
    h, w = imgs.shape[1:3]
    b = max(1, int(round(min(h, w) * ring)))
    mask = np.zeros((h, w), bool)
    mask[:b], mask[-b:], mask[:, :b], mask[:, -b:] = True, True, True, True
    px = imgs[:, mask].reshape(-1, 3).astype(np.float64)
    px = px / 255.0 if imgs.dtype == np.uint8 else px
    q = np.clip((px * 4).astype(int), 0, 3)
    code = q[:, 0] * 16 + q[:, 1] * 4 + q[:, 2]
    top = np.bincount(code, minlength=64).argmax()
    return tuple(float(x) for x in px[code == top].mean(0))


def _work_key(poses_dir: Path, cfg: SplatStageConfig) -> str:
    h = hashlib.sha256((poses_dir / "cameras.json").read_bytes())
    h.update(json.dumps(dataclasses.asdict(cfg), sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def _gt_depth_frames(gt_dir: Path | None):
    if gt_dir is None or not (gt_dir / "frames").is_dir():
        return []
    frames = []
    for f in sorted((gt_dir / "frames").glob("*.npz")):
        with np.load(f, allow_pickle=False) as d:
            frames.append({"depth": d["depth"], "K": d["K"], "c2w": d["c2w"], "rgb": d["rgb"]})
    return frames


def _depth_error_mm(gaussians, frames) -> float | None:
    from pwtf.splat.render import render

    errs = []
    for fr in frames:
        h, w = fr["depth"].shape
        out = render(gaussians, fr["K"], fr["c2w"], w, h, backend="numba")
        med, alpha = np.asarray(out.median_depth), np.asarray(out.alpha)
        ok = np.isfinite(fr["depth"]) & (fr["depth"] > 0) & (alpha >= 0.5) & (med > 0)
        errs.append(np.abs(med[ok] - fr["depth"][ok]))
    e = np.concatenate(errs) if errs else np.zeros(0)
    return float(np.median(e) * 1000) if len(e) else None


def _render_rgb(gaussians, app, K, c2w, w, h):
    """(RenderOutput, (H,W,3) float RGB in [0,1]) with the fit's background model."""
    import torch

    from pwtf.splat.render import render

    out = render(gaussians, K, c2w, w, h, backend="numba", background=(0.0, 0.0, 0.0))
    rgb = app.composite(torch.as_tensor(np.asarray(out.rgb)), torch.as_tensor(np.asarray(out.alpha)), K, c2w)
    return out, np.clip(rgb.numpy(), 0, 1)


def planning_view_truth(gt_dir: Path):
    """The four planning views (front/left/right/top, as the ground-truth twin places them) rendered
    from the ground-truth world like the scan (TinyRenderer, shadows, 2x supersampling) but without
    its artefacts: [(name, K, c2w, (H,W,3) uint8)]. [] when the scene has no world.json."""
    import pybullet as p

    from pwtf.schemas import World
    from pwtf.synth import scan as scanlib
    from pwtf.synth import world as worldlib
    from pwtf.twin.export_gt import standard_views

    if gt_dir is None or not (gt_dir / "world.json").is_file():
        return []
    world = schemas.load(gt_dir / "world.json", World, STAGE)
    views = standard_views(world)
    cid = worldlib.new_client()
    out, offsets = [], {}
    try:
        worldlib.build_world(world, cid, robot=False, base_dir=gt_dir)
        for v in views:
            K = np.array(v.K, float)
            # TinyRenderer puts the principal point off by a measured offset: render with the
            # corrected K so that the picture's true intrinsics are the view's K
            key = (v.width, v.height, K.tobytes())
            if key not in offsets:
                offsets[key] = np.round(scanlib.measure_pixel_offset(v.width, v.height, K, 2) * 4) / 4
            off = offsets[key]
            K_r = K.copy()
            K_r[:2, 2] -= off
            r = scanlib.render(cid, K_r, np.array(v.c2w, float), v.width, v.height, supersample=2)
            out.append((v.name, K, np.array(v.c2w, float), r.rgb))
    finally:
        p.disconnect(cid)
    return out


def _planning_metrics(gaussians, app, views) -> dict:
    import torch

    from pwtf.splat.appearance import matched_gain
    from pwtf.splat.train import ssim as ssim_t

    raw, matched, ss = [], [], []
    for _, K, c2w, truth in views:
        h, w = truth.shape[:2]
        _, rgb = _render_rgb(gaussians, app, K, c2w, w, h)
        t = truth.astype(np.float64) / 255
        raw.append(-10 * np.log10(max(((rgb - t) ** 2).mean(), 1e-12)))
        rgb_m = np.clip(rgb * matched_gain(rgb, t), 0, 1)
        matched.append(-10 * np.log10(max(((rgb_m - t) ** 2).mean(), 1e-12)))
        ss.append(float(ssim_t(torch.as_tensor(rgb_m), torch.as_tensor(t))))
    return {
        "psnr_planning_views": float(np.mean(matched)),
        "psnr_planning_views_raw": float(np.mean(raw)),
        "ssim_planning_views": float(np.mean(ss)),
        "psnr_planning_views_per_view": {v[0]: round(float(x), 3) for v, x in zip(views, matched)},
    }


def _preview(path: Path, gaussians, imgs, K, c2ws, n: int, app):
    rows = []
    for v in np.linspace(0, len(imgs) - 1, min(n, len(imgs))).astype(int):
        h, w = imgs[v].shape[:2]
        out, rgb = _render_rgb(gaussians, app, K, c2ws[v], w, h)
        rgb = (rgb * 255).astype(np.uint8)
        d = np.asarray(out.median_depth)
        valid = d > 0
        lo, hi = np.percentile(d[valid], [2, 98]) if valid.any() else (0, 1)
        dn = np.clip((d - lo) / max(hi - lo, 1e-6), 0, 1)
        depth = cv2.applyColorMap((255 - dn * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[..., ::-1]
        depth[~valid] = 0
        nrm = ((np.asarray(out.normals) * 0.5 + 0.5).clip(0, 1) * 255).astype(np.uint8)
        rows.append(np.concatenate([imgs[v], rgb, depth, nrm], axis=1))
    sheet = np.concatenate(rows, axis=0)
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))


def _total(earlier: float | None, this_run: float) -> float | None:
    return None if earlier is None else round(float(earlier) + this_run, 2)


def main(poses_dir, out_dir, cfg: SplatStageConfig | None = None, gt_dir=None) -> dict:
    """Fit, evaluate and write ``out_dir``: gaussians.ply, metrics.json, preview.png (atomically)."""
    from pwtf.splat.ply import write_ply
    from pwtf.splat.train import evaluate, fit_scene

    cfg = cfg or SplatStageConfig()
    poses_dir, out_dir = Path(poses_dir), Path(out_dir)
    cams = schemas.load(poses_dir / "cameras.json", schemas.Cameras, STAGE)
    train_idx, held_idx = split_holdout(len(cams.frames), cfg.holdout_fraction, cfg.holdout_gap)
    imgs, K, c2ws = _load_images(cams, poses_dir, train_idx, cfg.train_width)
    xyz, rgb = _points(poses_dir, cfg.max_init_points, cfg.train.seed)
    if cfg.init_above_table > 0:
        xyz, rgb = seed_above_table(xyz, rgb, cfg)
    work = Path(cfg.work_dir) / _work_key(poses_dir, cfg)
    bg = background_colour(imgs, cfg.background)
    train_cfg = dataclasses.replace(cfg.train, checkpoint_dir=str(work), background=bg)
    t0, c0 = time.perf_counter(), time.process_time()
    timing: dict = {}
    gaussians, app = fit_scene(imgs, K, c2ws, xyz, rgb, train_cfg, timing=timing)
    fit_time, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
    if not np.isfinite(gaussians.means.detach().cpu().numpy()).all():
        raise StageError(STAGE, "the fit diverged (NaN surfels)", fix="lower the learning rates")
    held_imgs, held_K, held_c2w = _load_images(cams, poses_dir, held_idx, cfg.eval_width)
    match = bool(cfg.train.exposure)
    ev = evaluate(
        gaussians, held_imgs, held_K, held_c2w, backend="numba", appearance=app, match_exposure=match
    )
    every = max(1, len(imgs) // 4)
    train_ev = evaluate(gaussians, imgs[::every], K, c2ws[::every], backend="numba", appearance=app,
                        match_exposure=match)  # fmt: skip
    metrics = {
        "psnr": ev["psnr"],
        "ssim": ev["ssim"],
        "psnr_raw": ev["psnr_raw"],
        "exposure_matched": match,
        "held_out_gains": ev["gains"],
        "psnr_train": train_ev["psnr"],
        "num_gaussians": int(gaussians.means.shape[0]),
        "fit_time_s": round(fit_time, 2),
        # CPU seconds of this process (all threads): on a shared machine wall time says little, and
        # with num_threads torch threads the idle wall time is about fit_cpu_s / num_threads
        "fit_cpu_s": round(fit_cpu, 2),
        "fit_threads": int(cfg.train.num_threads),
        # A fit resumed from a checkpoint: the runs before this one (up to their last checkpoint,
        # kept in it) plus this one; null when the checkpoint predates keeping them.
        "resumed_from_iteration": int(timing.get("resumed_from_iteration", 0)),
        "fit_time_total_s": _total(timing.get("earlier_fit_time_s", 0.0), fit_time),
        "fit_cpu_total_s": _total(timing.get("earlier_fit_cpu_s", 0.0), fit_cpu),
        "peak_memory_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "train_views": len(train_idx),
        "held_out_views": held_idx,
        "eval_size": list(held_imgs.shape[2:0:-1]),
        "iterations": cfg.train.iterations,
        "background": [round(float(x), 4) for x in app.background(K, c2ws[0], 1, 1)[0, 0]],
        "background_sh_degree": app.degree,
    }
    depth_mm = _depth_error_mm(gaussians, _gt_depth_frames(Path(gt_dir) if gt_dir else None))
    if depth_mm is not None:
        metrics["depth_error_mm_median"] = depth_mm
    if cfg.planning_views:
        views = planning_view_truth(Path(gt_dir) if gt_dir else None)
        if views:
            metrics.update(_planning_metrics(gaussians, app, views))
    schemas.check_metrics(STAGE, metrics)
    with atomic_path(out_dir, STAGE) as tmp:
        tmp.mkdir(parents=True)
        write_ply(tmp / "gaussians.ply", gaussians)
        (tmp / "metrics.json").write_text(dumps(metrics))
        (tmp / "appearance.json").write_text(dumps(app.to_json()))
        _preview(tmp / "preview.png", gaussians, held_imgs, held_K, held_c2w, cfg.preview_views, app)
    return metrics
