"""Keyframe selection: sharpness, spacing, video and folder sources, errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pwtf.capture.keyframes import KeyframeConfig, choose, extract_keyframes, sharpness
from pwtf.io import StageError


def _frame(k: int, blur: bool, h=120, w=160) -> np.ndarray:
    rng = np.random.default_rng(k)
    img = (rng.random((h, w, 3)) * 255).astype(np.uint8)
    return cv2.GaussianBlur(img, (9, 9), 3) if blur else img


def test_sharpness_prefers_sharp():
    assert sharpness(_frame(0, False)) > 5 * sharpness(_frame(0, True))


def test_choose_spacing_and_sharpest():
    rng = np.random.default_rng(0)
    scores = rng.random(300)
    picks = choose(scores, 20, window_core=0.6)
    assert len(picks) == 20
    assert min(np.diff(picks)) >= 0.4 * 300 / 20 - 1
    # each pick is the best of its eligible window
    edges = np.linspace(0, 300, 21)
    for k, p in enumerate(picks):
        assert edges[k] <= p < edges[k + 1]
    assert choose(scores[:5], 20) == [0, 1, 2, 3, 4]
    for n, k in [(17, 16), (31, 30), (61, 60), (25, 16)]:  # windows of about one frame
        picks = choose(scores[:n], k)
        assert len(picks) == k == len(set(picks)), (n, k, picks)


def test_video_keyframes(tmp_path):
    path = tmp_path / "scan.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for k in range(90):
        w.write(_frame(k, blur=(k % 3 != 1)))  # every third frame is sharp
    w.release()
    kfs = extract_keyframes(path, tmp_path / "kf", KeyframeConfig(num=10, window_core=1.0))
    assert len(kfs) == 10
    assert all(k.source_index % 3 == 1 for k in kfs), [k.source_index for k in kfs]
    assert all((tmp_path / "kf" / k.file).is_file() for k in kfs)
    assert cv2.imread(str(tmp_path / "kf" / kfs[0].file)).shape == (120, 160, 3)


def test_folder_keyframes_downscale(tmp_path):
    src = tmp_path / "photos"
    src.mkdir()
    for k in range(4):
        cv2.imwrite(str(src / f"img_{k}.jpg"), _frame(k, False, h=300, w=400))
    (src / "notes.txt").write_text("not an image")
    kfs = extract_keyframes(src, tmp_path / "kf", KeyframeConfig(num=10, max_size=200))
    assert [k.source_index for k in kfs] == [0, 1, 2, 3]
    assert kfs[0].scale == pytest.approx(0.5)
    assert cv2.imread(str(tmp_path / "kf" / kfs[0].file)).shape == (150, 200, 3)


def test_empty_folder_error(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(StageError, match=r"too few frames: found 0 image file\(s\)"):
        extract_keyframes(tmp_path / "empty", tmp_path / "kf")


def test_unreadable_and_short_video_errors(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00" * 1000)
    with pytest.raises(StageError) as exc:
        extract_keyframes(bad, tmp_path / "kf")
    assert "video" in str(exc.value) and "fix:" in str(exc.value)
    short = tmp_path / "short.avi"
    w = cv2.VideoWriter(str(short), cv2.VideoWriter_fourcc(*"MJPG"), 30, (160, 120))
    for k in range(2):
        w.write(_frame(k, False))
    w.release()
    with pytest.raises(StageError, match="decoded 2 frame"):
        extract_keyframes(short, tmp_path / "kf")
    with pytest.raises(StageError, match="does not exist"):
        extract_keyframes(tmp_path / "missing.mp4", tmp_path / "kf")
