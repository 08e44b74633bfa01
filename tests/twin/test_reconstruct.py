"""The reconstructed twin of a TSDF mesh fused from true depth of cucumber_basket seed 0."""

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "segment"))

import seg_scene  # noqa: E402

from pwtf import schemas  # noqa: E402
from pwtf.io import StageError  # noqa: E402
from pwtf.segment import SegmentConfig  # noqa: E402
from pwtf.segment.naming import oracle_points  # noqa: E402
from pwtf.segment.plane import Plane  # noqa: E402
from pwtf.splat.ply import read_ply, write_ply  # noqa: E402
from pwtf.twin import reconstruct as R  # noqa: E402
from pwtf.twin.load import load  # noqa: E402


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    scene = seg_scene.cached_scene(tmp_path_factory)
    root = tmp_path_factory.mktemp("recon")
    gauss, owner = seg_scene.surface_gaussians(scene["world_json"], ["cucumber", "basket"])
    write_ply(root / "gaussians.ply", gauss)
    segmented = seg_scene.cached_segmentation(tmp_path_factory)  # ORACLE namer (true positions)
    cfg = R.ReconstructConfig(segment=segmented["cfg"])
    t0 = time.perf_counter()
    twin_json = R.main(
        scene["mesh"],
        root / "gaussians.ply",
        scene["cameras"],
        scene["instruction"],
        None,
        root / "twin",
        cfg,
        scene="cucumber_basket_0",
        ground_truth_world=scene["world_json"],
        segmentation=segmented["objects_json"],
    )
    seconds = time.perf_counter() - t0
    return {
        "twin_json": twin_json,
        "cfg": cfg,
        "owner": owner,
        "seconds": seconds,
        "root": root,
        "world_json": scene["world_json"],
    }


def test_objects_match_the_ground_truth(built):
    metrics = json.loads((built["twin_json"].parent / "metrics.json").read_text())
    gt = metrics["ground_truth"]
    print(f"\nreconstruction ({built['seconds']:.1f} s): {json.dumps(gt, indent=1)}")
    print("per object:", json.dumps(metrics["objects"], indent=1))
    cuc, bas = gt["cucumber"], gt["basket"]
    # Seen: cucumber F 0.996, centroid 1.2 mm, volume +2.5 %, IoU 0.89; basket F 0.96, IoU 0.74.
    assert cuc["fscore_5mm"] >= 0.8 and cuc["centroid_error_mm"] <= 5.0
    assert abs(cuc["volume_error_pct"]) < 20 and cuc["volume_iou"] > 0.7
    assert bas["fscore_5mm"] >= 0.8 and bas["centroid_error_mm"] <= 10.0 and bas["volume_iou"] > 0.5
    assert metrics["settle"]["displacement_mm_max"] < 2.0


def test_twin_manifest(built):
    twin = schemas.load(built["twin_json"], schemas.Twin)
    assert twin.source == "reconstruction"
    assert [(o.name, o.role) for o in twin.objects] == [("cucumber", "movable"), ("basket", "target")]
    for o in twin.objects:
        assert not Path(o.urdf).is_absolute() and (built["twin_json"].parent / o.urdf).is_file()
        assert (built["twin_json"].parent / o.gaussians).is_file()
        assert o.lateral_friction == built["cfg"].friction
    masses = {o.name: o.mass for o in twin.objects}
    assert 0.05 < masses["cucumber"] < 0.3 and 0.3 < masses["basket"] < 1.5, masses
    assert [v.name for v in twin.views] == ["front", "left", "right", "top"]
    assert (built["twin_json"].parent / "segmentation.png").is_file()


def test_loads_from_a_copied_folder_and_settles(built, tmp_path):
    copy = tmp_path / "moved"
    shutil.copytree(built["twin_json"].parent, copy)
    tw = load(copy / "twin.json")
    try:
        disp = tw.settle_stats["displacement_mm"]
        print(f"\nsettle: {tw.settle_stats}")
        assert set(disp) >= {"cucumber", "basket", "background"}
        assert max(disp[n] for n in ("cucumber", "basket")) < 2.0
        assert tw.robot is not None
        # The basket is hollow (convex hulls, not one hull): a ball dropped in lands on its floor.
        import pybullet as p

        c, pos = tw.client, tw.twin.objects[1].pose.position
        ball = p.createMultiBody(
            0.05,
            p.createCollisionShape(p.GEOM_SPHERE, radius=0.015, physicsClientId=c),
            basePosition=[pos[0], pos[1], 0.12],
            physicsClientId=c,
        )
        for _ in range(400):
            p.stepSimulation(physicsClientId=c)
        z = p.getBasePositionAndOrientation(ball, physicsClientId=c)[0][2]
        assert z - 0.015 < 0.02, z  # seen ~0.011 (true floor top 0.006; the rim is at ~0.06)
    finally:
        tw.close()


