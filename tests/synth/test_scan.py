"""The synthetic scan: video, ground truth, camera conventions against the rendered board."""

from __future__ import annotations

import json
import os
import stat

import cv2
import numpy as np
import pytest

from pwtf import board, schemas
from pwtf import geometry as G
from pwtf.io import StageError
from pwtf.synth import scan as S

SCENE = {"task": "cucumber_basket", "seed": 0, "distractors": 1}
CLEAN = S.ScanConfig(frames=24, width=320, height=240, artefacts=False, gt_frames=8, board_square_m=0.05)


@pytest.fixture(scope="module")
def clean_scan(tmp_path_factory):
    out = tmp_path_factory.mktemp("scan") / "scene"
    metrics = S.main(SCENE, CLEAN, out)
    return out, metrics


def test_layout_and_metrics(clean_scan):
    out, m = clean_scan
    for rel in (
        "scan.mp4",
        "gt/world.json",
        "gt/cameras.json",
        "contact_sheet.png",
        "overview.png",
        "metrics.json",
    ):
        assert (out / rel).is_file(), rel
    assert not (out / "gt" / "distortion.json").exists()  # distortion is off
    schemas.check_metrics("scan", json.loads((out / "metrics.json").read_text()))
    assert (m["frames"], m["width"], m["height"]) == (24, 320, 240)
    assert m["board_visible_fraction"] >= 0.5
    assert m["settle_displacement_mm_max"] < 3.0
    assert not any(p.name.endswith(".tmp") for p in out.parent.iterdir())


def test_video_decodes_to_frame_count(clean_scan):
    out, _ = clean_scan
    assert S.count_frames(out / "scan.mp4") == 24
    cap = cv2.VideoCapture(str(out / "scan.mp4"))
    ok, frame = cap.read()
    cap.release()
    assert ok and frame.shape == (240, 320, 3)


def test_ground_truth_files_load(clean_scan):
    out, _ = clean_scan
    world = schemas.load(out / "gt" / "world.json", schemas.World)
    cams = schemas.load(out / "gt" / "cameras.json", schemas.Cameras)
    assert len(cams.frames) == 24 and cams.source == "ground_truth"
    assert [f.source_index for f in cams.frames] == list(range(24))
    for o in world.objects:
        assert (out / "gt" / o.urdf).is_file()
        if o.mesh:
            assert (out / "gt" / o.mesh).is_file()
    files = sorted((out / "gt" / "frames").glob("*.npz"))
    assert len(files) == 8
    d = np.load(files[0], allow_pickle=False)
    assert d["depth"].shape == (240, 320) and d["depth"].dtype == np.float32
    assert d["mask"].shape == (240, 320)
    names = list(d["names"])
    assert names[0] == "table" and "cucumber" in names
    # Every object index in the mask names a world object; the table fills much of the view.
    assert set(np.unique(d["mask"])) <= set(range(-1, len(names)))
    assert (d["mask"] == 0).mean() > 0.2


def test_depth_matches_projection_of_table_plane(clean_scan):
    """Back-projected table pixels lie on z = 0: depth, K and c2w agree."""
    out, _ = clean_scan
    d = np.load(sorted((out / "gt" / "frames").glob("*.npz"))[0], allow_pickle=False)
    K, c2w, depth, mask = d["K"], d["c2w"], d["depth"], d["mask"]
    v, u = np.nonzero(mask == 0)
    z = depth[v, u]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(z)], 1) * z[:, None]
    world = rays @ c2w[:3, :3].T + c2w[:3, 3]
    assert np.median(np.abs(world[:, 2])) < 2e-3


def test_board_corners_project_within_half_a_pixel(clean_scan):
    """The exported K and c2w put every board corner where OpenCV finds it in the render.

    Conventions that are off show up as a bias in every frame (half a pixel for a wrong
    principal point, 0.2 px for a board 0.4 mm too high); what remains is the detector's noise,
    which grows on small, grazing views of the board at 320x240.
    """
    out, _ = clean_scan
    world = schemas.load(out / "gt" / "world.json", schemas.World)
    spec = board.BoardSpec(world.board.inner_cols, world.board.inner_rows, world.board.square_m)
    errors, biases, good = [], [], 0
    for f in sorted((out / "gt" / "frames").glob("*.npz")):
        d = np.load(f, allow_pickle=False)
        found = board.detect(d["rgb"], spec)
        if found is None:
            continue
        uv, _ = G.project(board.object_points(spec), d["K"], d["c2w"])
        e = np.linalg.norm(found - uv, axis=1)
        errors.append(e)
        biases.append(np.linalg.norm((found - uv).mean(0)))
        good += e.max() < 0.5
    assert len(errors) >= 3, "board found in fewer than 3 ground-truth frames"
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.2, np.median(errors)
    assert np.percentile(errors, 90) < 0.5, np.percentile(errors, 90)
    assert np.median(biases) < 0.15, biases
    assert good >= len(biases) / 2, (good, len(biases))


