"""The robot in a user's capture: a column standing at the robot's mount is cut out of the twin's
background (collision mesh, visual mesh, Gaussians) before the twin is built; the table around
it and the clutter beside it stay, and the simulated Franka no longer meets a frozen copy."""

import json

import numpy as np
import pybullet as p
import pytest
import trimesh

from pwtf.segment.plane import Plane
from pwtf.segment.stage import Segmentation
from pwtf.splat.model import from_points
from pwtf.twin import reconstruct as R
from pwtf.twin.load import load

MOUNT = np.array([0.6, -0.5, 0.0])  # ReconstructConfig's default robot_position


def captured_background():
    """A table (grid, z = 0) with what a capture sees of the robot at the mount (a 40 cm column
    of radius 6 cm) and a box of clutter 25 cm from it."""
    table = trimesh.creation.box([0.9, 0.9, 0.02])
    table.apply_translation([0.6, -0.3, -0.01])
    table = table.subdivide().subdivide().subdivide()
    table.update_faces(table.triangles_center[:, 2] > -1e-4)  # the top only, as a scan sees it
    column = trimesh.creation.cylinder(radius=0.06, height=0.4, sections=24).subdivide().subdivide()
    column.apply_translation(MOUNT + [0, 0, 0.2])
    clutter = trimesh.creation.box([0.06, 0.06, 0.1]).subdivide().subdivide()
    clutter.apply_translation([0.6, -0.25, 0.05])
    mesh = trimesh.util.concatenate([table, column, clutter])
    mesh.remove_unreferenced_vertices()
    return mesh, column, clutter


def _build(tmp_path, crop: bool):
    mesh, column, clutter = captured_background()
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    nf, nv = len(mesh.faces), len(mesh.vertices)
    seg = Segmentation(mesh, plane, [], [], np.zeros(nf, np.int64), np.zeros(nv, np.int64))
    pts, _ = trimesh.sample.sample_surface(mesh, 6000, seed=0)
    gauss = from_points(pts, np.full((len(pts), 3), 0.5), normals="up")
    in_column = (np.linalg.norm(pts[:, :2] - MOUNT[:2], axis=1) < 0.07) & (pts[:, 2] > 0.01)
    out = tmp_path / ("crop" if crop else "nocrop")
    out.mkdir()
    cfg = R.ReconstructConfig(robot_crop=crop)
    twin, _, stats = R.build_twin(seg, gauss, out, "capture", cfg)
    from pwtf import schemas

    schemas.save(out / "twin.json", twin)
    return out / "twin.json", stats, int(in_column.sum()), column, clutter


def _hit_z(client: int, body: int, xy) -> float:
    """Height where a ray straight down at ``xy`` first meets ``body`` (-inf: nothing)."""
    res = p.rayTest([xy[0], xy[1], 1.0], [xy[0], xy[1], -0.5], physicsClientId=client)[0]
    return res[3][2] if res[0] == body else -np.inf


@pytest.mark.parametrize("crop", [True, False])
def test_the_robot_column_is_cut_from_the_background(tmp_path, crop):
    twin_json, stats, n_column, column, clutter = _build(tmp_path, crop)
    rc = stats["robot_crop"]
    print(f"\ncrop={crop}: {rc}")
    tw = load(twin_json, settle=False)
    try:
        c, bg = tw.client, tw.bodies["background"]
        # Where the Franka meets the background above the table (its base stands on the table).
        touching = [
            q for q in p.getClosestPoints(tw.robot.body, bg, 0.0, physicsClientId=c) if q[6][2] > 0.01
        ]
        p.removeBody(tw.robot.body, physicsClientId=c)  # rays below meet the background only
        col_top, next_to = _hit_z(c, bg, MOUNT[:2] + [0.03, 0.0]), _hit_z(c, bg, MOUNT[:2] + [0.25, 0.0])
        box_top = _hit_z(c, bg, [0.6, -0.25])
    finally:
        tw.close()
    # The clutter stays a collision body; the table around the mount stays (top at z = 0).
    assert box_top == pytest.approx(0.1, abs=0.01)
    assert next_to == pytest.approx(0.0, abs=0.005)
    if crop:
        assert rc["vertices_removed"] >= int((column.vertices[:, 2] > 0.01).sum())
        assert rc["gaussians_removed"] == pytest.approx(n_column, rel=0.1)
        assert col_top == pytest.approx(0.0, abs=0.005)  # only the table under the mount is left
        assert not touching  # the simulated Franka meets no frozen copy of itself
        bg_mesh = trimesh.load(twin_json.parent / "background" / "visual.obj", force="mesh")
        near = np.linalg.norm(bg_mesh.vertices[:, :2] - MOUNT[:2], axis=1) < 0.15
        assert not (near & (bg_mesh.vertices[:, 2] > R.ReconstructConfig().robot_crop_min_height_m)).any()
        assert (near & (np.abs(bg_mesh.vertices[:, 2]) < 0.002)).sum() > 20  # the table there stays
    else:  # the control: the column is a collision body the Franka stands inside
        assert rc["vertices_removed"] == 0 and rc["gaussians_removed"] == 0
        assert col_top == pytest.approx(0.4, abs=0.01)
        assert touching
    metrics_like = json.loads(json.dumps(rc))  # JSON-ready for metrics.json
    assert metrics_like["radius_m"] == 0.15


def test_nothing_is_cropped_where_nothing_stands_at_the_mount(tmp_path):
    """A capture where the robot was not seen (a synthetic scan): the crop removes nothing."""
    mesh, _, clutter = captured_background()
    keep = np.linalg.norm(mesh.triangles_center[:, :2] - MOUNT[:2], axis=1) > 0.07
    mesh.update_faces(keep | (mesh.triangles_center[:, 2] < 0.005))
    mesh.remove_unreferenced_vertices()
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    out, stats = R.crop_robot(mesh, plane, MOUNT, R.ReconstructConfig())
    assert stats["vertices_removed"] == 0 and out is mesh
