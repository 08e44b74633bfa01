"""Fitting 2D Gaussian surfels to posed images (2DGS-style), and evaluating a fit.

``fit(images, K, c2ws, init_points, init_colors, cfg) -> Gaussians``

Loss: (1 - lambda) L1 + lambda (1 - SSIM), plus after a warm-up the 2DGS regularisers: normal
consistency (rendered normals vs normals of the rendered depth) and depth distortion. Adam with
per-parameter learning rates (position LR scaled by the scene radius, decayed exponentially).
Adaptive density control as in 3DGS: clone small / split large surfels with large screen-space
position gradients, prune transparent ones, never above ``max_gaussians``. A checkpoint (tensors
only) is written every ``checkpoint_every`` iterations; a fit started with the same checkpoint
folder resumes from it and ends bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from pwtf.io import StageError, atomic_path

from .appearance import Appearance, fold_mean_gain
from .model import Gaussians, from_points
from .render import render

STAGE = "splat"
CKPT_NAME = "splat_checkpoint.pt"
# config fields that may change between an interrupted fit and its resumption
_RESUME_IGNORES = ("iterations", "progress", "num_threads", "checkpoint_dir", "checkpoint_every")


@dataclass
class SplatTrainConfig:
    """How a splat fit runs. Learning rates follow 3DGS/2DGS defaults unless noted."""

    iterations: int = 3000
    """Optimisation steps, one training view per step."""
    seed: int = 0
    """Seeds the view order and the split sampling."""
    num_threads: int = 1
    """torch.set_num_threads for the fit: one thread beat two on the project's 2-core machines."""
    backend: str = "auto"
    """Differentiable renderer backend: "torch" (CPU/CUDA, the reference), "numba" (CPU: compiled
    forward and backward per pair, same rules and gradients as torch; on cucumber_basket_s0's default
    fit 2.3x less CPU per step) or "auto" (numba on CPU where installed, else torch). gsplat has its
    own trainer needs."""
    device: str = "cpu"
    """Where tensors live ("cpu" or "cuda")."""
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Colour behind the surfels, in training and evaluation."""
    max_per_pixel: int = 256
    """Per-pixel cap on composited surfels (renderer)."""
    sh_degree: int = 0
    """Highest SH degree; raised by one every ``sh_increase_every`` steps from 0."""
    sh_increase_every: int = 1000
    """Steps between SH degree increases."""
    init_opacity: float = 0.1
    """Opacity of the initial surfels."""
    init_scale_factor: float = 1.0
    """Initial disc scale = this x RMS distance to the 3 nearest initial points."""
    init_normals: str = "pca"
    """Initial disc orientation: "random", "up" (+z, tabletops) or "pca" (tangent to the points;
    vs random, 300 steps on a pybullet tabletop: +0.6 dB held-out, median depth error 10.5 -> 6.8 mm)."""
    lr_means: float = 1.6e-3
    """Position LR at step 0, times the scene radius. 10x 3DGS's value (tuned for 30k steps): in
    300-step fits it gained +2.0 dB held-out on a synthetic scene and +0.7 dB on a pybullet one."""
    lr_means_final: float = 1.6e-5
    """Position LR at the last step, times the scene radius (exponential decay in between)."""
    lr_quats: float = 1e-3
    """Rotation LR."""
    lr_scales: float = 5e-3
    """Log-scale LR."""
    lr_opacity: float = 5e-2
    """Opacity-logit LR."""
    lr_sh_dc: float = 2.5e-3
    """Base colour LR."""
    lr_sh_rest: float = 2.5e-3 / 20
    """Higher-order SH LR."""
    ssim_lambda: float = 0.2
    """Weight of (1 - SSIM) against L1."""
    normal_lambda: float = 0.05
    """Weight of the 2DGS normal-consistency term."""
    dist_lambda: float = 100.0
    """Weight of the depth-distortion term; our distortion is in metres^2 (2DGS used NDC depth)."""
    depth_ratio: float = 0.0
    """Depth the normal term differentiates: 0 = expected depth, 1 = median depth."""
    reg_from_iter: int = 300
    """Warm-up: the regularisers start at this step."""
    densify_from_iter: int = 100
    """First step of adaptive density control."""
    densify_until_iter: int = 1500
    """Last step of adaptive density control."""
    densify_every: int = 100
    """Steps between density-control rounds."""
    densify_grad_threshold: float = 2e-4
    """Mean screen-space position gradient (3DGS units: d loss / d NDC) above which surfels grow."""
    percent_dense: float = 0.01
    """Surfels larger than this x scene radius are split, smaller ones cloned."""
    max_gaussians: int = 20000
    """Budget: density control never grows the model past this many surfels."""
    prune_opacity: float = 0.005
    """Surfels below this opacity are pruned at each density-control round."""
    prune_scale: float = 0.1
    """Surfels larger than this x scene radius are pruned (floaters), from the 2nd round on."""
    learn_background: bool = False
    """Optimise the background (starting from ``background``) instead of keeping it fixed."""
    bg_sh_degree: int = 0
    """SH degree of the learned background as a function of the world ray direction (0 = one
    colour; needs ``learn_background``)."""
    lr_background: float = 5e-3
    """Background SH LR."""
    exposure: bool = False
    """Learn one gain per training frame and channel (auto-exposure, white balance); the mean is
    folded into the colours after the fit (see pwtf.splat.appearance)."""
    lr_exposure: float = 2e-2
    """Log-gain LR (each frame's gain only moves on the steps that render it)."""
    clamp_render: bool = False
    """Clamp the rendered frame to [0,1] in the loss, as the camera clips (saturated pixels then
    pull no colour above white)."""
    hull_alpha_lambda: float = 0.0
    """Weight of an opacity prior: inside the image of the initial points' convex hull (eroded by
    ``hull_erode_px``) the render should be opaque, mean (1 - alpha) there is added to the loss from
    ``hull_alpha_from_iter`` on. A learned background the colour of a textureless surface (white
    board squares on a white backdrop) otherwise lets the fit leave that surface transparent.
    0 = off."""
    hull_erode_px: int = 2
    """Pixels trimmed off each view's hull mask (its edge is the least certain)."""
    hull_alpha_from_iter: int = 100
    """First step of the opacity prior."""
    coarse_until_iter: int = 0
    """Coarse-to-fine: steps before this one train on the images shrunk by ``coarse_factor`` (area
    average, intrinsics scaled), a step there costing a fraction of a full-size one (the resolution
    schedule of nerfstudio's splatfacto, ``num_downscales`` / ``resolution_schedule``). 0 = off."""
    coarse_factor: int = 2
    """Integer shrink factor of the coarse steps."""
    checkpoint_dir: str | None = None
    """Folder for the resumable checkpoint; None disables checkpoints."""
    checkpoint_every: int = 500
    """Steps between checkpoints."""
    progress: bool = True
    """Show a tqdm bar with loss and PSNR."""


# --- image metrics ------------------------------------------------------------------------------
def _gauss_window(size: int = 11, sigma: float = 1.5, dtype=torch.float32, device="cpu") -> Tensor:
    """(size,) normalised 1-D Gaussian: the 2-D SSIM window is its outer product."""
    x = torch.arange(size, dtype=dtype, device=device) - (size - 1) / 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    return g / g.sum()


def ssim(a: Tensor, b: Tensor) -> Tensor:
    """Mean SSIM of two (H,W,3) images in [0,1] (11x11 Gaussian window, sigma 1.5, valid region).

    The window is separable, so the five local moments are filtered in one grouped call per axis
    (11 + 11 taps instead of 121: the 2-D convolutions were ~1/3 of a CPU training step)."""
    x, y = a.permute(2, 0, 1), b.permute(2, 0, 1)
    maps = torch.cat([x, y, x * x, y * y, x * y])[None]  # (1,15,H,W)
    g = _gauss_window(dtype=a.dtype, device=a.device)
    c = maps.shape[1]
    f = F.conv2d(maps, g.view(1, 1, -1, 1).repeat(c, 1, 1, 1), groups=c)
    f = F.conv2d(f, g.view(1, 1, 1, -1).repeat(c, 1, 1, 1), groups=c)[0]
    mx, my, exx, eyy, exy = f[0:3], f[3:6], f[6:9], f[9:12], f[12:15]
    sxx, syy, sxy = exx - mx * mx, eyy - my * my, exy - mx * my
    c1, c2 = 0.01**2, 0.03**2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    return s.mean()


def psnr(a: Tensor, b: Tensor) -> float:
    mse = float(((a - b) ** 2).mean())
    return float("inf") if mse == 0 else -10.0 * math.log10(mse)


def depth_normals(depth: Tensor, K: Tensor, c2w: Tensor) -> Tensor:
    """(H,W) depth -> (H,W,3) world normals facing the camera (central differences; border = 0)."""
    H, W = depth.shape
    v, u = torch.meshgrid(
        torch.arange(H, dtype=depth.dtype, device=depth.device),
        torch.arange(W, dtype=depth.dtype, device=depth.device),
        indexing="ij",
    )
    rays = torch.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], torch.ones_like(u)], -1)
    pts = (rays * depth[..., None]) @ c2w[:3, :3].T + c2w[:3, 3]
    dx = pts[1:-1, 2:] - pts[1:-1, :-2]
    dy = pts[2:, 1:-1] - pts[:-2, 1:-1]
    n = -torch.linalg.cross(dx, dy, dim=-1)  # right x down points away from the camera
    n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return F.pad(n.permute(2, 0, 1), (1, 1, 1, 1)).permute(1, 2, 0)


