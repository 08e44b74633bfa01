"""Task worlds: build and settle for five seeds, criteria, near misses, progress, scripted Franka."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.synth import world as W
from pwtf.synth.scene import SceneConfig, generate_world
from pwtf.tasks import get_task, known_tasks
from pwtf.tasks.state import Contact, capture

TASKS = ("cucumber_basket", "press_spacebar")
SEEDS = range(5)


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    """(task, seed) -> (world folder, settle stats); odd seeds get a distractor."""
    out = {}
    for task in TASKS:
        for seed in SEEDS:
            root = tmp_path_factory.mktemp(f"{task}_{seed}")
            _, stats = generate_world(SceneConfig(task=task, seed=seed, distractors=seed % 2), root)
            out[task, seed] = (root, stats)
    return out


def load(worlds, task, seed, client, robot=False):
    root, _ = worlds[task, seed]
    return W.build_world(root / "world.json", client, robot=robot)


def test_registry_has_both_tasks_with_paper_instructions():
    assert set(TASKS) <= set(known_tasks())
    assert get_task("cucumber_basket").instruction == "Put the green cucumber into the basket"
    assert get_task("press_spacebar").instruction == "Press the space on the keyboard"


def test_unknown_task_lists_known_ones():
    with pytest.raises(StageError) as e:
        get_task("juggle")
    assert "cucumber_basket" in str(e.value) and "press_spacebar" in str(e.value)


@pytest.mark.parametrize("task", TASKS)
def test_layouts_differ_by_seed_and_come_to_rest(worlds, task, client):
    positions = []
    for seed in SEEDS:
        root, stats = worlds[task, seed]
        # Objects start 1 mm above the table: settling drops them that far and no further.
        assert stats["displacement_mm_max"] < 3.0, stats
        assert stats["penetration_mm_max"] < 2.0, stats
        world = schemas.load(root / "world.json", schemas.World)
        positions.append(next(o.pose.position for o in world.objects if o.role in ("movable", "keyboard")))
    assert len({tuple(np.round(x, 3)) for x in positions}) == len(SEEDS)
    # The saved (settled) world stays put when loaded again.
    lw = load(worlds, task, 0, client)
    again = W.settle(lw)
    assert again["displacement_mm_max"] < 1.0, again
    assert again["penetration_mm_max"] < 2.0, again


def test_physics_drawn_per_seed_only_in_world_json(worlds):
    a = schemas.load(worlds["cucumber_basket", 0][0] / "world.json", schemas.World)
    b = schemas.load(worlds["cucumber_basket", 1][0] / "world.json", schemas.World)
    ma = {o.name: o.physics.mass for o in a.objects}
    mb = {o.name: o.physics.mass for o in b.objects}
    assert ma["cucumber"] != mb["cucumber"]
    urdf = (worlds["cucumber_basket", 0][0] / a.objects[2].urdf).read_text()
    assert f"{ma[a.objects[2].name]:.6g}" not in urdf


def test_loaded_masses_and_base_poses_match_world_json(worlds, client):
    lw = load(worlds, "cucumber_basket", 2, client)
    st = capture(lw)
    for o in lw.world.objects:
        if o.kind == "static":
            continue
        assert p.getDynamicsInfo(lw.bodies[o.name], -1, physicsClientId=client)[0] == pytest.approx(
            o.physics.mass
        )
        assert np.allclose(st.objects[o.name].position, o.pose.position, atol=1e-4)


@pytest.mark.parametrize("task", TASKS)
def test_criterion_false_at_start(worlds, task, client):
    t = get_task(task)
    for seed in SEEDS:
        lw = load(worlds, task, seed, client, robot=True)
        st = capture(lw)
        assert not t.success(st, lw.world.goal)
        assert 0.0 <= t.progress(st, lw.world.goal) < 0.5
        p.resetSimulation(physicsClientId=client)


def _basket_frame(lw):
    b = lw.bodies["basket"]
    pos, quat = p.getBasePositionAndOrientation(b, physicsClientId=lw.client)
    return np.array(pos), np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3), quat


def _put(lw, name, local, basket_quat, pos, R, yaw_local=0.0):
    q = p.multiplyTransforms([0, 0, 0], basket_quat, [0, 0, 0], W.yaw_quat(yaw_local))[1]
    p.resetBasePositionAndOrientation(
        lw.bodies[name], (pos + R @ np.asarray(local)).tolist(), q, physicsClientId=lw.client
    )


def test_cucumber_near_misses_are_not_success(worlds, client):
    t = get_task("cucumber_basket")
    lw = load(worlds, "cucumber_basket", 0, client)
    g = lw.world.goal
    pos, R, quat = _basket_frame(lw)
    hx, hy = g["inner_half_extents"]
    r = next(o for o in lw.world.objects if o.name == "cucumber").pose.position[2]
    # Lying along the top of a long wall: resting on the rim.
    _put(lw, "cucumber", [0.0, hy + 0.004, g["rim_z"] + r], quat, pos, R)
    lw.step(5)
    assert not t.success(capture(lw), g)
    # On the table, touching the outside of the wall.
    _put(lw, "cucumber", [0.0, hy + 0.008 + r + 0.002, r + 0.001], quat, pos, R)
    lw.step(30)
    assert not t.success(capture(lw), g)
    # Inside, lying on the floor: success.
    _put(lw, "cucumber", [0.0, 0.0, g["floor_z"] + r + 0.002], quat, pos, R)
    lw.step(60)
    assert t.success(capture(lw), g)


def test_spacebar_half_travel_is_not_pressed(worlds, client):
    t = get_task("press_spacebar")
    lw = load(worlds, "press_spacebar", 0, client)
    g = lw.world.goal
    body, j = lw.joints[g["joint"]]
    start = capture(lw)
    for frac, pressed in ((0.5, False), (0.7, False), (0.8, True), (1.0, True)):
        p.resetJointState(body, j, -frac * g["travel"], physicsClientId=client)
        assert t.success(capture(lw), g) is pressed, frac
    # The spring brings a released spacebar back up.
    p.resetJointState(body, j, -g["travel"], physicsClientId=client)
    lw.step(120)
    assert capture(lw).joints[g["joint"]] > -0.1 * g["travel"]
    assert not t.success(capture(lw), g)
    assert t.progress(start, g) < 0.2


def test_progress_rises_towards_goal(worlds, client):
    t = get_task("cucumber_basket")
    lw = load(worlds, "cucumber_basket", 1, client)
    g = lw.world.goal
    start = capture(lw)
    c = np.array(start.objects["cucumber"].position)
    b = np.array(start.objects["basket"].position)
    mid = c + 0.5 * (b - c)
    mid[2] = c[2] + 0.08
    p.resetBasePositionAndOrientation(
        lw.bodies["cucumber"], mid.tolist(), start.objects["cucumber"].quaternion, physicsClientId=client
    )
    # Carried half way (held: progress is staged, approach < hold < carry; no robot in this
    # world, so the contact alone counts as holding).
    carried = capture(lw)
    carried.contacts.append(Contact("cucumber", "robot", 10.0, 0.0))
    assert t.progress(carried, g) > t.progress(start, g) + 0.2
    # Moved there but not held scores below holding it there.
    assert t.progress(capture(lw), g) < t.progress(carried, g)

    p.resetSimulation(physicsClientId=client)
    t = get_task("press_spacebar")
    lw = load(worlds, "press_spacebar", 1, client)
    g = lw.world.goal
    start = capture(lw)
    body, j = lw.joints[g["joint"]]
    p.resetJointState(body, j, -0.5 * g["travel"], physicsClientId=client)
    assert t.progress(capture(lw), g) > t.progress(start, g) + 0.2


@pytest.mark.parametrize("task", TASKS)
def test_scripted_franka_succeeds(worlds, task, client):
    t = get_task(task)
    wins = []
    for seed in SEEDS:
        lw = load(worlds, task, seed, client, robot=True)
        start = capture(lw)
        assert not t.success(start, lw.world.goal)
        errors = lw.robot.execute(t.scripted_solution(lw.world, start))
        end = capture(lw)
        wins.append(t.success(end, lw.world.goal))
        if wins[-1]:
            assert t.progress(end, lw.world.goal) > t.progress(start, lw.world.goal)
            assert max(errors) < 0.01
        lw.robot.close()
        p.resetSimulation(physicsClientId=client)
    assert sum(wins) >= 4, wins


def test_bad_seed_and_task_are_reported(tmp_path):
    for bad, key in ((-1, "seed"), (1.5, "seed"), ("3", "seed")):
        with pytest.raises(StageError, match=key):
            generate_world(SceneConfig(seed=bad), tmp_path / "w")
    with pytest.raises(StageError, match="known tasks"):
        generate_world(SceneConfig(task="nope"), tmp_path / "w")
    with pytest.raises(StageError, match="distractors"):
        generate_world(SceneConfig(distractors=-2), tmp_path / "w")


def test_unknown_world_joint_or_missing_asset_is_reported(worlds, client, tmp_path):
    world = schemas.load(worlds["press_spacebar", 0][0] / "world.json", schemas.World)
    with pytest.raises(StageError, match="missing"):
        W.build_world(world, client, base_dir=tmp_path)


def test_down_quat_closes_fingers_across_yaw():
    from pwtf.sim.robot import down_quat

    for yaw in (0.0, 0.7, math.pi / 2):
        R = np.array(p.getMatrixFromQuaternion(down_quat(yaw))).reshape(3, 3)
        assert R[:, 2] @ [0, 0, -1] == pytest.approx(1.0, abs=1e-6)  # approach straight down
        assert abs(R[:, 1] @ [math.cos(yaw), math.sin(yaw), 0]) < 1e-6  # finger axis across yaw


def test_same_seed_same_world(worlds, tmp_path):
    """Outputs are a function of the config: DVC's cache stays honest."""
    root, _ = worlds["press_spacebar", 3]
    generate_world(SceneConfig(task="press_spacebar", seed=3, distractors=1), tmp_path / "again")
    assert (tmp_path / "again" / "world.json").read_text() == (root / "world.json").read_text()
    for f in (root / "objects").rglob("*"):
        if f.is_file():
            assert (tmp_path / "again" / f.relative_to(root)).read_bytes() == f.read_bytes(), f


