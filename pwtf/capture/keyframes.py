"""Keyframes from a scan video or a folder of photos.

A video is read once to score every frame's sharpness (variance of the Laplacian of a small
grey copy), then split into ``num`` equal windows in time; each window contributes its sharpest
frame, chosen from the window's central part so that neighbouring keyframes keep a minimum
spacing. A second pass decodes only the chosen frames. A folder of images is treated the same
way, with the sorted file order as time.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pwtf.io import StageError

log = logging.getLogger(__name__)

STAGE = "poses"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")


@dataclass(frozen=True)
class KeyframeConfig:
    num: int = 60
    """Number of keyframes wanted; a source with fewer frames gives all of them."""
    min_frames: int = 3
    """Fewer usable frames than this is an error (SfM cannot work)."""
    window_core: float = 0.6
    """Fraction of each time window (centred) the sharpest frame is picked from; keeps spacing."""
    max_size: int = 1280
    """Longest image side of the written keyframes in pixels (downscaled if larger; 0 = keep)."""
    score_size: int = 320
    """Longest side of the grey copy used to score sharpness (speed only)."""


KEYFRAME_PRESETS: dict[str, KeyframeConfig] = {
    "default": KeyframeConfig(),
    "small": KeyframeConfig(num=30, max_size=640),
    "all": KeyframeConfig(num=100000, window_core=1.0),
}
"""Named keyframe configurations."""


@dataclass
class Keyframe:
    file: str
    """File name of the written keyframe (PNG), relative to the keyframe folder."""
    source_index: int
    """Index of the frame in the video (or in the sorted image list)."""
    sharpness: float
    """Variance of the Laplacian on the scoring copy."""
    scale: float
    """Written size / source size (1.0 unless downscaled)."""


def sharpness(image: np.ndarray, score_size: int = 320) -> float:
    """Variance of the Laplacian of a grey copy whose longest side is ``score_size``."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    h, w = gray.shape
    s = score_size / max(h, w) if score_size else 1.0
    if s < 1.0:
        gray = cv2.resize(gray, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def choose(scores: np.ndarray, num: int, window_core: float = 0.6) -> list[int]:
    """Indices of the sharpest frame per window: ``num`` equal time windows over ``scores``.

    Only the central ``window_core`` fraction of each window is eligible, so consecutive picks
    are at least ``(1 - window_core) * len(scores) / num`` frames apart.
    """
    n = len(scores)
    if num >= n:
        return list(range(n))
    edges = np.linspace(0, n, num + 1)
    picks = []
    for k in range(num):
        lo, hi = edges[k], edges[k + 1]
        pad = (hi - lo) * (1.0 - window_core) / 2.0
        a = int(np.ceil(lo + pad - 1e-9))
        b = int(np.floor(hi - pad - 1e-9))
        a, b = min(max(a, int(lo)), n - 1), min(max(b, a), n - 1)
        picks.append(a + int(np.argmax(scores[a : b + 1])))
    picks = set(picks)
    while len(picks) < num:  # short sources: windows collided; add the frame farthest from the picks
        rest = np.array(sorted(set(range(n)) - picks))
        gap = np.min(np.abs(rest[:, None] - np.array(sorted(picks))[None]), axis=1)
        best = rest[gap == gap.max()]
        picks.add(int(best[np.argmax(scores[best])]))
    return sorted(picks)


def _resize(image: np.ndarray, max_size: int) -> tuple[np.ndarray, float]:
    h, w = image.shape[:2]
    if not max_size or max(h, w) <= max_size:
        return image, 1.0
    s = max_size / max(h, w)
    size = (round(w * s), round(h * s))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA), size[0] / w


