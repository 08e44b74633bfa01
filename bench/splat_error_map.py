"""Where a splat fit's held-out error lives: per view, per region, and how much exposure explains.

    python bench/splat_error_map.py --splat data/splat/<scene> --poses data/poses/<scene> \
        [--profile default] [--png errors.png] [--json out.json]

``--splat`` is a folder with gaussians.ply and appearance.json (the stage's output, or
``bench/splat_fit_levers.py --out``). The held-out frames are the stage's (same split, eval width).
Prints one JSON object:

* ``psnr_raw`` / ``psnr_gain`` / ``psnr_affine``: the render as is, with the per-channel
  least-squares gain (the stage's ``psnr``), and with a per-channel gain + offset;
* ``share``: the fraction of the gain-matched squared error in each region, and ``psnr_if_perfect``:
  the held-out PSNR were that region's error zero. Regions: ``background`` (render alpha < 0.5),
  ``edges`` (the 10 % of pixels with the largest ground-truth gradient, not background),
  ``interior`` (the rest);
* ``resample_ceiling_db``: PSNR of each held-out image against itself shrunk to the training width
  and enlarged back (area down, bilinear up): the detail a fit at that width never sees.

``--png`` writes, per held-out view, truth | gain-matched render | error (x4) side by side.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pwtf.config import as_dataclass, compose  # noqa: E402
from pwtf.splat import stage as st  # noqa: E402
from pwtf.splat.appearance import Appearance, matched_gain  # noqa: E402
from pwtf.splat.ply import read_ply  # noqa: E402


def load_appearance(path: Path) -> Appearance:
    d = json.loads(path.read_text())
    dc = torch.tensor(d["background_sh_dc"], dtype=torch.float32)
    rest = torch.tensor(d["background_sh_rest"], dtype=torch.float32).reshape(-1, 3)
    return Appearance(dc, rest, torch.zeros(0, 3))


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(-10 * np.log10(max(((a - b) ** 2).mean(), 1e-12)))


def _affine(rgb: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.empty_like(rgb)
    for c in range(3):
        A = np.stack([rgb[..., c].ravel(), np.ones(rgb[..., c].size)], 1)
        coef, *_ = np.linalg.lstsq(A, t[..., c].ravel(), rcond=None)
        out[..., c] = rgb[..., c] * coef[0] + coef[1]
    return np.clip(out, 0, 1)


def analyse(splat: Path, poses: Path, cfg: st.SplatStageConfig, png: Path | None = None) -> dict:
    g = read_ply(splat / "gaussians.ply")
    app = load_appearance(splat / "appearance.json")
    cams = st.schemas.load(poses / "cameras.json", st.schemas.Cameras, "splat")
    train_idx, held_idx = st.split_holdout(len(cams.frames), cfg.holdout_fraction, cfg.holdout_gap)
    imgs, K, c2ws = st._load_images(cams, poses, held_idx, cfg.eval_width)
    regions = ("background", "edges", "interior")
    sq = {r: 0.0 for r in regions}
    n_px, per_view, raw, gain, aff, ceil, tiles = 0, [], [], [], [], [], []
    for v in range(len(imgs)):
        t = imgs[v].astype(np.float64) / 255
        h, w = t.shape[:2]
        out, rgb = st._render_rgb(g, app, K, c2ws[v], w, h)
        rgb = rgb.astype(np.float64)
        m = np.clip(rgb * matched_gain(rgb, t), 0, 1)
        raw.append(_psnr(rgb, t))
        gain.append(_psnr(m, t))
        aff.append(_psnr(_affine(rgb, t), t))
        tw = cfg.train_width
        small = cv2.resize(imgs[v], (tw, round(h * tw / w)), interpolation=cv2.INTER_AREA)
        back = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float64) / 255
        ceil.append(_psnr(back, t))
        err = ((m - t) ** 2).sum(-1)
        gray = cv2.cvtColor(imgs[v], cv2.COLOR_RGB2GRAY).astype(np.float64)
        grad = np.hypot(cv2.Sobel(gray, cv2.CV_64F, 1, 0), cv2.Sobel(gray, cv2.CV_64F, 0, 1))
        bg = np.asarray(out.alpha) < 0.5
        edges = (grad >= np.percentile(grad, 90)) & ~bg
        masks = {"background": bg, "edges": edges, "interior": ~bg & ~edges}
        for r in regions:
            sq[r] += float(err[masks[r]].sum())
        n_px += err.size
        per_view.append({"frame": held_idx[v], "psnr_gain": round(gain[-1], 2), "psnr_raw": round(raw[-1], 2),
                         "background_px": round(float(bg.mean()), 3)})  # fmt: skip
        if png is not None:
            e = np.clip(np.sqrt(err / 3) * 4, 0, 1)
            tiles.append(np.concatenate([t, m, np.repeat(e[..., None], 3, -1)], 1))
    total = sum(sq.values())
    mse = total / (3 * n_px)
    res = {
        "splat": str(splat),
        "views": len(imgs),
        "psnr_raw": round(float(np.mean(raw)), 3),
        "psnr_gain": round(float(np.mean(gain)), 3),
        "psnr_affine": round(float(np.mean(aff)), 3),
        "share": {r: round(sq[r] / total, 3) for r in regions},
        "psnr_if_perfect": {
            r: round(float(np.mean(gain)) + 10 * np.log10(mse / max((total - sq[r]) / (3 * n_px), 1e-12)), 2)
            for r in regions
        },
        "resample_ceiling_db": round(float(np.mean(ceil)), 2),
        "train_width": cfg.train_width,
        "per_view": per_view,
    }
    if png is not None:
        sheet = (np.concatenate(tiles, 0) * 255).astype(np.uint8)
        cv2.imwrite(str(png), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--splat", type=Path, required=True, help="folder with gaussians.ply, appearance.json")
    ap.add_argument("--poses", type=Path, required=True, help="data/poses/<scene>")
    ap.add_argument("--scene", default="cucumber_basket_s0")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--set", action="append", default=[], help="Hydra override (e.g. splat.eval_width=344)")
    ap.add_argument("--png", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = as_dataclass(st.SplatStageConfig, compose(a.scene, a.profile, a.set).splat)
    res = analyse(a.splat, a.poses, cfg, a.png)
    print(json.dumps(res))
    if a.json:
        a.json.write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
