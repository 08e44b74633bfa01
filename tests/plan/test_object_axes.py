"""A reconstructed object's frame carries no orientation (identity at the scan): the oracle reads
its long axis off the twin's own collision mesh (pwtf.plan.mpc.object_axes), so the tasks'
progress measures (fingers across the cucumber, the basket's sides) judge it as they judge the
asset it came from."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pybullet as p

from pwtf import schemas
from pwtf.plan.mpc import (
    AXIS_MIN_ELONGATION,
    footprint_axis,
    object_axes,
    oracle_score_fn,
    rename_state,
    role_name_map,
)
from pwtf.schemas import Twin, World
from pwtf.tasks import get_task
from pwtf.tasks.state import capture
from pwtf.twin.fixtures import cached_gt_twin
from pwtf.twin.load import load


def _mod_pi(a: float) -> float:
    return abs(math.remainder(a, math.pi))


def test_footprint_axis_of_a_turned_box_not_its_vertex_density():
    rng = np.random.default_rng(0)
    yaw = 1.2
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[x, y, z] for x in (-0.075, 0.075) for y in (-0.02, 0.02) for z in (0, 0.03)])
    # many vertices crowded into one end, across the box: a vertex PCA would tilt towards them
    crowd = np.c_[rng.uniform(0.06, 0.075, 400), rng.uniform(-0.02, 0.02, 400), np.zeros(400)]
    pts = np.r_[local, crowd] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    got, elongation = footprint_axis(pts)
    assert _mod_pi(got - yaw) < 1e-6
    assert abs(elongation - 0.15 / 0.04) < 1e-6
    # a tapered footprint (a mallet's handle and head): the axis points to the wide end
    taper = np.array([[-0.12, -0.012, 0], [-0.12, 0.012, 0], [0.12, -0.018, 0], [0.12, 0.018, 0]])
    for turn in (0.3, 2.5, -2.0):
        c, s = math.cos(turn), math.sin(turn)
        got = footprint_axis(taper @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T)[0]
        assert abs(math.remainder(got - turn, 2 * math.pi)) < 1e-6, turn
    disc = np.c_[np.cos(np.linspace(0, 6.2, 40)), np.sin(np.linspace(0, 6.2, 40)), np.zeros(40)] * 0.04
    assert footprint_axis(disc)[1] < AXIS_MIN_ELONGATION
    assert footprint_axis(np.zeros((2, 3))) == (0.0, 1.0)


def _as_reconstructed(twin_json, out_dir):
    """A copy of a ground-truth twin whose cucumber looks reconstructed: its mesh expressed in the
    table's axes, its frame with the identity orientation (the basket, built of boxes, stays)."""
    shutil.copytree(twin_json.parent, out_dir)
    data = json.loads((out_dir / "twin.json").read_text())
    data["source"] = "reconstruction"
    for o in data["objects"]:
        if o["name"] != "cucumber":
            continue
        R = np.array(p.getMatrixFromQuaternion(o["pose"]["quaternion"])).reshape(3, 3)
        obj = (out_dir / o["urdf"]).parent / "visual.obj"
        lines = []
        for line in obj.read_text().splitlines():
            if line.startswith(("v ", "vn ")):
                key, *xyz = line.split()
                v = R @ np.array([float(x) for x in xyz[:3]])
                line = f"{key} {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}"
            lines.append(line)
        obj.write_text("\n".join(lines) + "\n")
        o["pose"]["quaternion"] = [0.0, 0.0, 0.0, 1.0]
    (out_dir / "twin.json").write_text(json.dumps(data))
    return out_dir / "twin.json"


def test_oracle_reads_the_reconstructed_cucumbers_axis_and_a_grasp_across_it_succeeds(
    cucumber_twin, tmp_path
):
    world_json, gt_json = cucumber_twin
    world = schemas.load(world_json, World)
    task = get_task(world.task)
    rec_json = _as_reconstructed(gt_json, tmp_path / "rec")
    gt, rec = schemas.load(gt_json, Twin), schemas.load(rec_json, Twin)
    assert object_axes(gt, gt_json) == {}  # an asset's frame is the goal's own
    axes = object_axes(rec, rec_json)
    truth = {o.name: o.pose.quaternion for o in gt.objects}
    assert _mod_pi(p.getEulerFromQuaternion(truth["cucumber"])[2]) > 0.5  # the identity frame is wrong
    assert set(axes) == {"cucumber"}
    assert _mod_pi(axes["cucumber"].yaw - p.getEulerFromQuaternion(truth["cucumber"])[2]) < 0.02
    names = role_name_map(world, rec)
    score = oracle_score_fn(task, world.goal, names, axes)
    tw = load(rec_json)
    try:
        start = capture(tw.lw)
        assert (
            abs(
                score({**start.to_dict(), "truncated": False}) - task.progress(_gt_start(gt_json), world.goal)
            )
            < 0.02
        )
        results = {}
        for label, ax in (("axes", axes), ("none", {})):
            p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
            tw.robot.execute(task.scripted_solution(world, rename_state(capture(tw.lw), names, ax)))
            results[label] = task.success(rename_state(capture(tw.lw), names, axes), world.goal)
    finally:
        tw.close()
    # the scripted grasp planned on the oracle's view of the cucumber: across it with the axis,
    # along it (the identity frame's x) without
    assert results == {"axes": True, "none": False}


def _gt_start(gt_json):
    tw = load(gt_json)
    try:
        return capture(tw.lw)
    finally:
        tw.close()


