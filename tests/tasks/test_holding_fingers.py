"""Issue 7: ``holding`` counted any robot contact with partly closed fingers as a grasp, so a
hand resting on the cucumber while the fingers closed on air moved the task to its carry stage
(the default main job's plan stalled at progress 0.32 that way). A grasp needs both finger links
on the object, which :func:`pwtf.tasks.state.capture` now records per robot contact."""

from types import SimpleNamespace

import pybullet as p

from pwtf.sim.robot import Franka, down_quat
from pwtf.tasks.more_common import holding
from pwtf.tasks.state import Contact, ObjectState, RobotState, SceneState, capture

GRASP = [0.5, 0.0, 0.02]


def _state(fingers: int) -> SceneState:
    robot = RobotState(ee_position=list(GRASP), ee_quaternion=[1.0, 0.0, 0.0, 0.0], gripper_width=0.03)
    return SceneState(
        objects={"box": ObjectState(list(GRASP), [0.0, 0.0, 0.0, 1.0])},
        contacts=[Contact("box", "robot", 12.0, 0.0, fingers=fingers)],
        robot=robot,
    )


def test_a_grasp_needs_both_fingers_on_the_object():
    assert holding(_state(2), "box", GRASP)
    assert not holding(_state(1), "box", GRASP)  # one fingertip or the hand only
    assert not holding(_state(0), "box", GRASP)


def _world(client, box_xy):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    plane = p.createMultiBody(
        0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client), physicsClientId=client
    )
    half = [0.015, 0.03, 0.025]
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


def test_capture_counts_the_fingers_touching_each_body():
    client = p.connect(p.DIRECT)
    try:
        lw = _world(client, GRASP[:2])
        quat = down_quat(0.0)  # the fingers close along y, across the box's 6 cm side
        lw.robot.move_to([GRASP[0], GRASP[1], 0.12], quat)
        lw.robot.move_to([GRASP[0], GRASP[1], 0.03], quat)
        lw.robot.close_gripper(40.0, 120)
        pinched = capture(lw)
        c = next(c for c in pinched.contacts if {c.a, c.b} == {"box", "robot"})
        assert c.fingers == 2
        assert holding(pinched, "box", [GRASP[0], GRASP[1], 0.03])
    finally:
        lw.robot.close()
        p.disconnect(client)


def test_a_fingertip_resting_on_the_object_is_not_a_grasp():
    client = p.connect(p.DIRECT)
    try:
        lw = _world(client, GRASP[:2])
        quat = down_quat(0.0)
        # The fingers half closed (4 cm apart), the hand set down off-centre: one fingertip rests
        # on the box's top, the other hangs in the air beyond its end.
        lw.robot.move_to([GRASP[0], GRASP[1] + 0.045, 0.12], quat)
        lw.robot._fingers(0.02, 40.0)
        lw.robot.move_to([GRASP[0], GRASP[1] + 0.045, 0.056], quat)
        state = capture(lw)
        assert 0.03 < state.robot.gripper_width < 0.046
        touching = [c for c in state.contacts if {c.a, c.b} == {"box", "robot"}]
        assert touching, "the test setup should leave the hand touching the box"
        assert touching[0].fingers < 2
        assert not holding(state, "box", state.robot.ee_position)
    finally:
        lw.robot.close()
        p.disconnect(client)
