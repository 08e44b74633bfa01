"""The poses stage end to end on a rendered tabletop with a chessboard (pybullet), plus bad inputs."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from pwtf import schemas
from pwtf.capture.keyframes import KeyframeConfig
from pwtf.geometry import opencv_to_opengl
from pwtf.io import StageError
from pwtf.poses import sfm, testscene
from pwtf.poses.export import PosesConfig, main, read_ply

pytest.importorskip("pybullet")
pycolmap = pytest.importorskip("pycolmap")

SPEC = testscene.DEFAULT_BOARD
FAST = PosesConfig(
    keyframes=KeyframeConfig(num=16),
    sfm=dataclasses.replace(sfm.SFM_PRESETS["video"], max_num_features=2048, first_octave=0, overlap=6),
)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("scene")
    video, gt = testscene.render(root, n_views=32, width=640, height=480, spec=SPEC, video=True)
    return root, video, gt


@pytest.fixture(scope="module")
def run(scene, tmp_path_factory):
    root, video, gt = scene
    out = tmp_path_factory.mktemp("poses") / "out"
    return out, main(FAST, video, SPEC, out, gt_cameras=gt), gt


def test_registers_all_and_aligns_to_table(run):
    out, m, gt = run
    assert m["registered"] == m["total"] == 16
    assert m["registered_fraction"] == 1.0
    assert m["frame"] == "table" and m["board_frames"] >= 12
    assert m["reprojection_error_px"] < 1.0
    assert m["alignment_residual_mm"] < 5.0
    assert abs(m["scale_error_pct"]) < 1.0
    # against the true cameras, after the stage's own alignment only
    assert m["gt_matched"] == 16
    assert m["center_error_mm_median"] < 3.0 and m["center_error_mm_max"] < 6.0, m
    assert m["rotation_error_deg_median"] < 0.5
    assert abs(m["focal_error_pct"]) < 1.0
    schemas.check_metrics("poses", m)


def test_outputs_valid_and_consistent(run):
    out, m, gt = run
    for name in ("cameras.json", "transforms.json", "points.ply", "metrics.json", "cameras.png", "sparse/0"):
        assert (out / name).exists(), name
    assert json.loads((out / "metrics.json").read_text())["registered"] == m["registered"]
    cams = schemas.load(out / "cameras.json", schemas.Cameras)
    assert cams.source == "sfm" and len(cams.frames) == 16
    assert all((out / f.file).is_file() for f in cams.frames)
    assert sorted(p.name for p in (out / "images").iterdir()) == sorted(
        f.file.split("/")[-1] for f in cams.frames
    )
    # transforms.json round-trips to the same camera-to-world
    tj = json.loads((out / "transforms.json").read_text())
    assert (tj["w"], tj["h"]) == (cams.width, cams.height)
    assert tj["fl_x"] == pytest.approx(cams.K[0][0]) and tj["cx"] == pytest.approx(cams.K[0][2] + 0.5)
    by_file = {f.file: np.asarray(f.c2w) for f in cams.frames}
    for fr in tj["frames"]:
        assert np.allclose(
            opencv_to_opengl(np.asarray(fr["transform_matrix"])), by_file[fr["file_path"]], atol=1e-9
        )
    # the COLMAP model is in the table frame too and agrees with cameras.json
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    assert rec.num_reg_images() == 16
    for img in rec.images.values():
        C = img.projection_center()
        assert np.allclose(C, by_file[f"images/{img.name}"][:3, 3], atol=1e-6)
    xyz, rgb = read_ply(out / "points.ply")
    assert len(xyz) == m["num_points"] == rec.num_points3D() > 500
    assert rgb.std() > 5  # coloured
    # the table is z = 0: most sparse points lie on or above it, near the board
    assert np.median(xyz[:, 2]) > -0.005 and np.percentile(np.abs(xyz[:, 2]), 25) < 0.005


def test_projects_board_corners(run):
    """Convention check: the true board corners project onto the detected ones with the stage's cameras."""
    import cv2

    from pwtf import board as boardlib
    from pwtf.geometry import project
    from pwtf.poses import align

    out, m, gt = run
    cams = schemas.load(out / "cameras.json", schemas.Cameras)
    K = np.asarray(cams.K)
    errs = []
    for f in cams.frames:
        c = align.detect_board(cv2.imread(str(out / f.file), cv2.IMREAD_GRAYSCALE), SPEC)
        if c is not None:
            uv, _ = project(boardlib.object_points(SPEC), K, np.asarray(f.c2w))
            errs.append(np.sqrt(np.mean(np.sum((uv - c) ** 2, axis=1))))
    assert len(errs) >= 10 and np.median(errs) < 1.5, errs


