"""Named static parts: the reconstructed twin of a lowest_tune world cuts each bar the user
clicks and measures (twin.build.parts, as conf/objects writes them) out of the xylophone's solid
as its own static body, named as the task's goal names it, so a stick's contacts are per bar and
the planner finds them; a part off its object, of a movable object or of an object the
segmentation lacks is a clear error."""

import json

import numpy as np
import pybullet as p
import pytest
import trimesh
from heightfield_mesh import topdown_scan as topdown_scan_of

from pwtf import schemas
from pwtf.segment import SegmentConfig
from pwtf.segment import stage as seg_stage
from pwtf.segment.metrics import true_surface
from pwtf.segment.scene_objects import part_specs
from pwtf.twin import reconstruct as R
from pwtf.twin.fixtures import cached_gt_twin
from pwtf.twin.load import load


def topdown_scan(world_json, names, spacing: float = 0.002, noise: float = 0.0005) -> trimesh.Trimesh:
    """What a top-down TSDF scan of the table with the objects ``names`` on it sees: one connected
    height field (nothing under an overhang), a little noise, grey table and dark objects."""
    return topdown_scan_of(
        trimesh.util.concatenate([true_surface(world_json, n) for n in names]),
        0.06,
        (120, 80, 40),
        spacing,
        noise,
    )


@pytest.fixture(scope="module")
def xylophone_twin(tmp_path_factory):
    world_json, _ = cached_gt_twin("lowest_tune", 1, tmp_path_factory)
    world = schemas.load(world_json, schemas.World)
    bars = [b["name"] for b in world.goal["bars"]]
    root = tmp_path_factory.mktemp("xylophone_recon")
    mesh_path = root / "scene.ply"
    topdown_scan(world_json, ["xylophone", *bars]).export(mesh_path)
    centre = true_surface(world_json, "xylophone").bounds.mean(0)
    seg_cfg = SegmentConfig(
        targets=["xylophone"], points={"xylophone": centre.tolist()}, views=16, width=128, height=96
    )
    objects_json = seg_stage.main(mesh_path, None, world.instruction, None, root / "segment", seg_cfg)
    # What the user says (conf/objects, written by pwtf.segment.scene_objects): a click on each
    # bar, the direction of its length, its size and thickness.
    specs = part_specs("lowest_tune", world_json)
    parts = {name: R.PartRegion(object="xylophone", **spec) for name, spec in specs.items()}
    cfg = R.ReconstructConfig(segment=seg_cfg, static=["xylophone"], decomposition="vhacd", parts=parts)
    args = (mesh_path, None, None, "", None)
    twin_json = R.main(*args, root / "twin", cfg, scene="lowest_tune_1", segmentation=objects_json)
    return {"twin_json": twin_json, "world_json": world_json, "world": world, "bars": bars, "args": args,
            "objects_json": objects_json, "cfg": cfg}  # fmt: skip


def test_each_bar_is_a_static_body_named_as_in_the_goal(xylophone_twin):
    world, bars = xylophone_twin["world"], xylophone_twin["bars"]
    twin = schemas.load(xylophone_twin["twin_json"], schemas.Twin)
    by_name = {o.name: o for o in twin.objects}
    assert set(by_name) == {"xylophone", *bars}
    assert world.goal["target"] in by_name  # what the task's measure reads
    assert not any(o.movable for o in twin.objects)
    metrics = json.loads((xylophone_twin["twin_json"].parent / "metrics.json").read_text())["objects"]
    assert metrics["xylophone"]["static_parts"] == bars
    truth = {o.name: o for o in world.objects}
    half_w, half_t = world.goal["bar_half_width"], world.goal["bar_half_thickness"]
    for spec in world.goal["bars"]:
        m = metrics[spec["name"]]
        assert m["part_of"] == "xylophone"
        true_volume = spec["length"] * 2 * half_w * 2 * half_t
        assert m["volume_m3"] == pytest.approx(true_volume, rel=0.3), spec["name"]
        centre = np.asarray(truth[spec["name"]].pose.position)
        assert np.linalg.norm(np.asarray(m["com"])[:2] - centre[:2]) < 0.004, spec["name"]
        assert abs(m["com"][2] - centre[2]) < 0.004, spec["name"]
    # The bars left the xylophone's solid: what remains is about the true base.
    base = true_surface(xylophone_twin["world_json"], "xylophone")
    assert metrics["xylophone"]["volume_m3"] < 1.3 * base.volume