def test_gaussians_anchored_in_object_frames(built):
    twin = schemas.load(built["twin_json"], schemas.Twin)
    owner = built["owner"]
    base = built["twin_json"].parent
    for k, o in enumerate(twin.objects):
        g = read_ply(base / o.gaussians)
        n_true = int((owner == k + 1).sum())
        assert 0.9 * n_true < len(g) < 1.1 * n_true, (o.name, len(g), n_true)
        assert set(g.object_id.tolist()) == {k + 1}
        centre = g.means.numpy().mean(0)
        assert np.linalg.norm(centre[:2]) < 0.02  # object-local: around the base frame
    bg = read_ply(base / twin.background_gaussians)
    assert abs(len(bg) - int((owner == 0).sum())) < 0.05 * len(bg)


def test_open_surface_becomes_a_closed_solid():
    box = trimesh.creation.box([0.1, 0.06, 0.04]).subdivide().subdivide()
    box.apply_translation([0, 0, 0.02])
    box.update_faces(box.triangles_center[:, 2] > 1e-4)  # no bottom, as a TSDF surface on a table
    box.remove_unreferenced_vertices()
    solid = R.solid_from_surface(box, Plane(np.array([0.0, 0.0, 1.0]), 0.0), 0.002, smooth=0)
    assert solid.volume == pytest.approx(0.1 * 0.06 * 0.04, rel=0.05)
    assert solid.mesh.is_watertight
    assert np.allclose(solid.centroid, [0, 0, 0.02], atol=0.002)


def test_empty_mesh_is_a_clear_error(tmp_path):
    path = tmp_path / "scene.ply"
    trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)).export(path)
    with pytest.raises(StageError, match="empty"):
        R.main(path, None, None, "x", None, tmp_path / "twin", R.ReconstructConfig())
    assert not (tmp_path / "twin").exists()


def test_twin_from_a_written_segmentation(tmp_path):
    """segment stage -> objects.json -> twin stage, on a small mesh: a box on a table."""
    from pwtf.segment import stage as seg_stage

    mesh_path = tmp_path / "scene.ply"
    seg_scene.flat_scene(spill=False).export(mesh_path)
    seg_cfg = SegmentConfig(
        movable=["blue box"], points={"blue box": [0.12, -0.06, 0.06]}, views=24, width=160, height=120
    )
    objects_json = seg_stage.main(mesh_path, None, "move the box", None, tmp_path / "segment", seg_cfg)
    cfg = R.ReconstructConfig(segment=seg_cfg, decomposition="hull")
    twin_json = R.main(mesh_path, None, None, "", None, tmp_path / "twin", cfg, segmentation=objects_json)
    twin = schemas.load(twin_json, schemas.Twin)
    assert twin.objects[0].urdf == "objects/blue_box/blue_box.urdf"
    assert [o.name for o in twin.objects] == ["blue box"] and twin.objects[0].gaussians == ""
    assert twin.objects[0].mass == pytest.approx(0.06**3 * cfg.density, rel=0.15)
    tw = load(twin_json)
    try:
        assert tw.settle_stats["displacement_mm"]["blue box"] < 2.0
    finally:
        tw.close()


def test_nothing_named_gives_a_twin_without_objects(tmp_path):
    """'Press the spacebar': only the robot moves, so everything is background."""
    mesh_path = tmp_path / "scene.ply"
    seg_scene.flat_scene(spill=False).export(mesh_path)

    class NothingMoves:
        critic_name = "stub"

        def list_movable_objects(self, instruction, image):
            from pwtf.vlm.protocol import ObjectList

            return ObjectList([], [])

    cfg = R.ReconstructConfig(segment=SegmentConfig(views=12, width=96, height=72))
    with pytest.warns(UserWarning, match="no objects"):
        twin_json = R.main(
            mesh_path, None, None, "press the spacebar", NothingMoves(), tmp_path / "twin", cfg
        )
    twin = schemas.load(twin_json, schemas.Twin)
    assert twin.objects == [] and len(twin.views) == 4
    tw = load(twin_json)
    tw.close()


def test_crumbs_at_an_object_are_not_background_collision():
    box = trimesh.creation.box([0.06, 0.06, 0.06]).apply_translation([0, 0, 0.03])
    clutter = (
        trimesh.creation.box([0.05, 0.05, 0.05]).subdivide().subdivide().apply_translation([0.3, 0, 0.025])
    )
    crumb = trimesh.creation.icosphere(1, 0.004).apply_translation([0.0, 0.0, 0.062])  # on the box's top
    bg = trimesh.util.concatenate([clutter, crumb])
    cfg = R.ReconstructConfig()
    col = R.background_collision(bg, Plane(np.array([0.0, 0.0, 1.0]), 0.0), [box], cfg)
    assert col is not None and col.bounds[0][0] > 0.2  # the clutter stays, the crumb goes


