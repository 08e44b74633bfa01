"""Joints where known: a user-declared key region of a static keyboard becomes a sprung prismatic
link of the reconstructed twin, named as the task reads it, and a push on it presses it."""

import json

import numpy as np
import pybullet as p
import pytest
import trimesh

from pwtf import schemas
from pwtf.segment import SegmentConfig
from pwtf.segment import stage as seg_stage
from pwtf.segment.metrics import true_surface
from pwtf.tasks.press_spacebar import PRESSED
from pwtf.twin import reconstruct as R
from pwtf.twin.load import load


def heightfield_scan(world_json, name: str, spacing: float = 0.002, noise: float = 0.0005) -> trimesh.Trimesh:
    """What a top-down TSDF scan of the table with ``name`` on it sees: one connected height field
    (no overhangs, nothing under the key caps), with a little noise, vertex-coloured."""
    import open3d as o3d
    import open3d.core as o3c

    obj = true_surface(world_json, name)
    lo, hi = obj.bounds[0][:2] - 0.08, obj.bounds[1][:2] + 0.08
    xs, ys = np.arange(lo[0], hi[0], spacing), np.arange(lo[1], hi[1], spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3c.Tensor(np.asarray(obj.vertices, np.float32)), o3c.Tensor(np.asarray(obj.faces, np.uint32))
    )
    rays = np.stack(
        [gx.ravel(), gy.ravel(), np.full(gx.size, 1.0), *np.zeros((2, gx.size)), -np.ones(gx.size)], 1
    )
    t = scene.cast_rays(o3c.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    z = np.where(np.isfinite(t), 1.0 - t, 0.0)
    rng = np.random.default_rng(0)
    verts = np.stack([gx.ravel(), gy.ravel(), z + rng.normal(0, noise, z.shape)], 1)
    nx, ny = gx.shape
    a = (np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + ny, a + ny + 1], 1), np.stack([a, a + ny + 1, a + 1], 1)])
    rgb = np.where((z > 0.002)[:, None], [50, 50, 60], [170, 170, 160]) + rng.normal(0, 4, (len(z), 3))
    colours = np.c_[np.clip(rgb, 0, 255), np.full(len(z), 255)].astype(np.uint8)
    return trimesh.Trimesh(verts, faces, vertex_colors=colours, process=False)


@pytest.fixture(scope="module")
def keyboard_twin(spacebar_twin, tmp_path_factory):
    world_json, _ = spacebar_twin
    root = tmp_path_factory.mktemp("keyboard_recon")
    world = schemas.load(world_json, schemas.World)
    goal = world.goal
    kb = next(o for o in world.objects if o.name == "keyboard")
    Rm = np.array(p.getMatrixFromQuaternion(kb.pose.quaternion)).reshape(3, 3)
    key_top = np.asarray(kb.pose.position) + Rm @ np.asarray(goal["spacebar_offset"])
    mesh_path = root / "scene.ply"
    heightfield_scan(world_json, "keyboard").export(mesh_path)
    centre = true_surface(world_json, "keyboard").bounds.mean(0)
    seg_cfg = SegmentConfig(
        targets=["keyboard"], points={"keyboard": centre.tolist()}, views=16, width=128, height=96
    )
    objects_json = seg_stage.main(mesh_path, None, world.instruction, None, root / "segment", seg_cfg)
    # What the user declares: a click on the spacebar, its size, travel and a spring (not the
    # seed's true stiffness: a round guess).
    key = R.JointRegion(
        object="keyboard",
        link="spacebar",
        point=key_top.tolist(),
        size=[0.1, 0.018],
        thickness=0.008,
        lower=-goal["travel"],
        upper=0.0,
        stiffness=200.0,
        damping=1.0,
        rest=0.002,
    )
    cfg = R.ReconstructConfig(
        segment=seg_cfg, static=["keyboard"], decomposition="vhacd", joints={"spacebar_joint": key}
    )
    twin_json = R.main(
        mesh_path,
        None,
        None,
        "",
        None,
        root / "twin",
        cfg,
        scene="press_spacebar_0",
        segmentation=objects_json,
    )
    return {"twin_json": twin_json, "goal": goal, "key_top": key_top, "world": world}


def _joint(tw, key):
    body, j = tw.lw.joints[key]
    return p.getJointState(body, j, physicsClientId=tw.client)[0]


def test_key_region_is_a_sprung_prismatic_link(keyboard_twin):
    twin = schemas.load(keyboard_twin["twin_json"], schemas.Twin)
    kb = twin.objects[0]
    assert kb.name == "keyboard" and not kb.movable
    assert [(j.name, j.type, j.link) for j in kb.joints] == [("spacebar_joint", "prismatic", "spacebar")]
    assert kb.links == {"spacebar": "spacebar"}
    metrics = json.loads((keyboard_twin["twin_json"].parent / "metrics.json").read_text())
    part = metrics["objects"]["keyboard"]["parts"]["spacebar_joint"]
    # The true spacebar: 0.09-0.11 x 0.018 x 0.008 m, ~14 cm^3; its link sits on the click.
    assert 6e-6 < part["volume_m3"] < 2.5e-5, part
    assert np.linalg.norm(np.asarray(part["origin"])[:2] - keyboard_twin["key_top"][:2]) < 0.01


