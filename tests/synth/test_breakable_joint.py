"""Breakable joints in world.json: schema validation, holding, breaking, and pybullet state resets."""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from pwtf import schemas
from pwtf.io import StageError
from pwtf.schemas import BoardInfo, BreakableJoint, Physics, Pose, RobotSpec, SchemaError, World, WorldObject
from pwtf.synth import world as W

BOX = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="{name}">
    <inertial><origin xyz="{com}"/><mass value="1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
    <collision><origin xyz="0 0 0"/><geometry><box size="{size}"/></geometry></collision>
  </link>
</robot>
"""

HELD_AT = [0.0, 0.0, 0.1]
"""The child's pose in the parent's frame: 10 cm above the block, in the air (no contact)."""


def world(tmp_path, break_force=10.0, axis=(0.0, 0.0, 1.0), filter_steps=8) -> World:
    # The child's centre of mass is off its URDF origin: the constraint frames must account for it.
    (tmp_path / "block.urdf").write_text(BOX.format(name="block", com="0 0 0", size="0.1 0.1 0.04"))
    (tmp_path / "plug.urdf").write_text(BOX.format(name="plug", com="0.005 0 0.01", size="0.02 0.02 0.02"))
    joint = BreakableJoint(
        "socket", "block", Pose(list(HELD_AT)), break_force, list(axis), filter_steps=filter_steps
    )
    return World(
        task="",
        seed=0,
        instruction="",
        objects=[
            WorldObject("block", "static", "static", "block.urdf", Pose([0.3, 0.1, 0.02]), Physics(0.0)),
            WorldObject(
                "plug",
                "movable",
                "movable",
                "plug.urdf",
                Pose([0.3, 0.1, 0.12]),
                Physics(0.05),
                breakable_joints=[joint],
            ),
        ],
        robot=RobotSpec(),
        board=BoardInfo(0, 0, 0.0),
    )


@pytest.fixture
def client():
    cid = W.new_client()
    yield cid
    p.disconnect(cid)


def push(lw, force, steps, until_broken=False):
    body = lw.bodies["plug"]
    for _ in range(steps):
        if until_broken and not lw.breakables["plug/socket"].connected:
            return
        pos = p.getBasePositionAndOrientation(body, physicsClientId=lw.client)[0]
        p.applyExternalForce(body, -1, force, pos, p.WORLD_FRAME, physicsClientId=lw.client)
        lw.step(1)


def plug_z(lw) -> float:
    return float(p.getBasePositionAndOrientation(lw.bodies["plug"], physicsClientId=lw.client)[0][2])


def test_old_files_load_without_the_field(tmp_path):
    w = world(tmp_path)
    data = schemas.to_dict(w)
    for o in data["objects"]:
        del o["breakable_joints"]
    (tmp_path / "world.json").write_text(json.dumps(data))
    loaded = schemas.load(tmp_path / "world.json", World)
    assert all(o.breakable_joints == [] for o in loaded.objects)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(break_force=0.0), "break_force must be > 0"),
        (dict(axis=[0.0, 0.0, 2.0]), "axis must be empty or a unit 3-vector"),
        (dict(filter_steps=0), "filter_steps must be >= 1"),
        (dict(parent="nowhere"), "parent must be another object"),
        (dict(parent="plug"), "parent must be another object"),
    ],
)
def test_invalid_breakable_joints_are_refused_by_name(tmp_path, change, message):
    data = schemas.to_dict(world(tmp_path))
    data["objects"][1]["breakable_joints"][0].update(change)
    (tmp_path / "world.json").write_text(json.dumps(data))
    with pytest.raises(SchemaError, match=message) as err:
        schemas.load(tmp_path / "world.json", World)
    assert "socket" in str(err.value) or "plug" in str(err.value)


def test_unknown_parent_link_is_a_stage_error(tmp_path, client):
    w = world(tmp_path)
    w.objects[1].breakable_joints[0].parent_link = "lid"
    with pytest.raises(StageError, match="no link or part 'lid'"):
        W.build_world(w, client, base_dir=tmp_path)


def test_holds_gravity_pushes_and_a_pull_below_the_break_force(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    assert b.connected
    lw.step(240)
    push(lw, [0.0, 0.0, -30.0], 120)  # pressed in: the pull is negative
    push(lw, [30.0, 0.0, 0.0], 120)  # sideways: no pull along the axis
    push(lw, [0.0, 0.0, 9.0], 120)  # 9 N + 0.5 N weight below 10 N
    dist, ang = b.seat_error(client)
    assert b.connected and b.broke_at is None and dist < 1e-4 and ang < 1e-3, (dist, ang)
    assert lw.broken() == {"plug/socket": None}


def test_a_pull_above_the_break_force_breaks_it_and_records_the_step(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    lw.step(10)
    push(lw, [0.0, 0.0, 12.0], 30, until_broken=True)
    assert not b.connected
    # The average over 8 steps passes 10 N after 8 * 10 / (12 - 0.5) ~ 7 steps of pulling.
    assert 10 + 5 <= b.broke_at <= 10 + 9, b.broke_at
    push(lw, [0.0, 0.0, 1.0], 60)  # free: 1 N lifts the 0.05 kg plug
    assert plug_z(lw) > 0.12 + 0.005
    # Broken stays broken: released, it falls onto the block and is not caught again.
    lw.step(240)
    assert not b.connected and plug_z(lw) < 0.06


def test_a_single_step_spike_does_not_break_it(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    lw.step(10)
    push(lw, [0.0, 0.0, 60.0], 1)  # 60 / 8 = 7.5 N on average
    lw.step(30)
    assert lw.breakables["plug/socket"].connected
    # Without the filter the same spike breaks it.
    p.resetSimulation(physicsClientId=client)
    lw = W.build_world(world(tmp_path, filter_steps=1), client, base_dir=tmp_path)
    lw.step(10)
    push(lw, [0.0, 0.0, 60.0], 1)
    assert not lw.breakables["plug/socket"].connected


def test_without_an_axis_the_whole_force_counts(tmp_path, client):
    lw = W.build_world(world(tmp_path, axis=()), client, base_dir=tmp_path)
    lw.step(10)
    push(lw, [12.0, 0.0, 0.0], 30)
    assert not lw.breakables["plug/socket"].connected


def test_restored_states_and_reset_poses_rederive_the_joint(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    lw.step(10)
    seated = p.saveState(physicsClientId=client)
    push(lw, [0.0, 0.0, 15.0], 30)
    assert not b.connected
    # pybullet's states do not hold user constraints: restoring the seated state connects it again.
    p.restoreState(stateId=seated, physicsClientId=client)
    push(lw, [0.0, 0.0, 9.0], 120)
    assert b.connected and b.seat_error(client)[0] < 1e-4
    # Moved out by hand (a reset pose): disconnected, not yanked back.
    body = lw.bodies["plug"]
    p.resetBasePositionAndOrientation(body, [0.3, 0.3, 0.02], [0, 0, 0, 1], physicsClientId=client)
    lw.step(60)
    assert not b.connected
    pos = p.getBasePositionAndOrientation(body, physicsClientId=client)[0]
    assert np.hypot(pos[0] - 0.3, pos[1] - 0.3) < 0.01


def nudge_sideways(lw, mm=2.5):
    """One step of a sideways push just above what the joint can hold: the plug is still connected
    but ~``mm`` off its seat (a state saved mid-push, as after a planning step that pressed on it)."""
    b = lw.breakables["plug/socket"]
    over = 0.05 * mm * 1e-3 / W.TIME_STEP**2  # mass * offset / dt^2: the excess force for one step
    push(lw, [W.MAX_FORCE_FACTOR * b.spec.break_force + over, 0.0, 0.0], 1)
    dist, _ = b.seat_error(lw.client)
    assert b.connected and 0.7 * mm * 1e-3 < dist < 1.5 * mm * 1e-3, dist
    return dist


def pull_trajectory(lw, force=9.0, steps=120) -> np.ndarray:
    out = []
    for _ in range(steps):
        push(lw, [0.0, 0.0, force], 1)
        out.append(p.getBasePositionAndOrientation(lw.bodies["plug"], physicsClientId=lw.client)[0])
    return np.asarray(out)


def test_a_pushed_joint_is_restored_connected_not_guessed_from_its_distance(tmp_path, client):
    """Issue: with the seat tolerance (1 mm) deciding after a restore, a plug saved 2.5 mm off its
    seat mid-push came back free and a 9 N pull (below the 10 N break force) took it out."""
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    lw.step(10)
    assert nudge_sideways(lw) > W.SEAT_TOLERANCE[0]
    sid = lw.save_state()
    state = tmp_path / "pushed.bullet"
    W.save_joint_states(lw, state)
    p.saveBullet(str(state), physicsClientId=client)
    ref = pull_trajectory(lw)  # what the simulation does without a save and restore
    assert b.connected and b.seat_error(client)[0] < 1e-4
    push(lw, [0.0, 0.0, 15.0], 30, until_broken=True)
    assert not b.connected
    # Restored in the same client: connected again, and the pull gives the same motion.
    p.restoreState(stateId=sid, physicsClientId=client)
    again = pull_trajectory(lw)
    assert b.connected and b.broke_at is None
    np.testing.assert_allclose(again, ref, atol=1e-9)
    # Restored from the file in a fresh client (a rollout worker): the same.
    fresh = W.new_client()
    try:
        lw2 = W.build_world(world(tmp_path), fresh, base_dir=tmp_path)
        W.restore_state_file(lw2, state)
        b2 = lw2.breakables["plug/socket"]
        assert b2.connected
        np.testing.assert_allclose(pull_trajectory(lw2), ref, atol=1e-9)
        assert b2.connected and b2.broke_at is None and lw2.broken() == {"plug/socket": None}
    finally:
        p.disconnect(fresh)


def test_a_broken_joint_is_restored_broken_even_near_its_seat(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    lw.step(10)
    push(lw, [0.0, 0.0, 12.0], 30, until_broken=True)
    at = b.broke_at
    assert not b.connected and b.seat_error(client)[0] < W.SEAT_TOLERANCE[0]  # just out: still "seated"
    sid = lw.save_state()
    state = tmp_path / "broken.bullet"
    W.save_joint_states(lw, state)
    p.saveBullet(str(state), physicsClientId=client)
    p.restoreState(stateId=sid, physicsClientId=client)
    lw.step(1)
    assert not b.connected and b.broke_at == at
    fresh = W.new_client()
    try:
        lw2 = W.build_world(world(tmp_path), fresh, base_dir=tmp_path)
        W.restore_state_file(lw2, state)
        push(lw2, [0.0, 0.0, 1.0], 60)  # 1 N lifts the free plug
        assert not lw2.breakables["plug/socket"].connected and lw2.broken() == {"plug/socket": at}
        assert plug_z(lw2) > 0.12 + 0.005
    finally:
        p.disconnect(fresh)


def test_joint_records_of_another_state_or_none_fall_back_to_the_seat(tmp_path, client):
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    lw.step(10)
    seated = tmp_path / "seated.bullet"
    p.saveBullet(str(seated), physicsClientId=client)  # saved without its joints (an old state file)
    nudge_sideways(lw)
    W.save_joint_states(lw, tmp_path / "pushed.bullet")
    push(lw, [0.0, 0.0, 15.0], 30, until_broken=True)
    b = lw.breakables["plug/socket"]
    W.restore_state_file(lw, seated)  # no joints file: seated, so connected
    assert b.connected
    # The pushed state's record does not describe the seated state: ignored, seated decides.
    W.joints_path(seated).write_text(W.joints_path(tmp_path / "pushed.bullet").read_text())
    push(lw, [0.0, 0.0, 15.0], 30, until_broken=True)
    W.restore_state_file(lw, seated)
    assert b.connected and b.broke_at is None


def embedded_world(tmp_path, collide_connected: bool) -> World:
    """The plug held 5 mm inside the block's top, as a reconstructed twin's plug sits fused with
    its socket (the recess never seen)."""
    w = world(tmp_path)
    plug = w.objects[1]
    plug.pose = Pose([0.3, 0.1, 0.045])
    plug.breakable_joints[0].pose = Pose([0.0, 0.0, 0.025])
    plug.breakable_joints[0].collide_connected = collide_connected
    return w


def test_an_embedded_plug_is_broken_by_the_contact_unless_it_skips_collisions_while_connected(
    tmp_path, client
):
    lw = W.build_world(embedded_world(tmp_path, True), client, base_dir=tmp_path)
    lw.step(60)
    assert not lw.breakables["plug/socket"].connected  # pushed out by the overlap: no pull at all
    p.resetSimulation(physicsClientId=client)
    lw = W.build_world(embedded_world(tmp_path, False), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    lw.step(240)
    push(lw, [0.0, 0.0, -30.0], 60)  # pressed in: still held, not through the block
    assert b.connected and b.collisions_off and b.seat_error(client)[0] < 1e-3
    push(lw, [0.0, 0.0, 15.0], 60, until_broken=True)  # a pull above the break force
    assert not b.connected and b.collisions_off  # still inside the block: no contact to fling it
    push(lw, [0.0, 0.0, 0.6], 90)  # lifted clear (just above its 0.49 N weight), then let go
    assert not b.collisions_off
    lw.step(240)
    # Dropped back, it lands on the block's top (0.04 m) instead of falling through it.
    assert 0.045 < plug_z(lw) < 0.06, plug_z(lw)
    # Collision state comes back with a saved joint record.
    rec = b.snapshot(client)
    assert rec["collisions_off"] is False


def test_a_shove_that_makes_the_constraint_yield_does_not_break_it(tmp_path, client):
    """A heavy body ramming the plug sideways (as the arm's fingers did in a twin) makes the
    constraint yield centimetres: that is a shove a socket's walls would take, not a pull. The
    joint holds, the plug goes back to its seat, and a pull still breaks it (W.JAMMED)."""
    lw = W.build_world(world(tmp_path), client, base_dir=tmp_path)
    b = lw.breakables["plug/socket"]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.02, 0.02, 0.005], physicsClientId=client)
    ram = p.createMultiBody(20.0, shape, -1, [0.265, 0.1, 0.128], physicsClientId=client)
    p.setCollisionFilterPair(ram, lw.bodies["block"], -1, -1, 0, physicsClientId=client)
    lw.step(2)
    worst, jammed = 0.0, []
    for _ in range(120):  # 1000 N into the plug's upper edge, its weight carried
        pos = p.getBasePositionAndOrientation(ram, physicsClientId=client)[0]
        p.applyExternalForce(ram, -1, [1000.0, 0.0, 9.81 * 20.0], pos, p.WORLD_FRAME, physicsClientId=client)
        lw.step(1)
        worst = max(worst, b.seat_error(client)[0])
        jammed.append(b.jammed)
    assert worst > 0.01  # it did yield, by more than a centimetre
    # Jammed from the shove until back in its seat (its spring-back is no pull either).
    assert any(jammed) and not b.jammed
    assert b.connected and b.seat_error(client)[0] < 0.002
    p.removeBody(ram, physicsClientId=client)
    push(lw, [0.0, 0.0, 15.0], 60, until_broken=True)
    assert not b.connected
