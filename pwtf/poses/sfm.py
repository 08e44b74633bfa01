"""Structure from motion with pycolmap, in-process, on the CPU.

Steps, each an importable function driven by an :class:`SfmConfig` (named presets in
:data:`SFM_PRESETS`): :func:`extract` (SIFT into a database), :func:`match` (sequential pairs
for video, exhaustive for photo sets or as a fallback), :func:`reconstruct` (incremental
mapping, one shared camera, the largest model kept) and :func:`find_outlier_cameras` (poses
inconsistent with their neighbours in time or with the model), all chained by :func:`run`.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pwtf.geometry import rotation_angle_deg
from pwtf.io import StageError

log = logging.getLogger(__name__)
STAGE = "poses"


def _pycolmap():
    # glog is chatty (one line per registered image); keep warnings and errors only.
    os.environ.setdefault("GLOG_minloglevel", "1")
    import pycolmap

    try:
        pycolmap.logging.minloglevel = int(os.environ.get("PWTF_COLMAP_LOGLEVEL", "1"))
    except Exception:  # pragma: no cover - older bindings
        pass
    return pycolmap


@dataclass(frozen=True)
class SfmConfig:
    camera_model: str = "SIMPLE_RADIAL"
    """COLMAP camera model of the ONE shared camera: SIMPLE_RADIAL (f, cx, cy, k; robust with few
    images) or OPENCV (fx, fy, cx, cy, k1, k2, p1, p2; phone lenses, needs many views)."""
    matcher: str = "sequential"
    """'sequential' (video order, see ``overlap``) or 'exhaustive' (all pairs)."""
    overlap: int = 10
    """Sequential matching: each image is matched with this many following images."""
    quadratic_overlap: bool = True
    """Sequential matching: also match images 2^k apart (helps close short loops)."""
    fallback_exhaustive: bool = True
    """Re-match exhaustively when sequential matching registers fewer than ``fallback_below``."""
    fallback_below: float = 0.9
    """Registered fraction under which the exhaustive fallback runs."""
    max_num_features: int = 8192
    """SIFT features per image."""
    peak_threshold: float = 0.0066666
    """SIFT peak threshold (lower = more features on weak texture)."""
    max_image_size: int = 1600
    """SIFT works on images downscaled to this longest side."""
    first_octave: int = -1
    """SIFT first octave: -1 upsamples the image 2x (more small features, ~3x slower), 0 does not."""
    min_num_matches: int = 15
    """Verified matches for an image pair to count."""
    init_num_trials: int = 200
    """Initial-pair trials of the incremental mapper."""
    refine_principal_point: bool = False
    """Let bundle adjustment move the principal point (rarely helps)."""
    num_threads: int = -1
    """Threads for extraction, matching and mapping (-1: all cores)."""
    seed: int = 0
    """Random seed of the mapper (RANSAC)."""
    outlier_center_factor: float = 5.0
    """A camera is a temporal outlier when its centre is farther than this factor times the
    median neighbour distance from both time neighbours ..."""
    outlier_rotation_deg: float = 30.0
    """... and its rotation differs from both by more than this (and by ``outlier_center_factor``
    times the median neighbour rotation)."""
    outlier_reproj_px: float = 3.0
    """A camera whose mean reprojection error exceeds this (and 3x the median) is dropped."""
    outlier_min_points_ratio: float = 0.1
    """A camera seeing fewer than this fraction of the median number of 3-D points is dropped."""
    temporal_check: bool = True
    """Run the temporal-neighbour check (turn off for unordered photo sets)."""


SFM_PRESETS: dict[str, SfmConfig] = {
    "video": SfmConfig(),
    "photos": SfmConfig(matcher="exhaustive", temporal_check=False),
    "phone": SfmConfig(camera_model="OPENCV"),
    "fast": SfmConfig(max_num_features=4096, max_image_size=800, overlap=6, first_octave=0),
}
"""Named SfM configurations: 'video' (default), 'photos' (unordered set), 'phone' (OPENCV
distortion, video), 'fast' (fewer features, smaller images)."""


@dataclass
class SfmResult:
    reconstruction: object
    """pycolmap.Reconstruction (largest model, outliers de-registered)."""
    matcher: str
    """Matcher that produced the kept model."""
    dropped: list[dict] = field(default_factory=list)
    """Cameras removed by :func:`find_outlier_cameras`: name and reason."""
    timings_s: dict[str, float] = field(default_factory=dict)


def _threads(n: int) -> int:
    return n if n > 0 else (os.cpu_count() or 1)


def extract(database: Path, image_dir: Path, names: list[str], cfg: SfmConfig) -> None:
    """SIFT features of ``names`` (in ``image_dir``) into ``database``, one shared camera."""
    pycolmap = _pycolmap()
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = cfg.camera_model
    opts = pycolmap.FeatureExtractionOptions()
    opts.num_threads = _threads(cfg.num_threads)
    opts.max_image_size = cfg.max_image_size
    opts.sift.max_num_features = cfg.max_num_features
    opts.sift.peak_threshold = cfg.peak_threshold
    opts.sift.first_octave = cfg.first_octave
    pycolmap.extract_features(
        database,
        image_dir,
        image_names=list(names),
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=opts,
        device=pycolmap.Device.cpu,
    )


def match(database: Path, cfg: SfmConfig, matcher: str | None = None) -> None:
    """Match features in ``database`` sequentially (video order = image name order) or exhaustively."""
    pycolmap = _pycolmap()
    matcher = matcher or cfg.matcher
    mopts = pycolmap.FeatureMatchingOptions()
    mopts.num_threads = _threads(cfg.num_threads)
    if matcher == "sequential":
        po = pycolmap.SequentialPairingOptions()
        po.overlap = cfg.overlap
        po.quadratic_overlap = cfg.quadratic_overlap
        po.loop_detection = False  # needs a vocabulary tree, not shipped with the wheels
        pycolmap.match_sequential(
            database, matching_options=mopts, pairing_options=po, device=pycolmap.Device.cpu
        )
    elif matcher == "exhaustive":
        pycolmap.match_exhaustive(database, matching_options=mopts, device=pycolmap.Device.cpu)
    else:
        raise ValueError(f"unknown matcher {matcher!r} (use 'sequential' or 'exhaustive')")


def reconstruct(database: Path, image_dir: Path, out_dir: Path, cfg: SfmConfig):
    """Incremental mapping; returns the largest model (pycolmap.Reconstruction) or None."""
    pycolmap = _pycolmap()
    opts = pycolmap.IncrementalPipelineOptions()
    opts.num_threads = _threads(cfg.num_threads)
    opts.min_num_matches = cfg.min_num_matches
    opts.init_num_trials = cfg.init_num_trials
    opts.ba_refine_principal_point = cfg.refine_principal_point
    opts.random_seed = cfg.seed
    opts.mapper.random_seed = cfg.seed
    opts.triangulation.random_seed = cfg.seed
    out_dir.mkdir(parents=True, exist_ok=True)
    models = pycolmap.incremental_mapping(database, image_dir, out_dir, options=opts)
    if not models:
        return None
    return max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))


def camera_arrays(rec, names: list[str]):
    """(centres (N,3), world-to-camera rotations (N,3,3), registered mask) in ``names`` order."""
    by_name = {img.name: img for img in rec.images.values()}
    C = np.full((len(names), 3), np.nan)
    R = np.tile(np.eye(3), (len(names), 1, 1))
    reg = np.zeros(len(names), bool)
    for i, n in enumerate(names):
        img = by_name.get(n)
        if img is None or not img.has_pose:
            continue
        m = img.cam_from_world().matrix()
        R[i], C[i], reg[i] = m[:, :3], img.projection_center(), True
    return C, R, reg


def temporal_outliers(
    C: np.ndarray, R: np.ndarray, center_factor: float = 5.0, rotation_deg: float = 30.0
) -> dict[int, str]:
    """Cameras (rows of centres ``C`` and rotations ``R``, in time order) that jump away from
    BOTH time neighbours in position and in orientation. Returns {index: reason}."""
    n = len(C)
    if n < 4:
        return {}
    step = np.linalg.norm(np.diff(C, axis=0), axis=1)
    rot = np.array([rotation_angle_deg(R[i], R[i + 1]) for i in range(n - 1)])
    med_step, med_rot = float(np.median(step)), float(np.median(rot))
    out = {}
    floor_d, floor_r = center_factor * max(med_step, 1e-12), max(rotation_deg, center_factor * med_rot)
    for i in range(n):
        steps = [k for k in (i - 1, i) if 0 <= k < n - 1]  # the steps touching camera i
        d, r = min(step[k] for k in steps), min(rot[k] for k in steps)
        if d > floor_d and r > floor_r:
            out[i] = (
                f"jumps {d / max(med_step, 1e-12):.1f}x the median step and {r:.0f} deg "
                "from its time neighbours"
            )
    return out


def find_outlier_cameras(rec, names: list[str], cfg: SfmConfig) -> dict[str, str]:
    """Registered images (by name) whose pose disagrees with their time neighbours or the model."""
    C, R, reg = camera_arrays(rec, names)
    idx = np.flatnonzero(reg)
    out: dict[str, str] = {}
    if cfg.temporal_check and len(idx) >= 4:
        for k, why in temporal_outliers(
            C[idx], R[idx], cfg.outlier_center_factor, cfg.outlier_rotation_deg
        ).items():
            out[names[idx[k]]] = why
    by_name = {img.name: img for img in rec.images.values() if img.has_pose}
    errs, npts = {}, {}
    for n, img in by_name.items():
        errs[n], npts[n] = image_reprojection_error(rec, img)
    if errs:
        med_e, med_n = np.median(list(errs.values())), np.median(list(npts.values()))
        for n in by_name:
            if errs[n] > max(cfg.outlier_reproj_px, 3 * med_e):
                out.setdefault(n, f"mean reprojection error {errs[n]:.2f} px (median {med_e:.2f})")
            elif npts[n] < cfg.outlier_min_points_ratio * med_n:
                out.setdefault(n, f"sees {npts[n]} 3-D points (median {med_n:.0f})")
    return out


def image_reprojection_error(rec, img) -> tuple[float, int]:
    """Mean reprojection error (px) of one registered image's own observations, and their count."""
    obs = [(p.xy, rec.points3D[p.point3D_id].xyz) for p in img.points2D if p.has_point3D()]
    if not obs:
        return float("inf"), 0
    uv = np.array([o[0] for o in obs])
    X = np.array([o[1] for o in obs])
    m = img.cam_from_world().matrix()
    Xc = X @ m[:, :3].T + m[:, 3]
    if (Xc[:, 2] <= 1e-9).any():  # points behind the camera
        return float("inf"), len(obs)
    proj = img.camera.img_from_cam(Xc)
    return float(np.mean(np.linalg.norm(proj - uv, axis=1))), len(obs)