def list_images(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


def _from_folder(folder: Path, out_dir: Path, cfg: KeyframeConfig) -> list[Keyframe]:
    files = list_images(folder)
    scores, bad = [], []
    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_COLOR)
        if img is None:
            bad.append(f.name)
            scores.append(-1.0)
            continue
        scores.append(sharpness(img, cfg.score_size))
    usable = [i for i, s in enumerate(scores) if s >= 0]
    if len(usable) < cfg.min_frames:
        found = f"{len(files)} image file(s)" + (
            f", {len(bad)} unreadable ({', '.join(bad[:5])})" if bad else ""
        )
        raise StageError(
            STAGE,
            f"too few frames: found {found} in the folder, need at least {cfg.min_frames}",
            folder,
            f"put {cfg.min_frames}+ overlapping photos ({'/'.join(IMAGE_SUFFIXES)}) in the folder, or pass a video",
        )
    chosen = choose(np.array([scores[i] for i in usable]), cfg.num, cfg.window_core)
    frames = []
    for k in chosen:
        i = usable[k]
        img = cv2.imread(str(files[i]), cv2.IMREAD_COLOR)
        frames.append(_write(img, i, scores[i], out_dir, cfg))
    return frames


def _write(img: np.ndarray, index: int, score: float, out_dir: Path, cfg: KeyframeConfig) -> Keyframe:
    img, scale = _resize(img, cfg.max_size)
    name = f"frame_{index:06d}.png"
    if not cv2.imwrite(str(out_dir / name), img):
        raise StageError(STAGE, "cannot write keyframe", out_dir / name, "check disk space and permissions")
    return Keyframe(name, index, score, scale)


def _from_video(video: Path, out_dir: Path, cfg: KeyframeConfig) -> list[Keyframe]:
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise StageError(
            STAGE,
            "cannot open the video (unreadable file or unsupported codec)",
            video,
            "check the file plays; re-encode with `ffmpeg -i in.mov -c:v libx264 out.mp4`, "
            "or extract frames into a folder and pass the folder",
        )
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    scores = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        scores.append(sharpness(frame, cfg.score_size))
    cap.release()
    if len(scores) < cfg.min_frames:
        raise StageError(
            STAGE,
            f"too few frames: decoded {len(scores)} frame(s) from the video (fps {fps:.1f}), "
            f"need at least {cfg.min_frames}",
            video,
            "the file may be empty, truncated or in a codec OpenCV cannot decode; re-encode with ffmpeg "
            "(libx264) or pass a folder of images",
        )
    chosen = set(choose(np.array(scores), cfg.num, cfg.window_core))
    cap = cv2.VideoCapture(str(video))
    frames, i = [], 0
    while chosen:
        ok, frame = cap.read()
        if not ok:
            break
        if i in chosen:
            frames.append(_write(frame, i, scores[i], out_dir, cfg))
            chosen.discard(i)
        i += 1
    cap.release()
    if chosen:
        log.warning("video: %d chosen frame(s) could not be decoded on the second pass", len(chosen))
    log.info("video: %d frames (%.1f fps) -> %d keyframes", len(scores), fps, len(frames))
    return frames


def extract_keyframes(
    source: str | Path, out_dir: str | Path, cfg: KeyframeConfig = KeyframeConfig()
) -> list[Keyframe]:
    """Write keyframes of a video file or image folder to ``out_dir`` as PNG; return them in time order."""
    source, out_dir = Path(source), Path(out_dir)
    if not source.exists():
        raise StageError(
            STAGE,
            "input video or image folder does not exist",
            source,
            "pass the path of the scan video (e.g. data/scenes/<scene>/scan.mp4) or of a photo folder",
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    if source.is_dir():
        frames = _from_folder(source, out_dir, cfg)
    else:
        if source.suffix.lower() not in VIDEO_SUFFIXES:
            log.warning("%s: unusual video suffix, trying to decode anyway", source.name)
        frames = _from_video(source, out_dir, cfg)
    if len(frames) < cfg.min_frames:
        raise StageError(
            STAGE,
            f"too few frames: wrote {len(frames)} keyframe(s), need {cfg.min_frames}",
            source,
            "use a longer video or more photos",
        )
    return frames