def test_a_push_on_the_key_presses_it_and_the_spring_returns_it(keyboard_twin):
    goal = keyboard_twin["goal"]
    tw = load(keyboard_twin["twin_json"])
    try:
        key = goal["joint"]  # what the task's progress and success read: "keyboard/spacebar_joint"
        assert key in tw.lw.joints
        c = tw.client
        q0 = _joint(tw, key)
        assert -0.2 * goal["travel"] <= q0 <= 1e-4, q0  # settled up (preloaded against the stop)
        body, j = tw.lw.links["keyboard/spacebar"]
        for _ in range(120):  # 5 N straight down on the key's top
            pos = p.getLinkState(body, j, physicsClientId=c)[0]
            p.applyExternalForce(body, j, [0, 0, -5.0], pos, p.WORLD_FRAME, physicsClientId=c)
            tw.lw.step()
        q = _joint(tw, key)
        print(f"\nspacebar joint: settled {q0 * 1000:.2f} mm, pushed {q * 1000:.2f} mm")
        assert -q / goal["travel"] >= PRESSED, q
        for _ in range(240):
            tw.lw.step()
        assert _joint(tw, key) > -0.2 * goal["travel"]
        # The keyboard's base does not move (a static target).
        assert np.allclose(
            p.getBasePositionAndOrientation(body, physicsClientId=c)[0],
            tw.twin.objects[0].pose.position,
            atol=1e-6,
        )
    finally:
        tw.close()


def test_a_key_region_off_the_object_is_a_clear_error(keyboard_twin, tmp_path):
    root = keyboard_twin["twin_json"].parent.parent
    bad = R.JointRegion(object="keyboard", link="spacebar", point=[5.0, 5.0, 0.0], size=[0.1, 0.02])
    cfg = R.ReconstructConfig(static=["keyboard"], decomposition="hull", joints={"spacebar_joint": bad})
    with pytest.raises(R.StageError, match="spacebar_joint"):
        R.main(
            root / "scene.ply",
            None,
            None,
            "",
            None,
            tmp_path / "twin",
            cfg,
            segmentation=root / "segment" / "objects.json",
        )
    assert not (tmp_path / "twin").exists()


def test_a_revolute_lid_region_opens_about_its_hinge(tmp_path):
    """The same cut, revolute: the top 1 cm of a closed box is a lid hinged on its -x edge."""
    from pwtf.segment.plane import Plane

    box = trimesh.creation.box([0.1, 0.06, 0.04]).subdivide().subdivide()
    box.apply_translation([0.5, 0.0, 0.02])
    box.update_faces(box.triangles_center[:, 2] > 1e-4)
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    solid = R.solid_from_surface(box, plane, 0.002, smooth=0)
    lid = R.JointRegion(
        object="box", link="lid", point=[0.5, 0.0, 0.04], size=[0.1, 0.06], yaw_deg=0.0, thickness=0.01,
        type="revolute", axis=[0.0, 1.0, 0.0], origin=[0.45, 0.0, 0.04], lower=-1.5, upper=0.0,
        stiffness=0.0, damping=0.0,
    )  # fmt: skip
    body, [(_, _, part)] = R.split_parts(solid, [("lid_joint", lid)], plane, "box", smooth=0)
    assert part.volume == pytest.approx(0.1 * 0.06 * 0.01, rel=0.15)
    assert body.volume == pytest.approx(0.1 * 0.06 * 0.03, rel=0.15)
    com = body.centroid
    local = body.mesh.copy()
    local.apply_translation(-com)
    local.export(tmp_path / "visual.obj")
    R.write_hulls(tmp_path / "collision.obj", [local.convex_hull])
    child = R.part_link("lid_joint", lid, part, com, 900.0, tmp_path, [0.5, 0.5, 0.5, 1.0], 0.01)
    (tmp_path / "box.urdf").write_text(R.object_urdf("box", 1.0, np.ones(3) * 1e-3, [0.5] * 4, [child]))
    c = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        b = p.loadURDF(str(tmp_path / "box.urdf"), com.tolist(), useFixedBase=True, physicsClientId=c)
        assert p.getJointInfo(b, 0, physicsClientId=c)[2] == p.JOINT_REVOLUTE
        p.setJointMotorControl2(b, 0, p.VELOCITY_CONTROL, force=0, physicsClientId=c)
        for _ in range(120):  # lift the free (+x) edge of the lid
            p.applyExternalForce(b, 0, [0, 0, 2.0], [0.55, 0.0, 0.04], p.WORLD_FRAME, physicsClientId=c)
            p.stepSimulation(physicsClientId=c)
        angle = p.getJointState(b, 0, physicsClientId=c)[0]
        assert angle < -0.3, angle  # opened upwards (about +y, negative angle lifts +x)
        hinge = p.getLinkState(b, 0, physicsClientId=c)[4]  # link frame = the hinge point
        assert np.allclose(hinge, [0.45, 0.0, 0.04], atol=1e-3)
    finally:
        p.disconnect(c)


def test_twin_metrics_measure_the_key_with_its_keyboard(keyboard_twin):
    from pwtf.twin.metrics import object_meshes

    closed = object_meshes(keyboard_twin["twin_json"])["keyboard"]["closed"]
    # The base alone ends at its top (z 0.018); with the spacebar link the mesh reaches the key top.
    assert closed.bounds[1][2] > keyboard_twin["key_top"][2] - 0.004