# --- inputs ---------------------------------------------------------------------------------
def _prep_views(images, K, c2ws, device, dtype=torch.float32):
    imgs = torch.as_tensor(np.asarray(images))
    if imgs.ndim != 4 or imgs.shape[-1] != 3:
        raise StageError(STAGE, f"images must be (V,H,W,3), got {tuple(imgs.shape)}")
    imgs = imgs.to(dtype) / 255.0 if imgs.dtype == torch.uint8 else imgs.to(dtype)
    V = imgs.shape[0]
    Ks = torch.as_tensor(np.asarray(K), dtype=dtype)
    Ks = Ks.expand(V, 3, 3) if Ks.ndim == 2 else Ks
    cams = torch.as_tensor(np.asarray(c2ws), dtype=dtype)
    if Ks.shape != (V, 3, 3) or cams.shape != (V, 4, 4):
        raise StageError(STAGE, f"need one K (3,3) or (V,3,3) and c2ws (V,4,4) for V={V} images")
    return imgs.to(device), Ks.to(device), cams.to(device)


def _coarse_views(imgs: Tensor, Ks: Tensor, f: int) -> tuple[Tensor, Tensor]:
    """Images (V,H,W,3) area-averaged by ``f`` (cropped to a multiple of f) and their intrinsics
    (pixel centres at integers: c' = (c + 0.5) / f - 0.5)."""
    V, H, W, _ = imgs.shape
    h, w = H // f, W // f
    small = F.avg_pool2d(imgs[:, : h * f, : w * f].permute(0, 3, 1, 2), f).permute(0, 2, 3, 1).contiguous()
    K2 = Ks.clone()
    K2[:, :2, :2] /= f
    K2[:, :2, 2] = (Ks[:, :2, 2] + 0.5) / f - 0.5
    return small, K2


