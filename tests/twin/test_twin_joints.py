"""Joints where known: a user-declared key region of a static keyboard becomes a sprung prismatic
link of the reconstructed twin, named as the task reads it, and a push on it presses it; the key's
Gaussians go with its link and the layered renderer draws them where the joint puts the key."""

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
from pwtf.tasks.press_spacebar import PRESSED
from pwtf.twin import reconstruct as R
from pwtf.twin.load import load


def heightfield_scan(world_json, name: str, spacing: float = 0.002, noise: float = 0.0005) -> trimesh.Trimesh:
    """What a top-down TSDF scan of the table with ``name`` on it sees: one connected height field
    (no overhangs, nothing under the key caps), with a little noise, vertex-coloured."""
    return topdown_scan_of(true_surface(world_json, name), 0.08, (50, 50, 60), spacing, noise)


KEY_RGB = np.array([230, 200, 40])


def scan_gaussians(scan: trimesh.Trimesh, kb_pose, offset, half=(0.07, 0.0105)):
    """What the splat stage would give for the height-field scan: a surfel per vertex with its
    colour, the spacebar's top painted ``KEY_RGB`` (the true key: above the other key caps, within
    ``half`` of the keyboard-frame ``offset``, a box that holds the key and no cap). Returns
    (Gaussians, key row mask)."""
    from pwtf.splat.model import from_points

    v = np.asarray(scan.vertices)
    Rm = np.array(p.getMatrixFromQuaternion(kb_pose.quaternion)).reshape(3, 3)
    local = (v - np.asarray(kb_pose.position)) @ Rm
    key = (
        (np.abs(local[:, 0] - offset[0]) < half[0])
        & (np.abs(local[:, 1] - offset[1]) < half[1])
        & (local[:, 2] > offset[2] - 0.003)
    )
    rgb = np.where(key[:, None], KEY_RGB, scan.visual.vertex_colors[:, :3]).astype(np.uint8)
    g = from_points(
        v, rgb, normals="up", opacity=0.95, scale_factor=1.2, object_id=np.zeros(len(v), np.int64)
    )
    return g, key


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
    scan = heightfield_scan(world_json, "keyboard")
    scan.export(mesh_path)
    from pwtf.splat.ply import write_ply

    gaussians, key_rows = scan_gaussians(scan, kb.pose, goal["spacebar_offset"])
    write_ply(root / "gaussians.ply", gaussians)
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
        root / "gaussians.ply",
        None,
        "",
        None,
        root / "twin",
        cfg,
        scene="press_spacebar_0",
        segmentation=objects_json,
    )
    return {
        "twin_json": twin_json,
        "goal": goal,
        "key_top": key_top,
        "world": world,
        "gaussians": gaussians,
        "key_rows": key_rows,
    }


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


def _key_view(key_top, size: int) -> schemas.View:
    """A camera 30 cm in front of and above the key, looking at it."""
    from pwtf.geometry import look_at

    c2w = look_at(np.asarray(key_top) + [0.0, -0.22, 0.2], key_top)
    K = [[1.1 * size, 0, (size - 1) / 2], [0, 1.1 * size, (size - 1) / 2], [0, 0, 1]]
    return schemas.View("key", size, size, K, c2w.tolist())


def _key_mask(img: np.ndarray) -> np.ndarray:
    return (np.abs(img.astype(int) - KEY_RGB).max(-1) < 45) & (img.sum(-1) < 650)


def _centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