def test_bad_input_keeps_previous_outputs(run, tmp_path):
    out, m, gt = run
    before = (out / "cameras.json").read_text()
    (tmp_path / "empty").mkdir()
    with pytest.raises(StageError, match=r"too few frames: found 0 image file"):
        main(FAST, tmp_path / "empty", SPEC, out)
    assert (out / "cameras.json").read_text() == before


def test_board_missing_fails_before_sfm(scene, tmp_path, datasets_dir):
    root, video, gt = scene
    kermit = datasets_dir / "kermit"
    if not kermit.is_dir():
        pytest.skip("kermit dataset not found")
    src = tmp_path / "photos"
    src.mkdir()
    import cv2

    for k, f in enumerate(sorted(kermit.glob("*.jpg"))[:3]):  # half size: detection cost ~ pixels
        cv2.imwrite(str(src / f"a{k}.png"), cv2.resize(cv2.imread(str(f)), (320, 240)))
    with pytest.raises(StageError, match=r"chessboard seen in 0 frames, need 3") as exc:
        main(FAST, src, SPEC, tmp_path / "out")
    assert "require_board=false" in str(exc.value)
    shutil.copy(root / "frames" / "view_0000.png", src / "b0.png")
    with pytest.raises(StageError, match=r"chessboard seen in 1 frame, need 3"):
        main(FAST, src, SPEC, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_unrelated_images_fail_registration(tmp_path):
    import cv2

    src = tmp_path / "noise"
    src.mkdir()
    rng = np.random.default_rng(0)
    for k in range(6):
        cv2.imwrite(str(src / f"n{k}.png"), testscene.noise_texture(240, 320, rng))
    cfg = dataclasses.replace(FAST, align=dataclasses.replace(FAST.align, require_board=False))
    with pytest.raises(StageError, match=r"registered \d of 6 frames"):
        main(cfg, src, None, tmp_path / "out")


def test_flipped_camera_is_detected(run):
    """A camera moved to the far side of the scene (as a repeating texture can do) is flagged."""
    from pwtf.geometry import look_at

    out, m, gt = run
    rec = pycolmap.Reconstruction(out / "sparse" / "0")
    names = sorted(img.name for img in rec.images.values())
    assert sfm.find_outlier_cameras(rec, names, sfm.SfmConfig()) == {}
    img = next(i for i in rec.images.values() if i.name == names[7])
    C = img.projection_center()
    target = np.array([0.14, 0.1, 0.0])
    flipped = look_at([2 * target[0] - C[0], 2 * target[1] - C[1], C[2]], target)  # mirrored round the board
    w2c = np.linalg.inv(flipped)
    rec.frames[img.frame_id].rig_from_world = pycolmap.Rigid3d(pycolmap.Rotation3d(w2c[:3, :3]), w2c[:3, 3])
    rec.update_point_3d_errors()
    bad = sfm.find_outlier_cameras(rec, names, sfm.SfmConfig())
    assert list(bad) == [names[7]], bad
    sfm.drop_images(rec, list(bad))
    assert rec.num_reg_images() == 15


@pytest.mark.slow
def test_full_quality_video(tmp_path):
    """The default 'video' preset on 30 keyframes from a 60-frame scan (several minutes on 2 cores)."""
    video, gt = testscene.render(tmp_path / "scene", n_views=60, spec=SPEC, video=True)
    m = main(PosesConfig(keyframes=KeyframeConfig(num=30)), video, SPEC, tmp_path / "out", gt_cameras=gt)
    assert m["registered_fraction"] == 1.0
    assert m["center_error_mm_median"] < 2.0 and m["center_error_mm_max"] < 4.0, m
    assert m["rotation_error_deg_median"] < 0.2
    assert abs(m["scale_error_pct"]) < 0.5


@pytest.mark.slow
def test_ci_resolution_320x240(tmp_path):
    """The CI profile's size: 320x240 frames with a 50 mm board still align within a few mm."""
    spec = testscene.DEFAULT_BOARD.__class__(7, 6, 0.05)
    video, gt = testscene.render(tmp_path / "scene", n_views=60, width=320, height=240, spec=spec, video=True)
    m = main(PosesConfig(keyframes=KeyframeConfig(num=30)), video, spec, tmp_path / "out", gt_cameras=gt)
    assert m["registered_fraction"] == 1.0
    assert m["board_frames"] >= 20
    assert m["center_error_mm_median"] < 5.0 and m["center_error_mm_max"] < 12.0, m