def test_renderer_principal_point_is_measured():
    """The renderer's offset from ``project`` is a fixed sub-pixel shift, scaled by supersampling.

    (With geometry's projection matrix compensating TinyRenderer it is 0; before, (0.5, -0.5).)
    """
    K = S.ScanConfig(width=320, height=240).nominal_K()
    one = S.measure_pixel_offset(320, 240, K, supersample=1)
    two = S.measure_pixel_offset(320, 240, K, supersample=2)
    assert np.abs(one).max() < 0.75
    assert np.allclose(two, one / 2, atol=0.1), (one, two)
    assert np.allclose(one * 4, np.round(one * 4), atol=0.4)  # close to a quarter-pixel step


def test_artefacts_and_distortion_sidecar(tmp_path):
    cfg = S.ScanConfig(frames=6, width=160, height=120, gt_frames=1, board_square_m=0.06)
    m = S.main({"task": "press_spacebar", "seed": 1}, cfg, tmp_path / "s")
    assert m["frames"] == 6 and all(m["artefacts"].values())
    dist = json.loads((tmp_path / "s" / "gt" / "distortion.json").read_text())
    assert dist["coefficients"][:2] == [cfg.k1, cfg.k2]
    assert S.count_frames(tmp_path / "s" / "scan.mp4") == 6


def test_distortion_moves_points_as_opencv_says():
    K = G.intrinsics(200, 200, 79.5, 59.5)
    dist = np.array([-0.2, 0.05, 0, 0, 0])
    img = np.zeros((120, 160), np.uint8)
    img[20:23, 20:23] = 255  # a dot near the corner, where distortion is largest
    out = S.distort_image(img, K, dist)
    v, u = np.unravel_index(np.argmax(cv2.GaussianBlur(out.astype(float), (5, 5), 0)), out.shape)
    expect = cv2.projectPoints(
        np.array([[(21 - 79.5) / 200, (21 - 59.5) / 200, 1.0]]), np.zeros(3), np.zeros(3), K, dist
    )[0].ravel()
    assert np.hypot(u - expect[0], v - expect[1]) < 1.5


def test_pipeline_config_layout_is_accepted():
    scene = S.coerce(
        S.SceneConfig,
        {
            "name": "x",
            "kind": "synthetic",
            "task": "press_spacebar",
            "seed": 2,
            "distractors": 0,
            "instruction": "",
            "board": {"inner_cols": 7, "inner_rows": 6, "square_m": 0.05},
            "capture": {},
        },
        "scene",
    )
    assert scene.board_square_m == 0.05 and scene.seed == 2
    scan = S.coerce(S.ScanConfig, {"frames": 10, "orbit_radius_m": 0.7, "board_square_m": 0.0}, "scan")
    assert scan.radius_m == 0.7
    with pytest.raises(StageError, match="framez"):
        S.coerce(S.ScanConfig, {"framez": 3}, "scan")


@pytest.mark.parametrize(
    "scene,key",
    [
        ({"task": "juggle"}, "known tasks"),
        ({"seed": -1}, "seed"),
        ({"seed": 0.5}, "seed"),
        ({"seed": "1"}, "seed"),
    ],
)
def test_bad_scene_input(tmp_path, scene, key):
    with pytest.raises(StageError, match=key):
        S.main(scene, CLEAN, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_bad_scan_input(tmp_path):
    with pytest.raises(StageError, match="frames"):
        S.main(SCENE, S.ScanConfig(frames=0), tmp_path / "out")


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores directory permissions")
def test_unwritable_output_dir(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        with pytest.raises(StageError) as e:
            S.main(SCENE, CLEAN, ro / "scene")
        assert str(ro) in str(e.value)
    finally:
        ro.chmod(stat.S_IRWXU)


def test_output_under_a_file_is_reported(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(StageError) as e:
        S.main(SCENE, CLEAN, f / "scene")
    assert str(f) in str(e.value)


@pytest.mark.slow
def test_default_scan_full_size(tmp_path):
    """The default profile: 90 frames at 640x480 with every artefact on (minutes on 2 cores)."""
    m = S.main({"task": "press_spacebar", "seed": 3, "distractors": 2}, S.ScanConfig(), tmp_path / "s")
    assert (m["frames"], m["width"], m["height"]) == (90, 640, 480)
    assert S.count_frames(tmp_path / "s" / "scan.mp4") == 90
    assert m["board_visible_fraction"] > 0.8
    world = schemas.load(tmp_path / "s" / "gt" / "world.json", schemas.World)
    spec = board.BoardSpec(world.board.inner_cols, world.board.inner_rows, world.board.square_m)
    cap = cv2.VideoCapture(str(tmp_path / "s" / "scan.mp4"))
    found = 0
    for _ in range(0, 90, 10):
        ok, frame = cap.read()
        for _ in range(9):
            cap.read()
        found += ok and board.detect(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB), spec) is not None
    cap.release()
    # Through noise, blur, exposure drift, distortion and mp4 compression, OpenCV still finds it.
    assert found >= 5, found
