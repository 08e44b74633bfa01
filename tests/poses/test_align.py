"""Alignment pieces without SfM: RANSAC Sim(3), board PnP, triangulation, outlier cameras."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pwtf import board as boardlib
from pwtf.geometry import intrinsics, look_at, project, rotation_angle_deg
from pwtf.poses import align, sfm


def _random_sim(rng):
    return align.Sim3(
        float(rng.uniform(0.1, 5)), Rotation.random(random_state=1).as_matrix(), rng.normal(0, 1, 3)
    )


def test_ransac_sim3_with_outliers():
    rng = np.random.default_rng(0)
    src = rng.normal(0, 1, (30, 3))
    true = _random_sim(rng)
    dst = true.points(src) + rng.normal(0, 1e-4, (30, 3))
    dst[[3, 7, 11, 20]] += rng.normal(0, 0.5, (4, 3))  # wrong poses
    sim, inl = align.ransac_sim3(src, dst, threshold=0.01)
    assert not inl[[3, 7, 11, 20]].any() and inl.sum() == 26
    assert sim.s == pytest.approx(true.s, rel=1e-3)
    assert rotation_angle_deg(sim.R, true.R) < 0.05
    c2w = look_at([1, 2, 3], [0, 0, 0])
    out = sim.c2w(c2w)
    assert np.allclose(out[:3, 3], sim.points(c2w[:3, 3]))
    assert np.allclose(out[:3, :3], sim.R @ c2w[:3, :3])


def test_board_pose_and_triangulation():
    spec = boardlib.BoardSpec(7, 6, 0.03)
    K = intrinsics(500, 500, 319.5, 239.5)
    obj = boardlib.object_points(spec)
    centre = obj.mean(0)
    cams = [
        look_at([centre[0] + 0.4 * np.cos(a), centre[1] + 0.4 * np.sin(a), 0.45], centre) for a in (0, 1.5, 3)
    ]
    poses = []
    for k, c2w in enumerate(cams):
        uv, z = project(obj, K, c2w)
        assert (z > 0).all()
        est, rms = align.board_pose(uv, K, spec)
        assert rms < 1e-6
        assert np.allclose(est, c2w, atol=1e-6)
        poses.append(align.BoardPose(f"v{k}", uv, est, rms))
    checks = align.board_checks(poses, {p.name: p.c2w for p in poses}, K, spec)
    assert abs(checks["scale_error_pct"]) < 1e-6
    assert checks["board_corner_error_mm"] < 1e-6
    # scaled SfM cameras: the check sees the scale error
    c2w_big = {p.name: np.c_[np.r_[p.c2w[:3, :3], [[0, 0, 0]]], np.r_[1.02 * p.c2w[:3, 3], 1]] for p in poses}
    assert align.board_checks(poses, c2w_big, K, spec)["scale_error_pct"] != pytest.approx(0, abs=0.5)


def test_align_to_board_recovers_frame():
    rng = np.random.default_rng(1)
    true_c2w = {
        f"f{k}": look_at([0.5 * np.cos(a), 0.5 * np.sin(a), 0.4], [0.1, 0.08, 0])
        for k, a in enumerate(np.linspace(0, 5, 12))
    }
    g = _random_sim(rng)  # SfM frame = g^-1 (table)
    inv = align.Sim3(1 / g.s, g.R.T, -g.R.T @ g.t / g.s)
    sfm_c2w = {n: inv.c2w(m) for n, m in true_c2w.items()}
    poses = [align.BoardPose(n, np.zeros((42, 2)), m.copy(), 0.1) for n, m in true_c2w.items()]
    poses[4].c2w[:3, 3] += [0.2, 0, 0]  # one bad PnP
    sim, metrics = align.align_to_board(sfm_c2w, poses, align.AlignConfig())
    assert metrics["board_outliers"] == ["f4"]
    assert metrics["alignment_residual_mm"] < 1e-6
    for n, m in sfm_c2w.items():
        assert np.allclose(sim.c2w(m), true_c2w[n], atol=1e-9)


def test_temporal_outlier_flipped_camera():
    n = 30
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    c2w = [look_at([np.cos(t), np.sin(t), 0.8], [0, 0, 0]) for t in a]
    c2w[12] = look_at([-np.cos(a[12]), -np.sin(a[12]), 0.8], [0, 0, 0])  # flipped to the far side
    C = np.array([m[:3, 3] for m in c2w])
    R = np.array([m[:3, :3].T for m in c2w])
    out = sfm.temporal_outliers(C, R)
    assert list(out) == [12], out
    assert sfm.temporal_outliers(np.delete(C, 12, 0), np.delete(R, 12, 0)) == {}


def test_no_board_transform_known_distance():
    c2w = {
        f"f{k}": look_at([np.cos(t), np.sin(t), 2.0], [0, 0, 0]) for k, t in enumerate(np.linspace(0, 3, 5))
    }
    src = {f"f{k}": 10 * k for k in range(5)}
    pts = np.random.default_rng(0).normal(0, 0.1, (50, 3))
    d = np.linalg.norm(c2w["f0"][:3, 3] - c2w["f4"][:3, 3])
    sim, m = align.no_board_transform(c2w, pts, src, [0, 40, 2 * d])
    assert sim.s == pytest.approx(2.0)
    assert "known camera distance" in m["warning"]
    up = np.mean([-sim.c2w(x)[:3, 1] for x in c2w.values()], axis=0)
    assert up[2] / np.linalg.norm(up) > 0.999
    _, m = align.no_board_transform(c2w, pts, src, None)
    assert "ARBITRARY" in m["warning"]