@pytest.mark.slow
def test_scene_with_distractors(tmp_path):
    """cucumber_basket seed 1 with 3 distractors (they stay static background): ~60 s."""
    scene = seg_scene.make_scene(tmp_path / "scene", seed=1, distractors=3)
    seg = SegmentConfig(movable=["cucumber"], targets=["basket"], points=oracle_points(scene["world_json"]))
    twin_json = R.main(
        scene["mesh"],
        None,
        scene["cameras"],
        scene["instruction"],
        None,
        tmp_path / "twin",
        R.ReconstructConfig(segment=seg),
        ground_truth_world=scene["world_json"],
    )
    m = json.loads((twin_json.parent / "metrics.json").read_text())
    print(json.dumps(m["ground_truth"], indent=1), m["settle"])
    assert m["candidates"] >= 5  # cucumber, basket and the distractors
    assert m["ground_truth"]["cucumber"]["fscore_5mm"] > 0.9
    assert m["ground_truth"]["basket"]["fscore_5mm"] > 0.85
    assert max(m["settle"]["displacement_mm"].values()) < 2.0


def test_a_spill_becomes_a_static_flat_object_and_region(tmp_path):
    mesh_path = tmp_path / "scene.ply"
    seg_scene.flat_scene().export(mesh_path)
    seg = SegmentConfig(
        movable=["box"],
        targets=["spill"],
        points={"box": [0.12, -0.06, 0.06], "spill": [0.28, 0.08, 0.0]},
        views=24,
        width=160,
        height=120,
    )
    twin_json = R.main(mesh_path, None, None, "", None, tmp_path / "twin", R.ReconstructConfig(segment=seg))
    twin = schemas.load(twin_json, schemas.Twin)
    spill = twin.objects[1]
    assert spill.name == "spill" and not spill.movable and spill.mass == 0.0
    assert np.allclose(spill.pose.position[:2], [0.28, 0.08], atol=0.005)
    (region,) = twin.regions
    assert region.name == "spill" and 0.035 < region.half_extents[0] < 0.05
    tw = load(twin_json)
    try:
        assert tw.settle_stats["displacement_mm"]["box"] < 2.0
    finally:
        tw.close()


@pytest.mark.slow
def test_clean_up_scene_spill_and_sponge(tmp_path):
    """clean_up seed 0: the sponge (a box) and the printed tea spill (flat, found by colour): ~60 s."""
    scene = seg_scene.make_scene(tmp_path / "scene", task="clean_up", seed=0)
    seg = SegmentConfig(movable=["sponge"], targets=["spill"], points=oracle_points(scene["world_json"]))
    twin_json = R.main(
        scene["mesh"],
        None,
        scene["cameras"],
        scene["instruction"],
        None,
        tmp_path / "twin",
        R.ReconstructConfig(segment=seg),
        ground_truth_world=scene["world_json"],
    )
    m = json.loads((twin_json.parent / "metrics.json").read_text())
    print(json.dumps(m["ground_truth"], indent=1))
    # Seen: sponge F 1.0, IoU 0.95, centroid 0.2 mm; spill F 0.98 (segmented), centroid 2.7 mm.
    assert m["ground_truth"]["sponge"]["fscore_5mm"] > 0.9
    assert m["ground_truth"]["spill"]["fscore_5mm_segmented_surface"] > 0.9
    assert m["ground_truth"]["spill"]["centroid_error_mm"] < 8.0
    assert max(m["settle"]["displacement_mm"].values()) < 2.0


def test_twin_metrics_report_mass_against_the_truth(built):
    from pwtf.twin.metrics import twin_object_metrics

    m = twin_object_metrics(built["twin_json"], built["world_json"], count=5000)["cucumber"]
    twin = schemas.load(built["twin_json"], schemas.Twin)
    assert m["mass_kg"] == pytest.approx(twin.objects[0].mass)
    assert m["true_mass_kg"] > 0 and m["mass_ratio"] == pytest.approx(m["mass_kg"] / m["true_mass_kg"])
    assert 0.4 < m["mass_ratio"] < 2.5, m  # 900 kg/m^3 x the reconstructed volume, no material given


def test_a_scripted_grasp_lifts_the_reconstructed_cucumber(built):
    """Closing across the cucumber's long axis at its mid-height and lifting 3 cm carries it up
    in the reconstructed twin (its closed-bottom convex hull); a grasp whose fingertips only
    reach the top of it (grasp point at the top surface) does not hold."""
    from pwtf.twin.grasp import grasp_trial

    tw = load(built["twin_json"])
    try:
        mid = grasp_trial(tw, "cucumber", carry=False)
        print(f"\nmid-height grasp: {mid}")
        assert mid.held_after_lift and mid.rise_mm > 20.0, mid
        top = float(p_aabb(tw, "cucumber")[1][2])
        high = grasp_trial(tw, "cucumber", carry=False, grasp_z=top + 0.004)
        print(f"grasp point 4 mm over the top: {high}")
        assert not high.held_after_lift and high.rise_mm < 10.0, high
        # Trials are independent: the same grasp after another one gives the same lift (pybullet's
        # restoreState keeps motor targets; the closed fingers of the last trial must not carry over).
        again = grasp_trial(tw, "cucumber", carry=False)
        assert again.held_after_lift and abs(again.rise_mm - mid.rise_mm) < 1.0, (again, mid)
    finally:
        tw.close()


def p_aabb(tw, name):
    import pybullet as p

    return p.getAABB(tw.bodies[name], physicsClientId=tw.client)
