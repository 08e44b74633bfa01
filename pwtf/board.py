"""The chessboard that defines the metric table frame.

Convention (pinned by tests):

* A board has ``inner_cols`` x ``inner_rows`` inner corners and squares of ``square_m`` metres.
  One of the two counts must be even and the other odd, so the board is not symmetric under a
  half turn and its corner ordering can be made unambiguous.
* Table frame: origin at the **origin corner**, the inner corner next to the board's black
  corner square; x along the ``inner_cols`` direction, y along ``inner_rows``, z = x × y points
  up, out of the table. The board's printed surface is z = 0.
* Corner (i, j), i < inner_cols, j < inner_rows, sits at (i * square_m, j * square_m, 0).
  Square (a, b), a <= inner_cols, b <= inner_rows, spans x in [(a-1)s, a s], y in [(b-1)s, b s]
  and is black when a + b is even: square (0, 0), diagonally outside the origin, is black and the
  opposite corner square is white.
* :func:`detect` returns corners in the order of :func:`object_points` (index j * inner_cols + i):
  it fixes the handedness so that z faces the camera, then the half-turn ambiguity by colour.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class BoardSpec:
    inner_cols: int = 7
    """Inner corners along the board's x axis."""
    inner_rows: int = 6
    """Inner corners along the board's y axis (parity must differ from ``inner_cols``)."""
    square_m: float = 0.03
    """Side of one square in metres."""
    margin_squares: float = 0.75
    """White border around the squares, in squares (OpenCV needs a quiet zone)."""

    def __post_init__(self):
        if (self.inner_cols + self.inner_rows) % 2 == 0:
            raise ValueError(
                f"chessboard {self.inner_cols}x{self.inner_rows}: one inner-corner count must be "
                "even and the other odd, otherwise the corner ordering is ambiguous"
            )
        if self.square_m <= 0:
            raise ValueError(f"chessboard square_m must be > 0, got {self.square_m}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.inner_cols, self.inner_rows)

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the printed board including its margin, metres."""
        s, m = self.square_m, self.margin_squares * self.square_m
        return (-s - m, self.inner_cols * s + m, -s - m, self.inner_rows * s + m)


def object_points(spec: BoardSpec) -> np.ndarray:
    """(inner_cols * inner_rows, 3) corner positions in the table frame."""
    j, i = np.mgrid[0 : spec.inner_rows, 0 : spec.inner_cols]
    pts = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * spec.square_m
    return pts.astype(np.float64)


def board_image(spec: BoardSpec, px_per_square: int = 64) -> np.ndarray:
    """The printed board as a uint8 grey image, seen from above: x to the right, y up.

    Pixel (r, c) covers x = x_min + (c + 0.5) / px_per_square * s, y = y_max - (r + 0.5) / ... .
    """
    x0, x1, y0, y1 = spec.extent()
    s = spec.square_m
    w = int(round((x1 - x0) / s * px_per_square))
    h = int(round((y1 - y0) / s * px_per_square))
    c, r = np.meshgrid(np.arange(w), np.arange(h))
    x = x0 + (c + 0.5) / px_per_square * s
    y = y1 - (r + 0.5) / px_per_square * s
    a = np.floor(x / s).astype(int) + 1
    b = np.floor(y / s).astype(int) + 1
    inside = (a >= 0) & (a <= spec.inner_cols) & (b >= 0) & (b <= spec.inner_rows)
    black = inside & ((a + b) % 2 == 0)
    img = np.full((h, w), 255, np.uint8)
    img[black] = 0
    return img


def _sample(gray: np.ndarray, uv: np.ndarray) -> float:
    u, v = int(round(uv[0])), int(round(uv[1]))
    h, w = gray.shape
    u, v = min(max(u, 0), w - 1), min(max(v, 0), h - 1)
    return float(gray[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2].mean())


def order_corners(gray: np.ndarray, corners: np.ndarray, spec: BoardSpec) -> np.ndarray:
    """Reorder OpenCV's corners (N,2) to the convention in the module docstring."""
    grid = corners.reshape(spec.inner_rows, spec.inner_cols, 2)
    dx = grid[0, 1] - grid[0, 0]
    dy = grid[1, 0] - grid[0, 0]
    # With v pointing down in the image, z = x × y faces the camera when this cross is < 0.
    if dx[0] * dy[1] - dx[1] * dy[0] > 0:
        grid = grid[:, ::-1]  # mirror x to flip handedness
    # Half-turn ambiguity: the square diagonally outside the origin corner must be black.
    def outside(g):
        d = (g[0, 1] - g[0, 0]) + (g[1, 0] - g[0, 0])
        return _sample(gray, g[0, 0] - 0.5 * d)

    rotated = grid[::-1, ::-1]
    if outside(rotated) < outside(grid):
        grid = rotated
    return np.ascontiguousarray(grid.reshape(-1, 2))


def detect(image: np.ndarray, spec: BoardSpec) -> np.ndarray | None:
    """Find the board in an RGB or grey uint8 image. Returns (N,2) ordered corners or None."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    found, corners = cv2.findChessboardCornersSB(gray, spec.pattern_size, flags=flags)
    if not found:
        return None
    return order_corners(gray, corners.reshape(-1, 2).astype(np.float64), spec)