def test_the_keys_gaussians_follow_its_joint(keyboard_twin):
    """Lift the key 3 cm by its joint: in the layered render its (yellow) pixels move by the
    projected displacement of its link, the keyboard's pixels stay, and the picture matches the
    scan's own Gaussians with the true key moved. With the key's Gaussians left on the base (the
    control) its pixels do not move and the check fails."""
    from pwtf.geometry import project
    from pwtf.sim.layered import LayeredConfig, LayeredRenderer, part_pose
    from pwtf.splat import render
    from pwtf.twin.load import link_rest_frames

    size, lift = 128, 0.03
    twin_json = keyboard_twin["twin_json"]
    twin = schemas.load(twin_json, schemas.Twin)
    kb = twin.objects[0]
    assert kb.link_gaussians == {"spacebar": "objects/keyboard/spacebar_gaussians.ply"}
    metrics = json.loads((twin_json.parent / "metrics.json").read_text())["objects"]["keyboard"]
    n_key = int(keyboard_twin["key_rows"].sum())
    n_part = metrics["parts"]["spacebar_joint"]["gaussians"]
    assert 0.8 * n_key <= n_part <= 1.5 * n_key, (n_part, n_key)
    view = _key_view(keyboard_twin["key_top"], size)
    K, c2w = np.array(view.K), np.array(view.c2w)
    tw = load(twin_json)
    try:
        ren = LayeredRenderer(LayeredConfig())
        ren.begin_state(tw)
        assert ren.splats.source == "twin" and "keyboard/spacebar" in ren.splats.count()
        body, j = tw.lw.links["keyboard/spacebar"]
        T0 = part_pose(tw.client, body, j)
        before = ren(tw, view, size)
        q0 = p.getJointState(body, j, physicsClientId=tw.client)[0]
        p.resetJointState(body, j, q0 + lift, physicsClientId=tw.client)
        T1 = part_pose(tw.client, body, j)
        after = ren(tw, view, size)
        assert ren.rerendered == 1  # only the key's layer is drawn again
        # Control: the key's Gaussians on the base (static), where they were at rest.
        from pwtf.splat import Gaussians, read_ply

        T_base = part_pose(tw.client, tw.bodies["keyboard"], -1)
        g_key = read_ply(twin_json.parent / kb.link_gaussians["spacebar"])
        T_rest = T_base @ link_rest_frames(twin_json.parent / kb.urdf)["spacebar"]
        left_on_base = Gaussians.cat([ren.splats.static, g_key.transformed(T_rest)])
    finally:
        tw.close()
    control = (render(left_on_base, K, c2w, size, size, backend="numba", background=(1, 1, 1)).rgb.numpy()
               .clip(0, 1) * 255 + 0.5).astype(np.uint8)  # fmt: skip
    uv, _ = project(np.stack([T0[:3, 3], T1[:3, 3]]), K, c2w)
    expected = uv[1] - uv[0]
    m0, m1, mc = _key_mask(before), _key_mask(after), _key_mask(control)
    moved = _centroid(m1) - _centroid(m0)
    print(f"\nkey lifted {lift * 1000:.0f} mm: expected shift {expected.round(2)} px, "
          f"layered {moved.round(2)} px, key on the base {(_centroid(mc) - _centroid(m0)).round(2)} px; "
          f"key pixels {m0.sum()} -> {m1.sum()}")  # fmt: skip
    assert np.linalg.norm(expected) > 6  # the lift is visible at this size
    assert m0.sum() > 150 and 0.7 < m1.sum() / m0.sum() < 1.3
    assert np.linalg.norm(moved - expected) < 1.0, (moved, expected)
    # The control fails the same check: the key drawn on the base does not move.
    assert np.linalg.norm(_centroid(mc) - _centroid(m0) - expected) > 4
    # The keyboard's pixels (away from the key before and after) do not change.
    from scipy import ndimage

    near_key = ndimage.binary_dilation(m0 | m1, iterations=3)
    diff = np.abs(after.astype(int) - before.astype(int)).max(-1)
    assert (diff[~near_key] > 12).mean() < 0.01
    # Against the scan's own Gaussians with the true key moved by the same lift: PSNR in the key's
    # image region (before and after).
    g, rows = keyboard_twin["gaussians"], torch_bool(keyboard_twin["key_rows"])
    shift = np.eye(4)
    shift[:3, 3] = T1[:3, 3] - T0[:3, 3]
    truth_g = Gaussians.cat([g.select(~rows), g.select(rows).transformed(shift)])
    truth = (render(truth_g, K, c2w, size, size, backend="numba", background=(1, 1, 1)).rgb.numpy()
             .clip(0, 1) * 255 + 0.5).astype(np.uint8)  # fmt: skip
    region = near_key
    err = lambda a: psnr_in(a, truth, region)  # noqa: E731
    print(f"PSNR in the key's region vs the moved scan: layered {err(after):.1f} dB, "
          f"key left on the base {err(control):.1f} dB")  # fmt: skip
    assert err(after) > 30  # measured 76 dB (the control: 8 dB)
    assert err(control) < 20


def torch_bool(mask):
    import torch

    return torch.as_tensor(np.asarray(mask, bool))


def psnr_in(a: np.ndarray, b: np.ndarray, region: np.ndarray) -> float:
    mse = float(np.mean((a[region].astype(float) - b[region].astype(float)) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


def test_a_twin_without_link_gaussians_still_loads(keyboard_twin, tmp_path):
    """A twin.json written before ``link_gaussians`` (the key's Gaussians in the object's file):
    the layered renderer samples the jointed object's meshes per link as before; the twin's
    pictures place the key's own Gaussians at its link's rest pose."""
    import shutil

    from pwtf.sim.layered import scene_splats
    from pwtf.splat import read_ply
    from pwtf.twin.pictures import compose_gaussians

    src = keyboard_twin["twin_json"].parent
    twin_json = src / "twin.json"
    total = sum(len(read_ply(f)) for f in src.rglob("*gaussians.ply"))
    assert len(compose_gaussians(twin_json)) == total
    old = tmp_path / "twin"
    shutil.copytree(src, old)
    data = json.loads(twin_json.read_text())
    for o in data["objects"]:
        o.pop("link_gaussians")
    (old / "twin.json").write_text(json.dumps(data))
    tw = load(old / "twin.json", settle=False)
    try:
        splats = scene_splats(tw)
        assert splats.source == "mixed"  # the background's own Gaussians, the keyboard's samples
        assert "keyboard/spacebar" in splats.count()
    finally:
        tw.close()