# --- density control --------------------------------------------------------------------------
_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh_dc", "sh_rest")


def _make_optimizer(g: Gaussians, cfg: SplatTrainConfig, radius: float) -> torch.optim.Adam:
    lrs = {
        "means": cfg.lr_means * radius,
        "quats": cfg.lr_quats,
        "log_scales": cfg.lr_scales,
        "opacity_logits": cfg.lr_opacity,
        "sh_dc": cfg.lr_sh_dc,
        "sh_rest": cfg.lr_sh_rest,
    }
    groups = [{"params": [getattr(g, n)], "lr": lrs[n], "name": n} for n in _NAMES]
    return torch.optim.Adam(groups, lr=0.0, eps=1e-15)


def _rebuild(g: Gaussians, opt: torch.optim.Adam, src: Tensor, new_values: dict[str, Tensor], oid: Tensor):
    """Swap every parameter for ``new_values[name]`` (M,...); rows with src >= 0 keep the Adam
    moments of old row ``src``, new rows (src < 0) start from zero moments."""
    keep = src >= 0
    fields = {}
    for group in opt.param_groups:
        name = group["name"]
        old = group["params"][0]
        new = new_values[name].detach().clone().requires_grad_(True)
        state = opt.state.pop(old, None)
        if state:
            for key in ("exp_avg", "exp_avg_sq"):
                moment = torch.zeros_like(new)
                moment[keep] = state[key][src[keep]]
                state[key] = moment
            opt.state[new] = state
        group["params"][0] = new
        fields[name] = new
    return Gaussians(**fields, object_id=oid)


