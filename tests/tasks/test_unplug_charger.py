"""Unplug charger: five seeded worlds, the criterion and its near misses, the socket's breakable
joint (holds light pushes, gives way to a pull), a scripted Franka, the ground-truth twin."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
from more_helpers import SEEDS, check_false_at_start, check_settled, load, make_worlds, run_scripted

from pwtf import schemas
from pwtf.synth.objects_more import PLUG_BREAK_FORCE
from pwtf.tasks import get_task
from pwtf.tasks.state import capture
from pwtf.twin.export_gt import export_ground_truth_twin
from pwtf.twin.load import load as load_twin

TASK = "unplug_charger"


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    return make_worlds(TASK, tmp_path_factory)


def test_instruction():
    assert get_task(TASK).instruction == "Unplug the charger"


def test_worlds_settle_with_the_charger_seated(worlds, client):
    check_settled(worlds, client)
    t = get_task(TASK)
    lw = load(worlds, 0, client)
    up, side = t.measure(capture(lw), lw.world.goal)
    assert up == pytest.approx(-lw.world.goal["socket_depth"], abs=1e-3) and side < 1e-3
    # world.json describes the hold; loaded, it is connected and has not broken.
    (joint,) = next(o for o in lw.world.objects if o.name == "charger").breakable_joints
    assert (joint.parent, joint.break_force, joint.axis) == ("power_strip", PLUG_BREAK_FORCE, [0, 0, 1])
    assert lw.breakables["charger/socket"].connected and lw.broken() == {"charger/socket": None}


def test_criterion_false_at_start(worlds, client):
    check_false_at_start(TASK, worlds, client)


def _lift(lw, dz, dxy=(0.0, 0.0)):
    body = lw.bodies["charger"]
    pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=lw.client)
    p.resetBasePositionAndOrientation(
        body, (np.asarray(pos) + [dxy[0], dxy[1], dz]).tolist(), quat, physicsClientId=lw.client
    )


def test_near_misses(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 1, client)
    g = lw.world.goal
    start = capture(lw)
    # Up 8 mm (put there by hand, which unplugs it): the core is still in the 12 mm recess.
    _lift(lw, 0.008)
    half = capture(lw)
    assert not t.success(half, g) and t.progress(half, g) > t.progress(start, g)
    # Released there, it drops back into the socket: not out.
    lw.step(120)
    assert not t.success(capture(lw), g)
    assert not lw.breakables["charger/socket"].connected  # dropped back, it is not plugged in again
    # Pulled 2.5 cm up (the core's bottom 1.3 cm over the strip): out. The planner aims at 3 cm
    # (plan_goal: a grasp on a reconstructed charger's hull lifts the real one by less), so it
    # keeps pulling there, with more to gain.
    _lift(lw, 0.025)
    out = capture(lw)
    plan_goal = t.plan_goal(g)
    assert t.success(out, g) and not t.success(out, plan_goal)
    assert t.progress(out, plan_goal) < 1.0 and t.progress(half, plan_goal) < t.progress(out, plan_goal)
    _lift(lw, 0.025)  # the core's bottom 3.8 cm over the strip
    assert t.success(capture(lw), plan_goal) and "out_height" not in g
    # Set down on the table beside the strip: still out.
    p.resetSimulation(physicsClientId=client)
    lw = load(worlds, 1, client)
    st = capture(lw)
    strip = np.asarray(st.objects["power_strip"].position)
    R = np.array(p.getMatrixFromQuaternion(st.objects["power_strip"].quaternion)).reshape(3, 3)
    beside = strip + R @ [0.0, -0.1, 0.0]
    p.resetBasePositionAndOrientation(
        lw.bodies["charger"],
        [beside[0], beside[1], 0.002],
        st.objects["charger"].quaternion,
        physicsClientId=client,
    )
    lw.step(120)
    assert t.success(capture(lw), g)


def _push(lw, force, steps, at_top=True):
    """``force`` (world frame, N) on the charger, at its brick's top (a finger's push) or its base."""
    body = lw.bodies["charger"]
    g = lw.world.goal
    for _ in range(steps):
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=lw.client)
        where = np.asarray(pos) + (
            R(quat) @ [0, 0, 2 * g["grip_height"] - g["socket_depth"]] if at_top else 0
        )
        p.applyExternalForce(body, -1, list(force), where.tolist(), p.WORLD_FRAME, physicsClientId=lw.client)
        lw.step(1)


def R(quat):
    return np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)


def _seated(lw, tol=3e-4):
    b = lw.breakables["charger/socket"]
    dist, ang = b.seat_error(lw.client)
    return b.connected and b.broke_at is None and dist < tol and ang < 0.01


def test_the_socket_holds_gravity_and_light_pushes(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 0, client)
    lw.step(480)  # two seconds under gravity alone
    assert _seated(lw)
    up = R(capture(lw).objects["power_strip"].quaternion)[:, 2]
    side = R(capture(lw).objects["power_strip"].quaternion)[:, 1]
    _push(lw, 5.0 * side, 120)  # a finger brushing it sideways, at the top of the brick
    _push(lw, -10.0 * up, 120)  # pressed down into the socket
    _push(lw, 0.6 * PLUG_BREAK_FORCE * up, 240)  # a pull below the break force
    assert _seated(lw, tol=1e-3)
    lw.step(120)
    assert _seated(lw) and not t.success(capture(lw), lw.world.goal)


def test_a_pull_above_the_break_force_unplugs_it(worlds, client):
    t = get_task(TASK)
    lw = load(worlds, 0, client)
    lw.step(24)
    up = R(capture(lw).objects["power_strip"].quaternion)[:, 2]
    weight = 9.81 * p.getDynamicsInfo(lw.bodies["charger"], -1, physicsClientId=client)[0]
    # Just above the break force (plus the charger's weight, which the joint also carries).
    _push(lw, (1.1 * PLUG_BREAK_FORCE + weight) * up, 24, at_top=False)
    b = lw.breakables["charger/socket"]
    assert not b.connected and 24 < b.broke_at <= 48
    _push(lw, 2.0 * weight * up, 60, at_top=False)  # then lifted gently: out
    assert t.success(capture(lw), lw.world.goal)


def test_scripted_franka_one_seed(worlds, client):
    assert run_scripted(TASK, worlds, [0], client) == [True]


def test_scripted_franka_pulls_it_out_of_the_joint(worlds, client):
    """The grasp holds while the arm pulls: the joint breaks under the pull, not by slipping out."""
    t = get_task(TASK)
    lw = load(worlds, 2, client, robot=True)
    lw.robot.execute(t.scripted_solution(lw.world, capture(lw)))
    b = lw.breakables["charger/socket"]
    assert b.broke_at is not None and t.success(capture(lw), lw.world.goal)
    assert lw.robot.grasped() == lw.bodies["charger"]


def test_ground_truth_twin_carries_the_joint_and_it_breaks_there(worlds, tmp_path):
    root, _ = worlds[0]
    twin_json = export_ground_truth_twin(root / "world.json", tmp_path / "twin", "unplug_charger_s0")
    twin = schemas.load(twin_json, schemas.Twin)
    (joint,) = next(o for o in twin.objects if o.name == "charger").breakable_joints
    world = schemas.load(root / "world.json", schemas.World)
    assert joint == next(o for o in world.objects if o.name == "charger").breakable_joints[0]
    tw = load_twin(twin_json)
    try:
        lw = tw.lw
        assert _seated(lw)  # settled in the twin, with its estimated mass
        t = get_task(TASK)
        lw.robot.execute(t.scripted_solution(world, capture(lw)))
        assert lw.broken()["charger/socket"] is not None and t.success(capture(lw), world.goal)
        # Restoring the settled state plugs it in again (pybullet's states hold no constraints).
        p.restoreState(stateId=tw.state_id, physicsClientId=tw.client)
        lw.step(1)
        assert lw.breakables["charger/socket"].connected and lw.broken() == {"charger/socket": None}
    finally:
        tw.close()


@pytest.mark.slow
def test_scripted_franka_five_seeds(worlds, client):
    wins = run_scripted(TASK, worlds, SEEDS, client)
    print("unplug_charger scripted", wins)
    assert sum(wins) >= 4, wins


def test_bound_goal_measures_from_the_start_in_a_twins_own_frames(worlds, client):
    """A reconstructed twin's frames sit at its solids: the charger's above the strip's top, the
    strip's at mid-height (unplug_charger_s0's ci twin: 2-3 cm from the assets'). Against the
    assets' socket offset the seated charger already counted as out; bound to the twin's start
    (Task.bind) it is seated, and comes out as in the world."""
    from pwtf.tasks.state import ObjectState

    t = get_task(TASK)
    lw = load(worlds, 0, client)
    g, start = lw.world.goal, capture(lw)

    def shifted(state, dz_plug, lift=0.0):
        objs = dict(state.objects)
        for name, dz in (("charger", dz_plug + lift), ("power_strip", 0.0175)):
            o = objs[name]
            objs[name] = ObjectState([o.position[0], o.position[1] + 0.004, o.position[2] + dz], o.quaternion)
        return type(state)(objects=objs, joints=state.joints, contacts=state.contacts, robot=state.robot)

    twin_start = shifted(start, 0.045)  # the twin's charger frame at its brick's centre
    assert t.success(twin_start, g)  # the assets' offsets: "out" before anything moved
    bound = t.bind(g, twin_start)
    assert not t.success(twin_start, bound) and t.progress(twin_start, bound) < 0.3
    assert t.measure(twin_start, bound) == pytest.approx(t.measure(start, g), abs=1e-6)
    assert not t.success(shifted(start, 0.045, lift=0.018), bound)  # core still in the recess
    assert t.success(shifted(start, 0.045, lift=0.025), bound)  # out by 1.3 cm over the top
    # In the world, bound to its own start, the criterion is the one it was.
    assert t.measure(start, t.bind(g, start)) == pytest.approx(t.measure(start, g), abs=1e-6)

    # The grasp height over the frame: the twin's grasp point at the world's, not 4.5 cm above it.
    def grasp_z(state, goal):
        return state.objects["charger"].position[2] + goal["grip_height"]

    assert grasp_z(twin_start, g) - grasp_z(start, g) > 0.04
    assert grasp_z(twin_start, bound) == pytest.approx(grasp_z(start, g), abs=1e-3)
    assert t.bind(g, start)["grip_height"] == pytest.approx(g["grip_height"], abs=1e-3)
