"""Image checks, PNG data URLs and pixel hashes for VLM requests."""

from __future__ import annotations

import base64
import hashlib
import io

import numpy as np

from pwtf.vlm.protocol import Image

_DATA_URL_PREFIX = "data:image/"


def check_image(image: Image, what: str = "image") -> np.ndarray:
    """Return ``image`` as a C-contiguous ``uint8`` (H, W, 3) array or raise ``ValueError``."""
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ValueError(f"{what}: expected uint8 pixels, got {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{what}: expected shape (H, W, 3), got {arr.shape}")
    return np.ascontiguousarray(arr)


def pixel_hash(image: Image) -> str:
    """sha256 over the shape and raw pixels: independent of how the image was ever encoded."""
    arr = check_image(image)
    digest = hashlib.sha256(f"{arr.shape[0]}x{arr.shape[1]}x{arr.shape[2]}:".encode())
    digest.update(arr.tobytes())
    return digest.hexdigest()


def encode_png(image: Image, compress_level: int = 1) -> bytes:
    """PNG bytes of ``image`` (lossless; level 1 is fast and small enough for renders)."""
    from PIL import Image as PILImage

    buf = io.BytesIO()
    PILImage.fromarray(check_image(image)).save(buf, format="PNG", compress_level=compress_level)
    return buf.getvalue()


def png_data_url(image: Image, compress_level: int = 1) -> str:
    """``data:image/png;base64,...`` URL of ``image``, as chat-completions servers accept."""
    return "data:image/png;base64," + base64.b64encode(encode_png(image, compress_level)).decode("ascii")


def decode_data_url(url: str) -> np.ndarray:
    """Pixels of a ``data:image/<fmt>;base64,...`` URL (PNG, JPEG, ...) as uint8 (H, W, 3)."""
    from PIL import Image as PILImage

    if not url.startswith(_DATA_URL_PREFIX) or ";base64," not in url:
        raise ValueError(f"not a base64 image data URL: {url[:40]!r}")
    raw = base64.b64decode(url.split(";base64,", 1)[1], validate=True)
    with PILImage.open(io.BytesIO(raw)) as img:
        return np.asarray(img.convert("RGB"), dtype=np.uint8).copy()