def test_cucumber_on_the_rim_stays_out_in_a_twins_own_frames(worlds, client):
    """cucumber_basket_s0's default twin has the basket's frame 1.7 cm over its bottom, which
    lifted the assets' floor-to-rim band by as much there: a cucumber lying on the rim (its centre
    within 2 cm over it) counted as inside. Bound to the twin's start (Task.bind) it does not."""
    from pwtf.tasks.state import ObjectState

    t = get_task("cucumber_basket")
    lw = load(worlds, "cucumber_basket", 0, client)
    g = lw.world.goal
    start = capture(lw)
    pos, R, quat = _basket_frame(lw)
    r = next(o for o in lw.world.objects if o.name == "cucumber").pose.position[2]
    _put(lw, "cucumber", [0.0, 0.0, g["rim_z"] + r - 0.004], quat, pos, R)  # sunk 4 mm into the rim
    on_rim = capture(lw)

    def twin(state):
        b = state.objects["basket"]
        objs = {
            **state.objects,
            "basket": ObjectState([*b.position[:2], b.position[2] + 0.017], b.quaternion),
        }
        return type(state)(objects=objs, joints=state.joints, contacts=state.contacts, robot=state.robot)

    assert not t.success(on_rim, g) and t.success(twin(on_rim), g)
    assert not t.success(twin(on_rim), t.bind(g, twin(start)))
    assert not t.success(on_rim, t.bind(g, start))
