import numpy as np
import pytest
import trimesh

from pwtf.mesh import metrics
from pwtf.mesh.tsdf import MeshConfig

BOX = ((-0.2, -0.2, -0.05), (0.2, 0.2, 0.2))


def plane(size=0.6, z=0.0, divisions=30):
    """A flat square at height z, larger than BOX, finely triangulated."""
    xs = np.linspace(-size / 2, size / 2, divisions + 1)
    gx, gy = np.meshgrid(xs, xs)
    verts = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], 1)
    idx = np.arange(verts.shape[0]).reshape(divisions + 1, divisions + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return trimesh.Trimesh(verts, faces, process=False)


def scene():
    box = trimesh.creation.box(extents=[0.1, 0.08, 0.06])
    box.apply_translation([0.03, -0.02, 0.03])
    return trimesh.util.concatenate(
        [plane(), box, trimesh.creation.icosphere(3, 0.04).apply_translation([-0.1, 0.1, 0.04])]
    )


def test_identical_meshes_score_zero():
    m = scene()
    r = metrics.surface_metrics(m, m.copy(), BOX, count=20_000)
    assert r["chamfer_mm"] < 1e-3 and r["accuracy_mm"] < 1e-3 and r["completeness_mm"] < 1e-3
    assert r["fscore"] == pytest.approx(1.0)


def test_plane_shifted_5mm_scores_5mm():
    a, b = plane(), plane(z=0.005)
    assert metrics.chamfer_mm(a, b, BOX, count=20_000) == pytest.approx(5.0, abs=0.05)
    assert metrics.accuracy_mm(a, b, BOX, count=20_000) == pytest.approx(5.0, abs=0.05)
    assert metrics.completeness_mm(a, b, BOX, count=20_000) == pytest.approx(5.0, abs=0.05)
    assert metrics.fscore(a, b, threshold_mm=3.0, box=BOX, count=20_000) == 0.0
    assert metrics.fscore(a, b, threshold_mm=6.0, box=BOX, count=20_000) == pytest.approx(1.0)


def test_scene_shifted_5mm_along_normal_directions():
    """Shifting a whole scene by 5 mm diagonally: every surface moves, chamfer is a few mm."""
    a = scene()
    b = a.copy().apply_translation(np.full(3, 0.005 / np.sqrt(3)))
    r = metrics.surface_metrics(a, b, BOX, count=20_000)
    assert 2.0 < r["chamfer_mm"] < 5.0


def test_missing_part_hurts_completeness_not_accuracy():
    full = scene()
    only_plane = plane()
    r = metrics.surface_metrics(only_plane, full, BOX, count=20_000)
    assert r["accuracy_mm"] < 0.5  # the plane is all correct (where the box sits it is hidden)
    assert r["completeness_mm"] > 3.0  # the objects are missing


def test_crop_to_box_is_exact():
    m = metrics.crop_mesh_to_box(plane(), *BOX)
    assert np.all(m.vertices[:, :2] >= -0.2 - 1e-9) and np.all(m.vertices[:, :2] <= 0.2 + 1e-9)
    assert m.area == pytest.approx(0.4 * 0.4, rel=1e-6)


def test_default_box_and_empty_surface():
    far_away = plane().apply_translation([5.0, 0, 0])
    with pytest.raises(ValueError, match="no surface inside the box"):
        metrics.surface_metrics(far_away, plane(), MeshConfig(), count=1000)