def _densify(g, opt, grad_acc, grad_cnt, cfg, radius, gen, prune_big: bool):
    with torch.no_grad():
        n = len(g)
        grads = grad_acc / grad_cnt.clamp_min(1)
        max_scale = g.scales.max(1).values
        big = max_scale > cfg.percent_dense * radius
        grow = grads >= cfg.densify_grad_threshold
        room = max(0, cfg.max_gaussians - n)
        cand = torch.nonzero(grow).squeeze(1)
        if len(cand) > room:  # spend the budget on the largest gradients
            cand = cand[torch.argsort(grads[cand], descending=True)[:room]]
        clone = cand[~big[cand]]
        split = cand[big[cand]]
        vals = {k: getattr(g, k) for k in _NAMES}
        # a split replaces a surfel by two samples drawn on its disc, each 1/1.6 the size
        rot = g.rotations[split]
        s = g.scales[split]
        offs = []
        for _ in range(2):
            uv = torch.randn(len(split), 2, generator=gen, dtype=g.dtype).to(g.device) * s
            offs.append(g.means[split] + rot[:, :, 0] * uv[:, :1] + rot[:, :, 1] * uv[:, 1:])
        pieces = {k: [v, v[clone], v[split], v[split]] for k, v in vals.items()}
        pieces["means"][2], pieces["means"][3] = offs
        shrunk = g.log_scales[split] - math.log(1.6)
        pieces["log_scales"][2] = pieces["log_scales"][3] = shrunk
        new_vals = {k: torch.cat(p) for k, p in pieces.items()}
        oid = torch.cat([g.object_id, g.object_id[clone], g.object_id[split], g.object_id[split]])
        src = torch.cat([torch.arange(n), clone.cpu(), torch.full((2 * len(split),), -1)]).to(g.device)
        # prune: transparent, split parents, and (later rounds) huge surfels
        drop = torch.zeros(len(src), dtype=torch.bool, device=g.device)
        drop[split] = True
        drop |= torch.sigmoid(new_vals["opacity_logits"]) < cfg.prune_opacity
        if prune_big:
            drop |= torch.exp(new_vals["log_scales"]).max(1).values > cfg.prune_scale * radius
        if bool(drop.all()):
            drop[:] = False  # never prune everything: an empty model cannot recover
        keep = ~drop
        new_vals = {k: v[keep] for k, v in new_vals.items()}
        g = _rebuild(g, opt, src[keep], new_vals, oid[keep])
        return g, len(clone), len(split), int(drop.sum())


# --- checkpoints ------------------------------------------------------------------------------
def _config_dict(cfg: SplatTrainConfig) -> dict:
    d = dataclasses.asdict(cfg)
    for k in _RESUME_IGNORES:
        d.pop(k, None)
    d["background"] = list(d["background"])
    return d


def _save_checkpoint(
    path: Path, it, g, opt, grad_acc, grad_cnt, gen, cfg, order, rounds, app=None, times=None
):
    """``times``: (wall s, CPU s) the fit has taken so far over every run that led to this
    checkpoint (None each when a run resumed from a checkpoint written before they were kept)."""
    wall, cpu = times if times is not None else (None, None)
    state = {
        "fit_time_s": wall,
        "fit_cpu_s": cpu,
        "appearance": app.state_dict() if app is not None else {},
        "appearance_optimizer": app.optimizer.state_dict() if app is not None and app.optimizer else {},
        "iteration": it,
        "order": list(order),
        "rounds": rounds,
        "gaussians": g.state_dict(),
        "optimizer": opt.state_dict(),
        "grad_acc": grad_acc.cpu(),
        "grad_cnt": grad_cnt.cpu(),
        "generator": gen.get_state(),
        "torch_rng": torch.get_rng_state(),
        "config": _config_dict(cfg),
    }
    with atomic_path(path, STAGE) as tmp:
        torch.save(state, tmp)


def _load_checkpoint(path: Path, cfg: SplatTrainConfig):
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable checkpoint gets the same advice
        raise StageError(
            STAGE, f"cannot read the splat checkpoint: {exc}", path, "delete it to start over"
        ) from exc
    saved, now = state.get("config", {}), _config_dict(cfg)
    diff = sorted(k for k in set(saved) | set(now) if saved.get(k) != now.get(k))
    if diff:
        raise StageError(
            STAGE,
            f"checkpoint was written with a different config ({', '.join(diff)})",
            path,
            "delete the checkpoint folder or rerun with the config it was written with",
        )
    return state


# --- the fit -------------------------------------------------------------------------------------
def scene_radius(c2ws: Tensor, points: np.ndarray) -> float:
    """1.1 x the largest camera distance from the camera centroid (3DGS's 'spatial_lr_scale')."""
    centres = c2ws[:, :3, 3]
    r = float((centres - centres.mean(0)).norm(dim=1).max()) * 1.1
    if r < 1e-6:  # a single camera: use the point cloud's size instead
        pts = np.asarray(points, float)
        r = float(np.linalg.norm(pts - pts.mean(0), axis=1).max()) * 1.1
    return max(r, 1e-6)


