"""Synthetic scan: a handheld-like orbit video of a ground-truth world, plus its ground truth.

Output folder (written atomically as a whole)::

    out_dir/scan.mp4            the video (artefacts applied when enabled)
    out_dir/gt/world.json       pwtf.schemas.World, object assets under gt/objects/
    out_dir/gt/cameras.json     pwtf.schemas.Cameras: K of the undistorted pinhole, c2w per video frame
    out_dir/gt/distortion.json  only when lens distortion is on: OpenCV (k1, k2, p1, p2, k3)
    out_dir/gt/frames/NNNN.npz  a few frames: rgb (clean pinhole render), depth (m), mask (object
                                index into world.objects, -1 = nothing), names, K, c2w
    out_dir/contact_sheet.png   a grid of video frames
    out_dir/overview.png        the world seen from above the robot, robot included
    out_dir/metrics.json        frames, width, height, board_visible_fraction, settle_displacement_mm_max, ...
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as p

from pwtf import board as board_mod
from pwtf import geometry as G
from pwtf import schemas
from pwtf.io import StageError, atomic_path, write_json
from pwtf.schemas import CameraFrame, Cameras, World
from pwtf.synth import world as W
from pwtf.synth.scene import SceneConfig, check_config, generate_world

STAGE = "scan"


@dataclass
class ScanConfig:
    """How the handheld scan is filmed (conf/scan or the scene's profile)."""

    frames: int = 90
    """Video frames (60-120 for a real run; 24-36 in ci)."""
    width: int = 640
    """Image width, pixels (320 in ci)."""
    height: int = 480
    """Image height, pixels (240 in ci)."""
    fov_deg: float = 60.0
    """Horizontal field of view of the pinhole camera."""
    fps: float = 30.0
    """Video frame rate (only affects playback)."""
    target: tuple[float, float, float] = (0.36, 0.05, 0.0)
    """Point the operator keeps in view: between the board and the task objects."""
    radius_m: float = 0.75
    """Mean horizontal distance of the camera from ``target``."""
    radius_variation: float = 0.08
    """Relative slow variation of the radius along the orbit (walking in and out)."""
    height_m: float = 0.62
    """Mean camera height above the table top."""
    height_variation_m: float = 0.08
    """Amplitude of slow height changes (raising and lowering the phone)."""
    arc_deg: float = 360.0
    """How far around the table the operator walks."""
    start_deg: float = -60.0
    """Azimuth of the first frame, degrees from +x."""
    jitter_m: float = 0.008
    """Hand shake: smooth random position offset amplitude, metres."""
    jitter_deg: float = 1.2
    """Hand shake: smooth random aim and roll amplitude, degrees."""
    artefacts: bool = True
    """Master switch for the four image artefacts below (off: clean renders, for exact tests)."""
    noise: bool = True
    """Sensor noise: shot plus read noise."""
    noise_std: float = 2.5
    """Read noise standard deviation, grey levels."""
    motion_blur: bool = True
    """Blur along each frame's image motion."""
    shutter: float = 0.35
    """Fraction of the frame interval the shutter is open (blur length = shutter x motion)."""
    exposure: bool = True
    """Slow auto-exposure drift: a gain per frame."""
    exposure_range: tuple[float, float] = (0.8, 1.2)
    """Gain limits of the exposure drift."""
    distortion: bool = True
    """Mild radial lens distortion; coefficients go to gt/distortion.json."""
    k1: float = -0.04
    """Radial distortion coefficient k1 (OpenCV model)."""
    k2: float = 0.01
    """Radial distortion coefficient k2."""
    gt_frames: int = 4
    """How many evenly spaced frames get depth and instance masks in gt/frames."""
    board_square_m: float = 0.0
    """Overrides the scene's board square size when > 0 (small images need bigger squares)."""
    sheet_cols: int = 6
    """Contact sheet columns."""
    sheet_frames: int = 18
    """Frames shown on the contact sheet."""
    near: float = 0.05
    """Renderer near plane, metres."""
    far: float = 5.0
    """Renderer far plane, metres."""
    shadows: bool = True
    """Cast shadows in the renders (more realistic, about 1.5x slower)."""
    supersample: int = 2
    """Render this many times larger and average down (anti-aliasing; cost grows with its square)."""

    def nominal_K(self) -> np.ndarray:
        f = self.width / 2 / math.tan(math.radians(self.fov_deg) / 2)
        return G.intrinsics(f, f, (self.width - 1) / 2, (self.height - 1) / 2)


_IGNORED = {"scene": {"name", "kind", "capture"}, "scan": set()}
"""Keys of the pipeline's configs (pwtf.config) that filming does not use."""


def _plain(cfg) -> dict:
    try:
        from omegaconf import OmegaConf

        if OmegaConf.is_config(cfg):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:
        pass
    if dataclasses.is_dataclass(cfg):
        return dataclasses.asdict(cfg)
    if not isinstance(cfg, dict):
        raise StageError(STAGE, f"config must be a mapping, got {type(cfg).__name__}")
    return dict(cfg)


def coerce(cls, cfg, what: str):
    """A dataclass config from a dataclass, dict or OmegaConf node; unknown keys are errors.

    Accepts the pipeline's own layout (pwtf.config): ``scene.board.{inner_cols,inner_rows,square_m}``
    and ``scan.orbit_radius_m``/``scan.board_square_m`` are mapped onto this module's fields.
    """
    if isinstance(cfg, cls):
        return cfg
    if cfg is None:
        return cls()
    data = _plain(cfg)
    if what == "scene" and isinstance(data.get("board"), dict):
        b = data.pop("board")
        for src, dst in (
            ("inner_cols", "board_cols"),
            ("inner_rows", "board_rows"),
            ("square_m", "board_square_m"),
        ):
            if src in b:
                data.setdefault(dst, b[src])
    if what == "scan" and "orbit_radius_m" in data:
        data.setdefault("radius_m", data.pop("orbit_radius_m"))
    for k in _IGNORED[what]:
        data.pop(k, None)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise StageError(STAGE, f"unknown {what} key(s) {unknown}; known: {sorted(names)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**kw)


def check_scan(cfg: ScanConfig) -> None:
    for key in ("frames", "width", "height", "gt_frames", "supersample"):
        v = getattr(cfg, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "gt_frames" else 1):
            raise StageError(STAGE, f"scan.{key} must be a positive integer, got {v!r}")
    if cfg.width < 32 or cfg.height < 32:
        raise StageError(STAGE, f"scan resolution {cfg.width}x{cfg.height} is too small (>= 32x32)")
    if not 1.0 < cfg.fov_deg < 170.0:
        raise StageError(STAGE, f"scan.fov_deg must be in (1, 170), got {cfg.fov_deg}")


# ----------------------------------------------------------------------------- trajectory


def _smooth_noise(rng: np.random.Generator, n: int, dims: int, waves: int = 4) -> np.ndarray:
    """(n, dims) smooth random signal in about [-1, 1]: a few random low-frequency sines."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    out = np.zeros((n, dims))
    for _ in range(waves):
        freq = rng.uniform(0.5, 4.0, dims)
        phase = rng.uniform(0, 2 * np.pi, dims)
        out += np.sin(2 * np.pi * freq * t + phase) / waves
    return out * 1.6


def _rot(axis, angle) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(axis, float) * angle)[0]


def trajectory(cfg: ScanConfig, rng: np.random.Generator) -> list[np.ndarray]:
    """Camera-to-world (OpenCV) poses of a handheld orbit around ``cfg.target``."""
    n = cfg.frames
    target = np.asarray(cfg.target, float)
    s = np.linspace(0.0, 1.0, n, endpoint=cfg.arc_deg < 360.0)
    az = np.radians(cfg.start_deg + cfg.arc_deg * s)
    slow = _smooth_noise(rng, n, 2, waves=2)
    shake = _smooth_noise(rng, n, 6, waves=5)
    poses = []
    for i in range(n):
        r = cfg.radius_m * (1.0 + cfg.radius_variation * slow[i, 0])
        h = cfg.height_m + cfg.height_variation_m * slow[i, 1]
        eye = target + [r * math.cos(az[i]), r * math.sin(az[i]), h] + cfg.jitter_m * shake[i, :3]
        c2w = G.look_at(eye, target)
        # Aim and roll wobble of a hand-held phone.
        a = np.radians(cfg.jitter_deg) * shake[i, 3:]
        R = c2w[:3, :3] @ _rot([1, 0, 0], a[0]) @ _rot([0, 1, 0], a[1]) @ _rot([0, 0, 1], a[2])
        c2w[:3, :3] = R
        poses.append(c2w)
    return poses


# ----------------------------------------------------------------------------- rendering


@dataclass
class Render:
    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray


def _render_raw(client, K, c2w, width, height, near, far, shadows, light) -> Render:
    out = p.getCameraImage(
        width,
        height,
        G.pybullet_view_matrix(c2w),
        G.pybullet_projection_matrix(K, width, height, near, far),
        renderer=p.ER_TINY_RENDERER,
        shadow=int(shadows),
        lightDirection=list(light),
        lightAmbientCoeff=0.55,
        lightDiffuseCoeff=0.5,
        lightSpecularCoeff=0.05,
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client,
    )
    rgb = np.reshape(np.asarray(out[2], np.uint8), (height, width, 4))[..., :3].copy()
    z = np.reshape(np.asarray(out[3], np.float32), (height, width))
    seg = np.reshape(np.asarray(out[4], np.int64), (height, width))
    return Render(rgb, G.pybullet_depth_to_metric(z, near, far).astype(np.float32), seg)


def render(
    client: int,
    K: np.ndarray,
    c2w: np.ndarray,
    width: int,
    height: int,
    near=0.05,
    far=5.0,
    shadows: bool = True,
    light=(0.4, -0.3, 1.0),
    supersample: int = 1,
    exact_depth: bool = False,
) -> Render:
    """TinyRenderer image through pinhole ``K`` (as pybullet places it, see measure_pixel_offset).

    ``supersample`` > 1 renders s times larger and area-averages: TinyRenderer does no
    anti-aliasing, and jagged edges bias corner detection. Depth and segmentation then come from
    the large render's samples nearest each pixel centre (a quarter pixel off for s = 2) unless
    ``exact_depth`` asks for an extra pass at the output size.
    """
    s = int(supersample)
    if s <= 1:
        return _render_raw(client, K, c2w, width, height, near, far, shadows, light)
    Ks = K.copy()
    Ks[:2, :2] *= s
    # Output pixel u covers big pixels s*u .. s*u+s-1, centred at s*u + (s-1)/2.
    Ks[:2, 2] = s * K[:2, 2] + (s - 1) / 2
    big = _render_raw(client, Ks, c2w, width * s, height * s, near, far, shadows, light)
    rgb = cv2.resize(big.rgb, (width, height), interpolation=cv2.INTER_AREA)
    if exact_depth:
        fine = _render_raw(client, K, c2w, width, height, near, far, False, light)
        return Render(rgb, fine.depth, fine.seg)
    k = s // 2
    return Render(rgb, big.depth[k::s, k::s].copy(), big.seg[k::s, k::s].copy())


def measure_pixel_offset(width: int, height: int, K: np.ndarray, supersample: int = 1) -> np.ndarray:
    """Where TinyRenderer really puts points rendered with ``K``: the (du, dv) to add to K's centre.

    Renders 30 flat squares facing the camera, at random sub-pixel positions and sizes (a single
    square's rasterised centroid is quantised), and averages centroid minus ``project``.
    Measured: (0.5, -0.5) / supersample, i.e. TinyRenderer centres images at (W/2, H/2 - 1).
    """
    rng = np.random.default_rng(12345)
    cid = p.connect(p.DIRECT)
    try:
        c2w = G.look_at([0, 0, 1.0], [0, 0, 0], up=(0, 1, 0))
        fx, fy = K[0, 0], K[1, 1]
        cols, rows = 6, 5
        cell = min(width / cols, height / rows)
        centres = []
        for i in range(cols):
            for j in range(rows):
                u = (i + 0.5) * width / cols + rng.uniform(-0.5, 0.5)
                v = (j + 0.5) * height / rows + rng.uniform(-0.5, 0.5)
                half = (cell * rng.uniform(0.18, 0.28)) / fx
                # A point at depth 1 seen at pixel (u, v); project() below gives the exact target.
                c = [(u - K[0, 2]) / fx, -(v - K[1, 2]) / fy, 0.0]
                vs = p.createVisualShape(
                    p.GEOM_BOX, halfExtents=[half, half, 1e-4], rgbaColor=[1, 0, 0, 1], physicsClientId=cid
                )
                p.createMultiBody(0, -1, vs, basePosition=c, physicsClientId=cid)
                centres.append(c)
        r = render(cid, K, c2w, width, height, 0.05, 5.0, shadows=False, supersample=supersample)
        red = (r.rgb[..., 0].astype(float) - r.rgb[..., 1]) / 255.0
        n, lab = cv2.connectedComponents((red > 0.3).astype(np.uint8))
        uv, _ = G.project(np.array(centres), K, c2w)
        offsets = []
        for k in range(1, n):
            ys, xs = np.nonzero(lab == k)
            w = np.clip(red[ys, xs], 0, 1)
            c = np.array([(xs * w).sum(), (ys * w).sum()]) / w.sum()
            j = int(np.argmin(np.linalg.norm(uv - c, axis=1)))
            offsets.append(c - uv[j])
        if len(offsets) < 20:
            raise StageError(STAGE, f"could not measure the renderer's principal point at {width}x{height}")
        return np.mean(np.array(offsets), axis=0)
    finally:
        p.disconnect(cid)


# ----------------------------------------------------------------------------- artefacts


def distort_image(img: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """The image a lens with OpenCV coefficients ``dist`` would record of a pinhole image."""
    h, w = img.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    pts = np.stack([u.ravel(), v.ravel()], 1)[:, None, :]
    und = cv2.undistortPoints(pts, K, dist, P=K).reshape(h, w, 2)
    return cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def motion_blur(img: np.ndarray, motion_px: np.ndarray) -> np.ndarray:
    length = float(np.linalg.norm(motion_px))
    if length < 1.0:
        return img
    k = int(math.ceil(length)) | 1
    kernel = np.zeros((k, k), np.float32)
    d = motion_px / length
    c = (k - 1) / 2
    for t in np.linspace(-length / 2, length / 2, 2 * k):
        x, y = int(round(c + t * d[0])), int(round(c + t * d[1]))
        kernel[y, x] += 1.0
    return cv2.filter2D(img, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REFLECT)


def apply_artefacts(img: np.ndarray, cfg: ScanConfig, rng, gain: float, motion_px, K, dist) -> np.ndarray:
    out = img
    if cfg.distortion and dist is not None:
        out = distort_image(out, K, dist)
    if cfg.motion_blur:
        out = motion_blur(out, motion_px)
    f = out.astype(np.float32)
    if cfg.exposure:
        f = f * gain
    if cfg.noise:
        shot = rng.normal(0.0, 1.0, f.shape).astype(np.float32) * np.sqrt(np.clip(f, 0, None) / 40.0)
        f = f + shot + rng.normal(0.0, cfg.noise_std, f.shape).astype(np.float32)
    return np.clip(f, 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- outputs


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> None:
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not vw.isOpened():
        raise StageError(
            STAGE, "OpenCV cannot write mp4 (mp4v) video", path, "install opencv with ffmpeg support"
        )
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()


def count_frames(path: Path) -> int:
    """Frames that actually decode (not the container's claim)."""
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def contact_sheet(frames: list[np.ndarray], cols: int, count: int, thumb_w: int = 240) -> np.ndarray:
    idx = np.linspace(0, len(frames) - 1, min(count, len(frames))).round().astype(int)
    h, w = frames[0].shape[:2]
    th = int(round(thumb_w * h / w))
    thumbs = [cv2.resize(frames[i], (thumb_w, th), interpolation=cv2.INTER_AREA) for i in idx]
    rows = int(math.ceil(len(thumbs) / cols))
    sheet = np.full((rows * th, cols * thumb_w, 3), 255, np.uint8)
    for k, t in enumerate(thumbs):
        r, c = divmod(k, cols)
        t = t.copy()
        cv2.putText(t, str(idx[k]), (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 0), 1, cv2.LINE_AA)
        sheet[r * th : (r + 1) * th, c * thumb_w : (c + 1) * thumb_w] = t
    return sheet


def board_visible(spec: board_mod.BoardSpec, K, c2w, depth: np.ndarray, margin: float = 3.0) -> bool:
    """All board corners inside the image and not hidden behind anything."""
    h, w = depth.shape
    uv, z = G.project(board_mod.object_points(spec), K, c2w)
    if (z <= 0).any():
        return False
    inside = (
        (uv[:, 0] > margin) & (uv[:, 0] < w - 1 - margin) & (uv[:, 1] > margin) & (uv[:, 1] < h - 1 - margin)
    )
    if not inside.all():
        return False
    px = np.round(uv).astype(int)
    seen = depth[px[:, 1], px[:, 0]]
    return bool((seen > z - 0.005).all())


def instance_mask(seg: np.ndarray, body_index: dict[int, int]) -> np.ndarray:
    """pybullet segmentation (body | (link+1) << 24) -> index into world.objects, -1 elsewhere."""
    body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
    out = np.full(seg.shape, -1, np.int16)
    for b, i in body_index.items():
        out[body == b] = i
    return out


def _save_png(path: Path, rgb: np.ndarray) -> None:
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise StageError(STAGE, "could not write image", path)


def render_overview(world: World, gt_dir: Path, width: int = 640, height: int = 480) -> np.ndarray:
    """The world with the robot, seen from behind and above the robot."""
    cid = W.new_client()
    try:
        W.build_world(world, cid, robot=True, base_dir=gt_dir)
        # From across the table, facing the robot: nothing hides the workspace.
        base = np.asarray(world.robot.base_pose.position)
        target = np.array([0.5, 0.0, 0.1])
        eye = target + (target - base) * np.array([1.2, 1.2, 0.0]) + [0.0, 0.0, 0.9]
        K = G.intrinsics(width * 0.75, width * 0.75, (width - 1) / 2, (height - 1) / 2)
        return render(cid, K, G.look_at(eye, target), width, height).rgb
    finally:
        p.disconnect(cid)


def main(scene_cfg, scan_cfg, out_dir) -> dict:
    """Build the world of ``scene_cfg``, film it as ``scan_cfg`` says, write ``out_dir``.

    ``scene_cfg``/``scan_cfg``: :class:`SceneConfig`/:class:`ScanConfig`, dicts or OmegaConf
    nodes. Returns metrics.json's content.
    """
    scene = coerce(SceneConfig, scene_cfg, "scene")
    scan = coerce(ScanConfig, scan_cfg, "scan")
    if scan.board_square_m > 0:
        scene = dataclasses.replace(scene, board_square_m=float(scan.board_square_m))
    check_config(scene)
    check_scan(scan)
    t0 = time.perf_counter()
    with atomic_path(Path(out_dir), STAGE) as tmp:
        tmp.mkdir(parents=True)
        gt = tmp / "gt"
        world, settle = generate_world(scene, gt)
        metrics = film(world, scene, scan, tmp)
        metrics.update(
            settle_displacement_mm_max=round(settle["displacement_mm_max"], 4),
            penetration_mm_max=round(settle["penetration_mm_max"], 4),
            build_s=round(settle["build_s"], 3),
            settle_s=round(settle["settle_s"], 3),
            total_s=round(time.perf_counter() - t0, 3),
        )
        schemas.check_metrics(STAGE, metrics)
        write_json(tmp / "metrics.json", metrics, STAGE)
    return metrics


def film(world: World, scene: SceneConfig, scan: ScanConfig, out: Path) -> dict:
    """Render the scan of a generated world into ``out`` (scan.mp4, gt/ cameras and frames, sheets)."""
    t0 = time.perf_counter()
    gt = out / "gt"
    rng = np.random.default_rng(np.random.SeedSequence([int(scene.seed), 991]))
    W_, H_ = scan.width, scan.height
    K_render = scan.nominal_K()
    measured = measure_pixel_offset(W_, H_, K_render, scan.supersample)
    # Renderer offsets are structural (half pixels / supersample); snapping to a quarter pixel
    # removes the measurement's own noise (about 0.05 px).
    offset = np.round(measured * 4) / 4
    K = K_render.copy()
    K[0, 2] += offset[0]
    K[1, 2] += offset[1]
    use_art = scan.artefacts
    art = dataclasses.replace(
        scan,
        noise=scan.noise and use_art,
        motion_blur=scan.motion_blur and use_art,
        exposure=scan.exposure and use_art,
        distortion=scan.distortion and use_art,
    )
    dist = np.array([scan.k1, scan.k2, 0.0, 0.0, 0.0]) if art.distortion else None
    poses = trajectory(scan, rng)
    gains = np.interp(_smooth_noise(rng, len(poses), 1, waves=3)[:, 0], [-1, 1], scan.exposure_range)
    gt_idx = (
        set(np.linspace(0, len(poses) - 1, scan.gt_frames).round().astype(int).tolist())
        if scan.gt_frames
        else set()
    )
    spec = scene.board_spec()

    cid = W.new_client()
    frames, visible = [], 0
    try:
        lw = W.build_world(world, cid, robot=False, base_dir=gt)
        body_index = {lw.bodies[o.name]: i for i, o in enumerate(world.objects)}
        names = np.array([o.name for o in world.objects])
        (gt / "frames").mkdir(parents=True, exist_ok=True)
        target = np.asarray(scan.target, float)[None]
        for i, c2w in enumerate(poses):
            r = render(
                cid,
                K_render,
                c2w,
                W_,
                H_,
                scan.near,
                scan.far,
                scan.shadows,
                supersample=scan.supersample,
                exact_depth=i in gt_idx,
            )
            visible += board_visible(spec, K, c2w, r.depth)
            # Image motion of the orbit target over the shutter time: the blur direction.
            j = min(i + 1, len(poses) - 1) if i + 1 < len(poses) else i - 1
            uv0 = G.project(target, K, c2w)[0][0]
            uv1 = G.project(target, K, poses[j])[0][0]
            motion = (uv1 - uv0) * scan.shutter * (1 if j > i else -1)
            frames.append(apply_artefacts(r.rgb, art, rng, float(gains[i]), motion, K, dist))
            if i in gt_idx:
                np.savez_compressed(
                    gt / "frames" / f"{i:04d}.npz",
                    rgb=r.rgb,
                    depth=r.depth,
                    mask=instance_mask(r.seg, body_index),
                    names=names,
                    K=K,
                    c2w=c2w,
                    index=np.int64(i),
                )
    finally:
        p.disconnect(cid)
    t_render = time.perf_counter() - t0

    video = out / "scan.mp4"
    write_video(video, frames, scan.fps)
    decoded = count_frames(video)
    if decoded != len(frames):
        raise StageError(STAGE, f"video decodes to {decoded} frames, wrote {len(frames)}", video)
    cams = Cameras(
        width=W_,
        height=H_,
        K=K.tolist(),
        frames=[CameraFrame(file="../scan.mp4", c2w=c.tolist(), source_index=i) for i, c in enumerate(poses)],
        source="ground_truth",
    )
    schemas.save(gt / "cameras.json", cams, STAGE)
    if dist is not None:
        write_json(
            gt / "distortion.json",
            {
                "model": "opencv",
                "coefficients": dist.tolist(),
                "order": ["k1", "k2", "p1", "p2", "k3"],
                "note": "scan.mp4 frames are distorted with these; K in cameras.json is the undistorted pinhole",
            },
            STAGE,
        )
    _save_png(out / "contact_sheet.png", contact_sheet(frames, scan.sheet_cols, scan.sheet_frames))
    _save_png(out / "overview.png", render_overview(world, gt))
    return {
        "frames": decoded,
        "width": W_,
        "height": H_,
        "board_visible_fraction": round(visible / len(poses), 4),
        "principal_offset_px": [round(float(v), 3) for v in offset],
        "principal_offset_measured_px": [round(float(v), 3) for v in measured],
        "artefacts": {k: getattr(art, k) for k in ("noise", "motion_blur", "exposure", "distortion")},
        "render_s": round(t_render, 3),
        "video_s": round(time.perf_counter() - t0 - t_render, 3),
        "task": world.task,
        "seed": world.seed,
    }


__all__ = ["ScanConfig", "SceneConfig", "main", "film", "render", "trajectory", "measure_pixel_offset"]
