"""Scenes: a synthetic world (task + seed) or a user's own capture; after `scan` both look alike.

Both end up as ``data/scenes/<S>/scene.json`` (:class:`pwtf.schemas.SceneManifest`) beside the video
or image folder. A capture is ingested here (validated and copied); a synthetic scene is rendered by
:mod:`pwtf.synth`.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from pwtf import schemas
from pwtf.io import StageError, atomic_path

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".JPG", ".JPEG", ".PNG"}


def _resolve(root: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else root / p


def ingest_capture(scene_cfg, root: Path, out_dir: Path) -> schemas.SceneManifest:
    """Validate a user's capture (video or image folder) and copy it into ``out_dir``."""
    cap = scene_cfg.capture
    conf_file = f"conf/scene/{scene_cfg.name}.yaml"
    if bool(cap.video) == bool(cap.images):
        raise StageError("scan", "a capture needs exactly one of scene.capture.video and scene.capture.images",
                         conf_file, "set one of them to a path relative to the project root")
    if not scene_cfg.instruction:
        raise StageError("scan", "a capture needs scene.instruction (what the robot should do)", conf_file)
    src = _resolve(root, cap.video or cap.images)
    if cap.video and not src.is_file():
        raise StageError("scan", "capture video not found", src,
                         f"put the video there or fix scene.capture.video in {conf_file}")
    if cap.images:
        if not src.is_dir():
            raise StageError("scan", "capture image folder not found", src,
                             f"put the images there or fix scene.capture.images in {conf_file}")
        files = sorted(p for p in src.iterdir() if p.suffix in IMAGE_SUFFIXES)
        if not files:
            raise StageError("scan", "capture image folder holds no .png/.jpg images", src)
    b = scene_cfg.board
    manifest = schemas.SceneManifest(
        name=scene_cfg.name, kind="capture", instruction=scene_cfg.instruction,
        board=schemas.BoardInfo(b.inner_cols, b.inner_rows, b.square_m),
        robot=schemas.RobotSpec(base_pose=schemas.Pose(list(cap.robot_base))),
        video="scan" + src.suffix if cap.video else "", images="images" if cap.images else "",
        task=scene_cfg.task)
    with atomic_path(out_dir, "scan") as tmp:
        tmp.mkdir()
        if cap.video:
            shutil.copy2(src, tmp / manifest.video)
        else:
            (tmp / "images").mkdir()
            for f in files:
                shutil.copy2(f, tmp / "images" / f.name)
        schemas.save(tmp / "scene.json", manifest, "scan")
    return manifest


def load_scene(scene_dir: Path, stage: str) -> tuple[schemas.SceneManifest, Path]:
    """The manifest and the path of its video or image folder."""
    manifest = schemas.load(Path(scene_dir) / "scene.json", schemas.SceneManifest, stage)
    return manifest, Path(scene_dir) / (manifest.video or manifest.images)


def render_synthetic(scene_cfg, scan_cfg, out_dir: Path) -> dict:
    """Render a synthetic scene's scan + ground truth into ``out_dir`` and write its scene.json."""
    from pwtf.synth import scan as synth_scan

    with atomic_path(out_dir, "scan") as tmp:
        metrics = synth_scan.main(scene_cfg, scan_cfg, tmp)
        world = schemas.load(tmp / "gt" / "world.json", schemas.World, "scan")
        manifest = schemas.SceneManifest(
            name=scene_cfg.name, kind="synthetic",
            instruction=scene_cfg.instruction or world.instruction,
            board=world.board, robot=world.robot, video="scan.mp4", task=world.task,
            ground_truth="gt")
        schemas.save(tmp / "scene.json", manifest, "scan")
    return metrics
