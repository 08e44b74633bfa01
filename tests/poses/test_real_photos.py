"""SfM and calibration on real photo sets (../shared/datasets; skipped when absent)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pwtf import board as boardlib
from pwtf import schemas
from pwtf.geometry import rotation_angle_deg, umeyama_sim3
from pwtf.poses import align, sfm
from pwtf.poses.export import POSES_PRESETS, main


def _dataset(datasets_dir, name):
    d = datasets_dir / name
    if not d.is_dir():
        pytest.skip(f"dataset {name} not found at {d}")
    return d


def _bundle_focal(path) -> float:
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    return float(lines[1].split()[0])  # line 0: "<cameras> <points>", line 1: "f k1 k2" of camera 0


def test_kermit_all_register_and_focal(datasets_dir, tmp_path):
    """The whole stage on a photo folder without a board: all 11 register, focal as Bundler's."""
    d = _dataset(datasets_dir, "kermit")
    cfg = dataclasses.replace(POSES_PRESETS["photos"], align=align.ALIGN_PRESETS["optional_board"])
    m = main(cfg, d, None, tmp_path / "out")
    assert m["registered"] == m["total"] == 11, m["dropped_cameras"]
    f_ref = _bundle_focal(d / "bundle.out")
    assert 680 < f_ref < 700
    assert m["camera_model"] == "SIMPLE_RADIAL"
    f = m["camera_params"][0]
    assert abs(f - f_ref) / f_ref < 0.03, (f, f_ref)
    assert m["reprojection_error_px"] < 1.0
    # no board: loudly not the table frame, and no metric claims
    assert m["frame"] == "arbitrary" and any("ARBITRARY" in w for w in m["warnings"])
    assert m["alignment_residual_mm"] is None and m["scale_error_pct"] is None
    cams = schemas.load(tmp_path / "out" / "cameras.json", schemas.Cameras)
    assert len(cams.frames) == 11 and [f.source_index for f in cams.frames] == list(range(11))


def _temple_truth(path):
    truth = {}
    for ln in path.read_text().splitlines()[1:]:
        parts = ln.split()
        if len(parts) != 22:
            continue
        v = np.array(parts[1:], float)
        K, R, t = v[:9].reshape(3, 3), v[9:18].reshape(3, 3), v[18:21]
        truth[parts[0]] = (K, R, t)
    return truth


def test_temple_ring_poses(datasets_dir, tmp_path):
    d = _dataset(datasets_dir, "temple_sparse_ring")
    truth = _temple_truth(d / "templeSR_par.txt")
    names = sorted(truth)
    assert len(names) == 16
    # The temple's true principal point is 18 px off the image centre: with it fixed at the centre
    # (the default) the worst camera is 1.1 % of the radius off (median 0.36 %); refining it
    # gives 0.46 % / 0.86 deg at most.
    cfg = dataclasses.replace(sfm.SFM_PRESETS["photos"], refine_principal_point=True)
    res = sfm.run(d, names, tmp_path, cfg)
    C, Rw2c, reg = sfm.camera_arrays(res.reconstruction, names)
    assert reg.sum() >= 12, f"registered {reg.sum()} of 16"
    C_true = np.array([-truth[n][1].T @ truth[n][2] for n in names])
    R_true = np.array([truth[n][1] for n in names])
    s, R, t = umeyama_sim3(C[reg], C_true[reg])
    C_al = s * C[reg] @ R.T + t
    radius = np.median(np.linalg.norm(C_true - C_true.mean(0), axis=1))
    err = np.linalg.norm(C_al - C_true[reg], axis=1)
    assert err.max() < 0.01 * radius, (err.max(), radius)
    # camera-to-world rotations: R_c2w_aligned = R @ Rw2c.T vs true Rw2c.T
    rot = [rotation_angle_deg(R @ Rw2c[i].T, R_true[i].T) for i in np.flatnonzero(reg)]
    assert max(rot) < 1.0, rot
    f = next(iter(res.reconstruction.cameras.values())).mean_focal_length()
    assert abs(f - truth[names[0]][0][0, 0]) / truth[names[0]][0][0, 0] < 0.02


def test_opencv_chessboard_calibration(datasets_dir):
    cv2 = pytest.importorskip("cv2")
    d = _dataset(datasets_dir, "opencv_chessboard")
    files = sorted(d.glob("left*.jpg"))
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    spec = boardlib.BoardSpec(9, 6, 0.025)
    K, dist, rms, used = align.calibrate(images, spec)  # the fast detector (fallback: pwtf.board.detect)
    fs = cv2.FileStorage(str(d / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    K_ref = fs.getNode("camera_matrix").mat()
    assert used >= 12
    assert rms < 0.5, rms
    assert abs(K[0, 0] - K_ref[0, 0]) / K_ref[0, 0] < 0.01, (K[0, 0], K_ref[0, 0])
    assert abs(K[1, 1] - K_ref[1, 1]) / K_ref[1, 1] < 0.01


@pytest.mark.slow
def test_opencv_chessboard_calibration_accurate_detector(datasets_dir):
    cv2 = pytest.importorskip("cv2")
    d = _dataset(datasets_dir, "opencv_chessboard")
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in sorted(d.glob("left*.jpg"))]
    K, dist, rms, used = align.calibrate(images, boardlib.BoardSpec(9, 6, 0.025), detector="accurate")
    fs = cv2.FileStorage(str(d / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    K_ref = fs.getNode("camera_matrix").mat()
    assert used >= 12 and rms < 0.5
    assert abs(K[0, 0] - K_ref[0, 0]) / K_ref[0, 0] < 0.01
