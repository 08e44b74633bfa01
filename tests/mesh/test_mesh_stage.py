"""The mesh stage: outputs, atomic writes and the errors a user sees."""

import json

import numpy as np
import pytest
import trimesh
from PIL import Image

from pwtf import schemas
from pwtf.io import StageError
from pwtf.mesh import stage


def write_cameras(path, scan, c2ws=None):
    c2ws = scan["c2ws"] if c2ws is None else c2ws
    cams = schemas.Cameras(
        width=scan["width"],
        height=scan["height"],
        K=np.asarray(scan["K"]).tolist(),
        frames=[
            schemas.CameraFrame(file=f"{i:03d}.png", c2w=np.asarray(c).tolist()) for i, c in enumerate(c2ws)
        ],
        source="ground_truth",
    )
    schemas.save(path, cams)
    return path


def source(scan):
    return lambda i: (scan["depths"][i], scan["colors"][i])


@pytest.fixture(scope="module")
def stage_run(scan, tmp_path_factory):
    root = tmp_path_factory.mktemp("mesh_stage")
    cams = write_cameras(root / "cameras.json", scan)
    gt_path = root / "gt.ply"
    scan["gt"].export(gt_path)
    out = root / "out"
    m = stage.main(cams, source(scan), out, scan["cfg"], gt_mesh=gt_path)
    return root, out, m


def test_outputs(stage_run):
    _, out, m = stage_run
    assert sorted(p.name for p in out.iterdir()) == ["mesh.png", "metrics.json", "scene.ply"]
    saved = json.loads((out / "metrics.json").read_text())
    schemas.check_metrics("mesh", saved)
    for key in ("num_vertices", "num_faces", "chamfer_mm", "accuracy_mm", "completeness_mm", "fscore"):
        assert key in saved
    assert saved["chamfer_mm"] < 2.5 and saved == pytest.approx(m)
    ply = trimesh.load(out / "scene.ply", force="mesh")
    assert len(ply.faces) == saved["num_faces"] and len(ply.vertices) == saved["num_vertices"]
    colours = np.asarray(ply.visual.vertex_colors)[:, :3]
    assert colours.std(0).max() > 20  # real colours, not a constant default
    img = np.asarray(Image.open(out / "mesh.png"))
    assert img.shape == (480, 640, 3) and (img < 250).any(axis=2).mean() > 0.2


def test_without_gt_only_counts(scan, tmp_path):
    every = slice(None, None, 3)  # 8 of the 24 views keep this quick
    cams = write_cameras(tmp_path / "cameras.json", scan, scan["c2ws"][every])
    seq = list(zip(scan["depths"][every], scan["colors"][every]))
    m = stage.main(cams, seq, tmp_path / "out", scan["cfg"])
    assert m["num_faces"] > 0 and "chamfer_mm" not in m


def test_rerun_replaces_outputs_and_failure_keeps_them(scan, stage_run, tmp_path):
    root, out, _ = stage_run
    before = (out / "scene.ply").read_bytes()
    with pytest.raises(StageError):
        stage.main(root / "cameras.json", [], out, scan["cfg"])
    assert (out / "scene.ply").read_bytes() == before
    assert not [p for p in root.iterdir() if p.name.startswith(".out.")]  # no temp leftovers


def test_no_depth(scan, tmp_path):
    cams = write_cameras(tmp_path / "cameras.json", scan)
    with pytest.raises(StageError, match="no depth maps were given"):
        stage.main(cams, [], tmp_path / "out", scan["cfg"])
    with pytest.raises(StageError, match="no depth source"):
        stage.main(cams, None, tmp_path / "out", scan["cfg"])
    empty = [(np.zeros_like(d), c) for d, c in zip(scan["depths"], scan["colors"])]
    with pytest.raises(StageError, match="no depth: every depth map is empty"):
        stage.main(cams, empty, tmp_path / "out", scan["cfg"])
    assert not (tmp_path / "out").exists()