def drop_images(rec, names: list[str]) -> None:
    """De-register the frames of the named images (and their observations)."""
    by_name = {img.name: img for img in rec.images.values()}
    for n in names:
        img = by_name.get(n)
        if img is not None and img.has_pose:
            rec.deregister_frame(img.frame_id)


def run(image_dir: Path, names: list[str], work_dir: Path, cfg: SfmConfig = SfmConfig()) -> SfmResult:
    """Extract, match, map (with the exhaustive fallback), drop outlier cameras."""
    work_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}

    features = work_dir / "features.db"
    if features.exists():
        features.unlink()
    t = time.perf_counter()
    extract(features, image_dir, names, cfg)
    timings["extract"] = time.perf_counter() - t
    log.info("extract: %d images, %.1f s", len(names), timings["extract"])

    def attempt(matcher: str, tag: str):
        db = work_dir / f"database_{matcher}.db"
        shutil.copyfile(features, db)  # the fallback re-matches without re-extracting
        t = time.perf_counter()
        match(db, cfg, matcher)
        timings[f"match{tag}"] = time.perf_counter() - t
        log.info("match (%s): %.1f s", matcher, timings[f"match{tag}"])
        t = time.perf_counter()
        rec = reconstruct(db, image_dir, work_dir / f"models_{matcher}", cfg)
        timings[f"map{tag}"] = time.perf_counter() - t
        n = rec.num_reg_images() if rec is not None else 0
        log.info("map: %d of %d images registered, %.1f s", n, len(names), timings[f"map{tag}"])
        return rec, n

    rec, n = attempt(cfg.matcher, "")
    used = cfg.matcher
    if cfg.matcher == "sequential" and cfg.fallback_exhaustive and n < cfg.fallback_below * len(names):
        log.warning(
            "sequential matching registered %d of %d images: retrying with exhaustive matching", n, len(names)
        )
        rec2, n2 = attempt("exhaustive", "_exhaustive")
        if n2 > n:
            rec, n, used = rec2, n2, "exhaustive"
    if rec is None:
        raise StageError(
            STAGE,
            f"registered 0 of {len(names)} frames: SfM found no initial image pair",
            image_dir,
            _advice(),
        )
    dropped = find_outlier_cameras(rec, names, cfg)
    if dropped:
        for name, why in dropped.items():
            log.warning("dropping camera %s: %s", name, why)
        drop_images(rec, list(dropped))
    return SfmResult(rec, used, [{"file": k, "reason": v} for k, v in dropped.items()], timings)


def _advice() -> str:
    return (
        "scan slower and closer with more overlap between frames (>= 70 %), light the scene evenly, "
        "add texture (a patterned cloth) to plain surfaces, avoid repeating patterns; or try "
        "poses.sfm.matcher=exhaustive, a lower sfm.peak_threshold, or more keyframes"
    )


def with_overrides(cfg: SfmConfig, **kw) -> SfmConfig:
    return replace(cfg, **kw)
