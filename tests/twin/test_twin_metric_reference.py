"""twin_metrics measures a twin object against what the true object looks like (its visual
geometry), not the simplification some synthetic assets collide with (issue 6).

The drum stick collides as the convex hull of its octagonal handle and ball head (168 cm^3 on
play_drum seed 0) while a scan sees, and the object is, the handle and head (117 cm^3). A twin
whose closed mesh is exactly the visual stick must score as a perfect reconstruction; against the
hull it scored F 0.85, IoU 0.66, centroid 6.1 mm (bench/twin_visible_cap.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from pwtf import schemas
from pwtf.mesh.ground_truth import visual_bodies
from pwtf.schemas import Pose, RobotSpec, Twin, TwinObject
from pwtf.synth.scene import SceneConfig, generate_world
from pwtf.twin.metrics import true_reference, true_solid, twin_object_metrics


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    root = tmp_path_factory.mktemp("ref_worlds")
    out = {}
    for task in ("play_drum", "water_plant", "clean_up"):
        generate_world(SceneConfig(task=task, seed=0), root / task)
        out[task] = root / task / "world.json"
    return out


def _grid(mesh: trimesh.Trimesh, voxel: float) -> np.ndarray:
    lo, hi = mesh.bounds[0] - voxel, mesh.bounds[1] + voxel
    axes = [np.arange(lo[i], hi[i], voxel) + 0.37 * voxel for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _twin_of(tmp_path, name: str, closed: trimesh.Trimesh, com: np.ndarray):
    """A twin folder holding one object whose closed mesh is ``closed`` (table frame)."""
    d = tmp_path / "twin"
    (d / "objects" / name).mkdir(parents=True)
    local = closed.copy()
    local.apply_translation(-com)
    local.export(d / "objects" / name / "visual.obj")
    closed.export(d / "objects" / name / "surface.ply")
    twin = Twin(
        scene="t",
        source="reconstruction",
        robot=RobotSpec(urdf="franka_panda/panda.urdf", base_pose=Pose([0.6, -0.5, 0.0])),
        objects=[
            TwinObject(name=name, role="movable", urdf=f"objects/{name}/{name}.urdf", pose=Pose(list(com)))
        ],
    )
    schemas.save(d / "twin.json", twin)
    stats = {"objects": {name: {"com": [float(v) for v in com], "volume_m3": None, "mass_kg": 0.06}}}
    (d / "metrics.json").write_text(json.dumps(stats))
    return d / "twin.json"


def test_a_twin_that_is_the_visual_stick_scores_as_perfect(worlds, tmp_path):
    world_json = worlds["play_drum"]
    gt, used = true_reference(world_json, "drum_stick")
    assert used == "visual"
    pts = _grid(gt, 0.001)
    _, vol, centre = true_solid(gt, pts, 0.001)
    hull, used_hull = true_reference(world_json, "drum_stick", "surface")
    assert used_hull == "surface" and hull.volume > 1.3 * vol  # the hull: 168 vs 117 cm^3
    # The visual stick: an octagonal prism of apothem 12 mm plus a ball, handle to the head's centre.
    assert 100e-6 < vol < 130e-6, vol
    m = twin_object_metrics(_twin_of(tmp_path, "drum_stick", gt, centre), world_json, count=5000)[
        "drum_stick"
    ]
    print(m)
    assert m["reference"] == "visual"
    assert m["fscore_5mm"] > 0.97, m
    assert m["volume_iou"] > 0.9, m  # 2 mm voxels; the twin mesh's overlapping bodies by parity
    assert m["centroid_error_mm"] < 1.0, m
    # The same twin against the collision hull: the old reference, out of reach of a faithful twin.
    old = twin_object_metrics(
        _twin_of(tmp_path / "b", "drum_stick", gt, centre), world_json, 0.002, 5000, "surface"
    )
    assert old["drum_stick"]["reference"] == "surface"
    assert old["drum_stick"]["volume_iou"] < 0.75 and old["drum_stick"]["centroid_error_mm"] > 4.0


def test_the_open_cup_is_its_wall_and_floor(worlds):
    """The cup's visual wall and floor share their rim vertices, so the merged mesh splits into
    the closed wall and two open pieces of the floor: tested together they are the closed floor
    (the solid is the cup's material, not the closed cylinder it collides as)."""
    world_json = worlds["water_plant"]
    gt, used = true_reference(world_json, "cup")
    assert used == "visual"
    occ, vol, centre = true_solid(gt, _grid(gt, 0.001), 0.001)
    world = schemas.load(world_json, schemas.World)
    o = next(o for o in world.objects if o.name == "cup")
    bodies = visual_bodies(world_json.parent, o)
    r = max(np.ptp(b.vertices[:, 0]) for b in bodies) / 2
    h = float(gt.bounds[1][2] - gt.bounds[0][2])
    wall = 0.003
    expected = math.pi * r**2 * wall + math.pi * (r**2 - (r - wall) ** 2) * (h - wall)
    # 40-sided polygons instead of circles: 0.4 % less area
    assert vol == pytest.approx(expected, rel=0.03), (vol, expected)
    assert centre[2] - gt.bounds[0][2] > 0.4 * h  # an open cup's material is mostly its wall


def test_the_sponge_is_one_block_whichever_reference(worlds):
    """The sponge's pad sits on its foam (faces doubled at the interface once vertices merge): its
    visual solid is the same block as its collision surface, with the exact volume."""
    world_json = worlds["clean_up"]
    vis, _ = true_reference(world_json, "sponge")
    surf, _ = true_reference(world_json, "sponge", "surface")
    pts = _grid(surf, 0.002)
    occ_v, vol_v, c_v = true_solid(vis, pts, 0.002)
    occ_s, vol_s, c_s = true_solid(surf, pts, 0.002)
    assert vol_v == pytest.approx(vol_s, rel=1e-4)  # exact volumes; the visual OBJ rounds vertices
    assert np.allclose(c_v, c_s, atol=1e-5)
    assert (occ_v != occ_s).mean() < 0.01


def test_an_unknown_reference_is_refused(worlds):
    from pwtf.io import StageError

    with pytest.raises(StageError, match="unknown metric reference"):
        true_reference(worlds["play_drum"], "drum_stick", "hull")


def test_collision_excess_reads_how_far_a_hull_stands_proud():
    """A hull 3 mm larger a side than the true box stands 3 mm proud on average (its corners up to
    3 mm x sqrt 3, in the 95th percentile), one of the true box's own size 0, and one smaller too
    (inside the true solid counts 0: it is what the fingers meet first that matters)."""
    import trimesh

    from pwtf.twin.metrics import collision_excess

    true = trimesh.creation.box([0.09, 0.055, 0.028])
    for grow, expected in ((0.003, 3.0), (0.0, 0.0), (-0.003, 0.0)):
        hull = trimesh.creation.box(np.array([0.09, 0.055, 0.028]) + 2 * grow).vertices
        m = collision_excess([hull], true, 0.002)
        assert m["collision_excess_mean_mm"] == pytest.approx(expected, abs=0.3), (grow, m)
        assert expected - 0.3 <= m["collision_excess_p95_mm"] <= expected * 1.6 + 0.3, (grow, m)