def test_count_mismatch(scan, tmp_path):
    cams = write_cameras(tmp_path / "cameras.json", scan)
    seq = list(zip(scan["depths"], scan["colors"]))[:-2]
    with pytest.raises(StageError, match=r"24 cameras in cameras.json but 22 depth maps"):
        stage.main(cams, seq, tmp_path / "out", scan["cfg"])

    def short(i):
        return seq[i]

    with pytest.raises(StageError, match=r"24 cameras in cameras.json but no depth map for frame 22"):
        stage.main(cams, short, tmp_path / "out", scan["cfg"])


def test_wrong_resolution(scan, tmp_path):
    cams = write_cameras(tmp_path / "cameras.json", scan)
    seq = [(d[::2, ::2], c[::2, ::2]) for d, c in zip(scan["depths"], scan["colors"])]
    with pytest.raises(StageError, match="do not match the cameras"):
        stage.main(cams, seq, tmp_path / "out", scan["cfg"])


def test_nan_cameras(scan, tmp_path):
    # in a file: the schema reader refuses the non-finite number and names the field
    path = write_cameras(tmp_path / "cameras.json", scan)
    data = json.loads(path.read_text())
    data["frames"][3]["c2w"][0][3] = float("nan")
    path.write_text(json.dumps(data))  # NaN, as a careless writer would put it
    with pytest.raises(StageError, match=r"frames\[3\]\.c2w.*finite"):
        stage.main(path, source(scan), tmp_path / "out", scan["cfg"])
    # passed as an object: the stage's own check names the frame
    cams = schemas.load(write_cameras(tmp_path / "ok.json", scan), schemas.Cameras)
    cams.frames[3].c2w[0][3] = float("nan")
    with pytest.raises(StageError, match=r"camera 3 \(003.png\) has a NaN"):
        stage.main(cams, source(scan), tmp_path / "out", scan["cfg"])


def test_non_rigid_camera(scan, tmp_path):
    c2ws = [c.copy() for c in scan["c2ws"]]
    c2ws[5][:3, :3] *= 2.0
    path = write_cameras(tmp_path / "cameras.json", scan, c2ws)
    with pytest.raises(StageError, match="camera 5 .* not orthonormal"):
        stage.main(path, source(scan), tmp_path / "out", scan["cfg"])


def test_empty_mesh_after_crop(scan, tmp_path):
    """Cameras 1 m too high (a wrong table frame): the surface lands below the box."""
    c2ws = [c.copy() for c in scan["c2ws"]]
    for c in c2ws:
        c[2, 3] += 1.0
    path = write_cameras(tmp_path / "cameras.json", scan, c2ws)
    with pytest.raises(
        StageError,
        match="the fused mesh is empty inside the workspace box .*check the table frame / depth_trunc",
    ):
        stage.main(path, source(scan), tmp_path / "out", scan["cfg"])
    assert not (tmp_path / "out").exists()


def test_rendered_depth_source_adapts_a_splat_renderer(scan, tmp_path):
    """A stand-in for pwtf.splat.render.render: returns the true depth, alpha and rgb in [0, 1]."""
    from types import SimpleNamespace

    calls = []

    def fake_render(gaussians, K, c2w, width, height, backend="torch"):
        i = next(j for j, c in enumerate(scan["c2ws"]) if np.allclose(c, c2w))
        calls.append((gaussians, backend, width, height))
        d = scan["depths"][i]
        return SimpleNamespace(
            median_depth=d, alpha=(d > 0).astype(np.float32), rgb=scan["colors"][i] / 255.0
        )

    cams = schemas.load(write_cameras(tmp_path / "cameras.json", scan), schemas.Cameras)
    src = stage.rendered_depth_source(fake_render, "G", cams, backend="numba")
    d, rgb = src(2)
    np.testing.assert_array_equal(d, scan["depths"][2])
    np.testing.assert_array_equal(rgb, scan["colors"][2])
    assert calls == [("G", "numba", scan["width"], scan["height"])]