def test_a_stick_head_on_the_longest_bar_touches_that_bar_only(xylophone_twin):
    """Contacts are per body: a ball the size of the stick's head resting on the longest bar
    touches that bar's body, neither its neighbours nor the base."""
    world = xylophone_twin["world"]
    target = world.goal["target"]
    r = world.goal["head_radius"]
    tw = load(xylophone_twin["twin_json"])
    try:
        c = tw.client
        bar = next(o for o in world.objects if o.name == target)
        top = np.asarray(bar.pose.position) + [0.0, 0.0, world.goal["bar_half_thickness"]]
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=r, physicsClientId=c)
        ball = p.createMultiBody(
            0.02, shape, basePosition=(top + [0, 0, r + 0.002]).tolist(), physicsClientId=c
        )
        for _ in range(120):
            p.stepSimulation(physicsClientId=c)
        names = {v: k for k, v in tw.bodies.items()}
        touched = {names.get(cp[2]) for cp in p.getContactPoints(bodyA=ball, physicsClientId=c)}
        assert touched == {target}, touched
    finally:
        tw.close()


def test_the_planner_finds_every_bar_the_goal_names_and_metrics_measure_each(xylophone_twin):
    from pwtf.plan.mpc import goal_names, role_name_map
    from pwtf.twin.metrics import twin_object_metrics

    world = xylophone_twin["world"]
    twin = schemas.load(xylophone_twin["twin_json"], schemas.Twin)
    named = set(role_name_map(world, twin).values())
    wanted = set(goal_names(world.goal, world)[0]) - {"drum_stick"}  # this scan has no stick
    assert wanted == {"xylophone", *xylophone_twin["bars"]} and wanted <= named
    m = twin_object_metrics(xylophone_twin["twin_json"], xylophone_twin["world_json"], count=5000)
    for name in xylophone_twin["bars"]:
        print(f"{name}: F@5mm {m[name]['fscore_5mm']:.3f}, centroid {m[name]['centroid_error_mm']:.1f} mm")
        assert m[name]["fscore_5mm"] > 0.8, (name, m[name])


def test_a_part_off_its_object_of_a_movable_or_unknown_object_is_a_clear_error(xylophone_twin, tmp_path):
    cfg = xylophone_twin["cfg"]
    off = R.PartRegion(object="xylophone", point=[5.0, 5.0, 0.04], size=[0.1, 0.028], thickness=0.012)
    bad = R.ReconstructConfig(segment=cfg.segment, static=["xylophone"], decomposition="hull",
                              parts={"xylophone_bar_0": off})  # fmt: skip
    with pytest.raises(R.StageError, match="(?s)part 'xylophone_bar_0'.*fix: check twin.build.parts"):
        R.main(*xylophone_twin["args"], tmp_path / "a", bad, segmentation=xylophone_twin["objects_json"])
    assert not (tmp_path / "a").exists()
    movable = R.ReconstructConfig(segment=cfg.segment, decomposition="hull", parts=dict(cfg.parts))
    with pytest.raises(R.StageError, match="must be static"):
        R.main(*xylophone_twin["args"], tmp_path / "b", movable, segmentation=xylophone_twin["objects_json"])
    assert not (tmp_path / "b").exists()
    typo = R.PartRegion(object="xylophon", point=off.point, size=off.size, thickness=off.thickness)
    unknown = R.ReconstructConfig(segment=cfg.segment, static=["xylophone", "xylophon"], decomposition="hull",
                                  parts={"xylophone_bar_0": typo})  # fmt: skip
    with pytest.raises(R.StageError, match=r"(?s)\['xylophone_bar_0'\] belong to \['xylophon'\].*fix"):
        R.main(*xylophone_twin["args"], tmp_path / "c", unknown, segmentation=xylophone_twin["objects_json"])
    assert not (tmp_path / "c").exists()