def fit(
    images,
    K,
    c2ws,
    init_points,
    init_colors,
    cfg: SplatTrainConfig | None = None,
    *,
    callback: Callable[[int, dict], None] | None = None,
    history: list | None = None,
    timing: dict | None = None,
) -> Gaussians:
    """Fit surfels to posed images.

    Args:
        images: (V,H,W,3) float in [0,1] or uint8.
        K: (3,3) or (V,3,3) intrinsics (pixel centres at integer coordinates).
        c2ws: (V,4,4) camera-to-world, OpenCV axes.
        init_points: (N,3) initial surfel centres (e.g. SfM points), world frame.
        init_colors: (N,3) their colours, [0,1] floats or uint8.
        cfg: training settings.
        callback: called after each step with (iteration, stats); raising from it stops the fit
            (the last checkpoint survives).
        history: if given, gets one stats dict appended per step.
        timing: if given, gets what the runs before this one took when it resumed from a
            checkpoint: ``resumed_from_iteration`` (0 = a fresh fit), ``earlier_fit_time_s`` and
            ``earlier_fit_cpu_s`` (wall and CPU seconds up to the checkpoint, summed over every
            run that led to it; 0 for a fresh fit, None from a checkpoint written before they
            were kept). Time a run spent after its last checkpoint is lost with its iterations.

    Returns:
        The fitted :class:`Gaussians` (detached, on ``cfg.device``).
    """
    return fit_scene(
        images, K, c2ws, init_points, init_colors, cfg, callback=callback, history=history, timing=timing
    )[0]


def fit_scene(
    images,
    K,
    c2ws,
    init_points,
    init_colors,
    cfg: SplatTrainConfig | None = None,
    *,
    callback=None,
    history=None,
    timing=None,
) -> tuple[Gaussians, Appearance]:
    """:func:`fit`, also returning the learned :class:`Appearance` (background, per-frame gains;
    the gains' mean already folded into the surfel colours and background)."""
    cfg = cfg or SplatTrainConfig()
    prev_threads = torch.get_num_threads()
    torch.set_num_threads(max(1, int(cfg.num_threads)))
    try:
        return _fit(images, K, c2ws, init_points, init_colors, cfg, callback, history, timing)
    finally:
        torch.set_num_threads(prev_threads)


class _AppearanceState:
    """Trainable appearance: background SH (one tensor each) and one (3,) log gain per view (so
    Adam moves a view's gain only on the steps that render it)."""

    def __init__(self, cfg: SplatTrainConfig, V: int, dev):
        self.active = bool(cfg.learn_background or cfg.exposure)
        deg = cfg.bg_sh_degree if cfg.learn_background else 0
        a = Appearance.create(cfg.background, deg, 0, device=dev)
        self.bg_dc, self.bg_rest = a.bg_dc, a.bg_rest
        self.gains = [torch.zeros(3, device=dev) for _ in range(V if cfg.exposure else 0)]
        groups = []
        if cfg.learn_background:
            self.bg_dc.requires_grad_(True)
            self.bg_rest.requires_grad_(True)
            groups.append({"params": [self.bg_dc, self.bg_rest], "lr": cfg.lr_background})
        if self.gains:
            for t in self.gains:
                t.requires_grad_(True)
            groups.append({"params": self.gains, "lr": cfg.lr_exposure})
        self.optimizer = torch.optim.Adam(groups, lr=0.0, eps=1e-15) if groups else None

    def appearance(self) -> Appearance:
        lg = torch.stack(self.gains) if self.gains else self.bg_dc.new_zeros(0, 3)
        return Appearance(self.bg_dc, self.bg_rest, lg)

    def state_dict(self) -> dict:
        return self.appearance().state_dict()

    def load(self, state: dict, opt_state: dict):
        with torch.no_grad():
            self.bg_dc.copy_(state["bg_dc"])
            self.bg_rest.copy_(state["bg_rest"])
            for i, t in enumerate(self.gains):
                t.copy_(state["log_gains"][i])
        if self.optimizer is not None and opt_state:
            self.optimizer.load_state_dict(opt_state)


