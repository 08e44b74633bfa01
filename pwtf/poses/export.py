"""The poses stage: keyframes -> SfM -> undistortion -> chessboard alignment -> exports.

:func:`main` writes, atomically (a failure leaves the previous outputs in place), into ``out_dir``:

* ``sparse/0``        COLMAP model (binary) of the undistorted PINHOLE camera, in the table frame
* ``images/``         undistorted keyframes (PNG), the images every later stage reads
* ``cameras.json``    :class:`pwtf.schemas.Cameras` (source ``'sfm'``), OpenCV camera-to-world
* ``transforms.json`` nerfstudio: OpenGL ``transform_matrix``; ``cx``/``cy`` in nerfstudio's
                      (COLMAP's) convention, i.e. OpenCV's + 0.5 pixel
* ``points.ply``      sparse points (x, y, z, red, green, blue) in the table frame
* ``metrics.json``    registration, reprojection, alignment and (with ground truth) pose errors
* ``cameras.png``     frusta and sparse points over the table, top and side views
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pwtf import board as boardlib
from pwtf import schemas
from pwtf.capture.keyframes import KEYFRAME_PRESETS, KeyframeConfig, extract_keyframes
from pwtf.geometry import opencv_to_opengl, rotation_angle_deg
from pwtf.io import StageError, atomic_path, dumps
from pwtf.poses import align as alignlib
from pwtf.poses import sfm as sfmlib

log = logging.getLogger(__name__)
STAGE = "poses"


@dataclass
class PosesConfig:
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    """Keyframe selection (count, spacing, image size)."""
    sfm: sfmlib.SfmConfig = field(default_factory=sfmlib.SfmConfig)
    """Features, matching, mapping, outlier cameras."""
    align: alignlib.AlignConfig = field(default_factory=alignlib.AlignConfig)
    """Chessboard detection, PnP and the robust Sim(3)."""
    min_registered_fraction: float = 0.5
    """Fail when fewer of the keyframes than this fraction are registered ..."""
    min_registered: int = 3
    """... or fewer than this many."""
    preview: bool = True
    """Draw ``cameras.png``."""
    keep_work: bool = False
    """Keep ``work/`` (raw keyframes, COLMAP databases, all models) in the output for debugging."""


POSES_PRESETS: dict[str, PosesConfig] = {
    "video": PosesConfig(),
    "phone": PosesConfig(sfm=sfmlib.SFM_PRESETS["phone"]),
    "photos": PosesConfig(keyframes=KEYFRAME_PRESETS["all"], sfm=sfmlib.SFM_PRESETS["photos"]),
    "ci": PosesConfig(keyframes=KEYFRAME_PRESETS["small"], sfm=sfmlib.SFM_PRESETS["fast"]),
}
"""Named stage configurations."""


def _timer(timings: dict, key: str):
    class _T:
        def __enter__(self):
            self.t = time.perf_counter()
            log.info("%s ...", key)

        def __exit__(self, *exc):
            timings[key] = round(time.perf_counter() - self.t, 3)
            if exc[0] is None:
                log.info("%s done in %.1f s", key, timings[key])

    return _T()


def pinhole_K(camera) -> np.ndarray:
    """OpenCV 3x3 K (pixel centres at integers) of a COLMAP PINHOLE camera (centres at +0.5)."""
    fx, fy, cx, cy = camera.params[:4]
    return np.array([[fx, 0.0, cx - 0.5], [0.0, fy, cy - 0.5], [0.0, 0.0, 1.0]])


def c2w_of(image) -> np.ndarray:
    w2c = np.eye(4)
    w2c[:3] = image.cam_from_world().matrix()
    return np.linalg.inv(w2c)


def undistort(rec, image_dir: Path, work: Path):
    """pycolmap undistortion of the registered images; returns (reconstruction, image folder)."""
    pycolmap = sfmlib._pycolmap()
    model = work / "distorted"
    model.mkdir(parents=True, exist_ok=True)
    rec.write(model)
    out = work / "undistorted"
    pycolmap.undistort_images(out, model, image_dir)
    return pycolmap.Reconstruction(out / "sparse"), out / "images"


def write_ply(path: Path, xyz: np.ndarray, rgb: np.ndarray) -> None:
    """Binary little-endian PLY with float x, y, z and uchar red, green, blue."""
    xyz = np.asarray(xyz, "<f4").reshape(-1, 3)
    rgb = np.asarray(rgb, np.uint8).reshape(-1, 3)
    rec = np.empty(
        len(xyz),
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")],
    )
    rec["x"], rec["y"], rec["z"] = xyz.T
    rec["red"], rec["green"], rec["blue"] = rgb.T
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(xyz)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(rec.tobytes())


def read_ply(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read back what :func:`write_ply` wrote."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    n = int(
        next(ln for ln in data[:end].decode().splitlines() if ln.startswith("element vertex")).split()[-1]
    )
    rec = np.frombuffer(
        data[end:],
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")],
        count=n,
    )
    return np.stack([rec["x"], rec["y"], rec["z"]], 1), np.stack([rec["red"], rec["green"], rec["blue"]], 1)


def transforms_json(cams: schemas.Cameras) -> dict:
    """nerfstudio transforms.json of undistorted pinhole frames."""
    K = np.asarray(cams.K)
    return {
        "camera_model": "OPENCV",
        "fl_x": K[0, 0],
        "fl_y": K[1, 1],
        "cx": K[0, 2] + 0.5,
        "cy": K[1, 2] + 0.5,  # nerfstudio/COLMAP: pixel centres at +0.5
        "w": cams.width,
        "h": cams.height,
        "k1": 0.0,
        "k2": 0.0,
        "p1": 0.0,
        "p2": 0.0,
        "ply_file_path": "points.ply",
        "frames": [
            {
                "file_path": f.file,
                "transform_matrix": opencv_to_opengl(np.asarray(f.c2w)).tolist(),
                "colmap_im_id": i + 1,
                "source_index": f.source_index,
            }
            for i, f in enumerate(cams.frames)
        ],
    }


def gt_errors(cams: schemas.Cameras, gt: schemas.Cameras, scale: float) -> dict:
    """Pose errors against ground truth, matched by source_index, with NO extra fit."""
    truth = {f.source_index: np.asarray(f.c2w) for f in gt.frames}
    ce, re = [], []
    for f in cams.frames:
        if f.source_index in truth:
            a, b = np.asarray(f.c2w), truth[f.source_index]
            ce.append(1000 * np.linalg.norm(a[:3, 3] - b[:3, 3]))
            re.append(rotation_angle_deg(a[:3, :3], b[:3, :3]))
    if not ce:
        return {"gt_matched": 0}
    fx = np.asarray(cams.K)[0, 0] / scale  # back to the source resolution
    fx_gt = np.asarray(gt.K)[0, 0]
    return {
        "gt_matched": len(ce),
        "center_error_mm_median": float(np.median(ce)),
        "center_error_mm_max": float(np.max(ce)),
        "rotation_error_deg_median": float(np.median(re)),
        "rotation_error_deg_max": float(np.max(re)),
        "focal_error_pct": float(100 * (fx - fx_gt) / fx_gt),
    }


def plot_cameras(
    path: Path,
    cams: schemas.Cameras,
    xyz: np.ndarray,
    rgb: np.ndarray,
    spec: boardlib.BoardSpec | None,
    title: str = "",
) -> None:
    """Top (x-y) and side (x-z) views of the frusta and sparse points in the table frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    K = np.asarray(cams.K)
    C = np.array([np.asarray(f.c2w)[:3, 3] for f in cams.frames])
    span = float(np.ptp(C, axis=0).max()) if len(C) > 1 else 1.0
    step = float(np.median(np.linalg.norm(np.diff(C, axis=0), axis=1))) if len(C) > 1 else span
    depth = min(0.08 * max(span, 1e-6), 1.5 * max(step, 1e-6))  # frusta about one camera step deep
    corners_px = np.array(
        [[0, 0], [cams.width - 1, 0], [cams.width - 1, cams.height - 1], [0, cams.height - 1]], float
    )
    rays = np.c_[(corners_px - K[:2, 2]) / np.diag(K)[:2], np.ones(4)] * depth
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    near = np.linalg.norm(xyz - C.mean(0), axis=1) < 2.0 * max(span, 1e-6) if len(xyz) else np.zeros(0, bool)
    xyz, rgb = xyz[near], rgb[near]  # far outliers would squash the plot
    keep = np.random.default_rng(0).permutation(len(xyz))[:20000]
    segments = []
    for f in cams.frames:
        m = np.asarray(f.c2w)
        pts = rays @ m[:3, :3].T + m[:3, 3]
        segments += [(m[:3, 3], p) for p in pts] + [(pts[k], pts[(k + 1) % 4]) for k in range(4)]
    segments = np.asarray(segments).reshape(-1, 2, 3)
    for ax, (i, j, name) in zip(axes, [(0, 1, "top (x-y)"), (0, 2, "side (x-z)")]):
        if len(xyz):
            ax.scatter(xyz[keep, i], xyz[keep, j], s=1, c=rgb[keep] / 255.0, linewidths=0)
        if spec is not None:
            x0, x1, y0, y1 = spec.extent()
            box = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]])
            ax.plot(box[:, i], box[:, j], "k-", lw=1)
        ax.add_collection(LineCollection(segments[:, :, [i, j]], colors="r", linewidths=0.5))
        ax.plot(C[:, i], C[:, j], "b.-", lw=0.5, ms=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name)
        ax.set_xlabel("xyz"[i] + " [m]")
        ax.set_ylabel("xyz"[j] + " [m]")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(
    cfg: PosesConfig,
    video_or_folder,
    board_spec: boardlib.BoardSpec | None,
    out_dir,
    gt_cameras: schemas.Cameras | None = None,
) -> dict:
    """Run the poses stage; returns the metrics written to ``out_dir/metrics.json``."""
    src, out_dir = Path(video_or_folder), Path(out_dir)
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    with atomic_path(out_dir, STAGE) as tmp:
        tmp.mkdir(parents=True)
        work = tmp / "work" if cfg.keep_work else Path(tempfile.mkdtemp(prefix="pwtf-poses-"))
        try:
            metrics = _run(cfg, src, board_spec, tmp, work, gt_cameras, timings, warnings)
        finally:
            if not cfg.keep_work:
                shutil.rmtree(work, ignore_errors=True)
        metrics["timings_s"] = {**timings, "total": round(time.perf_counter() - t_all, 3)}
        schemas.check_metrics(STAGE, metrics)
        (tmp / "metrics.json").write_text(dumps(metrics))
    for w in warnings:
        log.warning(w)
    log.info(
        "poses: registered %d of %d frames, reprojection %.2f px, alignment %s mm -> %s",
        metrics["registered"],
        metrics["total"],
        metrics["reprojection_error_px"],
        metrics["alignment_residual_mm"],
        out_dir,
    )
    return metrics