def _stick_as_reconstructed(twin_json, out_dir):
    """A copy of a ground-truth twin whose drum stick looks reconstructed: its frame at the
    solid's centre of mass (towards the heavy head) with the identity orientation, its mesh in
    the table's axes about that point."""
    import trimesh

    shutil.copytree(twin_json.parent, out_dir)
    data = json.loads((out_dir / "twin.json").read_text())
    data["source"] = "reconstruction"
    (o,) = [o for o in data["objects"] if o["name"] == "drum_stick"]
    R = np.array(p.getMatrixFromQuaternion(o["pose"]["quaternion"])).reshape(3, 3)
    obj = (out_dir / o["urdf"]).parent / "visual.obj"
    com = trimesh.load(obj, force="mesh", process=False).center_mass
    assert abs(com[0]) > 0.008  # the head pulls it well off the length's middle
    lines = []
    for line in obj.read_text().splitlines():
        if line.startswith(("v ", "vn ")):
            key, *xyz = line.split()
            v = np.array([float(x) for x in xyz[:3]])
            v = R @ (v - com) if key == "v" else R @ v
            line = f"{key} {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}"
        lines.append(line)
    obj.write_text("\n".join(lines) + "\n")
    # the asset's principal inertia, turned with the mesh (else the stick rolls off as it settles)
    urdf = out_dir / o["urdf"]
    rpy = " ".join(f"{a:.9f}" for a in p.getEulerFromQuaternion(o["pose"]["quaternion"]))
    text = urdf.read_text()
    assert text.count('<inertial><origin xyz="0 0 0" rpy="0 0 0"/>') == 1
    urdf.write_text(
        text.replace(
            '<inertial><origin xyz="0 0 0" rpy="0 0 0"/>', f'<inertial><origin xyz="0 0 0" rpy="{rpy}"/>'
        )
    )
    o["pose"]["position"] = (np.asarray(o["pose"]["position"]) + R @ com).tolist()
    o["pose"]["quaternion"] = [0.0, 0.0, 0.0, 1.0]
    (out_dir / "twin.json").write_text(json.dumps(data))
    return out_dir / "twin.json"


def test_oracle_reads_a_reconstructed_sticks_head_from_its_footprint_not_its_centre_of_mass(tmp_path):
    """lowest_tune: the goal's head and grasp offsets run from the middle of the stick's length; a
    reconstructed stick's frame sits at its centre of mass, 13 mm towards the head (more than the
    9 mm the criterion allows off the bar). Read in the recentred frame, the head and the grasp
    point are where the asset's are."""
    from pwtf.plan.mpc import ObjectAxis
    from pwtf.tasks.more_common import head_point, stick_grasp

    world_json, gt_json = cached_gt_twin("lowest_tune", 0, _Factory(tmp_path))
    world = schemas.load(world_json, World)
    rec_json = _stick_as_reconstructed(gt_json, tmp_path / "rec")
    rec = schemas.load(rec_json, Twin)
    axes = object_axes(rec, rec_json)
    assert set(axes) == {"drum_stick"}
    names = role_name_map(world, rec)
    gt_start = _gt_start(gt_json)
    tw = load(rec_json)
    try:
        start = capture(tw.lw)
    finally:
        tw.close()
    err = {}
    for label, ax in (("centred", axes), ("com", {k: ObjectAxis(a.yaw) for k, a in axes.items()})):
        view = rename_state(start, names, ax)
        err[label] = [
            float(np.linalg.norm(head_point(view, world.goal) - head_point(gt_start, world.goal))),
            float(np.linalg.norm(stick_grasp(view, world.goal)[0] - stick_grasp(gt_start, world.goal)[0])),
        ]
    assert max(err["centred"]) < 0.003, err
    assert min(err["com"]) > 0.5 * world.goal["head_radius"], err


class _Factory:
    """A tmp_path_factory stand-in for one test's own folder."""

    def __init__(self, root):
        self.root = root

    def mktemp(self, name):
        d = self.root / name
        d.mkdir()
        return d


def test_a_compact_objects_origin_stays_at_its_centre_of_mass(cucumber_twin, tmp_path):
    """A charger's brick with its cable: elongated enough for an axis (along the cable), too
    compact for the footprint's middle, which the cable pulls 17 mm off the brick
    (CENTRE_MIN_ELONGATION); the centre of mass stays 5 mm from it."""
    import trimesh

    from pwtf.plan.mpc import CENTRE_MIN_ELONGATION

    _, gt_json = cucumber_twin
    rec_json = _as_reconstructed(gt_json, tmp_path / "rec")
    data = json.loads(rec_json.read_text())
    (o,) = [o for o in data["objects"] if o["name"] == "cucumber"]
    brick = trimesh.creation.box([0.038, 0.030, 0.025])
    cable = trimesh.creation.box(
        [0.008, 0.040, 0.008], trimesh.transformations.translation_matrix([0, 0.035, 0])
    )
    charger = trimesh.util.concatenate([brick, cable])
    charger.apply_translation(-charger.center_mass)
    charger.export((rec_json.parent / o["urdf"]).parent / "visual.obj")
    rec = schemas.load(rec_json, Twin)
    axes = object_axes(rec, rec_json)
    _, elongation = footprint_axis(charger.vertices)
    assert AXIS_MIN_ELONGATION <= elongation < CENTRE_MIN_ELONGATION
    assert _mod_pi(axes["cucumber"].yaw - math.pi / 2) < 1e-6  # along the cable
    assert axes["cucumber"].centre == (0.0, 0.0)