def hull_masks(points, Ks: Tensor, cams: Tensor, W: int, H: int, erode_px: int = 2) -> Tensor:
    """(V,H,W) bool: pixels inside the projected convex hull of ``points`` (N,3) in each view
    (points behind a camera are left out), eroded by ``erode_px``."""
    import cv2

    pts = np.asarray(points, float)
    out = np.zeros((len(cams), H, W), np.uint8)
    kernel = np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8) if erode_px > 0 else None
    for v in range(len(cams)):
        c2w = cams[v].detach().cpu().double().numpy()
        Kv = Ks[v].detach().cpu().double().numpy()
        pc = (pts - c2w[:3, 3]) @ c2w[:3, :3]
        pc = pc[pc[:, 2] > 1e-3]
        if len(pc) < 3:
            continue
        uv = pc @ Kv.T
        uv = uv[:, :2] / uv[:, 2:]
        uv = uv[np.isfinite(uv).all(1) & (np.abs(uv) < 1e5).all(1)]
        if len(uv) < 3:
            continue
        hull = cv2.convexHull(np.round(uv).astype(np.int32))
        cv2.fillConvexPoly(out[v], hull, 1)
        if kernel is not None:
            out[v] = cv2.erode(out[v], kernel)
    return torch.from_numpy(out.astype(bool)).to(cams.device)


def _auto_backend(device: str) -> str:
    if torch.device(device).type != "cpu":
        return "torch"
    try:
        import numba  # noqa: F401
    except ImportError:
        return "torch"
    return "numba"