def undistort_points(corners: np.ndarray, camera, K: np.ndarray) -> np.ndarray:
    """OpenCV pixel coordinates in a raw (distorted) keyframe -> the undistorted pinhole image ``K``."""
    xy = camera.cam_from_img(np.asarray(corners, np.float64) + 0.5)  # COLMAP pixel centres at +0.5
    return xy * np.diag(K)[:2] + K[:2, 2]


def _board_error(spec, seen: int, registered, need: int, src) -> StageError:
    if spec is None:
        return StageError(
            STAGE,
            "no chessboard given, and the stage requires one",
            src,
            "give the scene's chessboard spec, or set poses.align.require_board=false",
        )
    what = f"chessboard seen in {seen} frame{'' if seen == 1 else 's'}"
    if registered is not None:
        what += f" ({registered[0]} of them registered, {registered[1]} with a usable pose)"
    return StageError(
        STAGE,
        f"{what}, need {need}",
        src,
        f"keep the whole {spec.inner_cols}x{spec.inner_rows}-corner board (with its white border) in view in "
        f"more frames, closer and sharper (squares >= ~25 px), and check that the scene config's board size "
        f"matches the print; or set poses.align.require_board=false to accept an arbitrary frame and scale",
    )


def _run(cfg, src, spec, tmp, work, gt, timings, warnings) -> dict:
    raw = work / "keyframes"
    with _timer(timings, "keyframes"):
        kfs = extract_keyframes(src, raw, cfg.keyframes)
    names = [k.file for k in kfs]
    by_name = {k.file: k for k in kfs}
    total = len(names)

    # The board is looked for first, on the raw keyframes: a scan without it fails in seconds,
    # not after SfM. Corners are later undistorted with the SfM camera (no re-detection).
    raw_corners: dict[str, np.ndarray] = {}
    if spec is not None:
        with _timer(timings, "detect_board"):
            raw_corners = alignlib.detect_boards({n: raw / n for n in names}, spec, cfg.align.detector)
        log.info("chessboard found in %d of %d keyframes", len(raw_corners), total)
    if cfg.align.require_board and len(raw_corners) < cfg.align.min_board_frames:
        raise _board_error(spec, len(raw_corners), None, cfg.align.min_board_frames, src)

    res = sfmlib.run(raw, names, work / "sfm", cfg.sfm)
    for k, v in res.timings_s.items():
        timings[k] = round(v, 3)
    rec = res.reconstruction
    n_reg = rec.num_reg_images()
    need = max(cfg.min_registered, int(np.ceil(cfg.min_registered_fraction * total)))
    if n_reg < need:
        raise StageError(STAGE, f"registered {n_reg} of {total} frames (need {need})", src, sfmlib._advice())

    with _timer(timings, "undistort"):
        und, und_dir = undistort(rec, raw, work)
    cam = next(iter(und.cameras.values()))
    K, W, H = pinhole_K(cam), int(cam.width), int(cam.height)
    images = sorted(
        (img for img in und.images.values() if img.has_pose), key=lambda i: by_name[i.name].source_index
    )
    sfm_c2w = {img.name: c2w_of(img) for img in images}

    with _timer(timings, "align"):
        dist_cam = next(iter(rec.cameras.values()))
        corners = {n: undistort_points(c, dist_cam, K) for n, c in raw_corners.items() if n in sfm_c2w}
        poses = alignlib.board_poses(corners, K, spec, cfg.align.pnp_max_error_px) if corners else []
        if len(poses) >= cfg.align.min_board_frames:
            sim, am = alignlib.align_to_board(sfm_c2w, poses, cfg.align)
            aligned = {n: sim.c2w(m) for n, m in sfm_c2w.items()}
            good = [p for p in poses if p.name not in am["board_outliers"]]
            am.update(alignlib.board_checks(good, aligned, K, spec))
            if am["board_outliers"]:
                warnings.append(f"board poses disagreeing with SfM (not used): {am['board_outliers']}")
        elif cfg.align.require_board:
            raise _board_error(
                spec, len(raw_corners), (len(corners), len(poses)), cfg.align.min_board_frames, src
            )
        else:
            pts = np.array([p.xyz for p in und.points3D.values()]).reshape(-1, 3)
            src_idx = {n: by_name[n].source_index for n in sfm_c2w}
            sim, am = alignlib.no_board_transform(sfm_c2w, pts, src_idx, cfg.align.known_distance)
            warnings.append(am["warning"])
        pycolmap = sfmlib._pycolmap()
        und.transform(pycolmap.Sim3d(sim.s, pycolmap.Rotation3d(sim.R), np.asarray(sim.t, float)))

    with _timer(timings, "export"):
        (tmp / "sparse" / "0").mkdir(parents=True)
        und.write(tmp / "sparse" / "0")
        (tmp / "images").mkdir()
        frames = []
        for img in images:
            shutil.copy2(und_dir / img.name, tmp / "images" / img.name)
            c2w = c2w_of(und.images[img.image_id])
            frames.append(
                schemas.CameraFrame(f"images/{img.name}", c2w.tolist(), by_name[img.name].source_index)
            )
        cams = schemas.Cameras(W, H, K.tolist(), frames, source="sfm",
                               frame="table" if am.get("warning") is None else "arbitrary")
        schemas.save(tmp / "cameras.json", cams, STAGE)
        (tmp / "transforms.json").write_text(dumps(transforms_json(cams)))
        pts = list(und.points3D.values())
        xyz = np.array([p.xyz for p in pts]).reshape(-1, 3)
        rgb = np.array([p.color for p in pts], np.uint8).reshape(-1, 3)
        write_ply(tmp / "points.ply", xyz, rgb)

    registered = {img.name for img in images}
    metrics = {
        "registered": len(registered),
        "total": total,
        "registered_fraction": len(registered) / total,
        "reprojection_error_px": float(und.compute_mean_reprojection_error()),
        "alignment_residual_mm": am.get("alignment_residual_mm"),
        "scale_error_pct": am.get("scale_error_pct"),
        "frame": "table" if am.get("warning") is None else "arbitrary",
        **{k: v for k, v in am.items() if k not in ("alignment_residual_mm", "scale_error_pct", "warning")},
        "board_detected": len(raw_corners),
        "num_points": len(xyz),
        "matcher": res.matcher,
        "camera_model": dist_cam.model_name if hasattr(dist_cam, "model_name") else str(dist_cam.model),
        "camera_params": [float(v) for v in dist_cam.params],
        "K": K.tolist(),
        "width": W,
        "height": H,
        "dropped_cameras": res.dropped,
        "unregistered": sorted(set(names) - registered - {d["file"] for d in res.dropped}),
        "keyframe_scale": kfs[0].scale,
        "warnings": warnings,
    }
    if gt is not None:
        metrics.update(gt_errors(cams, gt, kfs[0].scale))
    if cfg.preview:
        with _timer(timings, "preview"):
            plot_cameras(
                tmp / "cameras.png",
                cams,
                xyz,
                rgb,
                spec,
                f"{len(registered)}/{total} registered, {metrics['reprojection_error_px']:.2f} px",
            )
    if cfg.keep_work:
        (work / "keyframes.json").write_text(json.dumps([dataclasses.asdict(k) for k in kfs], indent=1))
    return metrics
