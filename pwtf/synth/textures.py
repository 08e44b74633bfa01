"""Procedural, seeded textures: non-repeating and rich in corners, so SIFT finds many matches.

Every texture is a multi-octave value noise in a random palette with random shapes painted on
top. Nothing tiles: a texture covers its whole surface once (see :mod:`pwtf.synth.meshes`).
"""

from __future__ import annotations

import cv2
import numpy as np


def value_noise(rng: np.random.Generator, size: int, octaves: int = 5) -> np.ndarray:
    """Fractal value noise in [0, 1], (size, size) float32."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = 4 * 2**o
        grid = rng.random((cells, cells)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.55
    out /= total
    lo, hi = np.percentile(out, [1, 99])
    return np.clip((out - lo) / max(hi - lo, 1e-6), 0, 1)


def _palette(rng: np.random.Generator, base_rgb=None, spread: float = 0.5) -> np.ndarray:
    """Three colours (3,3) in [0,1] around ``base_rgb`` (random if None)."""
    base = rng.random(3) if base_rgb is None else np.asarray(base_rgb, float)
    cols = base[None, :] + spread * (rng.random((3, 3)) - 0.5)
    return np.clip(cols, 0.02, 0.98)


def _paint_shapes(rng: np.random.Generator, img: np.ndarray, count: int, spread: float) -> None:
    """Random filled circles, rectangles and lines (colours in [0, 1]): corners for feature detectors."""
    size = img.shape[0]
    mean = img.reshape(-1, 3).mean(0)
    for _ in range(count):
        col = np.clip(mean + spread * (rng.random(3) - 0.5) * 2, 0, 1)
        col = tuple(float(c) for c in col)
        kind = rng.integers(3)
        x, y = (int(v) for v in rng.integers(0, size, 2))
        r = int(rng.integers(max(size // 120, 2), max(size // 28, 3)))
        if kind == 0:
            cv2.circle(img, (x, y), r, col, -1, cv2.LINE_AA)
        elif kind == 1:
            w, h = (int(v) for v in rng.integers(r // 2 + 1, 2 * r + 2, 2))
            cv2.rectangle(img, (x, y), (x + w, y + h), col, -1, cv2.LINE_AA)
        else:
            x2, y2 = (int(v) for v in rng.integers(0, size, 2))
            x2, y2 = x + (x2 - x) // 4, y + (y2 - y) // 4
            cv2.line(img, (x, y), (x2, y2), col, max(1, r // 4), cv2.LINE_AA)


def make_texture(
    rng: np.random.Generator,
    size: int = 512,
    base_rgb=None,
    spread: float = 0.5,
    shapes: int = 120,
    stripes: int = 0,
) -> np.ndarray:
    """A seeded texture as a uint8 RGB (size, size, 3) image.

    ``base_rgb`` keeps an object recognisable (the cucumber stays green); ``stripes`` adds soft
    bands along the texture's u direction (cucumber skin).
    """
    pal = _palette(rng, base_rgb, spread).astype(np.float32)
    n1, n2 = value_noise(rng, size)[..., None], value_noise(rng, size, octaves=6)[..., None]
    img = pal[0] + (pal[1] - pal[0]) * n1
    img += (pal[2] - img) * (0.35 * n2)
    if stripes:
        v = np.linspace(0, 2 * np.pi * stripes, size, dtype=np.float32)
        band = 0.5 + 0.5 * np.sin(v + 4.8 * n1[:, 0, 0])
        img *= (0.75 + 0.25 * band)[:, None, None]
    img = np.ascontiguousarray(img, dtype=np.float32)
    _paint_shapes(rng, img, shapes, spread * 0.35)
    # Fine grain: gives every patch its own signature at close range.
    img = img * 255.0 + rng.standard_normal((size, size, 1), dtype=np.float32) * 6.0
    return np.clip(img, 0, 255).astype(np.uint8)


def save_png(path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image (cv2 wants BGR)."""
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