def _fit(images, K, c2ws, init_points, init_colors, cfg, callback, history, timing):
    from tqdm.auto import tqdm

    t_run, c_run = time.perf_counter(), time.process_time()

    if cfg.backend == "auto":
        cfg = dataclasses.replace(cfg, backend=_auto_backend(cfg.device))
    if cfg.backend not in ("torch", "numba", "gsplat"):
        raise StageError(
            STAGE,
            f"splat training needs a differentiable backend ('torch', 'numba' or 'gsplat'), not {cfg.backend!r}",
        )
    dev = torch.device(cfg.device)
    imgs, Ks, cams = _prep_views(images, K, c2ws, dev)
    V, H, W, _ = imgs.shape
    hulls = hull_masks(init_points, Ks, cams, W, H, cfg.hull_erode_px) if cfg.hull_alpha_lambda > 0 else None
    coarse = None
    if cfg.coarse_until_iter > 0 and cfg.coarse_factor > 1:
        coarse = _coarse_views(imgs, Ks, int(cfg.coarse_factor))
        cH, cW = coarse[0].shape[1:3]
        c_hulls = None
        if hulls is not None:
            c_hulls = hull_masks(init_points, coarse[1], cams, cW, cH, max(0, cfg.hull_erode_px // 2))
        coarse = coarse + (c_hulls,)
    radius = scene_radius(cams.cpu(), init_points)
    gen = torch.Generator().manual_seed(cfg.seed)
    g = from_points(
        init_points,
        init_colors,
        normals=cfg.init_normals,
        opacity=cfg.init_opacity,
        sh_degree=cfg.sh_degree,
        scale_factor=cfg.init_scale_factor,
        seed=cfg.seed,
        device=dev,
    ).requires_grad_()
    opt = _make_optimizer(g, cfg, radius)
    grad_acc = torch.zeros(len(g), device=dev)
    grad_cnt = torch.zeros(len(g), device=dev)
    start, rounds = 0, 0
    order: list[int] = []
    earlier: tuple[float | None, float | None] = (0.0, 0.0)
    ckpt = Path(cfg.checkpoint_dir) / CKPT_NAME if cfg.checkpoint_dir else None
    app = _AppearanceState(cfg, V, dev)
    black = (0.0, 0.0, 0.0)
    if ckpt is not None and ckpt.is_file():
        state = _load_checkpoint(ckpt, cfg)
        g = Gaussians.from_state_dict(state["gaussians"]).to(dev).requires_grad_()
        opt = _make_optimizer(g, cfg, radius)
        opt.load_state_dict(state["optimizer"])
        grad_acc, grad_cnt = state["grad_acc"].to(dev), state["grad_cnt"].to(dev)
        gen.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        start, rounds, order = int(state["iteration"]), int(state["rounds"]), list(state["order"])
        earlier = (state.get("fit_time_s"), state.get("fit_cpu_s"))  # None each in older checkpoints
        if app.active:
            app.load(state["appearance"], state.get("appearance_optimizer", {}))
    if timing is not None:
        timing.update(
            resumed_from_iteration=start, earlier_fit_time_s=earlier[0], earlier_fit_cpu_s=earlier[1]
        )
    means_lr0, means_lr1 = cfg.lr_means * radius, cfg.lr_means_final * radius
    bar = tqdm(
        range(start, cfg.iterations),
        initial=start,
        total=cfg.iterations,
        disable=not cfg.progress,
        desc="splat",
    )
    for it in bar:
        # learning-rate schedule and SH degree for this step
        t = it / max(1, cfg.iterations - 1)
        for group in opt.param_groups:
            if group["name"] == "means":
                group["lr"] = math.exp((1 - t) * math.log(means_lr0) + t * math.log(max(means_lr1, 1e-20)))
        degree = min(cfg.sh_degree, it // max(1, cfg.sh_increase_every))
        # view order: a fresh permutation per epoch, from a generator that checkpoints restore
        if not order:
            order = torch.randperm(V, generator=gen).tolist()
        v = order.pop()
        view = g
        if g.sh_rest.shape[1] and degree < cfg.sh_degree:
            view = g.replace(sh_rest=g.sh_rest[:, : (degree + 1) ** 2 - 1])
        if coarse is not None and it < cfg.coarse_until_iter:
            s_imgs, s_Ks, s_hulls = coarse
        else:
            s_imgs, s_Ks, s_hulls = imgs, Ks, hulls
        sH, sW = s_imgs.shape[1:3]
        out = render(view, s_Ks[v], cams[v], sW, sH, backend=cfg.backend,
                     background=black if app.active else cfg.background,
                     max_per_pixel=cfg.max_per_pixel)  # fmt: skip
        gt = s_imgs[v]
        pred = out.rgb
        if app.active:
            pred = app.appearance().composite(pred, out.alpha, s_Ks[v], cams[v], v if app.gains else None)
        if cfg.clamp_render:
            pred = pred.clamp(0, 1)
        l1 = (pred - gt).abs().mean()
        s = ssim(pred, gt)
        loss = (1 - cfg.ssim_lambda) * l1 + cfg.ssim_lambda * (1 - s)
        stats = {"iteration": it, "l1": float(l1.detach()), "ssim": float(s.detach())}
        if s_hulls is not None and it >= cfg.hull_alpha_from_iter and bool(s_hulls[v].any()):
            hull_loss = (1 - out.alpha[s_hulls[v]]).mean()
            loss = loss + cfg.hull_alpha_lambda * hull_loss
            stats["hull_alpha"] = float(hull_loss.detach())
        if it >= cfg.reg_from_iter and (cfg.normal_lambda > 0 or cfg.dist_lambda > 0):
            surf_depth = (1 - cfg.depth_ratio) * out.depth + cfg.depth_ratio * out.median_depth
            n_surf = depth_normals(surf_depth, s_Ks[v], cams[v]) * out.alpha.detach()[..., None]
            normal_loss = (1 - (out.normals * n_surf).sum(-1))[1:-1, 1:-1].mean()
            dist_loss = out.distortion.mean()
            loss = loss + cfg.normal_lambda * normal_loss + cfg.dist_lambda * dist_loss
            stats.update(normal=float(normal_loss.detach()), distortion=float(dist_loss.detach()))
        if not torch.isfinite(loss):
            raise StageError(
                STAGE,
                f"splat loss became {float(loss.detach())} at iteration {it} (view {v})",
                cfg.checkpoint_dir,
                "lower the learning rates (lr_means, lr_opacity) or check the images and cameras for NaNs",
            )
        loss.backward()
        stats["loss"] = float(loss.detach())
        stats["psnr"] = psnr(pred.detach(), gt)
        grad = g.means.grad
        if grad is not None and cfg.densify_from_iter <= it < cfg.densify_until_iter:
            with torch.no_grad():
                # screen-space gradient proxy, 3DGS units: |dL/dmu| * depth / f * W/2
                vis = out.visible if out.visible is not None else grad.norm(dim=1) > 0
                w2c = torch.linalg.inv(cams[v])
                z = (g.means[vis] @ w2c[:3, :3].T + w2c[:3, 3])[:, 2].clamp_min(1e-6)
                grad_acc[vis] += grad[vis].norm(dim=1) * z / s_Ks[v][0, 0] * (sW / 2)
                grad_cnt[vis] += 1
        opt.step()
        opt.zero_grad(set_to_none=True)
        if app.optimizer is not None:
            app.optimizer.step()
            app.optimizer.zero_grad(set_to_none=True)
        step = it + 1
        if (
            cfg.densify_from_iter < step <= cfg.densify_until_iter
            and step % cfg.densify_every == 0
            and step != cfg.iterations
        ):
            g, n_clone, n_split, n_pruned = _densify(g, opt, grad_acc, grad_cnt, cfg, radius, gen, rounds > 0)
            rounds += 1
            grad_acc = torch.zeros(len(g), device=dev)
            grad_cnt = torch.zeros(len(g), device=dev)
            stats.update(cloned=n_clone, split=n_split, pruned=n_pruned)
        stats["n"] = len(g)
        if history is not None:
            history.append(stats)
        if it % 10 == 0 or step == cfg.iterations:
            bar.set_postfix(loss=f"{stats['loss']:.4f}", psnr=f"{stats['psnr']:.2f}", n=len(g))
        if ckpt is not None and (step % cfg.checkpoint_every == 0 or step == cfg.iterations):
            so_far = (time.perf_counter() - t_run, time.process_time() - c_run)
            times = tuple(None if e is None else float(e) + t for e, t in zip(earlier, so_far))
            _save_checkpoint(ckpt, step, g, opt, grad_acc, grad_cnt, gen, cfg, order, rounds, app, times)
        if callback is not None:
            callback(it, stats)
    bar.close()
    return fold_mean_gain(g.detach(), app.appearance().detach())


# --- evaluation --------------------------------------------------------------------------------
@torch.no_grad()
def evaluate(
    gaussians: Gaussians,
    images,
    K,
    c2ws,
    depths=None,
    *,
    backend: str = "torch",
    background=(0.0, 0.0, 0.0),
    appearance: Appearance | None = None,
    match_exposure: bool = False,
) -> dict:
    """PSNR / SSIM per view and averaged; with ``depths`` (V,H,W, metres, 0 or inf = unknown) also
    the median-depth error on pixels where both the truth and the render (alpha >= 0.5) have depth.

    ``appearance`` (from :func:`fit_scene`) supplies the background per ray instead of
    ``background``. ``match_exposure``: each frame's render is first scaled by its per-channel
    least-squares gain (a frame not trained on has no learned exposure); ``psnr_raw`` is always
    the unscaled figure.

    Returns a dict: psnr, ssim (means), psnr_raw, psnr_per_view, ssim_per_view, gains, and when
    depths are given depth_abs_median, depth_abs_mean (metres), depth_coverage (fraction of valid
    truth pixels).
    """
    from .appearance import matched_gain

    imgs, Ks, cams = _prep_views(images, K, c2ws, gaussians.device, gaussians.dtype)
    V, H, W, _ = imgs.shape
    ps, ss, errs, cover, raw, gains = [], [], [], [], [], []
    for v in range(V):
        bg = background if appearance is None else (0.0, 0.0, 0.0)
        out = render(gaussians, Ks[v], cams[v], W, H, backend=backend, background=bg)
        rgb = out.rgb
        if appearance is not None:
            rgb = appearance.composite(rgb.to(appearance.bg_dc.device), out.alpha.to(appearance.bg_dc.device),
                                       Ks[v], cams[v]).to(imgs.device)  # fmt: skip
        rgb = rgb.clamp(0, 1)
        raw.append(psnr(rgb, imgs[v]))
        if match_exposure:
            gain = matched_gain(rgb.cpu().numpy(), imgs[v].cpu().numpy())
            gains.append([round(float(x), 4) for x in gain])
            rgb = (rgb * torch.as_tensor(gain, dtype=rgb.dtype, device=rgb.device)).clamp(0, 1)
        ps.append(psnr(rgb, imgs[v]))
        ss.append(float(ssim(rgb, imgs[v])))
        if depths is not None:
            d = torch.as_tensor(np.asarray(depths[v]), dtype=rgb.dtype, device=rgb.device)
            valid = torch.isfinite(d) & (d > 0)
            both = valid & (out.alpha >= 0.5) & (out.median_depth > 0)
            errs.append((out.median_depth - d)[both].abs().cpu())
            cover.append(float(both.sum()) / max(1, int(valid.sum())))
    res = {"psnr": float(np.mean(ps)), "ssim": float(np.mean(ss)), "psnr_raw": float(np.mean(raw)),
           "psnr_per_view": ps, "ssim_per_view": ss, "gains": gains}  # fmt: skip
    if depths is not None:
        e = torch.cat(errs) if errs else torch.zeros(0)
        res["depth_abs_median"] = float(e.median()) if len(e) else float("nan")
        res["depth_abs_mean"] = float(e.mean()) if len(e) else float("nan")
        res["depth_coverage"] = float(np.mean(cover))
    return res
