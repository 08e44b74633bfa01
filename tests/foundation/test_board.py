"""The chessboard convention: corners come back in object_points order from any viewpoint."""

import cv2
import numpy as np
import pytest

from pwtf import board, geometry


def _render_board(spec, K, c2w, size, pps=48):
    img = board.board_image(spec, pps)
    x0, _, _, y1 = spec.extent()
    s = spec.square_m
    # board-image pixel (c, r) -> table (x, y, 1): affine
    A = np.array([[s / pps, 0, x0 + 0.5 * s / pps], [0, -s / pps, y1 - 0.5 * s / pps], [0, 0, 1]])
    w2c = np.linalg.inv(c2w)
    H = K @ np.column_stack([w2c[:3, 0], w2c[:3, 1], w2c[:3, 3]]) @ A
    warped = cv2.warpPerspective(img, H, size, flags=cv2.INTER_AREA, borderValue=128)
    return warped


@pytest.mark.parametrize("azimuth_deg", [0, 70, 160, 200, 290])
def test_detect_orders_corners_like_object_points(azimuth_deg):
    spec = board.BoardSpec(7, 6, 0.03)
    W, H = 640, 480
    K = geometry.intrinsics(520, 520, (W - 1) / 2, (H - 1) / 2)
    centre = np.array([0.09, 0.075, 0.0])
    a = np.radians(azimuth_deg)
    eye = centre + np.array([0.35 * np.cos(a), 0.35 * np.sin(a), 0.45])
    c2w = geometry.look_at(eye, centre)
    img = _render_board(spec, K, c2w, (W, H))
    corners = board.detect(img, spec)
    assert corners is not None, "board not found"
    expected, _ = geometry.project(board.object_points(spec), K, c2w)
    err = np.linalg.norm(corners - expected, axis=1)
    assert err.max() < 0.5, f"max corner error {err.max():.3f} px at azimuth {azimuth_deg}"


def test_board_needs_mixed_parity():
    with pytest.raises(ValueError, match="even"):
        board.BoardSpec(7, 7, 0.03)


def test_origin_square_is_black():
    spec = board.BoardSpec(5, 4, 0.04)
    img = board.board_image(spec, 20)
    x0, _, _, y1 = spec.extent()
    # centre of square (0,0) is at (-s/2, -s/2)
    c = int((-0.02 - x0) / 0.04 * 20)
    r = int((y1 + 0.02) / 0.04 * 20)
    assert img[r, c] == 0
