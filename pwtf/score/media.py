"""Images and videos as bytes and data URIs, for self-contained HTML reports."""

from __future__ import annotations

import base64
import io
import os
import tempfile
from pathlib import Path

import numpy as np


def png_bytes(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, np.uint8)).save(buf, format="PNG", optimize=False, compress_level=6)
    return buf.getvalue()


def jpeg_bytes(image: np.ndarray, quality: int = 85) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, np.uint8)[..., :3]).convert("RGB").save(
        buf, format="JPEG", quality=quality
    )
    return buf.getvalue()


def data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def image_uri(image: np.ndarray) -> str:
    return data_uri(png_bytes(image), "image/png")


def file_uri(path: Path) -> str:
    mime = {
        ".png": "image/png",
        ".jpg": "image/jpeg",
        ".jpeg": "image/jpeg",
        ".gif": "image/gif",
        ".mp4": "video/mp4",
        ".webp": "image/webp",
    }.get(Path(path).suffix.lower(), "application/octet-stream")
    return data_uri(Path(path).read_bytes(), mime)


def _even(frames: list[np.ndarray]) -> list[np.ndarray]:
    h, w = frames[0].shape[:2]
    return [np.ascontiguousarray(f[: h - h % 2, : w - w % 2, :3]) for f in frames]


def mp4_bytes(frames: list[np.ndarray], fps: float = 30.0) -> bytes | None:
    """H.264 MP4 (yuv420p, faststart) via imageio-ffmpeg; None when it cannot be encoded."""
    if not frames:
        return None
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    frames = _even(frames)
    h, w = frames[0].shape[:2]
    fd, tmp = tempfile.mkstemp(suffix=".mp4")
    os.close(fd)
    try:
        writer = imageio_ffmpeg.write_frames(
            tmp,
            (w, h),
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=None,
            output_params=["-crf", "28", "-preset", "veryfast", "-movflags", "+faststart"],
            macro_block_size=2,
            ffmpeg_log_level="error",
        )
        writer.send(None)
        for f in frames:
            writer.send(f)
        writer.close()
        data = Path(tmp).read_bytes()
        return data or None
    except Exception:  # noqa: BLE001 - no encoder: the caller falls back to an animated image
        return None
    finally:
        Path(tmp).unlink(missing_ok=True)


def gif_bytes(frames: list[np.ndarray], fps: float = 15.0) -> bytes:
    """Animated GIF (the fallback when no H.264 encoder is available)."""
    from PIL import Image

    imgs = [Image.fromarray(f[..., :3]).convert("P", palette=Image.ADAPTIVE) for f in _even(frames)]
    buf = io.BytesIO()
    imgs[0].save(buf, format="GIF", save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return buf.getvalue()


def video(frames: list[np.ndarray], fps: float = 30.0) -> tuple[bytes, str] | None:
    """(bytes, mime) of the best available encoding: H.264 MP4, else an animated GIF."""
    if not frames:
        return None
    data = mp4_bytes(frames, fps)
    if data is not None:
        return data, "video/mp4"
    return gif_bytes(frames[:: max(1, int(round(fps / 15)))], min(fps, 15.0)), "image/gif"
