"""Issue 7: ``holding`` counted any robot contact with partly closed fingers as a grasp, so a
hand resting on the cucumber while the fingers closed on air moved the task to its carry stage
(the default main job's plan stalled at progress 0.32 that way). Then both fingertips on one
upper flank of the reconstructed cucumber still counted (its grasp trials were lost in the lift).
A grasp needs the object between the pads: both finger links touching it from opposite sides,
which :func:`pwtf.tasks.state.capture` records per robot contact (``fingers``, ``pinched``) and
:meth:`pwtf.sim.robot.Franka.grasped` checks the same way."""

from types import SimpleNamespace

import numpy as np
import pybullet as p

from pwtf.sim.robot import FINGERS, Franka, down_quat, pinched
from pwtf.tasks.more_common import holding
from pwtf.tasks.state import Contact, ObjectState, RobotState, SceneState, capture

GRASP = [0.5, 0.0, 0.02]


def _state(fingers: int, pinched: bool) -> SceneState:
    robot = RobotState(ee_position=list(GRASP), ee_quaternion=[1.0, 0.0, 0.0, 0.0], gripper_width=0.03)
    return SceneState(
        objects={"box": ObjectState(list(GRASP), [0.0, 0.0, 0.0, 1.0])},
        contacts=[Contact("box", "robot", 12.0, 0.0, fingers=fingers, pinched=pinched)],
        robot=robot,
    )


def test_a_grasp_needs_the_object_between_both_fingers():
    assert holding(_state(2, True), "box", GRASP)
    assert not holding(_state(2, False), "box", GRASP)  # both fingertips on one flank
    assert not holding(_state(1, False), "box", GRASP)  # one fingertip or the hand only
    assert not holding(_state(0, False), "box", GRASP)


def test_pinched_needs_opposing_contact_normals():
    assert pinched({FINGERS[0]: np.array([1.0, 0.0, 0.0]), FINGERS[1]: np.array([-1.0, 0.03, 0.0])})
    # Measured on the reconstructed cucumber: both pads on its upper flank (the lift lost it).
    flank = {FINGERS[0]: np.array([0.54, -0.16, 0.82]), FINGERS[1]: np.array([0.62, -0.18, 0.76])}
    assert not pinched(flank)
    assert not pinched({FINGERS[0]: np.array([1.0, 0.0, 0.0])})


def _world(client, box_xy, half=(0.015, 0.03, 0.025)):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    plane = p.createMultiBody(
        0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client), physicsClientId=client
    )
    half = list(half)
    box = p.createMultiBody(
        0.1,
        p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client),
        basePosition=[box_xy[0], box_xy[1], half[2]],
        physicsClientId=client,
    )
    robot = Franka(client)
    lw = SimpleNamespace(client=client, bodies={"box": box, "table": plane}, joints={}, robot=robot)
    lw.names = lambda: {box: "box", plane: "table", robot.body: "robot"}
    return lw


def _set_down_half_open(lw, dy: float) -> SceneState:
    """The fingers half closed (4 cm apart), the hand lowered to fingertip height on the box's top,
    ``dy`` off its centre along the finger axis; the scene captured there."""
    quat = down_quat(0.0)
    lw.robot.move_to([GRASP[0], GRASP[1] + dy, 0.12], quat)
    lw.robot._fingers(0.02, 40.0)
    lw.robot.move_to([GRASP[0], GRASP[1] + dy, 0.056], quat)
    return capture(lw)


def test_capture_counts_the_fingers_touching_each_body():
    client = p.connect(p.DIRECT)
    try:
        lw = _world(client, GRASP[:2])
        quat = down_quat(0.0)  # the fingers close along y, across the box's 6 cm side
        lw.robot.move_to([GRASP[0], GRASP[1], 0.12], quat)
        lw.robot.move_to([GRASP[0], GRASP[1], 0.03], quat)
        lw.robot.close_gripper(40.0, 120)
        pinched_state = capture(lw)
        c = next(c for c in pinched_state.contacts if {c.a, c.b} == {"box", "robot"})
        assert c.fingers == 2 and c.pinched
        assert holding(pinched_state, "box", [GRASP[0], GRASP[1], 0.03])
        assert lw.robot.grasped() == lw.bodies["box"]
    finally:
        lw.robot.close()
        p.disconnect(client)


def test_a_fingertip_resting_on_the_object_is_not_a_grasp():
    client = p.connect(p.DIRECT)
    try:
        lw = _world(client, GRASP[:2])
        # The hand set down off-centre: one fingertip rests on the box's top, the other hangs in
        # the air beyond its end.
        state = _set_down_half_open(lw, dy=0.045)
        assert 0.03 < state.robot.gripper_width < 0.046
        touching = [c for c in state.contacts if {c.a, c.b} == {"box", "robot"}]
        assert touching, "the test setup should leave the hand touching the box"
        assert touching[0].fingers < 2
        assert not holding(state, "box", state.robot.ee_position)
    finally:
        lw.robot.close()
        p.disconnect(client)


def test_both_fingertips_on_top_of_an_object_are_not_a_grasp():
    client = p.connect(p.DIRECT)
    try:
        lw = _world(client, GRASP[:2], half=(0.03, 0.07, 0.025))  # wider than the open hand
        state = _set_down_half_open(lw, dy=0.0)
        c = next(c for c in state.contacts if {c.a, c.b} == {"box", "robot"})
        assert c.fingers == 2, "the test setup should rest both fingertips on the box"
        assert not c.pinched
        assert not holding(state, "box", state.robot.ee_position)
        assert lw.robot.grasped() is None
    finally:
        lw.robot.close()
        p.disconnect(client)
